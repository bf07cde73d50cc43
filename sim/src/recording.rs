//! Recordings: see the crate docs.
