//! `stlc bench`: the paper's simulation studies (FBDL §VI, Table I) as reproducible instances,
//! solved by FBDL and by the centralized baseline on the same random starts, and summarised
//! like Table I.
//!
//! The missions are the bundled `specs/*.stl` (compiled into the binary). Run `i` of a study
//! run with base seed `S` uses seed `S + i`, which fixes its starts ([`instance`]); both
//! solvers are deterministic given the starts, so a run is repeated alone by its seed.

use crate::ir::{Smoothing, Tape};
use crate::plan::{self, Method, Plan, Polish, Problem, Schedule, Settings, Solver};
use crate::sema::Mission;
use nalgebra::Vector3;
use serde::Serialize;

/// The bundled missions: (path as shown, source).
pub const SPECS: [(&str, &str); 4] = [
    (
        "specs/reach_avoid.stl",
        include_str!("../specs/reach_avoid.stl"),
    ),
    (
        "specs/reach_avoid_until.stl",
        include_str!("../specs/reach_avoid_until.stl"),
    ),
    (
        "specs/surveillance.stl",
        include_str!("../specs/surveillance.stl"),
    ),
    ("specs/swarm.stl", include_str!("../specs/swarm.stl")),
];

/// One study: a mission at one fleet size, with its number of runs.
#[derive(Clone, Debug, PartialEq)]
pub struct Study {
    /// `reach_avoid`, `reach_avoid_until` or `surveillance`.
    pub name: &'static str,
    /// Index into [`SPECS`].
    pub spec: usize,
    /// The fleet size (`--agents`), when the study sets one.
    pub agents: Option<usize>,
    /// Default number of runs.
    pub runs: usize,
}

impl Study {
    /// The mission file's path, as shown.
    pub fn spec_path(&self) -> &'static str {
        SPECS[self.spec].0
    }
}

/// The suites `stlc bench` knows, with what each runs.
pub const SUITES: [(&str, &str); 6] = [
    (
        "paper",
        "reach_avoid, reach_avoid_until and surveillance (the default)",
    ),
    (
        "reach_avoid",
        "FBDL §VI-B, Table I: D = 2, 4, 8, 20 runs each",
    ),
    ("reach_avoid_until", "FBDL §VI-C: D = 2, 20 runs"),
    ("surveillance", "FBDL §VI-D: D = 3, 5 runs"),
    (
        "scale",
        "swarm (a goal per UAV, grows with the fleet) with D = 16, 64, 256, 1024, 1 run each",
    ),
    (
        "crowded",
        "reach_avoid with D = 16, 32, 64 (every UAV through one goal), 3 runs each",
    ),
];

/// The studies of a suite name; `NAME:D` picks one fleet size of `reach_avoid`, `scale` or
/// `crowded`.
/// An unknown name, a size that is not a whole number from 1 to [`crate::sema::MAX_FLEET`],
/// or a size for a suite that has a fixed fleet, is an error that says which.
pub fn suite(name: &str) -> Result<Vec<Study>, String> {
    let ra = |d: usize, runs: usize| Study {
        name: "reach_avoid",
        spec: 0,
        agents: Some(d),
        runs,
    };
    let until = Study {
        name: "reach_avoid_until",
        spec: 1,
        agents: None,
        runs: 20,
    };
    let surv = Study {
        name: "surveillance",
        spec: 2,
        agents: None,
        runs: 5,
    };
    // Fixed starts: one run says it all.
    let swarm = |d: usize| Study {
        name: "swarm",
        spec: 3,
        agents: Some(d),
        runs: 1,
    };
    let (base, d) = match name.split_once(':') {
        Some((b, d)) => (b, Some(d)),
        None => (name, None),
    };
    let all = match base {
        "paper" => vec![ra(2, 20), ra(4, 20), ra(8, 20), until, surv],
        "reach_avoid" => vec![ra(2, 20), ra(4, 20), ra(8, 20)],
        "reach_avoid_until" => vec![until],
        "surveillance" => vec![surv],
        "scale" => vec![swarm(16), swarm(64), swarm(256), swarm(1024)],
        "crowded" => vec![ra(16, 3), ra(32, 3), ra(64, 3)],
        _ => {
            let names: Vec<String> = SUITES.iter().map(|(s, _)| format!("`{s}`")).collect();
            return Err(format!(
                "unknown suite `{base}`; the suites are {}",
                names.join(", ")
            ));
        }
    };
    let Some(d) = d else { return Ok(all) };
    if !matches!(base, "reach_avoid" | "scale" | "crowded") {
        return Err(format!(
            "`{name}`: the `{base}` study has a fixed fleet; only `reach_avoid:D`, `scale:D` and `crowded:D` take a size"
        ));
    }
    match d.parse::<usize>() {
        Ok(d) if (1..=crate::sema::MAX_FLEET).contains(&d) => {
            if base == "scale" {
                return Ok(vec![swarm(d)]);
            }
            let runs = if d > 8 { 3 } else { 20 };
            Ok(vec![ra(d, runs)])
        }
        _ => Err(format!(
            "`{name}`: the fleet size must be a whole number from 1 to {}",
            crate::sema::MAX_FLEET
        )),
    }
}

