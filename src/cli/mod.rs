//! The command line: argument parsing, file reading, rendering and exit codes.
//!
//! Exit codes (the same for every subcommand):
//! - 0: success;
//! - 1: the input was rejected (diagnostics on stderr);
//! - 2: usage or I/O error (bad options, unreadable file);
//! - 3: the input was evaluated (or planned) and does not satisfy the mission;
//! - 130: interrupted (Ctrl-C).

use clap::{Parser, Subcommand};
use std::io::{IsTerminal, Read};
use std::process::ExitCode;

#[cfg(feature = "distributed")]
mod agent;
mod bench;
mod check;
mod dump_ir;
mod eval;
mod export;
mod launch;
mod picture;
mod plan;
mod plan_summary;
mod values;

/// Exit statuses, decided here only.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Exit {
    /// Success.
    Ok = 0,
    /// The mission file (or other input) was rejected.
    Rejected = 1,
    /// Usage or I/O error.
    Usage = 2,
    /// Evaluated, and the mission is not satisfied.
    Unsatisfied = 3,
    /// A distributed plan lost an agent, or one never showed up.
    Lost = 4,
    /// Interrupted by Ctrl-C (SIGINT).
    Interrupted = 130,
}

impl From<Exit> for ExitCode {
    fn from(e: Exit) -> Self {
        ExitCode::from(e as u8)
    }
}

#[derive(Parser)]
#[command(
    name = "stlc",
    version,
    about = "Compile Signal Temporal Logic missions for UAV fleets",
    long_about = "Compile Signal Temporal Logic (STL) missions for fleets of multi-rotor UAVs.\n\n\
        A mission file (.stl) declares regions, agents or fleets, planner settings and one \
        `mission` formula; see docs/language.md.\n\n\
        Exit status: 0 success, 1 input rejected (diagnostics on stderr), 2 usage or I/O error, \
        3 evaluated or planned and the mission is not satisfied, 4 a distributed plan lost an agent, \
        130 interrupted."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Parse and check a mission file; print a summary, or every problem found.
    Check(check::Args),
    /// Print the tape (the lowered mission) one instruction per line.
    DumpIr(dump_ir::Args),
    /// Exact and smooth robustness of a trajectory file (or a plan.json).
    Eval(eval::Args),
    /// Plan trajectories that satisfy the mission (FBDL, Algorithm 1); write them as JSON.
    Plan(Box<plan::Args>),
    /// Run the paper's studies with FBDL and the centralized baseline; print a Table I.
    Bench(bench::Args),
    /// Draw a plan as one SVG: trajectories over the regions, robustness, velocity and acceleration.
    Plot(picture::PlotArgs),
    /// Write a self-contained HTML page that plays a plan back in 3-D.
    View(picture::ViewArgs),
    /// Export a plan for a flight stack: Crazyswarm polynomials, setpoint streams, JSON pieces.
    Export(export::Args),
    /// Run one vehicle of a distributed plan (FBDL over Zenoh); `stlc plan --distributed`
    /// starts one per vehicle.
    #[cfg(feature = "distributed")]
    Agent(Box<agent::Args>),
}

/// When to colour diagnostics.
#[derive(Clone, Copy, Debug, clap::ValueEnum, Default)]
pub enum Color {
    /// When stderr is a terminal and NO_COLOR is not set.
    #[default]
    Auto,
    /// Always.
    Always,
    /// Never.
    Never,
}

impl Color {
    fn enabled(self) -> bool {
        match self {
            Color::Always => true,
            Color::Never => false,
            Color::Auto => {
                std::io::stderr().is_terminal() && std::env::var_os("NO_COLOR").is_none()
            }
        }
    }
}

/// Parses the command line and runs the subcommand.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    // Ctrl-C: end the progress line a terminal may be showing, then exit 130 (128 + SIGINT),
    // as shells expect of an interrupted command. Files are written atomically, so none is
    // left half-written.
    let _ = ctrlc::set_handler(|| {
        // A launcher of agent processes stops them first (`stlc plan --distributed`).
        if launch::LAUNCHING.load(std::sync::atomic::Ordering::SeqCst) {
            launch::INTERRUPTED.store(true, std::sync::atomic::Ordering::SeqCst);
            return;
        }
        if std::io::stderr().is_terminal() {
            eprintln!();
        }
        std::process::exit(Exit::Interrupted as i32);
    });
    // Every phase recurses at most `stlc::syntax::MAX_DEPTH` deep (the front end refuses
    // deeper input); the command runs on a thread with room for that in any build.
    let exit = std::thread::Builder::new()
        .name("stlc".into())
        .stack_size(256 << 20)
        .spawn(move || run(cli))
        .map(|h| h.join().unwrap_or_else(|p| std::panic::resume_unwind(p)));
    match exit {
        Ok(e) => e.into(),
        Err(e) => {
            eprintln!("error: cannot start the command's thread: {e}");
            Exit::Usage.into()
        }
    }
}

