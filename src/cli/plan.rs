//! `stlc plan FILE`: trajectories that satisfy the mission, by FBDL (Algorithm 1).

use super::plan_summary::{read_starts, summary};
use super::values::{CentralArg, PolishArg, ProjectionArg, SolverArg, plan_error};
use super::{Color, Exit, SmoothArgs};
use std::fmt::Write;
use std::io::IsTerminal;
use std::time::{Duration, Instant};
use stlc::plan::{self, Polish, Problem, Solver};
use stlc::sema::print::num;

/// The mission and the planner's settings: what `stlc plan` and `stlc agent` share (an agent
/// of a distributed plan must be given the same, to plan the same).
#[derive(clap::Args, Clone, Debug)]
pub struct SolveArgs {
    /// The mission file (`-` reads standard input).
    pub file: String,
    /// Override the size of the file's fleet.
    #[arg(long, value_name = "N", value_parser = super::fleet_size)]
    agents: Option<u64>,
    /// Seed of the random starts (default: the file's `seed`, else 1).
    #[arg(long, value_name = "S")]
    seed: Option<u64>,
    /// Starts to use instead of the file's: `{"starts": [[x, y, z], ...]}`, one per agent in
    /// the mission's order.
    #[arg(long, value_name = "FILE")]
    starts: Option<String>,
    /// The method: FBDL (Algorithm 1, distributed) or the centralized solver (every agent
    /// jointly, by --central).
    #[arg(long, value_enum, default_value_t = SolverArg(Solver::Fbdl))]
    solver: SolverArg,
    /// The centralized solver's algorithm, for --solver centralized and for --polish.
    #[arg(long, value_enum, value_name = "ALGORITHM",
          default_value_t = CentralArg(plan::Algorithm::Spg))]
    central: CentralArg,
    /// Iteration limit of one run (default: 2000; 500 for --central sqp).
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
    /// Multi-start, both solvers: when a run ends unsatisfied, start again (up to R times) from
    /// a random feasible initial point drawn from the seed, keeping the best plan; 0 is the
    /// paper's Algorithm 1 alone (and one centralized solve from hover).
    #[arg(long, value_name = "R", default_value_t = plan::DEFAULT_RESTARTS)]
    restarts: usize,
    /// Improvement restarts, both solvers: once a run satisfies the mission, start again (up
    /// to N times) from new random feasible initial points and keep the plan with the largest
    /// exact robustness; 0 stops at the first satisfying run, as the paper's algorithm does.
    #[arg(long, value_name = "N", default_value_t = plan::DEFAULT_IMPROVE)]
    improve: usize,
    /// The finishing phase, both solvers: up to N sweeps that raise the plan's exact
    /// robustness directly (each agent in turn for FBDL, all jointly for the centralized
    /// solver: a trust-region step on the minimum of its near-critical terms, kept only when
    /// it raises them); 0 turns it off, as in the paper's algorithm.
    #[arg(long, value_name = "N", default_value_t = plan::DEFAULT_FINISH)]
    finish: usize,
    /// FBDL continuation on k: when a run ends unsatisfied, go on from its best iterate with
    /// k x 4, up to this many times (before any restart); 0 is the paper's algorithm.
    #[arg(long, value_name = "N", default_value_t = plan::DEFAULT_K_STEPS)]
    k_steps: usize,
    /// FBDL: when to polish the plan with the centralized solver (--central started from
    /// FBDL's plan, run to a local optimum; a joint, not distributed, solve). `--polish` alone
    /// is `always`.
    #[arg(long, value_enum, value_name = "WHEN", default_value_t = PolishArg(Polish::Unsatisfied),
          num_args = 0..=1, default_missing_value = "always")]
    polish: PolishArg,
    /// FBDL: iterations of all runs together (continuation and restarts included).
    #[arg(long, value_name = "R", default_value_t = plan::DEFAULT_BUDGET)]
    budget: usize,
    /// FBDL: how each agent's projection onto its polytope is solved. Both give the exact
    /// projection (clarabel to about 1e-8, then pulled back); plans differ only by rounding.
    #[arg(long, value_enum, value_name = "HOW",
          default_value_t = ProjectionArg(plan::qp::Projector::ActiveSet))]
    projection: ProjectionArg,
    /// Anytime planning: spend this long improving the plan (`30s`, `500ms`, `2min`) and
    /// return the best one found. Until it is up either solver goes on with its restarts (FBDL
    /// with continuation too) even after the mission is satisfied (no limit on --restarts,
    /// --improve or --budget); a polish runs only in time left over. The plan then depends on
    /// the machine's speed.
    #[arg(long, value_name = "DURATION", value_parser = super::values::duration)]
    time_budget: Option<f64>,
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
    /// Threads for the agents of a group, the evaluation and the finishing phase (default:
    /// all cores; the evaluation and the finishing phase use two at most). Does not change
    /// the result.
    #[arg(long, value_name = "T", value_parser = stlc::plan::parse_threads)]
    pub threads: Option<usize>,
    /// Colour diagnostics.
    #[arg(long, value_enum, default_value_t = Color::Auto)]
    pub color: Color,
}

