//! The centralized solver (`stlc plan --solver centralized`): problem (2) of the FBDL paper
//! solved jointly over every agent's waypoints, on the same polytope and the same smooth
//! robustness as FBDL, by one of two algorithms ([`Algorithm`]):
//!
//! - **SPG** (the default): a spectral projected gradient method ([`spg`]); the polytope is a
//!   product of per-(agent, axis) polytopes, so its projection is FBDL's exact projection
//!   per block, and an iteration costs about one tape pass.
//! - **SQP**: sequential quadratic programming with a limited-memory BFGS matrix, as
//!   Fly-by-Logic did with IPOPT (below); each iteration solves one QP over the whole fleet
//!   (an interior-point solve, 10–50 ms at D = 8).
//!
//! Either runs from the hover point; while its plan does not satisfy the mission, again from
//! up to `restarts` random feasible points (FBDL's restart points); once satisfied, from up to
//! `improve` more; the best plan by exact robustness is kept. When every SPG run ends
//! unsatisfied (and `restarts` is not 0), SQP runs once more from hover as a last attempt.
//!
//! The SQP method: the constraints are linear, so every iterate stays feasible and SQP is a
//! projected quasi-Newton method:
//!
//! 1. at the iterate `y` with gradient `g = ∇ρ̃(y)`, the QP
//!    `max gᵀd − ½ dᵀBd  s.t.  y + d ∈ Y` (every agent's polytope, workspace at every sample)
//!    is solved with clarabel;
//! 2. a backtracking (Armijo) line search on the smooth robustness along `d`, from step 1,
//!    halving up to 30 times (`y + t d ∈ Y` for `t ∈ [0, 1]` by convexity);
//! 3. `B` is a limited-memory BFGS matrix of the last [`MEMORY`] steps, Powell-damped so it
//!    stays positive definite on this non-concave objective, with `B₀ = σI`,
//!    `σ = rᵀr / sᵀr` of the newest pair (`‖g‖∞ / 0.5 m` before the first step).
//!
//! `B = σI + Q(Λ − σI)Qᵀ` with `Q` orthonormal (`n × r`, `r ≤ 2·MEMORY`), so the QP keeps
//! sparse: with `z = Qᵀx` and `w = x − Qz`, `xᵀBx = σ‖w‖² + Σ λᵢ zᵢ²`, two extra blocks of
//! variables tied by equalities, and a diagonal objective.
//!
//! Stopping rule (a local optimum): the predicted ascent `gᵀd` of the QP step is below
//! [`SqpSettings::tol`] (first-order stationarity on the polytope); or no step along `d`
//! increases the smooth robustness even after a restart of the memory; or the iteration
//! limit. As for FBDL, the plan is the iterate with the best *exact* robustness, and `T_sat`
//! is the time to the first iterate with positive exact robustness.

//!
//! Files: `spg` (the SPG iteration), `metric` (the L-BFGS matrix), `stacked` (the stacked
//! QP), `polish` (FBDL's plan polished), and here the SQP loop.

mod metric;
mod polish;
mod spg;
mod stacked;

pub use spg::{MEMORY as SPG_MEMORY, PATIENCE as SPG_PATIENCE, THRESHOLD as SPG_THRESHOLD};

pub use polish::{Polish, polish};

use super::outcome::{Plan, Progress, StopReason};
use super::qp::Rows;
use super::record::Recorder;
use super::{PlanError, Problem};
use crate::ir::{Evaluator, Signals};
use metric::{Metric, dot};
use stacked::{blocks, solve_qp};
use std::collections::VecDeque;
use std::ops::ControlFlow;
use std::time::Instant;

/// Steps kept by the limited-memory Hessian (IPOPT's default is 6; Fly-by-Logic's setting is
/// not published).
pub const MEMORY: usize = 10;
/// Default iteration limit of the SQP method.
pub const DEFAULT_MAX_ITER: usize = 500;
/// Default iteration limit of the SPG method (FBDL's: an iteration costs about as much).
pub const DEFAULT_SPG_MAX_ITER: usize = 2000;

/// The centralized solver's algorithm (see the module doc).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Algorithm {
    /// Spectral projected gradient ([`spg`]).
    #[default]
    Spg,
    /// Sequential quadratic programming with a limited-memory BFGS matrix.
    Sqp,
}

