//! `stlc plan FILE`: trajectories that satisfy the mission, by FBDL (Algorithm 1).

use super::{Color, Exit, SmoothArgs};
use serde_json::{Value, json};
use std::fmt::Write;
use std::io::IsTerminal;
use std::time::{Duration, Instant};
use stlc::plan::{self, Plan, Problem, Schedule, Settings, StepRule};
use stlc::sema::print::num;

/// Arguments of `stlc plan`.
#[derive(clap::Args)]
#[command(allow_negative_numbers = true)]
#[command(after_long_help = "\
Exit status: 0 when the plan satisfies the mission (exact robustness > 0), 3 when it does not \
(the best plan found is still written with --out), 1 when the mission file is rejected, 2 for \
usage and I/O errors or an infeasible request (a start outside the workspace, ...).

The same seed gives the same plan whatever the thread count.")]
pub struct Args {
    /// The mission file (`-` reads standard input).
    file: String,
    /// Override the size of the file's fleet.
    #[arg(long, value_name = "N", value_parser = super::fleet_size)]
    agents: Option<u64>,
    /// Seed of the random starts (default: the file's `seed`, else 1).
    #[arg(long, value_name = "S")]
    seed: Option<u64>,
    /// Write the plan (waypoints, sampled p/v/a, history) to this JSON file.
    #[arg(long, short, value_name = "FILE")]
    out: Option<String>,
    /// Also draw the plan as an SVG (what `stlc plot` draws).
    #[arg(long, value_name = "FILE")]
    plot: Option<String>,
    /// Also export the plan (what `stlc export` writes): `crazyswarm:DIR`, `setpoints:DIR`
    /// or `json:FILE`; may be repeated. An unsatisfied plan is not exported unless
    /// --force-export.
    #[arg(long, value_name = "FORMAT:PATH", value_parser = super::export::Target::parse)]
    export: Vec<(super::export::Format, String)>,
    /// Setpoints per second of `--export setpoints:DIR`.
    #[arg(long, value_name = "HZ", default_value_t = super::export::DEFAULT_RATE)]
    export_rate: f64,
    /// Coordinate frame of `--export setpoints:DIR`.
    #[arg(long, value_enum, value_name = "FRAME", default_value_t = super::export::FrameArg::Enu)]
    export_frame: super::export::FrameArg,
    /// Export even an unsatisfied plan.
    #[arg(long)]
    force_export: bool,
    /// Starts to use instead of the file's: `{"starts": [[x, y, z], ...]}`, one per agent in
    /// the mission's order.
    #[arg(long, value_name = "FILE")]
    starts: Option<String>,
    /// The method: FBDL (Algorithm 1, distributed) or the centralized SQP baseline.
    #[arg(long, value_enum, default_value_t = Solver::Fbdl)]
    solver: Solver,
    /// Iteration limit of one run (default: 2000 for fbdl, 500 for centralized).
    #[arg(long, value_name = "R")]
    max_iter: Option<usize>,
    /// Stop when the best exact robustness has not grown by more than --threshold in this
    /// many iterations.
    #[arg(long, value_name = "R", default_value_t = plan::DEFAULT_PATIENCE)]
    patience: usize,
    /// See --patience, m.
    #[arg(long, value_name = "M", default_value_t = plan::DEFAULT_THRESHOLD)]
    threshold: f64,
    /// Proximal weight alpha of the subproblem (FBDL eq. 3); smaller takes bolder steps.
    #[arg(long, value_name = "A", default_value_t = plan::DEFAULT_ALPHA)]
    alpha: f64,
    /// FBDL multi-start: when a run ends unsatisfied, start again (up to R times) from a random
    /// feasible initial point drawn from the seed, keeping the best plan; 0 is the paper's
    /// Algorithm 1 alone.
    #[arg(long, value_name = "R", default_value_t = plan::DEFAULT_RESTARTS)]
    restarts: usize,
    /// FBDL continuation on k: when a run ends unsatisfied, go on from its best iterate with
    /// k x 4, up to this many times (before any restart); 0 is the paper's algorithm.
    #[arg(long, value_name = "N", default_value_t = plan::DEFAULT_K_STEPS)]
    k_steps: usize,
    /// FBDL: when to polish the plan with the centralized solver (SQP started from FBDL's
    /// plan, run to a local optimum; a joint, not distributed, solve). `--polish` alone is
    /// `always`.
    #[arg(long, value_enum, value_name = "WHEN", default_value_t = PolishArg::Unsatisfied,
          num_args = 0..=1, default_missing_value = "always")]
    polish: PolishArg,
    /// FBDL: iterations of all runs together (continuation and restarts included).
    #[arg(long, value_name = "R", default_value_t = plan::DEFAULT_BUDGET)]
    budget: usize,
    /// Constant step size gamma in (0, 1] instead of the paper's 0.99^r + 0.001.
    #[arg(long, value_name = "G")]
    gamma: Option<f64>,
    #[command(flatten)]
    smooth: SmoothArgs,
    /// Number of agent groups S_i, visited cyclically (default: the two halves of a fleet,
    /// else one group per agent).
    #[arg(long, value_name = "G")]
    groups: Option<usize>,
    /// Consecutive iterations per group (block-cyclic schedule; 1 is cyclic).
    #[arg(long, value_name = "B", default_value_t = 1)]
    block: usize,
    /// Threads for the agents of a group (default: all cores). Does not change the result.
    #[arg(long, value_name = "T", value_parser = stlc::plan::parse_threads)]
    threads: Option<usize>,
    /// No progress line (it is only drawn when stderr is a terminal anyway).
    #[arg(long)]
    no_progress: bool,
    /// Colour diagnostics.
    #[arg(long, value_enum, default_value_t = Color::Auto)]
    color: Color,
}

