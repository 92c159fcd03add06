//! `stlc dump-ir FILE`: the tape the mission lowers to.

use super::{Color, Exit, SmoothArgs};

/// Arguments of `stlc dump-ir`.
#[derive(clap::Args)]
pub struct Args {
    /// The mission file (`-` reads standard input).
    file: String,
    /// Override the size of the file's fleet.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..=stlc::sema::MAX_FLEET as u64))]
    agents: Option<u64>,
    #[command(flatten)]
    smooth: SmoothArgs,
    /// Colour diagnostics.
    #[arg(long, value_enum, default_value_t = Color::Auto)]
    color: Color,
}

/// Runs `stlc dump-ir`.
pub fn run(args: Args) -> Exit {
    let (src, m) = match super::load_mission(&args.file, args.agents, args.color, false) {
        Ok(x) => x,
        Err(e) => return e,
    };
    let (smoothing, k) = match args.smooth.resolve(&m) {
        Ok(x) => x,
        Err(e) => return e,
    };
    match super::lower(&m, smoothing) {
        Ok(tape) => {
            super::out(&stlc::ir::print::dump(&tape, &src.text, k));
            Exit::Ok
        }
        Err(e) => e,
    }
}
