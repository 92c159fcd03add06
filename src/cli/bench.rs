//! `stlc bench [SUITE...]`: the paper's studies, FBDL next to the centralized baseline on the
//! same random starts, summarised like the paper's Table I.

use super::Exit;
use serde_json::json;
use std::io::IsTerminal;
use stlc::bench;
use stlc::plan::{Polish, Solver};

/// Arguments of `stlc bench`.
#[derive(clap::Args)]
#[command(allow_negative_numbers = true)]
#[command(after_long_help = "\
Suites: paper (the default: reach_avoid, reach_avoid_until, surveillance), reach_avoid \
(D = 2, 4, 8; 20 runs each), reach_avoid_until (20 runs), surveillance (5 runs), scale \
(swarm, a goal per UAV, with D = 16, 64, 256, 1024; 1 run each: its starts are fixed), crowded \
(reach_avoid with D = 16, 32, 64; 3 runs each). `reach_avoid:D`, `scale:D` or `crowded:D` \
runs one fleet size.

Run i (from 0) of a study uses seed S + i for its random starts: uniform in the workspace \
outside U and G (or in the paper's start boxes for surveillance), at least 0.3 m apart; for \
reach_avoid_until the UAV nearer to G is uav[2]. Both solvers solve the same starts. Every \
run is repeated alone by the command results.json records for it, such as `stlc bench \
reach_avoid:8 --seed 7 --runs 1 --solver fbdl`.

Times are wall-clock times of the whole solve, gradients and robustness evaluations \
included (the paper counted only the time spent in the optimizer). T_term is where each \
solver's own stopping rule stops it (FBDL: the best robustness gained < 1e-4 in 150 \
iterations or 2000 iterations, then continuation and restarts while unsatisfied, and \
the --improve restarts once satisfied, at most 10000 iterations in all; centralized, SPG: a \
first-order point, the same stall rule or 2000 iterations (SQP: a local optimum or 500 \
iterations), from hover and then, while unsatisfied, from up to 20 random feasible points \
(SPG: then SQP from hover once more), and the --improve restarts once satisfied; both: then \
up to --finish sweeps of the finishing phase). The \
missions run with the workspace of their spec files, [-2,2]x[-2,2]x[0,2].

Exit status: 0 when every run's plan satisfies its mission, 3 when some do not (the table \
and results.json are still written), 2 for usage and I/O errors.")]
pub struct Args {
    /// Suites to run (default: paper).
    #[arg(value_name = "SUITE")]
    suites: Vec<String>,
    /// Runs per study (default: the paper's, 20 or 5; 3 for scale).
    #[arg(long, value_name = "N")]
    runs: Option<usize>,
    /// Base seed: run i uses seed S + i.
    #[arg(long, value_name = "S", default_value_t = 1)]
    seed: u64,
    /// Which solvers to run.
    #[arg(long, value_enum, default_value_t = Which(&[Solver::Fbdl, Solver::Centralized]))]
    solver: Which,
    /// When FBDL's plans are polished by the centralized solver (as `stlc plan --polish`):
    /// `never` (the default here: FBDL alone), `unsatisfied` (`stlc plan`'s default; reported
    /// as `fbdl+rescue`) or `always` (`fbdl+polish`). `--polish` alone is `always`.
    #[arg(long, value_enum, value_name = "WHEN", default_value_t = super::values::PolishArg(Polish::Never),
          num_args = 0..=1, default_missing_value = "always")]
    polish: super::values::PolishArg,
    /// How FBDL's projections are solved (as `stlc plan --projection`).
    #[arg(long, value_enum, value_name = "HOW",
          default_value_t = super::values::ProjectionArg(stlc::plan::qp::Projector::ActiveSet))]
    projection: super::values::ProjectionArg,
    /// Anytime planning: give every run this long (as `stlc plan --time-budget`; `30s`,
    /// `500ms`, `2min`); T_term is then the budget.
    #[arg(long, value_name = "DURATION", value_parser = super::values::duration)]
    time_budget: Option<f64>,
    /// Improvement restarts after a satisfying run, both solvers (as `stlc plan --improve`; 0
    /// stops at the first satisfying run, as the paper's algorithm).
    #[arg(long, value_name = "N", default_value_t = stlc::plan::DEFAULT_IMPROVE)]
    improve: usize,
    /// Sweeps of the finishing phase, both solvers (as `stlc plan --finish`; 0 turns it off).
    #[arg(long, value_name = "N", default_value_t = stlc::plan::DEFAULT_FINISH)]
    finish: usize,
    /// The centralized solver's algorithm, its runs and the polish (as `stlc plan --central`).
    #[arg(long, value_enum, value_name = "ALGORITHM",
          default_value_t = super::values::CentralArg(stlc::plan::Algorithm::Spg))]
    central: super::values::CentralArg,
    /// Write every run (seed, starts, figures) and the summary as JSON.
    #[arg(long, short, value_name = "FILE")]
    out: Option<String>,
    /// Threads for FBDL's agents, its evaluation and the finishing phase (default: all
    /// cores). The results do not depend on it; the times do.
    #[arg(long, value_name = "T", value_parser = stlc::plan::parse_threads)]
    threads: Option<usize>,
    /// No progress bar (it is only drawn when stderr is a terminal anyway).
    #[arg(long)]
    no_progress: bool,
}

