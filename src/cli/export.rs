//! `stlc export PLAN.json`: the plan in the formats flight stacks take (also `stlc plan
//! --export FORMAT:PATH`).

use super::Exit;
use stlc::export::{self, ExportError, Fleet, Frame};
use stlc::viz::PlanDoc;

/// Arguments of `stlc export`.
#[derive(clap::Args)]
#[command(allow_negative_numbers = true)]
#[command(after_long_help = "\
Formats:
  crazyswarm  one CSV per UAV in DIR (uav[3] -> uav_3.csv), Crazyswarm's uav_trajectory layout: \
header Duration,x^0..x^7,y^0..y^7,z^0..z^7,yaw^0..yaw^7, one row per segment, coefficients in \
ascending powers of the segment's local time (m, s). Warns above 31 pieces (the Crazyflie's \
trajectory memory).
  setpoints   one CSV per UAV in DIR: t,x,y,z,vx,vy,vz,ax,ay,az,yaw at --rate Hz (default 100), \
evaluated from the polynomials; --frame enu (default: the mission's frame, x east, y north, z up) \
or ned (PX4: x north, y east, z down).
  json        one JSON file (FILE, or - for standard output): \
{\"agents\": [{\"name\", \"pieces\": [{\"duration\", \"x\": [c0..c5], \"y\", \"z\"}]}]}.

DIR is created if it does not exist; files in it with the same names are replaced.

A plan marked unsatisfied or incomplete is refused unless --force. Exit status: 0 written, \
1 the plan is rejected (unreadable, no waypoints, inconsistent, refused), 2 usage or I/O error.")]
pub struct Args {
    /// The plan (as written by `stlc plan --out`; `-` reads standard input).
    plan: String,
    /// The format.
    #[arg(long, short, value_enum)]
    format: Format,
    /// The folder to write into (crazyswarm, setpoints), or the file (json; `-` for standard
    /// output).
    #[arg(long, short, value_name = "PATH")]
    out: String,
    /// Setpoints per second (setpoints only; default 100).
    #[arg(long, value_name = "HZ")]
    rate: Option<f64>,
    /// Coordinate frame of the setpoints (setpoints only; default enu).
    #[arg(long, value_enum)]
    frame: Option<FrameArg>,
    /// Export even a plan marked unsatisfied or incomplete.
    #[arg(long)]
    force: bool,
}

/// `--format` values.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    /// Crazyswarm / Crazyswarm2 piecewise polynomials, one CSV per UAV.
    Crazyswarm,
    /// Position/velocity/acceleration setpoints at a fixed rate, one CSV per UAV.
    Setpoints,
    /// Every UAV's pieces in one JSON file.
    Json,
}

impl Format {
    fn name(self) -> &'static str {
        match self {
            Format::Crazyswarm => "crazyswarm",
            Format::Setpoints => "setpoints",
            Format::Json => "json",
        }
    }
}

/// `--frame` values.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum FrameArg {
    /// x east, y north, z up: the mission's own frame.
    Enu,
    /// x north, y east, z down (PX4's local frame).
    Ned,
}

impl From<FrameArg> for Frame {
    fn from(f: FrameArg) -> Self {
        match f {
            FrameArg::Enu => Frame::Enu,
            FrameArg::Ned => Frame::Ned,
        }
    }
}

/// What to export and where.
#[derive(Clone, Debug)]
pub struct Target {
    /// The format.
    pub format: Format,
    /// The folder (or the file, for json).
    pub path: String,
    /// Setpoint rate, Hz.
    pub rate: f64,
    /// Setpoint frame.
    pub frame: Frame,
}

/// The default setpoint rate, Hz.
pub const DEFAULT_RATE: f64 = 100.0;

impl Target {
    /// Parses `FORMAT:PATH` (`stlc plan --export`).
    pub fn parse(s: &str) -> Result<(Format, String), String> {
        let (f, path) = s
            .split_once(':')
            .ok_or_else(|| format!("expected FORMAT:PATH (e.g. crazyswarm:out), found `{s}`"))?;
        let format = <Format as clap::ValueEnum>::from_str(f, false).map_err(|_| {
            format!("unknown export format `{f}`: expected crazyswarm, setpoints or json")
        })?;
        if path.is_empty() {
            return Err(format!("`{s}` names no folder or file after the `:`"));
        }
        Ok((format, path.to_string()))
    }

    /// Checks, before any work, that the target can be written: a folder that exists or can
    /// be created (its nearest existing ancestor is a folder), or a file whose folder exists.
    pub fn check(&self) -> Result<(), String> {
        let p = std::path::Path::new(&self.path);
        if self.format == Format::Json {
            return super::check_output_file(&self.path);
        }
        if p.exists() && !p.is_dir() {
            return Err(format!("`{}` exists and is not a folder", self.path));
        }
        let mut up = p.parent();
        while let Some(d) = up {
            if d.as_os_str().is_empty() || d.is_dir() {
                return Ok(());
            }
            if d.exists() {
                return Err(format!("`{}` is not a folder", d.display()));
            }
            up = d.parent();
        }
        Ok(())
    }
}

fn rejected(plan: &str, e: &ExportError) -> Exit {
    let src = super::Source {
        name: plan.to_string(),
        text: String::new(),
    };
    let d = [e.diagnostic()];
    super::report(&d, &src, super::Color::Auto);
    super::exit_for(&d)
}

