//! The server binary as operators run it (`CARGO_BIN_EXE_server`, which Cargo builds for
//! the `server` package's tests): draining on SIGTERM, a SIGKILL during ladder play, the
//! commands that work on a data directory. One test program with a module per part, so
//! that CI links it once; run one part with
//! `cargo test --release --workspace --test binary -- PART::`.

mod drain;
mod ladder_crash;
mod operator_cli;