/// `--polish` values.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum PolishArg {
    /// Never: FBDL's plan as it is.
    Never,
    /// Only when FBDL's plan does not satisfy the mission (a last attempt before giving up).
    Unsatisfied,
    /// Always (for robustness).
    Always,
}

impl From<PolishArg> for plan::central::Polish {
    fn from(p: PolishArg) -> Self {
        match p {
            PolishArg::Never => plan::central::Polish::Never,
            PolishArg::Unsatisfied => plan::central::Polish::Unsatisfied,
            PolishArg::Always => plan::central::Polish::Always,
        }
    }
}

/// `--solver` values.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Solver {
    /// Fly-by-Distributed-Logic: Algorithm 1, one convex subproblem per agent of a group.
    Fbdl,
    /// Centralized: SQP over every agent's waypoints at once (L-BFGS Hessian, clarabel QPs,
    /// Armijo line search), run to a local optimum.
    Centralized,
}

impl Solver {
    /// `fbdl` or `centralized`, as written in plan.json.
    pub fn name(self) -> &'static str {
        match self {
            Solver::Fbdl => "fbdl",
            Solver::Centralized => "centralized",
        }
    }
}

fn usage(msg: impl std::fmt::Display) -> Exit {
    eprintln!("error: {msg}");
    Exit::Usage
}

/// Reads `{"starts": [[x, y, z], ...]}`.
fn read_starts(path: &str, agents: usize) -> Result<Vec<nalgebra::Vector3<f64>>, Exit> {
    let src = super::read_source(path)?;
    let v: Value = serde_json::from_str(&src.text).map_err(|e| {
        eprintln!("error: {}:{}:{}: {e}", src.name, e.line(), e.column());
        Exit::Rejected
    })?;
    let bad = |m: String| {
        eprintln!("error: {}: {m}", src.name);
        Exit::Rejected
    };
    let Some(list) = v.get("starts").and_then(Value::as_array) else {
        return Err(bad("expected an object with a `starts` list".into()));
    };
    if list.len() != agents {
        return Err(bad(format!(
            "{} starts given, but the mission has {agents} agents",
            list.len()
        )));
    }
    list.iter()
        .enumerate()
        .map(|(i, p)| {
            let xs: Option<Vec<f64>> = p
                .as_array()
                .filter(|a| a.len() == 3)
                .map(|a| a.iter().filter_map(Value::as_f64).collect());
            match xs {
                Some(x) if x.len() == 3 => Ok(nalgebra::Vector3::new(x[0], x[1], x[2])),
                _ => Err(bad(format!("starts[{i}] is not a point [x, y, z]"))),
            }
        })
        .collect()
}

