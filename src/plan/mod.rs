//! Phase 4: trajectory planning. A checked mission and its tape become waypoints per agent
//! that maximise the smooth robustness under the kinematic limits (FBDL, Algorithm 1).
//!
//! The front door is [`solve`]: a [`Problem`] and a [`Method`] in, a [`Plan`] out.
//!
//! - [`starts`]: start positions (fixed, or drawn from the seed);
//! - [`qp`]: the per-agent, per-axis projection QPs, and [`active_set`], the exact
//!   projection method that solves them (clarabel as its fallback and reference);
//! - [`agent`]: one vehicle's step of Algorithm 1, and the [`Exchange`] agents talk through;
//! - [`fbdl`]: Algorithm 1 itself;
//! - [`central`]: the centralized baseline (SQP with a limited-memory BFGS Hessian), also the
//!   polish of FBDL's plans;
//! - [`outcome`]: the [`Plan`], [`Progress`], [`StopReason`], history;
//! - [`file`]: a plan as plan.json ([`crate::traj::PlanFile`]);
//! - [`request`]: a [`Request`], the options of `stlc plan` (and of Python's `Mission.plan`)
//!   with their defaults, resolved against a mission into a [`Method`];
//! - `record`: the bookkeeping both solvers share;
//! - [`Problem`]: everything fixed for one plan — the spline map `L`, the starts, the limits,
//!   the tape.
//!
//! Like the rest of the library it does no I/O: progress is reported through a callback and
//! the result is a [`Plan`] value.
//!
//! A new planner backend is one file (a function from `&Problem`, its settings and the
//! progress callback to a [`Plan`], reporting through the recorder) and one [`Method`]
//! variant that [`solve`] dispatches on.

pub mod active_set;
pub mod agent;
pub mod central;
pub mod fbdl;
pub mod file;
pub mod finish;
pub mod outcome;
pub mod peer;
pub mod qp;
mod record;
pub mod request;
pub mod starts;

use crate::ir::{Signals, Tape};
use crate::sema::{Axis, Mission, Signal};
use crate::traj::SplineMap;
use nalgebra::Vector3;
use std::ops::ControlFlow;

pub use agent::{Agent, Exchange, Shared};
pub use central::{Algorithm, Polish, SqpSettings};
pub use outcome::{
    HistoryEntry, Phase, Plan, Progress, Projections, QpFailures, StopReason, satisfies,
};
pub use record::Record;
pub use request::Request;

/// Which solver: the one enum that names them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Solver {
    /// Fly-by-Distributed-Logic: Algorithm 1, one convex subproblem per agent of a group.
    Fbdl,
    /// Centralized: SQP over every agent's waypoints at once.
    Centralized,
}

impl Solver {
    /// Every solver.
    pub const ALL: [Solver; 2] = [Solver::Fbdl, Solver::Centralized];

    /// `fbdl` or `centralized`, as written in plan.json and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Solver::Fbdl => "fbdl",
            Solver::Centralized => "centralized",
        }
    }
}

/// How to plan: a solver with all its settings.
#[derive(Clone, Debug, PartialEq)]
pub enum Method {
    /// FBDL (Algorithm 1 with its continuation and restarts), then the centralized solver
    /// from its plan when `polish` wants it.
    Fbdl {
        /// Algorithm 1's settings.
        settings: Settings,
        /// Which agents step together.
        schedule: Schedule,
        /// When the centralized solver polishes the plan.
        polish: Polish,
        /// The polish's settings.
        sqp: SqpSettings,
    },
    /// The centralized solver alone, from the hover point.
    Centralized(SqpSettings),
}

impl Method {
    /// The solver.
    pub fn solver(&self) -> Solver {
        match self {
            Method::Fbdl { .. } => Solver::Fbdl,
            Method::Centralized(_) => Solver::Centralized,
        }
    }

