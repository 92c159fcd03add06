//! `stlc dump-ir FILE`: the tape the mission lowers to.

use super::{Color, Exit, SmoothArgs};

/// Arguments of `stlc dump-ir`.
#[derive(clap::Args)]
#[command(allow_negative_numbers = true)]
pub struct Args {
    /// The mission file (`-` reads standard input).
    file: String,
    /// Override the size of the file's fleet.
    #[arg(long, value_name = "N", value_parser = super::fleet_size)]
    agents: Option<u64>,
    #[command(flatten)]
    smooth: SmoothArgs,
    /// Colour diagnostics.
    #[arg(long, value_enum, default_value_t = Color::Auto)]
    color: Color,
}

/// Runs `stlc dump-ir`.
pub fn run(args: Args) -> Exit {
    match super::load_tape(&args.file, args.agents, args.color, &args.smooth) {
        Ok(l) => {
            super::out(&stlc::ir::print::dump(&l.tape, &l.src.text, l.k));
            Exit::Ok
        }
        Err(e) => e,
    }
}
