//! `stlc plot` and `stlc view`: pictures of a plan.json.

use super::{Color, Exit};
use stlc::sema::Mission;
use stlc::viz::PlanDoc;

/// Arguments of `stlc plot`.
#[derive(clap::Args)]
#[command(allow_negative_numbers = true)]
#[command(after_long_help = "\
The SVG has three parts: (a) top (x-y) and side (x-z) views of every trajectory over the \
mission's regions, coloured by role (green: to reach, red: to avoid, amber: both; grey: not in \
the mission; black outline: the workspace), with starts (dots) and waypoints (crosses); \
(b) exact and smooth robustness against iteration, the first satisfying iteration marked; \
(c) every agent's velocity and acceleration per axis against time, with its bounds dashed.

Open it in any web browser or SVG viewer, e.g. `xdg-open plan.svg`.")]
pub struct PlotArgs {
    /// The plan (as written by `stlc plan --out`).
    plan: String,
    /// The mission file (default: the plan's `spec`).
    #[arg(long, value_name = "FILE")]
    spec: Option<String>,
    /// Where to write the SVG (`-` for standard output).
    #[arg(long, short, value_name = "FILE", default_value = "plan.svg")]
    out: String,
    /// Colour diagnostics.
    #[arg(long, value_enum, default_value_t = Color::Auto)]
    color: Color,
}

/// Arguments of `stlc view`.
#[derive(clap::Args)]
#[command(allow_negative_numbers = true)]
#[command(after_long_help = "\
The page is one self-contained file that works offline: open it in a browser \
(`xdg-open plan.html`). Drag to orbit, scroll to zoom, double-click to reset the view, space or \
the Play button to play and pause, the slider to scrub time.")]
pub struct ViewArgs {
    /// The plan (as written by `stlc plan --out`).
    plan: String,
    /// The mission file (default: the plan's `spec`).
    #[arg(long, value_name = "FILE")]
    spec: Option<String>,
    /// Where to write the HTML page (`-` for standard output).
    #[arg(long, short, value_name = "FILE", default_value = "plan.html")]
    out: String,
    /// Colour diagnostics.
    #[arg(long, value_enum, default_value_t = Color::Auto)]
    color: Color,
}

/// Reads a plan and the mission it was made for.
fn load(plan: &str, spec: Option<&str>, color: Color) -> Result<(PlanDoc, Mission), Exit> {
    let src = super::read_source(plan)?;
    let doc = PlanDoc::parse(&src.text).map_err(|e| {
        let d = [e.diagnostic(&src.text)];
        super::report(&d, &src, color);
        super::exit_for(&d)
    })?;
    let spec = match (spec, &doc.spec) {
        (Some(s), _) => s.to_string(),
        (None, Some(s)) => {
            // The path as given to `stlc plan`: relative to where it ran, or to the plan.
            let beside = std::path::Path::new(plan)
                .parent()
                .map(|d| d.join(s))
                .filter(|p| p.exists());
            if std::path::Path::new(s).exists() || s == "-" {
                s.clone()
            } else if let Some(p) = beside {
                p.to_string_lossy().into_owned()
            } else {
                eprintln!(
                    "error: the plan's mission file `{s}` cannot be found (from here or beside the plan); give it with --spec"
                );
                return Err(Exit::Usage);
            }
        }
        (None, None) => {
            eprintln!(
                "error: {}: the plan names no mission file; give it with --spec",
                src.name
            );
            return Err(Exit::Usage);
        }
    };
    if spec == "-" && plan == "-" {
        eprintln!("error: the plan and the mission cannot both be read from standard input");
        return Err(Exit::Usage);
    }
    // A plan made with `--agents N` has N fleet members: check the mission at that size.
    let (_, m) = super::load_mission_fit(&spec, None, Some(doc.agents.len()), color, false)?;
    Ok((doc, m))
}

fn write(path: &str, body: &str, what: &str) -> Exit {
    match super::write_output(path, body) {
        Ok(()) => {
            if path != "-" {
                eprintln!("wrote {what} {path}");
            }
            Exit::Ok
        }
        Err(e) => {
            eprintln!("error: cannot write `{path}`: {e}");
            Exit::Usage
        }
    }
}

/// The SVG of a plan, or the reason it cannot be drawn (printed).
pub fn svg(doc: &PlanDoc, m: &Mission) -> Result<String, Exit> {
    stlc::viz::svg::plot(doc, m).map_err(|e| {
        eprintln!("error: {e}");
        Exit::Rejected
    })
}

/// Runs `stlc plot`.
pub fn plot(args: PlotArgs) -> Exit {
    if let Err(e) = super::check_output_file(&args.out) {
        eprintln!("error: {e}");
        return Exit::Usage;
    }
    let (doc, m) = match load(&args.plan, args.spec.as_deref(), args.color) {
        Ok(x) => x,
        Err(e) => return e,
    };
    match svg(&doc, &m) {
        Ok(s) => write(&args.out, &s, "picture"),
        Err(e) => e,
    }
}

/// Runs `stlc view`.
pub fn view(args: ViewArgs) -> Exit {
    if let Err(e) = super::check_output_file(&args.out) {
        eprintln!("error: {e}");
        return Exit::Usage;
    }
    let (doc, m) = match load(&args.plan, args.spec.as_deref(), args.color) {
        Ok(x) => x,
        Err(e) => return e,
    };
    match stlc::viz::view::page(&doc, &m) {
        Ok(s) => write(&args.out, &s, "page"),
        Err(e) => {
            eprintln!("error: {e}");
            Exit::Rejected
        }
    }
}
