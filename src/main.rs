//! The `stlc` command-line tool. Each subcommand lives in `cli/`; this file only dispatches.
#![forbid(unsafe_code)]

mod cli;

fn main() -> std::process::ExitCode {
    cli::main()
}