    /// `fbdl` or `centralized`, as written in plan.json.
    pub fn name(&self) -> &'static str {
        self.solver().name()
    }

    /// The label of `stlc bench`'s rows: `fbdl`, `fbdl+rescue` (polished when unsatisfied),
    /// `fbdl+polish` (always polished) or `centralized`.
    pub fn label(&self) -> &'static str {
        match self {
            Method::Fbdl {
                polish: Polish::Never,
                ..
            } => "fbdl",
            Method::Fbdl {
                polish: Polish::Unsatisfied,
                ..
            } => "fbdl+rescue",
            Method::Fbdl {
                polish: Polish::Always,
                ..
            } => "fbdl+polish",
            Method::Centralized(_) => "centralized",
        }
    }

    /// The smoothing constant `k` the plan is judged with.
    pub fn k(&self) -> f64 {
        match self {
            Method::Fbdl { settings, .. } => settings.k,
            Method::Centralized(s) => s.k,
        }
    }

    /// The iteration limit shown with progress: FBDL's budget, the centralized solver's
    /// `max_iter`.
    pub fn iteration_bound(&self) -> usize {
        match self {
            Method::Fbdl { settings, .. } => settings.budget,
            Method::Centralized(s) => s.max_iter,
        }
    }

    /// Checks every setting (before any work).
    pub fn validate(&self, p: &Problem) -> Result<(), PlanError> {
        match self {
            Method::Fbdl {
                settings,
                schedule,
                sqp,
                ..
            } => {
                fbdl::validate(p, settings, schedule)?;
                sqp.validate()
            }
            Method::Centralized(s) => s.validate(),
        }
    }
}

/// A progress callback that never stops the solve: `plan::solve(&p, &m, &mut plan::quiet)`.
pub fn quiet(_: &Progress) -> ControlFlow<()> {
    ControlFlow::Continue(())
}

/// Plans `p` with `method`, reporting every iterate to `progress`. When `progress` returns
/// `ControlFlow::Break`, the solve stops after that iterate and returns the best plan so far,
/// with [`StopReason::Interrupted`] (and no polish). It is called on this thread.
pub fn solve(
    p: &Problem,
    method: &Method,
    progress: &mut dyn FnMut(&Progress) -> ControlFlow<()>,
) -> Result<Plan, PlanError> {
    method.validate(p)?;
    match method {
        Method::Fbdl {
            settings,
            schedule,
            polish,
            sqp,
        } => {
            let first = fbdl::plan(p, settings, schedule, progress)?;
            after_fbdl(p, settings, *polish, sqp, first, progress)
        }
        Method::Centralized(s) => {
            let first = central::plan(p, s, progress)?;
            // Jointly over every agent: the centralized solver's finishing phase.
            let all: Vec<usize> = (0..p.agents()).collect();
            // (one set: nothing to solve ahead)
            finish::finish_plan(p, first, &[all], s.finish, s.k, s.time_budget, 1, progress)
        }
    }
}

/// With a time budget and a finishing phase, the share of the budget the solver's runs get;
/// the phase has the rest (and ends earlier when it converges).
pub const RUN_SHARE: f64 = 0.9;

/// The time budget of the solver's runs: `budget`, or [`RUN_SHARE`] of it when a finishing
/// phase of `finish` sweeps follows.
pub(crate) fn run_budget(budget: Option<f64>, finish: usize) -> Option<f64> {
    budget.map(|b| if finish > 0 { b * RUN_SHARE } else { b })
}