/// A compiled study instance.
pub struct Instance {
    /// The mission at the study's fleet size.
    pub mission: Mission,
    /// Its tape (LSE smoothing).
    pub tape: Tape,
    /// The starts of this run.
    pub starts: Vec<Vector3<f64>>,
}

/// Euclidean distance from `p` to a region (0 inside).
fn distance(shape: &crate::sema::Shape, p: &Vector3<f64>) -> f64 {
    match *shape {
        crate::sema::Shape::Box { lo, hi } => {
            Vector3::from_fn(|l, _| (lo[l] - p[l]).max(0.0).max(p[l] - hi[l])).norm()
        }
        crate::sema::Shape::Ball { center, radius } => ((p - center).norm() - radius).max(0.0),
    }
}

/// The mission and starts of run `seed` of `study`: the mission's random starts from the
/// seed ([`plan::starts::resolve`]); for `reach_avoid_until`, the two starts are then ordered
/// so that `uav[2]` is the one nearer to `G` (the paper: "UAV 2 which starts closer to G").
pub fn instance(study: &Study, seed: u64) -> Result<Instance, String> {
    let (path, src) = SPECS[study.spec];
    let out = crate::compile(
        src,
        &crate::sema::Options {
            agents: study.agents,
        },
    );
    let mission = out.mission.ok_or_else(|| {
        let why = out
            .diagnostics
            .iter()
            .find(|d| d.is_error())
            .map_or_else(String::new, |d| format!(": {}", d.message));
        format!("{path} does not compile{why}")
    })?;
    let tape = crate::ir::lower(&mission, Smoothing::Lse).map_err(|e| e.to_string())?;
    let mut starts = plan::starts::resolve(&mission, seed).map_err(|e| e.to_string())?;
    if study.name == "reach_avoid_until" {
        let g = mission
            .regions
            .iter()
            .find(|r| r.name.as_deref() == Some("G"))
            .ok_or("reach_avoid_until.stl has no region G")?;
        if distance(&g.shape, &starts[0]) < distance(&g.shape, &starts[1]) {
            starts.swap(0, 1);
        }
    }
    Ok(Instance {
        mission,
        tape,
        starts,
    })
}

/// One solve, as recorded in results.json.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Run {
    /// The study.
    pub study: String,
    /// The mission file (bundled).
    pub spec: String,
    /// Number of agents.
    pub agents: usize,
    /// The method's label ([`Method::label`]): `fbdl`, `fbdl+rescue`, `fbdl+polish` or
    /// `centralized`.
    pub solver: String,
    /// The seed of the starts.
    pub seed: u64,
    /// The starts, one per agent in the mission's order (the `stlc plan --starts` format's
    /// list).
    pub starts: Vec<[f64; 3]>,
    /// Exact robustness > 0.
    pub satisfied: bool,
    /// Exact robustness of the plan.
    pub robustness: f64,
    /// Smooth robustness of the plan.
    pub smooth_robustness: f64,
    /// Time to the first satisfying iterate, s (wall clock, gradients included).
    pub t_sat_s: Option<f64>,
    /// Time of the whole solve, s.
    pub t_term_s: f64,
    /// Iterations.
    pub iterations: usize,
    /// Time in the subproblems (gradient pull-back and projections or QPs), s.
    pub subproblems_s: f64,
    /// Time in the tape (signals, smooth gradient, exact robustness), s.
    pub evaluation_s: f64,
    /// Time in the finishing phase (`--finish`: exact evaluations and one QP per step), s;
    /// part of `t_term_s`, none of the two above.
    pub finishing_s: f64,
    /// Why it stopped.
    pub stop: String,
    /// The command that repeats this run alone.
    pub replay: String,
}