impl SolveArgs {
    /// The command-line flags that give these settings (the file aside; `--threads` and
    /// `--color` left out): how the launcher of a distributed plan passes them on.
    pub fn flags(&self) -> Vec<String> {
        use clap::ValueEnum;
        fn name<T: ValueEnum>(v: &T) -> String {
            v.to_possible_value()
                .expect("no skipped values")
                .get_name()
                .to_string()
        }
        let mut f: Vec<String> = Vec::new();
        let mut put = |flag: &str, v: String| {
            f.push(format!("--{flag}"));
            f.push(v);
        };
        if let Some(n) = self.agents {
            put("agents", n.to_string());
        }
        if let Some(n) = self.seed {
            put("seed", n.to_string());
        }
        if let Some(s) = &self.starts {
            put("starts", s.clone());
        }
        put("solver", name(&self.solver));
        put("central", name(&self.central));
        if let Some(n) = self.max_iter {
            put("max-iter", n.to_string());
        }
        put("patience", self.patience.to_string());
        put("threshold", self.threshold.to_string());
        put("alpha", self.alpha.to_string());
        put("restarts", self.restarts.to_string());
        put("improve", self.improve.to_string());
        put("finish", self.finish.to_string());
        put("k-steps", self.k_steps.to_string());
        put("polish", name(&self.polish));
        put("budget", self.budget.to_string());
        put("projection", name(&self.projection));
        if let Some(t) = self.time_budget {
            put("time-budget", format!("{t}s"));
        }
        if let Some(g) = self.gamma {
            put("gamma", g.to_string());
        }
        if let Some(k) = self.smooth.k {
            put("k", k.to_string());
        }
        put("smoothing", name(&self.smooth.smoothing));
        if let Some(g) = self.groups {
            put("groups", g.to_string());
        }
        put("block", self.block.to_string());
        f
    }
}

/// Arguments of `stlc plan`.
#[derive(clap::Args)]
#[command(allow_negative_numbers = true)]
#[command(after_long_help = "\
Exit status: 0 when the plan satisfies the mission (exact robustness > 0), 3 when it does not \
(the best plan found is still written with --out), 1 when the mission file is rejected, 2 for \
usage and I/O errors or an infeasible request (a start outside the workspace, ...), 4 when \
--distributed lost an agent (the best plan the others knew is written, marked incomplete).

The same seed gives the same plan whatever the thread count, in one process or with \
--distributed.")]
pub struct Args {
    #[command(flatten)]
    pub solve: SolveArgs,
    /// Write the plan (waypoints, sampled p/v/a, history) to this JSON file.
    #[arg(long, short, value_name = "FILE")]
    pub out: Option<String>,
    /// Also draw the plan as an SVG (what `stlc plot` draws).
    #[arg(long, value_name = "FILE")]
    pub plot: Option<String>,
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
    /// One process per vehicle: start one `stlc agent` per agent on loopback (Zenoh over
    /// TCP), each owning its own waypoints and hearing only the agents it is coupled with;
    /// the plan is the same as without. Needs stlc built with `--features distributed`.
    #[arg(long)]
    pub distributed: bool,
    /// With --distributed: how long an agent waits for a peer (to show up, or for its next
    /// message) before giving up on it.
    #[arg(long, value_name = "DURATION", value_parser = super::values::duration,
          default_value = "10s")]
    pub peer_timeout: f64,
    /// No progress line (it is only drawn when stderr is a terminal anyway).
    #[arg(long)]
    no_progress: bool,
}

/// A checked request: the mission, its tape, the method and the starts.
pub struct Setup {
    pub src: super::Source,
    pub mission: stlc::sema::Mission,
    pub tape: stlc::ir::Tape,
    pub method: plan::Method,
    pub seed: u64,
    pub starts: Vec<nalgebra::Vector3<f64>>,
}

impl Setup {
    /// The id of the distributed plan of `p` with these FBDL settings (`plan::peer::mission_id`
    /// of the tape as `stlc dump-ir` prints it): what `stlc agent` and the launcher key on.
    pub fn mission_id(&self, p: &Problem, s: &plan::Settings, sched: &plan::Schedule) -> u64 {
        let tape = stlc::ir::print::dump(&self.tape, &self.src.text, self.method.k());
        plan::peer::mission_id(&tape, p, s, sched)
    }
}