/// What follows FBDL's plan `first` in [`solve`] (and in a distributed plan, once the
/// agents' parts are put together): the finishing phase (`settings.finish` sweeps, each
/// agent on its own, with `settings.threads`), then the centralized polish when `polish`
/// wants it, the run was neither interrupted nor lost an agent, and time is left.
pub fn after_fbdl(
    p: &Problem,
    settings: &Settings,
    polish: Polish,
    sqp: &SqpSettings,
    first: Plan,
    progress: &mut dyn FnMut(&Progress) -> ControlFlow<()>,
) -> Result<Plan, PlanError> {
    let each: Vec<Vec<usize>> = (0..p.agents()).map(|a| vec![a]).collect();
    let (finish, threads) = (settings.finish, settings.threads);
    let first = finish::finish_plan(
        p,
        first,
        &each,
        finish,
        sqp.k,
        sqp.time_budget,
        threads,
        progress,
    )?;
    let left = sqp.time_budget.map(|b| b - first.t_term);
    if polish.wanted(first.robustness)
        && !matches!(first.stop, StopReason::Interrupted | StopReason::PeerLost)
        && left.is_none_or(|l| l > 0.0)
    {
        let sqp = SqpSettings {
            time_budget: left,
            ..sqp.clone()
        };
        central::polish(p, first, &sqp, progress)
    } else {
        Ok(first)
    }
}

/// Why a plan could not be made.
#[derive(Clone, Debug, PartialEq)]
pub enum PlanError {
    /// A random start could not be drawn.
    NoStart {
        /// The agent.
        agent: String,
        /// Why.
        why: String,
    },
    /// A start outside the workspace (or otherwise infeasible for the constraints).
    InfeasibleStart {
        /// The agent.
        agent: String,
        /// Why.
        why: String,
    },
    /// A setting out of range: `setting` (its name in [`Settings`] or [`SqpSettings`])
    /// `rule` (for example "must be at least 1").
    Invalid {
        /// The setting's field name.
        setting: &'static str,
        /// What is wrong, said after the name.
        rule: String,
    },
    /// A request that cannot be planned.
    Setting(String),
    /// The number of starts given does not match the agents.
    Starts(String),
}

impl std::fmt::Display for PlanError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PlanError::NoStart { agent, why } => {
                write!(f, "cannot place the start of `{agent}`: {why}")
            }
            PlanError::InfeasibleStart { agent, why } => {
                write!(f, "the start of `{agent}` is infeasible: {why}")
            }
            PlanError::Invalid { setting, rule } => write!(f, "`{setting}` {rule}"),
            PlanError::Setting(s) => write!(f, "{s}"),
            PlanError::Starts(s) => write!(f, "{s}"),
        }
    }
}

impl std::error::Error for PlanError {}

impl PlanError {
    /// Its code: `stlc::plan-setting`, `stlc::plan-start` or `stlc::plan-starts`.
    pub fn code(&self) -> crate::diag::Code {
        use crate::diag::Code;
        match self {
            PlanError::NoStart { .. } | PlanError::InfeasibleStart { .. } => Code::PlanStart,
            PlanError::Invalid { .. } | PlanError::Setting(_) => Code::PlanSetting,
            PlanError::Starts(_) => Code::PlanStarts,
        }
    }

    /// As a diagnostic (about the request as a whole).
    pub fn diagnostic(&self) -> crate::diag::Diagnostic {
        crate::diag::Diagnostic::unplaced(self.code(), self.to_string())
    }
}

/// Step-size rule of Algorithm 1, line 8.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum StepRule {
    /// FBDL's `γ[r] = 0.99^r + 0.001`.
    Paper,
    /// A constant `γ`.
    Constant(f64),
}

impl StepRule {
    /// `γ[r]`, `r ≥ 1`.
    pub fn gamma(self, r: usize) -> f64 {
        match self {
            StepRule::Paper => (0.99f64.powi(r.min(100_000) as i32) + 0.001).min(1.0),
            StepRule::Constant(g) => g,
        }
    }
}

/// How the agents are scheduled.
#[derive(Clone, Debug, PartialEq)]
pub struct Schedule {
    /// The groups `S_i` (a partition of the agents), in the order they are visited.
    pub groups: Vec<Vec<usize>>,
    /// Consecutive iterations each group gets before the next one (1: cyclic).
    pub block: usize,
}