/// Runs `stlc plan`.
pub fn run(args: Args) -> Exit {
    if args.max_iter == Some(0) {
        return usage("`--max-iter` must be at least 1");
    }
    if args.budget == 0 {
        return usage("`--budget` must be at least 1");
    }
    let max_iter = args.max_iter.unwrap_or(match args.solver {
        Solver::Fbdl => plan::DEFAULT_MAX_ITER,
        Solver::Centralized => plan::central::DEFAULT_MAX_ITER,
    });
    if args.block == 0 {
        return usage("`--block` must be at least 1");
    }
    if args.patience == 0 {
        return usage("`--patience` must be at least 1");
    }
    if !(args.alpha.is_finite() && args.alpha > 0.0) {
        return usage(format!(
            "`--alpha` must be a positive number, found {}",
            args.alpha
        ));
    }
    if !(args.threshold.is_finite() && args.threshold >= 0.0) {
        return usage(format!(
            "`--threshold` must be a number >= 0, found {}",
            args.threshold
        ));
    }
    if let Some(g) = args.gamma.filter(|g| !(*g > 0.0 && *g <= 1.0)) {
        return usage(format!("`--gamma` must be in (0, 1], found {g}"));
    }
    let exports: Vec<super::export::Target> = args
        .export
        .iter()
        .map(|(format, path)| super::export::Target {
            format: *format,
            path: path.clone(),
            rate: args.export_rate,
            frame: args.export_frame.into(),
        })
        .collect();
    if exports
        .iter()
        .any(|t| t.format == super::export::Format::Setpoints)
    {
        if let Err(e) = stlc::export::setpoint_rows(0.0, args.export_rate) {
            return usage(e.message);
        }
    }
    for t in &exports {
        if let Err(e) = t.check() {
            return usage(e);
        }
    }
    for path in [&args.out, &args.plot].into_iter().flatten() {
        if let Err(e) = super::check_output_file(path) {
            return usage(e);
        }
    }
    let super::Loaded {
        src,
        mission: m,
        tape,
        k,
        ..
    } = match super::load_tape(&args.file, args.agents, args.color, &args.smooth) {
        Ok(x) => x,
        Err(e) => return e,
    };
    let agents = m.agents.len();
    let schedule = match args.groups {
        None => Schedule {
            block: args.block,
            ..Schedule::default_for(&m)
        },
        Some(g) if g >= 1 && g <= agents => Schedule::split(agents, g, args.block),
        Some(g) => {
            return usage(format!(
                "`--groups` must be between 1 and {agents} (the agents), found {g}"
            ));
        }
    };
    let seed = args.seed.or(m.planner.seed).unwrap_or(1);
    let starts = match &args.starts {
        Some(path) => match read_starts(path, agents) {
            Ok(s) => s,
            Err(e) => return e,
        },
        None => match plan::starts::resolve(&m, seed) {
            Ok(s) => s,
            Err(e) => return usage(e),
        },
    };
    let problem = match Problem::new(&m, &tape, starts) {
        Ok(p) => p,
        Err(e) => return usage(e),
    };
    let settings = Settings {
        k,
        alpha: args.alpha,
        step: args.gamma.map_or(StepRule::Paper, StepRule::Constant),
        max_iter,
        patience: args.patience,
        threshold: args.threshold,
        threads: args.threads.unwrap_or(0),
        restarts: args.restarts,
        budget: args.budget,
        k_steps: args.k_steps,
        seed,
    };

    let show = !args.no_progress && std::io::stderr().is_terminal();
    let bar = if show {
        let len = match args.solver {
            Solver::Fbdl => args.budget,
            Solver::Centralized => max_iter,
        };
        let b = indicatif::ProgressBar::new(len as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template("{spinner} iter {pos:>5}/{len} {msg}")
                .expect("a valid template"),
        );
        b
    } else {
        indicatif::ProgressBar::hidden()
    };
    let mut last_draw = Instant::now() - Duration::from_secs(1);
    let mut on_progress = |pr: &plan::Progress| {
        if show && last_draw.elapsed() >= Duration::from_millis(50) {
            last_draw = Instant::now();
            bar.set_position(pr.iter as u64);
            bar.set_message(format!(
                "robustness {:>9}  smooth {:>9}  best {:>9}",
                num(pr.robustness),
                num(pr.smooth_robustness),
                num(pr.best)
            ));
        }
    };
    let sqp = plan::central::SqpSettings {
        k,
        max_iter: if args.solver == Solver::Centralized {
            max_iter
        } else {
            plan::central::DEFAULT_MAX_ITER
        },
        ..Default::default()
    };
    let result = match args.solver {
        Solver::Fbdl => plan::plan(&problem, &settings, &schedule, &mut on_progress)
            .and_then(|r| plan::central::polish_when(&problem, r, args.polish.into(), &sqp)),
        Solver::Centralized => {
            plan::central::plan(&problem, &sqp, &mut on_progress).map(|r| (r, false))
        }
    };
    bar.finish_and_clear();
    let (result, polished) = match result {
        Ok(r) => r,
        Err(e) => return usage(e),
    };

    let peaks: Vec<plan::Peaks> = result
        .waypoints
        .iter()
        .map(|w| plan::peaks(&problem.map, w, plan::peak_steps(&problem.map)))
        .collect();
    let summary = summary(
        &src.name,
        &m,
        &problem,
        (args.solver, &settings, &schedule, polished),
        seed,
        &result,
        &peaks,
    );
    let mut text = summary;
    let doc = (args.out.is_some() || args.plot.is_some() || !exports.is_empty()).then(|| {
        plan_json(
            &src.name,
            seed,
            &m,
            &problem,
            (args.solver, &settings, polished),
            &result,
        )
    });
    if let (Some(path), Some(doc)) = (&args.out, &doc) {
        let body = serde_json::to_string(doc).expect("JSON of finite numbers") + "\n";
        if let Err(e) = super::write_output(path, &body) {
            eprintln!("error: cannot write `{path}`: {e}");
            super::out(&text);
            return Exit::Usage;
        }
        writeln!(text, "wrote {path}").unwrap();
    }
    let read_back = doc.map(|doc| {
        serde_json::from_value::<stlc::viz::PlanDoc>(doc)
            .map_err(|e| eprintln!("error: cannot read back the plan: {e}"))
            .ok()
    });
    if let (Some(path), Some(read_back)) = (&args.plot, &read_back) {
        let drawn = read_back
            .as_ref()
            .and_then(|d| super::picture::svg(d, &m).ok());
        match drawn.map(|svg| super::write_output(path, &svg)) {
            Some(Ok(())) => writeln!(text, "wrote {path}").unwrap(),
            Some(Err(e)) => {
                eprintln!("error: cannot write `{path}`: {e}");
                super::out(&text);
                return Exit::Usage;
            }
            None => {
                super::out(&text);
                return Exit::Usage;
            }
        }
    }
    let mut export_failed = None;
    if let Some(Some(d)) = &read_back {
        for t in &exports {
            match super::export::write(d, &src.name, t, args.force_export) {
                Ok(line) => writeln!(text, "{line}").unwrap(),
                Err(e) => {
                    export_failed.get_or_insert(e);
                }
            }
        }
    }
    super::out(&text);
    if let Some(e) = export_failed.filter(|_| result.robustness > 0.0) {
        return e;
    }
    if result.robustness > 0.0 {
        Exit::Ok
    } else {
        Exit::Unsatisfied
    }
}