fn run(cli: Cli) -> Exit {
    match cli.command {
        Command::Check(args) => check::run(args),
        Command::DumpIr(args) => dump_ir::run(args),
        Command::Eval(args) => eval::run(args),
        Command::Plan(args) => plan::run(*args),
        Command::Bench(args) => bench::run(args),
        Command::Plot(args) => picture::plot(args),
        Command::View(args) => picture::view(args),
        Command::Export(args) => export::run(args),
        #[cfg(feature = "distributed")]
        Command::Agent(args) => agent::run(*args),
    }
}

/// Writes to stdout. A closed pipe (`stlc dump-ir f.stl | head`) ends the output quietly
/// instead of panicking.
pub fn out(text: &str) {
    use std::io::Write;
    let mut stdout = std::io::stdout().lock();
    if let Err(e) = stdout
        .write_all(text.as_bytes())
        .and_then(|_| stdout.flush())
    {
        if e.kind() != std::io::ErrorKind::BrokenPipe {
            eprintln!("error: cannot write the output: {e}");
        }
    }
}

/// A source file read from disk or standard input.
pub struct Source {
    /// The name shown in diagnostics: the path, or `<stdin>`.
    pub name: String,
    /// The text.
    pub text: String,
}

/// Reads `path` (`-` for standard input). On failure prints the error and returns the exit code.
pub fn read_source(path: &str) -> Result<Source, Exit> {
    let (name, bytes) = if path == "-" {
        let mut buf = Vec::new();
        if let Err(e) = std::io::stdin().read_to_end(&mut buf) {
            eprintln!("error: cannot read standard input: {e}");
            return Err(Exit::Usage);
        }
        ("<stdin>".to_string(), buf)
    } else {
        match std::fs::read(path) {
            Ok(b) => (path.to_string(), b),
            Err(e) => {
                eprintln!("error: cannot read `{path}`: {}", io_reason(&e));
                return Err(Exit::Usage);
            }
        }
    };
    match String::from_utf8(bytes) {
        Ok(text) => Ok(Source { name, text }),
        Err(e) => {
            let at = e.utf8_error().valid_up_to();
            eprintln!("error: `{name}` is not valid UTF-8 (first bad byte at offset {at})");
            Err(Exit::Rejected)
        }
    }
}

fn io_reason(e: &std::io::Error) -> String {
    match e.kind() {
        std::io::ErrorKind::NotFound => "no such file".into(),
        std::io::ErrorKind::PermissionDenied => "permission denied".into(),
        std::io::ErrorKind::IsADirectory => "it is a directory".into(),
        _ => e.to_string(),
    }
}

/// Prints diagnostics to stderr.
/// Renders diagnostics that point at no file (a bad setting, an infeasible request) through
/// the one renderer, without a summary line.
pub fn report_plain(diags: &[stlc::diag::Diagnostic], color: Color) {
    let style = stlc::diag::RenderStyle {
        color: color.enabled(),
        width: if color.enabled() { 100 } else { 80 },
    };
    eprint!("{}", stlc::diag::render(diags, "", "", style));
}

/// Renders diagnostics against `src` and prints the summary line (`file: 2 errors`).
pub fn report(diags: &[stlc::diag::Diagnostic], src: &Source, color: Color) {
    if diags.is_empty() {
        return;
    }
    let width = if color.enabled() { 100 } else { 80 };
    let style = stlc::diag::RenderStyle {
        color: color.enabled(),
        width,
    };
    eprint!("{}", stlc::diag::render(diags, &src.name, &src.text, style));
    if let Some(line) = stlc::diag::summary(diags, &src.name) {
        eprintln!("{line}");
    }
}

/// Reads and checks a mission, printing its diagnostics. Returns the source, the mission and
/// the diagnostics, or the exit code when it cannot be used.
pub fn load_mission(
    file: &str,
    agents: Option<u64>,
    color: Color,
    deny_warnings: bool,
) -> Result<(Source, stlc::sema::Mission), Exit> {
    load_mission_fit(file, agents, None, color, deny_warnings)
}