impl Schedule {
    /// `g` contiguous groups of near-equal size.
    pub fn split(agents: usize, g: usize, block: usize) -> Schedule {
        let g = g.clamp(1, agents.max(1));
        let groups = (0..g)
            .map(|i| (i * agents / g..(i + 1) * agents / g).collect())
            .collect();
        Schedule { groups, block }
    }

    /// The paper's default: the two halves of a fleet (FBDL §VI-B), one group per agent
    /// otherwise (§VI-C, §VI-D).
    pub fn default_for(m: &Mission) -> Schedule {
        let n = m.agents.len();
        let one_fleet = m.fleets.len() == 1 && m.fleets[0].size == n;
        if one_fleet {
            Schedule::split(n, 2, 1)
        } else {
            Schedule::split(n, n, 1)
        }
    }

    /// The group updated at iteration `r ≥ 1`.
    pub fn group(&self, r: usize) -> &[usize] {
        &self.groups[((r - 1) / self.block.max(1)) % self.groups.len()]
    }
}

/// Settings of one plan. [`Settings::default`] is what `stlc plan` uses without options.
#[derive(Clone, Debug, PartialEq)]
pub struct Settings {
    /// Smoothing constant `k`.
    pub k: f64,
    /// Proximal weight `α` of the subproblem (3).
    pub alpha: f64,
    /// Step sizes.
    pub step: StepRule,
    /// Iteration limit `r_max` of one run of Algorithm 1.
    pub max_iter: usize,
    /// Iterations of all runs together (continuation and restarts included).
    pub budget: usize,
    /// Stop when the best exact robustness has not improved by more than `threshold` in
    /// `patience` iterations.
    pub patience: usize,
    /// See `patience`, m.
    pub threshold: f64,
    /// Threads for the agents of one group, the evaluation and the finishing phase (0: all
    /// cores), at most [`MAX_THREADS`]; the evaluation and the finishing phase use two when
    /// there are several. The result does not depend on it.
    pub threads: usize,
    /// Multi-start: when a run of Algorithm 1 ends without satisfying the mission, run it
    /// again (up to this many times) from a new random feasible initial point; the best plan
    /// over all runs is kept. 0 is the paper's algorithm.
    pub restarts: usize,
    /// Improvement restarts: once the mission is satisfied, run Algorithm 1 again (up to
    /// this many times) from new random feasible initial points, keeping the best plan by
    /// exact robustness (other local optima have larger margins); every other one smooths
    /// with `2 k`, and a satisfying run that is the best so far goes on from its best once
    /// with twice its `k`. 0 stops at the first satisfying run, as the paper's algorithm does.
    pub improve: usize,
    /// Seed of the restarts' initial points.
    pub seed: u64,
    /// Continuation on `k`: when a run ends unsatisfied, continue it from its best iterate
    /// with `k × 4`, up to this many times, before any restart. 0 is the paper's algorithm.
    pub k_steps: usize,
    /// How the per-agent projections are solved.
    pub projector: qp::Projector,
    /// The finishing phase ([`finish`]): at most this many sweeps in which every agent in
    /// turn raises the exact robustness of the terms it reads by a trust-region epigraph
    /// step. 0 turns it off (the paper's algorithm).
    pub finish: usize,
    /// Anytime planning: use this many seconds to improve the plan. The solve stops when they
    /// are up (with the best plan so far); until then FBDL goes on with continuation and
    /// restarts even after the mission is satisfied, with no limit on the restarts or the
    /// iteration budget. `None`: stop by the rules above. A budget makes the plan depend on
    /// the machine's speed.
    pub time_budget: Option<f64>,
}

/// A time budget must be a positive number of seconds.
pub(crate) fn check_time_budget(b: Option<f64>) -> Result<(), PlanError> {
    match b {
        Some(b) if !(b.is_finite() && b > 0.0) => invalid(
            "time_budget",
            format!("must be a positive number of seconds, found {b}"),
        ),
        _ => Ok(()),
    }
}