#[allow(clippy::too_many_arguments)]
fn summary(
    name: &str,
    m: &stlc::sema::Mission,
    p: &Problem,
    (solver, s, sched, polish): (Solver, &Settings, &Schedule, bool),
    seed: u64,
    r: &Plan,
    peaks: &[plan::Peaks],
) -> String {
    let mut o = String::new();
    let sat = r.robustness > 0.0;
    let method = match solver {
        Solver::Fbdl => format!(
            "fbdl{}, alpha = {}, {} group{}{}",
            if polish { " + centralized polish" } else { "" },
            s.alpha,
            sched.groups.len(),
            if sched.groups.len() == 1 { "" } else { "s" },
            if sched.block > 1 {
                format!(" (block-cyclic, {} iterations each)", sched.block)
            } else {
                String::new()
            }
        ),
        Solver::Centralized => format!("centralized SQP (L-BFGS memory {})", plan::central::MEMORY),
    };
    writeln!(
        o,
        "plan: {name}: {} agent{}, seed {seed}, k = {}, {method}",
        p.agents(),
        if p.agents() == 1 { "" } else { "s" },
        num(s.k),
    )
    .unwrap();
    writeln!(
        o,
        "result             {}",
        if sat { "satisfied" } else { "NOT satisfied" }
    )
    .unwrap();
    writeln!(o, "robustness         {}  (exact)", num(r.robustness)).unwrap();
    writeln!(
        o,
        "smooth robustness  {}  (delta = {})",
        num(r.smooth_robustness),
        num(r.delta)
    )
    .unwrap();
    let why = match r.stop {
        plan::StopReason::MaxIter => "iteration limit".to_string(),
        plan::StopReason::Stalled => format!(
            "best robustness gained < {} in {} iterations",
            s.threshold, s.patience
        ),
        plan::StopReason::Converged => format!(
            "local optimum: predicted ascent < {}",
            plan::central::DEFAULT_TOL
        ),
        plan::StopReason::LineSearch => {
            "local optimum: no ascent along the QP step, even after a restart".to_string()
        }
        plan::StopReason::SolverFailed => "the QP solver failed".to_string(),
    };
    writeln!(
        o,
        "iterations         {} (best at {}; stopped: {why})",
        r.iterations, r.best_iter
    )
    .unwrap();
    match (r.t_sat, r.sat_iter) {
        (Some(t), Some(i)) => writeln!(o, "T_sat              {t:.4} s (iteration {i})").unwrap(),
        _ => writeln!(o, "T_sat              - (never satisfied)").unwrap(),
    }
    writeln!(
        o,
        "T_term             {:.4} s (wall clock, gradients included; {:.1} ms/iteration: {:.0}% subproblems, {:.0}% robustness and gradient)",
        r.t_term,
        1e3 * r.t_term / r.iterations.max(1) as f64,
        100.0 * r.qp_s / r.t_term.max(1e-12),
        100.0 * r.tape_s / r.t_term.max(1e-12)
    )
    .unwrap();
    if r.qp_failures > 0 {
        writeln!(
            o,
            "warning            {} subproblem(s) failed to solve; those agents kept their waypoints",
            r.qp_failures
        )
        .unwrap();
    }
    let w = p
        .names
        .iter()
        .map(|n| n.len())
        .filter(|n| *n <= stlc::sema::print::MAX_ALIGN)
        .max()
        .unwrap_or(5)
        .max(5);
    writeln!(
        o,
        "{:<w$}  {:<26}  {:>17}  {:>17}  {:>8}  {:>8}",
        "agent", "start", "peak |v_axis|/max", "peak |a_axis|/max", "peak |v|", "peak |a|"
    )
    .unwrap();
    for (i, a) in m.agents.iter().enumerate() {
        let st = p.starts[i];
        let pk = &peaks[i];
        let vmax = a.vel.hi.max(-a.vel.lo);
        let amax = a.acc.hi.max(-a.acc.lo);
        writeln!(
            o,
            "{:<w$}  {:<26}  {:>17}  {:>17}  {:>8.3}  {:>8.3}",
            a.name,
            format!("[{:.3}, {:.3}, {:.3}]", st[0], st[1], st[2]),
            format!(
                "{:.3} / {}",
                pk.vel.iter().fold(0.0f64, |x, y| x.max(*y)),
                num(vmax)
            ),
            format!(
                "{:.3} / {}",
                pk.acc.iter().fold(0.0f64, |x, y| x.max(*y)),
                num(amax)
            ),
            pk.speed,
            pk.accel
        )
        .unwrap();
    }
    o
}

