//! `asv`: experiments over the generated solvers.
mod plots;

fn main() {}