/// `Err(Invalid { setting, rule })`.
pub(crate) fn invalid(setting: &'static str, rule: impl Into<String>) -> Result<(), PlanError> {
    Err(PlanError::Invalid {
        setting,
        rule: rule.into(),
    })
}

/// The smoothing constant `k` must be positive and finite (both solvers).
pub(crate) fn check_k(k: f64) -> Result<(), PlanError> {
    if k > 0.0 && k.is_finite() {
        Ok(())
    } else {
        invalid("k", format!("must be positive, not {k}"))
    }
}

impl Settings {
    /// Checks every setting against its range.
    pub fn validate(&self) -> Result<(), PlanError> {
        check_k(self.k)?;
        check_time_budget(self.time_budget)?;
        if !(self.alpha.is_finite() && self.alpha > 0.0) {
            return invalid(
                "alpha",
                format!("must be a positive number, found {}", self.alpha),
            );
        }
        if let StepRule::Constant(g) = self.step {
            if !(g > 0.0 && g <= 1.0) {
                return invalid("gamma", format!("must be in (0, 1], found {g}"));
            }
        }
        if !(self.threshold.is_finite() && self.threshold >= 0.0) {
            return invalid(
                "threshold",
                format!("must be a number >= 0, found {}", self.threshold),
            );
        }
        for (setting, v) in [
            ("max_iter", self.max_iter),
            ("budget", self.budget),
            ("patience", self.patience),
        ] {
            if v == 0 {
                return invalid(setting, "must be at least 1");
            }
        }
        if self.threads > MAX_THREADS {
            return invalid(
                "threads",
                format!("must be at most {MAX_THREADS}, not {}", self.threads),
            );
        }
        Ok(())
    }
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            k: crate::ir::DEFAULT_K,
            alpha: DEFAULT_ALPHA,
            step: StepRule::Paper,
            max_iter: DEFAULT_MAX_ITER,
            budget: DEFAULT_BUDGET,
            patience: DEFAULT_PATIENCE,
            threshold: DEFAULT_THRESHOLD,
            threads: 0,
            restarts: DEFAULT_RESTARTS,
            improve: DEFAULT_IMPROVE,
            seed: 1,
            k_steps: DEFAULT_K_STEPS,
            projector: qp::Projector::ActiveSet,
            finish: DEFAULT_FINISH,
            time_budget: None,
        }
    }
}

/// Default `α`. The paper's "of the order of 1e-3" takes the smallest steps; 1e-2 was
/// faster to satisfaction and termination on every study of `stlc bench paper`, and
/// satisfied every reach_avoid_until instance (docs/performance.md).
pub const DEFAULT_ALPHA: f64 = 1e-2;
/// Default iteration limit of one run of Algorithm 1.
pub const DEFAULT_MAX_ITER: usize = 2000;
/// Default iteration budget over all runs (continuation and restarts included).
pub const DEFAULT_BUDGET: usize = 10_000;
/// Default patience, iterations.
pub const DEFAULT_PATIENCE: usize = 150;
/// Default number of restarts (multi-start) after an unsatisfied run (10 until until seed 15
/// of `stlc bench`, whose FBDL runs needed 13: docs/performance.md).
pub const DEFAULT_RESTARTS: usize = 20;
/// Default number of improvement restarts after a satisfying run (docs/performance.md,
/// "Plan quality": what they add per study, and what they cost).
pub const DEFAULT_IMPROVE: usize = 4;
/// Default continuation steps on `k` after an unsatisfied run.
pub const DEFAULT_K_STEPS: usize = 1;
/// Default sweeps of the finishing phase, both solvers (docs/performance.md, "Plan
/// quality": what it adds).
pub const DEFAULT_FINISH: usize = 30;
/// Default improvement threshold, m.
pub const DEFAULT_THRESHOLD: f64 = 1e-4;

