//! The `gapc` command line: argument types and the commands behind them.
//!
//! This is the only crate that reads files, prints and decides exit codes;
//! everything below it works on values and returns typed errors, which are
//! wrapped here with `anyhow` and a context line naming the file.

pub mod compile;
pub mod inspect;
pub mod load;
pub mod output;
pub mod quantize;
pub mod run;
pub mod verify;