/// Checks the settings, reads and lowers the mission, resolves the method and the starts.
pub fn setup(a: &SolveArgs) -> Result<Setup, Exit> {
    // Every setting is checked before anything is read; `k` follows from the mission.
    let mut request = plan::Request {
        solver: a.solver.0,
        seed: a.seed,
        max_iter: a.max_iter,
        patience: a.patience,
        threshold: a.threshold,
        alpha: a.alpha,
        restarts: a.restarts,
        improve: a.improve,
        finish: a.finish,
        k_steps: a.k_steps,
        polish: a.polish.0,
        central: a.central.0,
        budget: a.budget,
        projector: a.projection.0,
        gamma: a.gamma,
        k: None,
        groups: a.groups,
        block: a.block,
        threads: a.threads,
        time_budget: a.time_budget,
    };
    request.validate().map_err(|e| plan_error(e, a.color))?;
    let super::Loaded {
        src,
        mission: m,
        tape,
        k,
        ..
    } = super::load_tape(&a.file, a.agents, a.color, &a.smooth)?;
    request.k = Some(k);
    let method = request.method(&m).map_err(|e| plan_error(e, a.color))?;
    let seed = request.seed(&m);
    let starts = match &a.starts {
        Some(path) => read_starts(path, m.agents.len(), a.color)?,
        None => plan::starts::resolve(&m, seed).map_err(|e| plan_error(e, a.color))?,
    };
    Problem::new(&m, &tape, starts.clone()).map_err(|e| plan_error(e, a.color))?;
    Ok(Setup {
        src,
        mission: m,
        tape,
        method,
        seed,
        starts,
    })
}

fn usage(msg: impl std::fmt::Display) -> Exit {
    eprintln!("error: {msg}");
    Exit::Usage
}

/// Runs `stlc plan`.
pub fn run(args: Args) -> Exit {
    let color = args.solve.color;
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
            let d = [e.diagnostic()];
            super::report_plain(&d, color);
            return super::exit_for(&d);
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
    if args.distributed && !cfg!(feature = "distributed") {
        return usage(
            "--distributed needs stlc built with the `distributed` feature: \
             `cargo build --release --features distributed` (see docs/distributed.md)",
        );
    }
    let setup = match setup(&args.solve) {
        Ok(s) => s,
        Err(e) => return e,
    };
    let Setup {
        src,
        mission: m,
        tape,
        method,
        seed,
        starts,
    } = &setup;
    let problem = Problem::new(m, tape, starts.clone()).expect("checked by setup");
    let (src, m, method, seed) = (src, m, method, *seed);

    let show = !args.no_progress && std::io::stderr().is_terminal();
    let bar = if show {
        let b = indicatif::ProgressBar::new(method.iteration_bound() as u64);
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
        std::ops::ControlFlow::Continue(())
    };
    let (result, distributed) = if args.distributed {
        match super::launch::run(&args, &setup, &problem, &mut on_progress) {
            Ok((r, d)) => (r, Some(d)),
            Err(e) => {
                bar.finish_and_clear();
                return e;
            }
        }
    } else {
        match plan::solve(&problem, method, &mut on_progress) {
            Ok(r) => (r, None),
            Err(e) => {
                bar.finish_and_clear();
                return plan_error(e, color);
            }
        }
    };
    bar.finish_and_clear();

    let doc = (args.out.is_some() || args.plot.is_some() || !exports.is_empty()).then(|| {
        let mut doc = plan::file::plan_file(&src.name, seed, m, &problem, method, &result);
        if let Some(d) = &distributed {
            d.annotate(&mut doc);
        }
        doc
    });
    // The lowest terms: plan.json's when it is written (one evaluation either way).
    let lowest = match doc.as_ref().and_then(|d| d.lowest.clone()) {
        Some(l) => l,
        None => plan::file::lowest_terms(&problem, &result, plan::file::LOWEST_TERMS),
    };
    let mut text = summary(&src.name, m, &problem, method, seed, &result, &lowest);
    if let Some(d) = &distributed {
        text.push_str(&d.summary());
    }
    if let (Some(path), Some(doc)) = (&args.out, &doc) {
        let body = serde_json::to_string(doc).expect("JSON of finite numbers") + "\n";
        if let Err(e) = super::write_output(path, &body) {
            eprintln!("error: cannot write `{path}`: {e}");
            super::out(&text);
            return Exit::Usage;
        }
        writeln!(text, "wrote {path}").unwrap();
    }
    let read_back = doc.map(Some);
    if let (Some(path), Some(read_back)) = (&args.plot, &read_back) {
        let drawn = read_back
            .as_ref()
            .and_then(|d| super::picture::svg(d, m).ok());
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
    if let Some(d) = &distributed
        && let Some(e) = d.exit()
    {
        return e;
    }
    if let Some(e) = export_failed.filter(|_| result.satisfied()) {
        return e;
    }
    if result.satisfied() {
        Exit::Ok
    } else {
        Exit::Unsatisfied
    }
}