/// Everything fixed during one plan.
pub struct Problem<'t> {
    /// The lowered mission.
    pub tape: &'t Tape,
    /// The waypoint → sample map.
    pub map: SplineMap,
    /// Agent names, in order.
    pub names: Vec<String>,
    /// Start of every agent.
    pub starts: Vec<Vector3<f64>>,
    /// Limits of every agent, per axis.
    pub limits: Vec<[qp::Limits; 3]>,
}

impl<'t> Problem<'t> {
    /// The problem of a mission with the given starts (see [`starts::resolve`]).
    pub fn new(m: &Mission, tape: &'t Tape, starts: Vec<Vector3<f64>>) -> Result<Self, PlanError> {
        if m.agents.is_empty() {
            return Err(PlanError::Setting(
                "the mission has no agents, so there is nothing to plan; declare one with \
                 `agent NAME { start = [x, y, z]; }` or a `fleet`"
                    .into(),
            ));
        }
        if starts.len() != m.agents.len() {
            return Err(PlanError::Starts(format!(
                "{} starts given for {} agents",
                starts.len(),
                m.agents.len()
            )));
        }
        let map = SplineMap::new(m.segments, m.planner.tau, m.planner.dt);
        debug_assert_eq!(map.samples, tape.samples());
        let ws = m.planner.workspace;
        let mut limits = Vec::with_capacity(m.agents.len());
        for (a, p) in m.agents.iter().zip(&starts) {
            if !p.iter().all(|x| x.is_finite()) {
                return Err(PlanError::InfeasibleStart {
                    agent: a.name.clone(),
                    why: "it is not a finite point".into(),
                });
            }
            if !starts::in_workspace(&ws, p) {
                let (lo, hi) = ws.expect("outside a workspace");
                return Err(PlanError::InfeasibleStart {
                    agent: a.name.clone(),
                    why: format!(
                        "[{}, {}, {}] is outside the workspace [{}, {}, {}]..[{}, {}, {}]",
                        p[0], p[1], p[2], lo[0], lo[1], lo[2], hi[0], hi[1], hi[2]
                    ),
                });
            }
            limits.push([0, 1, 2].map(|l| qp::Limits {
                vel: (a.vel.lo, a.vel.hi),
                acc: (a.acc.lo, a.acc.hi),
                workspace: ws.map(|(lo, hi)| (lo[l], hi[l])),
            }));
        }
        Ok(Problem {
            tape,
            map,
            names: m.agents.iter().map(|a| a.name.clone()).collect(),
            starts,
            limits,
        })
    }

    /// Number of agents.
    pub fn agents(&self) -> usize {
        self.starts.len()
    }

    /// Waypoints per agent and axis: `N + 1`.
    pub fn n1(&self) -> usize {
        self.map.segments + 1
    }

    /// The hover point: every waypoint at the start (always feasible).
    pub fn hover(&self) -> Vec<f64> {
        let n1 = self.n1();
        let mut y = vec![0.0; self.agents() * 3 * n1];
        for (a, p) in self.starts.iter().enumerate() {
            for l in 0..3 {
                y[(a * 3 + l) * n1..(a * 3 + l + 1) * n1].fill(p[l]);
            }
        }
        y
    }

    /// Writes the sampled position, velocity and acceleration of agent `a` from its waypoints
    /// (`(N+1) × 3`, column-major: `y[(axis)(N+1) + j]`) into `sig`.
    pub fn fill_signals(&self, a: usize, y: &[f64], sig: &mut Signals) {
        let per = sig_base(1, Signal::ALL[0], self.map.samples);
        self.fill_agent(y, &mut sig.data[a * per..(a + 1) * per]);
    }

    /// As [`Problem::fill_signals`], into one agent's run of a signal buffer.
    pub fn fill_agent(&self, y: &[f64], run: &mut [f64]) {
        self.fill_agent_only(y, run, [true; 3]);
    }