/// [`load_mission`] for a trajectory or plan with `fit` agents: without `--agents`, a mission
/// with one fleet is checked at the size that makes it `fit` agents (what `stlc plan
/// --agents N` did); an `--agents` that disagrees with `fit` is a usage error. The file is
/// read once and its diagnostics printed once, for the size used.
pub fn load_mission_fit(
    file: &str,
    agents: Option<u64>,
    fit: Option<usize>,
    color: Color,
    deny_warnings: bool,
) -> Result<(Source, stlc::sema::Mission), Exit> {
    let src = read_source(file)?;
    let opts = stlc::sema::Options {
        agents: agents.map(|n| n as usize),
    };
    let mut out = stlc::compile(&src.text, &opts);
    if let (Some(n), Some(m)) = (fit, &out.mission) {
        if m.agents.len() != n {
            if let Some(a) = agents {
                eprintln!(
                    "error: `--agents {a}` gives the mission {} agents, but the trajectory has {n}",
                    m.agents.len()
                );
                return Err(Exit::Usage);
            }
            let fleet = m.fleets.len() == 1;
            let fixed = m.agents.iter().filter(|a| a.fleet.is_none()).count();
            if fleet && n > fixed {
                let sized = stlc::compile(
                    &src.text,
                    &stlc::sema::Options {
                        agents: Some(n - fixed),
                    },
                );
                if sized.mission.is_some() {
                    out = sized;
                }
            }
        }
    }
    report(&out.diagnostics, &src, color);
    if exit_for(&out.diagnostics) == Exit::Usage {
        return Err(Exit::Usage);
    }
    match out.mission {
        Some(m) if !deny_warnings || out.diagnostics.is_empty() => Ok((src, m)),
        Some(_) => {
            eprintln!(
                "error: {}: rejected because warnings are denied (--deny-warnings)",
                src.name
            );
            Err(Exit::Rejected)
        }
        None => Err(Exit::Rejected),
    }
}

/// Lowers a mission to a tape; when it cannot be, reports why against `src`.
pub fn lower(
    m: &stlc::sema::Mission,
    smoothing: stlc::ir::Smoothing,
    src: &Source,
    color: Color,
) -> Result<stlc::ir::Tape, Exit> {
    stlc::ir::lower(m, smoothing).map_err(|e| {
        let d = [e.diagnostic(m)];
        report(&d, src, color);
        exit_for(&d)
    })
}

/// A mission read, checked and lowered, with its smoothing settings resolved.
pub struct Loaded {
    /// The mission file.
    pub src: Source,
    /// The checked mission.
    pub mission: stlc::sema::Mission,
    /// Its tape.
    pub tape: stlc::ir::Tape,
    /// The smooth semantics.
    pub smoothing: stlc::ir::Smoothing,
    /// The smoothing constant.
    pub k: f64,
}

/// [`load_mission`], [`SmoothArgs::resolve`] and [`lower`]: what every subcommand that
/// evaluates robustness starts with.
pub fn load_tape(
    file: &str,
    agents: Option<u64>,
    color: Color,
    smooth: &SmoothArgs,
) -> Result<Loaded, Exit> {
    load_tape_fit(file, agents, None, color, smooth)
}

/// [`load_tape`] for a trajectory of `fit` agents (see [`load_mission_fit`]).
pub fn load_tape_fit(
    file: &str,
    agents: Option<u64>,
    fit: Option<usize>,
    color: Color,
    smooth: &SmoothArgs,
) -> Result<Loaded, Exit> {
    let (src, mission) = load_mission_fit(file, agents, fit, color, false)?;
    let (smoothing, k) = smooth.resolve(&mission)?;
    let tape = lower(&mission, smoothing, &src, color)?;
    Ok(Loaded {
        src,
        mission,
        tape,
        smoothing,
        k,
    })
}

/// Options shared by the subcommands that evaluate robustness.
#[derive(clap::Args, Clone, Copy, Debug)]
pub struct SmoothArgs {
    /// Smoothing constant k of the smooth robustness (default: the file's `k`, else 50).
    #[arg(long, value_name = "K")]
    pub k: Option<f64>,
    /// Smooth semantics: `lse` (log-sum-exp, FBL/FBDL) or `under` (Gilpin-Kurtz-Lin: LSE min,
    /// Boltzmann max; never above the exact robustness).
    #[arg(long, value_enum, default_value_t = SmoothingArg::Lse)]
    pub smoothing: SmoothingArg,
}

/// `--smoothing` values.
#[derive(Clone, Copy, Debug, PartialEq, clap::ValueEnum)]
pub enum SmoothingArg {
    /// Log-sum-exp soft-min and soft-max.
    Lse,
    /// Log-sum-exp soft-min, Boltzmann-weighted soft-max: under-approximates.
    Under,
}