/// How the runs of a benchmark are made, beyond the solver: the FBDL options `stlc bench`
/// takes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Options {
    /// When FBDL's plans are polished by the centralized solver.
    pub polish: Polish,
    /// FBDL's threads (0 for all cores; the result does not depend on it).
    pub threads: usize,
    /// How FBDL's projections are solved.
    pub projector: crate::plan::qp::Projector,
    /// Anytime planning: seconds per run (`stlc plan --time-budget`), both solvers.
    pub time_budget: Option<f64>,
    /// Improvement restarts after a satisfying run, both solvers (`stlc plan --improve`).
    pub improve: usize,
    /// Sweeps of the finishing phase, both solvers (`stlc plan --finish`).
    pub finish: usize,
    /// The centralized solver's algorithm, its runs and the polish (`stlc plan --central`).
    pub central: plan::Algorithm,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            polish: Polish::Never,
            threads: 0,
            projector: crate::plan::qp::Projector::ActiveSet,
            time_budget: None,
            improve: plan::DEFAULT_IMPROVE,
            finish: plan::DEFAULT_FINISH,
            central: plan::Algorithm::Spg,
        }
    }
}

/// The method a run of `solver` uses on `inst`: the defaults of `stlc plan`, with `seed`
/// (FBDL's restarts) and the FBDL options of `opts`.
pub fn method(inst: &Instance, solver: Solver, seed: u64, opts: &Options) -> Method {
    let Options {
        polish,
        threads,
        projector,
        time_budget,
        improve,
        finish,
        central,
    } = *opts;
    let k = crate::ir::DEFAULT_K;
    let sqp = plan::SqpSettings {
        algorithm: central,
        max_iter: central.default_max_iter(),
        k,
        time_budget,
        improve,
        finish,
        seed,
        ..Default::default()
    };
    match solver {
        Solver::Fbdl => Method::Fbdl {
            settings: Settings {
                k,
                threads,
                seed,
                projector,
                time_budget,
                improve,
                finish,
                ..Settings::default()
            },
            schedule: Schedule::default_for(&inst.mission),
            polish,
            sqp,
        },
        Solver::Centralized => Method::Centralized(sqp),
    }
}

/// Solves one instance with `method`.
pub fn solve(inst: &Instance, method: &Method) -> Result<Plan, String> {
    let problem =
        Problem::new(&inst.mission, &inst.tape, inst.starts.clone()).map_err(|e| e.to_string())?;
    plan::solve(&problem, method, &mut plan::quiet).map_err(|e| e.to_string())
}