/// Writes `doc` to `target`; on success returns what was written (one line for the summary).
/// A refused plan (unsatisfied or incomplete, without `force`) is an error.
pub fn write(doc: &PlanDoc, name: &str, target: &Target, force: bool) -> Result<String, Exit> {
    if !force {
        if let Some(e) = export::refusal(doc) {
            return Err(rejected(name, &e));
        }
    }
    let fleet = Fleet::from_plan(doc).map_err(|e| rejected(name, &e))?;
    let io = |path: &str, e: std::io::Error| {
        eprintln!("error: cannot write `{path}`: {e}");
        Exit::Usage
    };
    if target.format == Format::Json {
        super::write_output(&target.path, &export::pieces_json(&fleet))
            .map_err(|e| io(&target.path, e))?;
        let n = fleet.vehicles.len();
        return Ok(format!(
            "wrote {} (the pieces of {n} agent{} as JSON)",
            target.path,
            if n == 1 { "" } else { "s" }
        ));
    }
    if target.format == Format::Setpoints {
        // Check the rate for every agent before writing any file.
        for v in &fleet.vehicles {
            export::setpoint_rows(stlc::traj::poly::duration(&v.pieces), target.rate).map_err(
                |e| {
                    rejected(name, &e);
                    Exit::Usage
                },
            )?;
        }
    }
    std::fs::create_dir_all(&target.path).map_err(|e| io(&target.path, e))?;
    let dir = std::path::Path::new(&target.path);
    for v in &fleet.vehicles {
        let body = match target.format {
            Format::Crazyswarm => {
                if v.pieces.len() > export::CRAZYFLIE_MAX_PIECES {
                    eprintln!(
                        "warning: `{}` has {} pieces, but a Crazyflie's trajectory memory holds {} \
                         uncompressed pieces\n  help: plan with a longer segment (`planner {{ tau = ...; }}`), \
                         or upload the flight in parts of at most {} pieces",
                        v.name,
                        v.pieces.len(),
                        export::CRAZYFLIE_MAX_PIECES,
                        export::CRAZYFLIE_MAX_PIECES
                    );
                }
                if v.pieces.len() == 1 {
                    eprintln!(
                        "warning: `{}` has 1 piece: Crazyswarm's `loadcsv` (numpy.loadtxt) reads a \
                         one-row file as a 1-D array and fails\n  help: plan with a shorter segment \
                         (`planner {{ tau = ...; }}`) so the flight has at least 2 pieces",
                        v.name
                    );
                }
                export::crazyswarm_csv(&v.pieces)
            }
            _ => export::setpoints_csv(&v.pieces, target.rate, target.frame)
                .map_err(|e| rejected(name, &e))?,
        };
        let path = dir.join(format!("{}.csv", v.file_stem));
        let path = path.to_string_lossy();
        super::write_output(&path, &body).map_err(|e| io(&path, e))?;
    }
    let (first, last) = (
        &fleet.vehicles[0].file_stem,
        &fleet.vehicles[fleet.vehicles.len() - 1].file_stem,
    );
    let files = if fleet.vehicles.len() == 1 {
        format!("{first}.csv")
    } else {
        format!("{first}.csv .. {last}.csv")
    };
    let what = match target.format {
        Format::Crazyswarm => "Crazyswarm piecewise polynomials".to_string(),
        _ => format!(
            "setpoints at {} Hz, {}",
            target.rate,
            target.frame.name().to_uppercase()
        ),
    };
    Ok(format!(
        "wrote {} {} to {}/ ({files})",
        fleet.vehicles.len(),
        if fleet.vehicles.len() == 1 {
            "file"
        } else {
            "files"
        },
        target.path.trim_end_matches('/'),
    ) + &format!(": {what}"))
}

/// Runs `stlc export`.
pub fn run(args: Args) -> Exit {
    if args.format != Format::Setpoints && (args.rate.is_some() || args.frame.is_some()) {
        eprintln!(
            "error: --rate and --frame apply to --format setpoints, not {}",
            args.format.name()
        );
        return Exit::Usage;
    }
    let target = Target {
        format: args.format,
        path: args.out,
        rate: args.rate.unwrap_or(DEFAULT_RATE),
        frame: args.frame.map(Frame::from).unwrap_or_default(),
    };
    if let Err(e) = target.check() {
        eprintln!("error: {e}");
        return Exit::Usage;
    }
    if let Err(e) = export::setpoint_rows(0.0, target.rate) {
        let d = [e.diagnostic()];
        super::report_plain(&d, super::Color::Auto);
        return super::exit_for(&d);
    }
    let src = match super::read_source(&args.plan) {
        Ok(s) => s,
        Err(e) => return e,
    };
    let doc = match PlanDoc::parse(&src.text) {
        Ok(d) => d,
        Err(e) => {
            let d = [e.diagnostic(&src.text)];
            super::report(&d, &src, super::Color::Auto);
            return super::exit_for(&d);
        }
    };
    match write(&doc, &src.name, &target, args.force) {
        Ok(line) => {
            eprintln!("{line}");
            Exit::Ok
        }
        Err(e) => e,
    }
}