impl SmoothArgs {
    /// The smoothing and the constant k to use for mission `m`.
    pub fn resolve(&self, m: &stlc::sema::Mission) -> Result<(stlc::ir::Smoothing, f64), Exit> {
        let k = self.k.or(m.planner.k).unwrap_or(stlc::ir::DEFAULT_K);
        if !(k.is_finite() && k > 0.0) {
            eprintln!("error: `--k` must be a positive number, found {k}");
            return Err(Exit::Usage);
        }
        let s = match self.smoothing {
            SmoothingArg::Lse => stlc::ir::Smoothing::Lse,
            SmoothingArg::Under => stlc::ir::Smoothing::Under,
        };
        Ok((s, k))
    }
}

/// The exit status for reported diagnostics, decided here only: 2 when one is about the
/// command line or the request rather than a file (`--agents` against the file, a planner
/// setting, an infeasible start, a bad `--rate`), else 1 when one is an error, else 0.
pub fn exit_for(diags: &[stlc::diag::Diagnostic]) -> Exit {
    use stlc::diag::Code;
    let usage = diags.iter().any(|d| {
        matches!(
            d.code,
            Code::AgentsWithoutFleet
                | Code::AgentsAmbiguous
                | Code::PlanSetting
                | Code::PlanStart
                | Code::ExportRate
        ) || (d.code == Code::FleetSize && d.primary.is_none())
    });
    if usage {
        Exit::Usage
    } else if stlc::diag::has_errors(diags) {
        Exit::Rejected
    } else {
        Exit::Ok
    }
}

/// The file that writing to `path` changes: the target of a symlink (followed to the end,
/// relative links resolved against their folder), else `path` itself.
fn resolve_output(path: &std::path::Path) -> std::path::PathBuf {
    let mut p = path.to_path_buf();
    for _ in 0..40 {
        match std::fs::read_link(&p) {
            Ok(t) if t.is_absolute() => p = t,
            Ok(t) => p = p.parent().map_or(t.clone(), |d| d.join(&t)),
            Err(_) => break,
        }
    }
    p
}

/// Checks before any work that `path` can be written as an output file: `-`, an existing
/// file that is not a folder, or a new file in a folder that exists.
pub fn check_output_file(path: &str) -> Result<(), String> {
    if path == "-" {
        return Ok(());
    }
    let p = resolve_output(std::path::Path::new(path));
    if p.is_dir() {
        return Err(format!("`{path}` is a folder; give a file name"));
    }
    if p.exists() {
        return Ok(());
    }
    match p.parent() {
        Some(d) if !d.as_os_str().is_empty() && !d.is_dir() => Err(format!(
            "cannot write `{path}`: the folder `{}` does not exist",
            d.display()
        )),
        _ => Ok(()),
    }
}

/// Writes an output file. `-` is standard output. A symlink is written through to its target.
/// A regular file (or a new one) is written to a temporary file in the same folder and renamed
/// over it, so it is never left half-written (an existing file keeps its permissions). A FIFO
/// or a device is written to directly.
pub fn write_output(path: &str, body: &str) -> std::io::Result<()> {
    use std::io::Write;
    if path == "-" {
        out(body);
        return Ok(());
    }
    let p = resolve_output(std::path::Path::new(path));
    let meta = std::fs::metadata(&p).ok();
    if let Some(m) = &meta {
        if m.is_dir() {
            return Err(std::io::Error::new(
                std::io::ErrorKind::IsADirectory,
                "it is a folder",
            ));
        }
        if !m.is_file() {
            // A FIFO, a character or block device: stream into it.
            let mut f = std::fs::OpenOptions::new().write(true).open(&p)?;
            f.write_all(body.as_bytes())?;
            return f.flush();
        }
    }
    let name = p
        .file_name()
        .map_or_else(|| std::ffi::OsString::from("out"), |n| n.to_os_string());
    let mut tmp_name = std::ffi::OsString::from(".");
    tmp_name.push(&name);
    tmp_name.push(format!(".{}.tmp", std::process::id()));
    let tmp = p.with_file_name(tmp_name);
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(body.as_bytes())?;
        f.sync_all()?;
        if let Some(m) = &meta {
            std::fs::set_permissions(&tmp, m.permissions())?;
        }
        std::fs::rename(&tmp, &p)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// `--agents N`: a whole number from 1 to [`stlc::sema::MAX_FLEET`].
pub fn fleet_size(s: &str) -> Result<u64, String> {
    match s.trim().parse::<i128>() {
        Ok(n) if (1..=stlc::sema::MAX_FLEET as i128).contains(&n) => Ok(n as u64),
        _ => Err(format!(
            "the fleet size must be a whole number from 1 to {}",
            stlc::sema::MAX_FLEET
        )),
    }
}