/// Runs `study` with `seed` on `solver` (for FBDL, polished as `polish` says).
pub fn run(study: &Study, seed: u64, solver: Solver, opts: &Options) -> Result<Run, String> {
    let inst = instance(study, seed)?;
    let m = method(&inst, solver, seed, opts);
    let r = solve(&inst, &m)?;
    let suite = match study.agents {
        Some(d) => format!("{}:{d}", study.name),
        None => study.name.to_string(),
    };
    let polish_flag = match &m {
        Method::Fbdl {
            polish: Polish::Always,
            ..
        } => " --polish always",
        Method::Fbdl {
            polish: Polish::Unsatisfied,
            ..
        } => " --polish unsatisfied",
        _ => "",
    };
    let projection_flag = match &m {
        Method::Fbdl { settings, .. } if settings.projector != Default::default() => {
            format!(" --projection {}", settings.projector.name())
        }
        _ => String::new(),
    };
    let improve_flag = if opts.improve != plan::DEFAULT_IMPROVE {
        format!(" --improve {}", opts.improve)
    } else {
        String::new()
    };
    // The centralized algorithm matters to the centralized runs and to a polish.
    let central_flag = match &m {
        Method::Fbdl {
            polish: Polish::Never,
            ..
        } => String::new(),
        _ if opts.central != plan::Algorithm::Spg => format!(" --central {}", opts.central.name()),
        _ => String::new(),
    };
    let finish_flag = if opts.finish != plan::DEFAULT_FINISH {
        format!(" --finish {}", opts.finish)
    } else {
        String::new()
    };
    let budget_flag = opts
        .time_budget
        .map_or(String::new(), |b| format!(" --time-budget {b}s"));
    Ok(Run {
        study: study.name.to_string(),
        spec: study.spec_path().to_string(),
        agents: inst.mission.agents.len(),
        solver: m.label().to_string(),
        seed,
        starts: inst.starts.iter().map(|p| [p[0], p[1], p[2]]).collect(),
        satisfied: r.satisfied(),
        robustness: r.robustness,
        smooth_robustness: r.smooth_robustness,
        t_sat_s: r.t_sat,
        t_term_s: r.t_term,
        iterations: r.iterations,
        subproblems_s: r.qp_s,
        evaluation_s: r.tape_s,
        finishing_s: (r.phases.iter())
            .filter(|ph| ph.solver == crate::plan::finish::PHASE)
            .map(|ph| ph.time_s)
            .sum(),
        stop: r.stop.name().to_string(),
        replay: format!(
            "stlc bench {suite} --seed {seed} --runs 1 --solver {}{polish_flag}{projection_flag}{central_flag}{improve_flag}{finish_flag}{budget_flag}",
            m.name()
        ),
    })
}

/// Mean and (sample) standard deviation; `None` for no values.
pub fn mean_std(xs: &[f64]) -> Option<(f64, f64)> {
    if xs.is_empty() {
        return None;
    }
    let n = xs.len() as f64;
    let m = xs.iter().sum::<f64>() / n;
    let v = if xs.len() > 1 {
        xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)
    } else {
        0.0
    };
    Some((m, v.sqrt()))
}

/// The paper's figures for a study cell: (T_sat, T_term, robustness), means.
pub fn paper(study: &str, agents: usize, label: &str) -> Option<(f64, f64, f64)> {
    let solver = if label.starts_with("fbdl") {
        Solver::Fbdl
    } else {
        Solver::Centralized
    };
    use Solver::*;
    Some(match (study, agents, solver) {
        ("reach_avoid", 2, Centralized) => (0.135, 2.763, 0.209),
        ("reach_avoid", 2, Fbdl) => (0.084, 0.931, 0.188),
        ("reach_avoid", 4, Centralized) => (0.609, 6.994, 0.121),
        ("reach_avoid", 4, Fbdl) => (0.276, 1.9141, 0.059),
        ("reach_avoid", 8, Centralized) => (3.033, 23.468, 0.064),
        ("reach_avoid", 8, Fbdl) => (1.081, 6.672, 0.023),
        ("reach_avoid_until", 2, Centralized) => (1.83, 19.8, 0.149),
        ("reach_avoid_until", 2, Fbdl) => (0.35, 0.96, 0.045),
        ("surveillance", 3, Centralized) => (33.0, 64.01, 0.096),
        ("surveillance", 3, Fbdl) => (14.67, 44.05, 0.094),
        _ => return None,
    })
}

/// One row of the summary: a study, a fleet size and a solver.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    /// The study.
    pub study: String,
    /// Agents.
    pub agents: usize,
    /// The method's label.
    pub solver: String,
    /// Runs.
    pub runs: usize,
    /// Runs whose plan satisfies the mission.
    pub satisfied: usize,
    /// T_sat over the runs that reached satisfaction.
    pub t_sat: Option<(f64, f64)>,
    /// T_term.
    pub t_term: (f64, f64),
    /// Exact robustness.
    pub robustness: (f64, f64),
    /// Iterations (mean).
    pub iterations: f64,
    /// Time per iteration (all runs' T_term over all their iterations), ms.
    pub ms_per_iteration: f64,
    /// Shares of the total time in the subproblems, in the tape and in the finishing phase;
    /// the rest is bookkeeping.
    pub shares: (f64, f64, f64),
}

