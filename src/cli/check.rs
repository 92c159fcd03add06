//! `stlc check FILE`: parse and check a mission, print a summary or the diagnostics.

use super::{Color, Exit};

/// Arguments of `stlc check`.
#[derive(clap::Args)]
#[command(allow_negative_numbers = true)]
pub struct Args {
    /// The mission file (`-` reads standard input).
    file: String,
    /// Override the size of the file's fleet (the file must have exactly one fleet).
    #[arg(long, value_name = "N", value_parser = super::fleet_size)]
    agents: Option<u64>,
    /// Treat warnings as errors (exit 1 if there is any).
    #[arg(long)]
    deny_warnings: bool,
    /// Print nothing on success (diagnostics still go to stderr).
    #[arg(short, long)]
    quiet: bool,
    /// Colour diagnostics.
    #[arg(long, value_enum, default_value_t = Color::Auto)]
    color: Color,
}

/// Runs `stlc check`.
pub fn run(args: Args) -> Exit {
    match super::load_mission(&args.file, args.agents, args.color, args.deny_warnings) {
        Ok((src, m)) => {
            if !args.quiet {
                super::out(&format!(
                    "ok: {}\n{}",
                    src.name,
                    stlc::sema::print::summary(&m)
                ));
            }
            Exit::Ok
        }
        Err(e) => e,
    }
}
