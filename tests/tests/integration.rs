//! The workspace's integration tests that need no process of their own, in one
//! binary: each file is a module, and the generated models are instantiated once
//! ([`models`]) rather than once per file, which keeps the release build of the
//! tests short. Run one file's tests with `cargo test --release -p asv-tests
//! --test integration rti::`.
//!
//! Files with a process of their own (see `Cargo.toml`): a counting global
//! allocator (`allocations`, `guard_rails`, `soak`), a swap-timing thread
//! (`hot_swap`), a watchdog that aborts the process (`fuzz`, `fuzz_c_abi`), and
//! the solver cache's builds (`solver_cache`, `diagnosis_loop`).

mod common;

/// The generated models every file shares.
mod models {
    runtime::generated_model!(pub Nominal = asv_nominal);
    runtime::generated_model!(pub Paper = asv, residual);
    runtime::generated_model!(pub Coupled = asv_coupled, residual);
    runtime::generated_model!(pub Rate = asv_rate);
}

mod architecture;
mod c_abi;
mod c_abi_feedforward;
mod code_shape;
mod condensing;
mod fast_tanh;
mod faults;
mod front_end;
mod generated_up_to_date;
mod generic;
mod input_rate;
mod learning;
mod observer;
mod online;
mod rti;
mod safety_notes;
mod sensitivities;
mod sparse_qp;