impl Algorithm {
    /// Its name on the command line and in plan.json.
    pub fn name(self) -> &'static str {
        match self {
            Algorithm::Spg => "spg",
            Algorithm::Sqp => "sqp",
        }
    }

    /// Its default iteration limit.
    pub fn default_max_iter(self) -> usize {
        match self {
            Algorithm::Spg => DEFAULT_SPG_MAX_ITER,
            Algorithm::Sqp => DEFAULT_MAX_ITER,
        }
    }
}
/// Default stationarity tolerance on the predicted ascent `gᵀd`, m.
pub const DEFAULT_TOL: f64 = 1e-7;

/// Settings of the centralized solver.
#[derive(Clone, Debug, PartialEq)]
pub struct SqpSettings {
    /// Its algorithm.
    pub algorithm: Algorithm,
    /// Smoothing constant `k`.
    pub k: f64,
    /// Iteration limit.
    pub max_iter: usize,
    /// Stop when the predicted ascent of the QP step is below this, m.
    pub tol: f64,
    /// Stop when this many seconds have passed (see [`super::Settings::time_budget`]).
    pub time_budget: Option<f64>,
    /// Multi-start: runs from random feasible points while the plan does not satisfy the
    /// mission (not used by a polish).
    pub restarts: usize,
    /// Improvement restarts: runs from more random feasible points once the plan satisfies
    /// the mission, the best kept (not used by a polish).
    pub improve: usize,
    /// Seed of the multi-start's points.
    pub seed: u64,
    /// Sweeps of the finishing phase after the solve ([`super::finish`], every agent jointly;
    /// not used by a polish).
    pub finish: usize,
}

impl SqpSettings {
    /// Checks every setting against its range.
    pub fn validate(&self) -> Result<(), PlanError> {
        super::check_k(self.k)?;
        super::check_time_budget(self.time_budget)?;
        if self.max_iter == 0 {
            return super::invalid("max_iter", "must be at least 1");
        }
        if !(self.tol.is_finite() && self.tol >= 0.0) {
            return super::invalid("tol", format!("must be a number >= 0, found {}", self.tol));
        }
        Ok(())
    }
}

impl Default for SqpSettings {
    fn default() -> Self {
        SqpSettings {
            algorithm: Algorithm::Spg,
            k: crate::ir::DEFAULT_K,
            max_iter: DEFAULT_SPG_MAX_ITER,
            tol: DEFAULT_TOL,
            time_budget: None,
            finish: super::DEFAULT_FINISH,
            restarts: super::DEFAULT_RESTARTS,
            improve: super::DEFAULT_IMPROVE,
            seed: 1,
        }
    }
}

/// Runs the centralized solver on `p` from the hover point; while its plan does not satisfy
/// the mission, again from up to `s.restarts` random feasible points, and once it does, from
/// up to `s.improve` more (multi-start: FBDL's restart points for `s.seed`), the best plan
/// kept. With a time budget the runs go on, without those limits, until it is used up.
pub fn plan(
    p: &Problem,
    s: &SqpSettings,
    progress: &mut dyn FnMut(&Progress) -> ControlFlow<()>,
) -> Result<Plan, PlanError> {
    let s = &SqpSettings {
        time_budget: super::run_budget(s.time_budget, s.finish),
        ..s.clone()
    };
    // A run that was stopped (or used up the time) ends the solve.
    let halted = |plan: &Plan| {
        matches!(
            plan.stop,
            StopReason::Interrupted | StopReason::TimeBudget | StopReason::PeerLost
        )
    };
    // Anytime planning: runs go on, satisfied or not, until the budget is used up.
    let anytime = s.time_budget.is_some();
    let mut best = run_from(p, s, &p.hover(), progress)?;
    let (mut restarts, mut improve) = (0, 0);
    for attempt in 1.. {
        if halted(&best) {
            break;
        }
        if super::outcome::satisfies(best.robustness) {
            if improve >= s.improve && !anytime {
                break;
            }
            improve += 1;
        } else {
            if restarts >= s.restarts && !anytime {
                break;
            }
            restarts += 1;
        }
        let left = s.time_budget.map(|b| b - best.t_term);
        if left.is_some_and(|l| l <= 0.0) {
            break;
        }
        let y0 = super::fbdl::restart_point(p, s.seed, attempt)?;
        let run = SqpSettings {
            time_budget: left,
            ..s.clone()
        };
        best = polish::follow(p, best, &run, &y0, progress)?;
    }
    // A last attempt: when every SPG run ended unsatisfied, SQP from hover (the two reach
    // different local optima: until seed 10 of `stlc bench`, docs/performance.md).
    if s.algorithm == Algorithm::Spg
        && s.restarts > 0
        && !super::outcome::satisfies(best.robustness)
        && !halted(&best)
    {
        let left = s.time_budget.map(|b| b - best.t_term);
        if left.is_none_or(|l| l > 0.0) {
            let run = SqpSettings {
                algorithm: Algorithm::Sqp,
                max_iter: DEFAULT_MAX_ITER.min(s.max_iter),
                time_budget: left,
                ..s.clone()
            };
            best = polish::follow(p, best, &run, &p.hover(), progress)?;
        }
    }
    Ok(best)
}

