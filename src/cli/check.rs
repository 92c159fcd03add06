//! `stlc check FILE`: parse and check a mission, print a summary or the diagnostics.

use super::{Color, Exit};

/// Arguments of `stlc check`.
#[derive(clap::Args)]
pub struct Args {
    /// The mission file (`-` reads standard input).
    file: String,
    /// Override the size of the file's fleet (the file must have exactly one fleet).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..=stlc::sema::MAX_FLEET as u64))]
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
    let src = match super::read_source(&args.file) {
        Ok(s) => s,
        Err(e) => return e,
    };
    let opts = stlc::sema::Options {
        agents: args.agents.map(|n| n as usize),
    };
    let out = super::compile(&src.text, &opts);
    super::report(&out.diagnostics, &src, args.color);
    if super::is_usage(&out.diagnostics) {
        return Exit::Usage;
    }
    let warned = args.deny_warnings && !out.diagnostics.is_empty();
    match out.mission {
        Some(m) if !warned => {
            if !args.quiet {
                println!("ok: {}", src.name);
                print!("{}", stlc::sema::print::summary(&m));
            }
            Exit::Ok
        }
        _ => Exit::Rejected,
    }
}