    /// Which signals (position, velocity, acceleration, in [`Signal::ALL`]'s order) the tape
    /// reads of any agent.
    pub fn loaded_signals(&self) -> [bool; 3] {
        let mut used = [false; 3];
        for ins in self.tape.instrs() {
            if let crate::ir::Op::Load { signal, .. } = ins.op
                && let Some(i) = Signal::ALL.iter().position(|s| *s == signal)
            {
                used[i] = true;
            }
        }
        used
    }

    /// As [`Problem::fill_agent`], but only the signals marked in `which` (the others are left
    /// as they are): for a buffer only the tape reads ([`Problem::loaded_signals`]).
    pub fn fill_agent_only(&self, y: &[f64], run: &mut [f64], which: [bool; 3]) {
        let (n1, s) = (self.n1(), self.map.samples);
        for (i, signal) in Signal::ALL.into_iter().enumerate() {
            if !which[i] {
                continue;
            }
            let start = sig_base(0, signal, s);
            for l in 0..3 {
                let out = &mut run[start + l * s..start + (l + 1) * s];
                self.map.apply(i, &y[l * n1..(l + 1) * n1], out);
            }
        }
    }

    /// A bound on how far the signals marked in `which` move when an agent's waypoints go
    /// from `old` to `new` (both laid out as [`Problem::fill_agent_only`] takes them), rounding
    /// included ([`crate::traj::SplineMap::drift_bound`]): what
    /// [`crate::ir::Evaluator::exact_and_gradient_drifted`] is told.
    pub fn signal_drift(&self, new: &[f64], old: &[f64], which: [bool; 3]) -> f64 {
        let n1 = self.n1();
        let mut most: f64 = 0.0;
        for i in (0..3).filter(|&i| which[i]) {
            for l in 0..3 {
                let axis = l * n1..(l + 1) * n1;
                most = most.max(self.map.drift_bound(i, &new[axis.clone()], &old[axis]));
            }
        }
        crate::ir::eval::Ulp::up(most)
    }

    /// The gradient with respect to agent `a`'s waypoints (`(N+1) × 3`, column-major) of a
    /// function whose gradient with respect to the samples is `grad`: `Lᵀ ∇`.
    pub fn pull_gradient(&self, a: usize, grad: &Signals, out: &mut [f64]) {
        self.pull_gradient_only(a, grad, out, [true; 3]);
    }

    /// As [`Problem::pull_gradient`], from the signals marked in `which` only: the same
    /// numbers when the others' gradient is 0 (zeros add nothing, see
    /// [`SplineMap::apply_transpose`]), as it is for the signals the tape does not read
    /// ([`Problem::loaded_signals`]), without reading them.
    pub fn pull_gradient_only(&self, a: usize, grad: &Signals, out: &mut [f64], which: [bool; 3]) {
        let (n1, s) = (self.n1(), self.map.samples);
        out.fill(0.0);
        for (i, signal) in Signal::ALL.into_iter().enumerate() {
            if !which[i] {
                continue;
            }
            let start = sig_base(a, signal, s);
            for l in 0..3 {
                let g = &grad.data[start + l * s..start + (l + 1) * s];
                self.map
                    .apply_transpose(i, g, &mut out[l * n1..(l + 1) * n1]);
            }
        }
    }

    /// Flat waypoints `y` (as [`Problem::hover`] lays them out) as `[agent][j] = [x, y, z]`.
    pub fn waypoints_of(&self, y: &[f64]) -> Vec<Vec<[f64; 3]>> {
        let n1 = self.n1();
        (0..self.agents())
            .map(|a| {
                (0..n1)
                    .map(|j| [0, 1, 2].map(|l| y[(a * 3 + l) * n1 + j]))
                    .collect()
            })
            .collect()
    }

