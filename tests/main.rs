//! End-to-end tests of the `ember` binary and the render farm, one module per suite, built
//! as one test binary (`cargo test --test end_to_end`; a suite: `--test end_to_end cli::`).

mod common;

mod bad_inputs;
mod cli;
mod farm;
mod instancing_memory;
mod interrupt;
mod memory_limit;