fn points(sig: &stlc::ir::Signals, a: usize, signal: stlc::sema::Signal) -> Value {
    use stlc::sema::Axis;
    let c = [Axis::X, Axis::Y, Axis::Z].map(|ax| sig.component(a, signal, ax));
    Value::Array(
        (0..sig.samples)
            .map(|k| json!([c[0][k], c[1][k], c[2][k]]))
            .collect(),
    )
}

use stlc::viz::extended::to_json as ext;

fn plan_json(
    spec: &str,
    seed: u64,
    m: &stlc::sema::Mission,
    p: &Problem,
    (solver, s, polish): (Solver, &Settings, bool),
    r: &Plan,
) -> Value {
    use stlc::sema::Signal;
    let agents: Vec<Value> = (0..p.agents())
        .map(|a| {
            let st = p.starts[a];
            json!({
                "name": p.names[a],
                "start": [st[0], st[1], st[2]],
                "waypoints": r.waypoints[a],
                "p": points(&r.signals, a, Signal::Pos),
                "v": points(&r.signals, a, Signal::Vel),
                "a": points(&r.signals, a, Signal::Acc),
            })
        })
        .collect();
    let history: Vec<Value> = r
        .history
        .iter()
        .map(|h| {
            json!({
                "iter": h.iter,
                "robustness": ext(h.robustness),
                "smooth_robustness": ext(h.smooth_robustness),
                "time_s": h.time_s,
            })
        })
        .collect();
    json!({
        "spec": spec,
        "solver": solver.name(),
        "polish": polish,
        "seed": seed,
        "satisfied": r.robustness > 0.0,
        "robustness": ext(r.robustness),
        "smooth_robustness": ext(r.smooth_robustness),
        "delta": r.delta,
        "iterations": r.iterations,
        "best_iteration": r.best_iter,
        "t_sat_s": r.t_sat,
        "t_term_s": r.t_term,
        "tau": m.planner.tau,
        "dt": m.planner.dt,
        "k": s.k,
        "alpha": (solver == Solver::Fbdl).then_some(s.alpha),
        "agents": agents,
        "history": history,
    })
}