/// `--solver` values: which of the library's [`Solver`]s to run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Which(&'static [Solver]);

impl clap::ValueEnum for Which {
    fn value_variants<'a>() -> &'a [Self] {
        &[
            Which(&[Solver::Fbdl]),
            Which(&[Solver::Centralized]),
            Which(&[Solver::Fbdl, Solver::Centralized]),
        ]
    }

    fn to_possible_value(&self) -> Option<clap::builder::PossibleValue> {
        Some(clap::builder::PossibleValue::new(match self.0 {
            [one] => one.name(),
            _ => "both",
        }))
    }
}

fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into())
}

/// Runs `stlc bench`.
pub fn run(args: Args) -> Exit {
    let names = if args.suites.is_empty() {
        vec!["paper".to_string()]
    } else {
        args.suites.clone()
    };
    let mut studies = Vec::new();
    for n in &names {
        match bench::suite(n) {
            Ok(s) => studies.extend(s),
            Err(e) => {
                eprintln!("error: {e}");
                return Exit::Usage;
            }
        }
    }
    if args.runs == Some(0) {
        eprintln!("error: `--runs` must be at least 1");
        return Exit::Usage;
    }
    if let Some(Err(e)) = args.out.as_deref().map(super::check_output_file) {
        eprintln!("error: {e}");
        return Exit::Usage;
    }
    let solvers = args.solver.0;
    let polish = args.polish.0;
    let total: usize = studies
        .iter()
        .map(|s| args.runs.unwrap_or(s.runs) * solvers.len())
        .sum();
    let show = !args.no_progress && std::io::stderr().is_terminal();
    let bar = if show {
        let b = indicatif::ProgressBar::new(total as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{bar:30} {pos}/{len} runs, {elapsed} elapsed, ~{eta} left  {msg}",
            )
            .expect("a valid template"),
        );
        b
    } else {
        indicatif::ProgressBar::hidden()
    };
    let threads = args.threads.unwrap_or(0);
    let opts = bench::Options {
        polish,
        threads,
        projector: args.projection.0,
        time_budget: args.time_budget,
        improve: args.improve,
        finish: args.finish,
        central: args.central.0,
    };
    let mut runs = Vec::new();
    for study in &studies {
        for i in 0..args.runs.unwrap_or(study.runs) {
            let seed = args.seed + i as u64;
            for &solver in solvers {
                bar.set_message(format!(
                    "{} D={} {} seed {seed}",
                    study.name,
                    study.agents.map_or("-".to_string(), |d| d.to_string()),
                    solver.name()
                ));
                match bench::run(study, seed, solver, &opts) {
                    Ok(r) => runs.push(r),
                    Err(e) => {
                        bar.finish_and_clear();
                        eprintln!("error: {} seed {seed}: {e}", study.name);
                        return Exit::Usage;
                    }
                }
                bar.inc(1);
            }
        }
    }
    bar.finish_and_clear();
    let rows = bench::summarize(&runs);
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let header = format!(
        "stlc bench {}: seeds from {}, {} ({} cores), FBDL threads: {}\n\
         Mean ± standard deviation over the runs. Times are wall clock of the whole solve, \
         gradients and robustness evaluations included (the paper counted QP time only). \
         T_sat: over the runs that reached satisfaction. T_term: each solver's own stopping \
         rule (FBDL: best robustness gained < 1e-4 m in 150 iterations or 2000 iterations, then \
         k continuation and up to 20 restarts while unsatisfied, then up to {} restarts once \
         satisfied, at most 10000 iterations in all; \
         centralized ({}): its own stopping rule, the same restarts; both: \
         then up to {} sweeps of the finishing phase). Workspace: the spec files' \
         [-2,2]×[-2,2]×[0,2]. `paper`: the paper's figure (and ours / paper).\n\n",
        names.join(" "),
        args.seed,
        cpu_model(),
        cores,
        if threads == 0 {
            format!("all ({cores})")
        } else {
            threads.to_string()
        },
        args.improve,
        args.central.0.name().to_uppercase(),
        args.finish,
    );
    let table = bench::table(&rows);
    super::out(&format!("{header}{table}"));
    if let Some(path) = &args.out {
        let doc = json!({
            "command": std::env::args().collect::<Vec<_>>().join(" "),
            "machine": {"cpu": cpu_model(), "cores": cores},
            "fbdl_threads": threads,
            "seed": args.seed,
            "table": table,
            "runs": runs,
        });
        let body = serde_json::to_string_pretty(&doc).expect("JSON") + "\n";
        if let Err(e) = super::write_output(path, &body) {
            eprintln!("error: cannot write `{path}`: {e}");
            return Exit::Usage;
        }
        eprintln!("wrote {path}");
    }
    if runs.iter().all(|r| r.satisfied) {
        Exit::Ok
    } else {
        Exit::Unsatisfied
    }
}