/// Runs the centralized solver's algorithm once on `p` from the waypoints `y0` (laid out as
/// [`Problem::hover`], feasible).
pub(crate) fn run_from(
    p: &Problem,
    s: &SqpSettings,
    y0: &[f64],
    progress: &mut dyn FnMut(&Progress) -> ControlFlow<()>,
) -> Result<Plan, PlanError> {
    match s.algorithm {
        Algorithm::Spg => {
            s.validate()?;
            if y0.len() != p.hover().len() {
                return Err(PlanError::Setting(
                    "the initial point has the wrong size".into(),
                ));
            }
            spg::spg_from(p, s, y0, progress)
        }
        Algorithm::Sqp => plan_from(p, s, y0, progress),
    }
}

/// Backtracking from the step `t = 1`, halved down to 1e-9: the first `t` whose smooth
/// robustness `value(t).0` is at least `reference + 1e-4 t ascent` (Armijo's test against
/// `reference`), with what `value` returned; `None` when there is none.
pub(super) fn backtrack(
    reference: f64,
    ascent: f64,
    mut value: impl FnMut(f64) -> (f64, f64),
) -> Option<(f64, (f64, f64))> {
    let mut t = 1.0;
    loop {
        let v = value(t);
        if v.0 >= reference + 1e-4 * t * ascent {
            return Some((t, v));
        }
        t *= 0.5;
        if t < 1e-9 {
            return None;
        }
    }
}