    /// The inverse of [`Problem::waypoints_of`].
    pub fn flat(&self, waypoints: &[Vec<[f64; 3]>]) -> Vec<f64> {
        let n1 = self.n1();
        let mut y = vec![0.0; self.agents() * 3 * n1];
        for (a, w) in waypoints.iter().enumerate() {
            for (j, q) in w.iter().enumerate() {
                for l in 0..3 {
                    y[(a * 3 + l) * n1 + j] = q[l];
                }
            }
        }
        y
    }

    /// The signals of every agent from waypoints `y` (as [`Problem::hover`] lays them out).
    pub fn signals(&self, y: &[f64]) -> Signals {
        let mut sig = Signals::zeros(self.agents(), self.map.samples);
        let n1 = self.n1();
        for a in 0..self.agents() {
            self.fill_signals(a, &y[a * 3 * n1..(a + 1) * 3 * n1], &mut sig);
        }
        sig
    }
}

/// Offset of `[agent][signal][x]` in [`Signals::data`] (the three axes follow contiguously).
fn sig_base(a: usize, signal: Signal, samples: usize) -> usize {
    ((a * 3 + signal as usize) * 3 + Axis::X as usize) * samples
}

/// The largest per-axis speed and acceleration of one agent's trajectory, and the largest
/// Euclidean ones, sampled `per` times per segment (continuous time, not only at `dt`).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Peaks {
    /// `max_t |v_l(t)|` per axis, m/s.
    pub vel: [f64; 3],
    /// `max_t |a_l(t)|` per axis, m/s².
    pub acc: [f64; 3],
    /// `max_t ‖v(t)‖`, m/s.
    pub speed: f64,
    /// `max_t ‖a(t)‖`, m/s².
    pub accel: f64,
}

/// The most instants [`peaks`] is asked to look at per trajectory by [`peak_steps`].
pub const MAX_PEAK_STEPS: usize = 1_000_000;

/// Steps per segment at which to look for peaks: one per millisecond, or fewer when that
/// would exceed [`MAX_PEAK_STEPS`] instants over the whole trajectory (very long segments).
pub fn peak_steps(map: &SplineMap) -> usize {
    let per_ms = (map.tau / 1e-3).round().max(1.0);
    let cap = (MAX_PEAK_STEPS / map.segments.max(1)).max(1) as f64;
    per_ms.min(cap) as usize
}

/// The most threads a plan may use (`--threads`): far above any core count this runs on, far
/// below what would take seconds to start.
pub const MAX_THREADS: usize = 1024;

/// `--threads T`: a whole number from 1 to [`MAX_THREADS`] (0, "all cores", is the default
/// when the option is absent).
pub fn parse_threads(s: &str) -> Result<usize, String> {
    match s.trim().parse::<i128>() {
        Ok(n) if (1..=MAX_THREADS as i128).contains(&n) => Ok(n as usize),
        _ => Err(format!(
            "the thread count must be a whole number from 1 to {MAX_THREADS}"
        )),
    }
}

/// [`Peaks`] of waypoints `wp` (`[j] = [x, y, z]`).
pub fn peaks(map: &SplineMap, wp: &[[f64; 3]], per: usize) -> Peaks {
    let mut pk = Peaks::default();
    let steps = map.segments * per + 1;
    let (mut v2, mut a2) = (vec![0.0; steps], vec![0.0; steps]);
    for l in 0..3 {
        let w: Vec<f64> = wp.iter().map(|p| p[l]).collect();
        let mut i = 0;
        map.sample_fine(&w, per, |_, _, v, a| {
            pk.vel[l] = pk.vel[l].max(v.abs());
            pk.acc[l] = pk.acc[l].max(a.abs());
            v2[i] += v * v;
            a2[i] += a * a;
            i += 1;
        });
    }
    pk.speed = v2.iter().fold(0.0f64, |m, x| m.max(x.sqrt()));
    pk.accel = a2.iter().fold(0.0f64, |m, x| m.max(x.sqrt()));
    pk
}