/// Groups runs by (study, agents, solver), in first-seen order.
pub fn summarize(runs: &[Run]) -> Vec<Row> {
    let mut keys: Vec<(String, usize, String)> = Vec::new();
    for r in runs {
        let k = (r.study.clone(), r.agents, r.solver.clone());
        if !keys.contains(&k) {
            keys.push(k);
        }
    }
    keys.into_iter()
        .map(|(study, agents, solver)| {
            let rs: Vec<&Run> = runs
                .iter()
                .filter(|r| r.study == study && r.agents == agents && r.solver == solver)
                .collect();
            let col = |f: &dyn Fn(&Run) -> Option<f64>| -> Vec<f64> {
                rs.iter().filter_map(|r| f(r)).collect()
            };
            Row {
                runs: rs.len(),
                satisfied: rs.iter().filter(|r| r.satisfied).count(),
                t_sat: mean_std(&col(&|r| r.t_sat_s)),
                t_term: mean_std(&col(&|r| Some(r.t_term_s))).unwrap_or_default(),
                robustness: mean_std(&col(&|r| Some(r.robustness))).unwrap_or_default(),
                iterations: mean_std(&col(&|r| Some(r.iterations as f64))).map_or(0.0, |x| x.0),
                ms_per_iteration: {
                    let t: f64 = rs.iter().map(|r| r.t_term_s).sum();
                    let it: usize = rs.iter().map(|r| r.iterations.max(1)).sum();
                    1e3 * t / it as f64
                },
                shares: {
                    let t: f64 = rs.iter().map(|r| r.t_term_s).sum::<f64>().max(1e-300);
                    (
                        rs.iter().map(|r| r.subproblems_s).sum::<f64>() / t,
                        rs.iter().map(|r| r.evaluation_s).sum::<f64>() / t,
                        rs.iter().map(|r| r.finishing_s).sum::<f64>() / t,
                    )
                },
                study,
                agents,
                solver,
            }
        })
        .collect()
}

fn pm((m, s): (f64, f64), digits: usize) -> String {
    format!("{m:.digits$} ± {s:.digits$}")
}

/// The summary as a markdown table laid out like Table I, with the paper's figure and our
/// ratio to it next to each mean where the paper has one.
pub fn table(rows: &[Row]) -> String {
    let mut o = String::new();
    o.push_str("| study | D | solver | T_sat (s) | paper | T_term (s) | paper | robustness | paper | iterations | ms/iteration (subproblems, evaluation, finishing) | success |\n");
    o.push_str("|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    for r in rows {
        let p = paper(&r.study, r.agents, &r.solver);
        let cmp = |ours: Option<f64>, theirs: Option<f64>, digits: usize| match (ours, theirs) {
            (Some(a), Some(b)) if b != 0.0 => format!("{b:.digits$} ({:.2}×)", a / b),
            (_, Some(b)) => format!("{b:.digits$}"),
            _ => "–".to_string(),
        };
        let t_sat = match r.t_sat {
            Some(t) if r.satisfied < r.runs => format!("{} (of {})", pm(t, 3), r.satisfied),
            Some(t) => pm(t, 3),
            None => "–".into(),
        };
        o.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {:.0} | {:.3} ({:.0}%, {:.0}%, {:.0}%) | {}/{} |\n",
            r.study,
            r.agents,
            r.solver,
            t_sat,
            cmp(r.t_sat.map(|x| x.0), p.map(|x| x.0), 3),
            pm(r.t_term, 3),
            cmp(Some(r.t_term.0), p.map(|x| x.1), 3),
            pm(r.robustness, 3),
            cmp(Some(r.robustness.0), p.map(|x| x.2), 3),
            r.iterations,
            r.ms_per_iteration,
            100.0 * r.shares.0,
            100.0 * r.shares.1,
            100.0 * r.shares.2,
            r.satisfied,
            r.runs
        ));
    }
    o
}