/// Runs the SQP method on `p` from the waypoints `y0` (laid out as [`Problem::hover`];
/// feasible, e.g. another plan's).
pub fn plan_from(
    p: &Problem,
    s: &SqpSettings,
    y0: &[f64],
    progress: &mut dyn FnMut(&Progress) -> ControlFlow<()>,
) -> Result<Plan, PlanError> {
    s.validate()?;
    let agents = p.agents();
    let n1 = p.n1();
    let n = n1 - 1;
    let nb = agents * 3;
    let npos = nb * n;
    // Dense rows of every block, for the exact pull-back onto the polytope.
    let mut exact_rows = Vec::with_capacity(nb);
    for a in 0..agents {
        for l in 0..3 {
            exact_rows.push(
                Rows::new(&p.map, p.starts[a][l], &p.limits[a][l]).map_err(|why| {
                    PlanError::InfeasibleStart {
                        agent: p.names[a].clone(),
                        why: format!("on the {} axis, {why}", ["x", "y", "z"][l]),
                    }
                })?,
            );
        }
    }
    Rows::share_all(&mut exact_rows);
    // As for FBDL's subproblems: the workspace at the waypoints only first, every sample
    // when that answer leaves it.
    let relaxed = blocks(p, false);
    let full = blocks(p, true);
    let has_workspace = p
        .limits
        .iter()
        .any(|l| l.iter().any(|a| a.workspace.is_some()));

    // y: every waypoint, [agent][axis][j]; x: the free ones (j >= 1), [block][j - 1].
    if y0.len() != p.hover().len() {
        return Err(PlanError::Setting(
            "the initial point has the wrong size".into(),
        ));
    }
    let mut y = y0.to_vec();
    let free = |i: usize| (i / n) * n1 + 1 + i % n;
    let mut rec = Recorder::start(s.max_iter, progress);
    rec.set_time_budget(s.time_budget);
    let mut tape_s = 0.0;
    let mut ev = Evaluator::new(p.tape);
    let mut sig = p.signals(&y);
    let mut grad = Signals::zeros(agents, p.map.samples);
    let mut gbuf = vec![0.0; 3 * n1];
    // The smooth robustness and its gradient over the free waypoints at `y`.
    let mut eval = |y: &[f64], g: &mut Vec<f64>, tape_s: &mut f64| -> (f64, f64) {
        let tt = Instant::now();
        for a in 0..agents {
            p.fill_signals(a, &y[a * 3 * n1..(a + 1) * 3 * n1], &mut sig);
        }
        let f = ev.gradient(&sig, s.k, &mut grad);
        let e = ev.exact(&sig);
        for a in 0..agents {
            p.pull_gradient(a, &grad, &mut gbuf);
            for l in 0..3 {
                for j in 1..n1 {
                    g[(a * 3 + l) * n + j - 1] = gbuf[l * n1 + j];
                }
            }
        }
        *tape_s += tt.elapsed().as_secs_f64();
        (f, e)
    };
    let mut g = vec![0.0; npos];
    let (mut f, mut exact) = eval(&y, &mut g, &mut tape_s);
    rec.initial(&y, exact, f);

    let mut pairs: VecDeque<(Vec<f64>, Vec<f64>)> = VecDeque::new();
    let initial_sigma = |g: &[f64]| g.iter().fold(0.0f64, |m, x| m.max(x.abs())).max(1e-6) / 0.5;
    let mut sigma = initial_sigma(&g);
    let mut stop = StopReason::MaxIter;
    let mut restarted = false;
    let (mut by, mut c) = (vec![0.0; npos], vec![0.0; npos]);
    let mut g_new = vec![0.0; npos];
    let mut y_new = y.clone();
    // `max_iter` bounds the QPs solved; `iterations` counts the accepted steps.
    'outer: for _ in 1..=s.max_iter {
        if let Some(why) = rec.halted() {
            stop = why;
            break;
        }
        let tq = Instant::now();
        let metric = Metric::from_pairs(&pairs, sigma);
        let x: Vec<f64> = (0..npos).map(|i| y[free(i)]).collect();
        metric.apply(&x, &mut by);
        for i in 0..npos {
            c[i] = by[i] + g[i];
        }
        let mut xh = solve_qp(&relaxed, n, &metric, &c);
        let outside = |xh: &[f64]| {
            exact_rows.iter().enumerate().any(|(b, rows)| {
                rows.workspace_violation(&xh[b * n..(b + 1) * n]) > super::qp::WORKSPACE_SLACK
            })
        };
        if has_workspace && xh.as_deref().map_or(true, outside) {
            xh = solve_qp(&full, n, &metric, &c);
        }
        let mut xh = match xh {
            Ok(xh) => xh,
            Err(status) => {
                rec.failures.add(&status);
                rec.qp_s += tq.elapsed().as_secs_f64();
                stop = StopReason::SolverFailed;
                break;
            }
        };
        for (b, rows) in exact_rows.iter().enumerate() {
            rows.pull_back(&mut xh[b * n..(b + 1) * n]);
        }
        rec.qp_s += tq.elapsed().as_secs_f64();
        let d: Vec<f64> = xh.iter().zip(&x).map(|(a, b)| a - b).collect();
        let ascent = dot(&g, &d);
        if ascent <= s.tol {
            stop = StopReason::Converged;
            break;
        }
        // Armijo backtracking.
        let accepted = backtrack(f, ascent, |t| {
            y_new.copy_from_slice(&y);
            for i in 0..npos {
                y_new[free(i)] = x[i] + t * d[i];
            }
            eval(&y_new, &mut g_new, &mut tape_s)
        });
        let Some((t, (fn_, en))) = accepted else {
            if restarted || pairs.is_empty() {
                stop = StopReason::LineSearch;
                break 'outer;
            }
            // Forget the curvature model once and retry from a scaled gradient step.
            pairs.clear();
            sigma = initial_sigma(&g);
            restarted = true;
            continue;
        };
        restarted = false;
        // BFGS pair for F = −ρ̃: s = Δx, yv = −Δg, Powell-damped.
        let sv: Vec<f64> = (0..npos).map(|i| t * d[i]).collect();
        let yv: Vec<f64> = (0..npos).map(|i| g[i] - g_new[i]).collect();
        let mut bs = vec![0.0; npos];
        metric.apply(&sv, &mut bs);
        let (sbs, sy) = (dot(&sv, &bs), dot(&sv, &yv));
        let rv: Vec<f64> = if sy >= 0.2 * sbs {
            yv
        } else {
            let th = 0.8 * sbs / (sbs - sy);
            (0..npos).map(|i| th * yv[i] + (1.0 - th) * bs[i]).collect()
        };
        let sr = dot(&sv, &rv);
        if sr > 0.0 {
            sigma = dot(&rv, &rv) / sr;
            pairs.push_back((sv, rv));
            if pairs.len() > MEMORY {
                pairs.pop_front();
            }
        }
        std::mem::swap(&mut y, &mut y_new);
        std::mem::swap(&mut g, &mut g_new);
        f = fn_;
        exact = en;
        rec.iterate(exact, f, |best| best.copy_from_slice(&y));
    }
    rec.tape_s = tape_s;
    Ok(rec.finish(p, &mut ev, s.k, "centralized", stop))
}
