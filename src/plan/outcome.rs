//! What a solve produces: the [`Plan`], the [`Progress`] reported on the way, why each phase
//! stopped ([`StopReason`]), the history of iterates, and the subproblems that failed.

use crate::ir::Signals;
use std::collections::BTreeMap;

/// Reported after every iteration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Progress {
    /// Iteration.
    pub iter: usize,
    /// Exact robustness of the iterate.
    pub robustness: f64,
    /// Smooth robustness of the iterate.
    pub smooth_robustness: f64,
    /// Best exact robustness so far.
    pub best: f64,
    /// The iteration limit.
    pub max_iter: usize,
}

/// Why a phase of a solve stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StopReason {
    /// A run reached its iteration limit (`max_iter`).
    MaxIter,
    /// FBDL: the iterations of all runs together (continuation and restarts) used up the
    /// budget.
    Budget,
    /// FBDL: the best robustness stopped improving (by the threshold, for the patience).
    Stalled,
    /// Centralized: the QP step predicts less ascent than the tolerance (a local optimum).
    Converged,
    /// Centralized: no step along the QP direction increases the smooth robustness.
    LineSearch,
    /// Centralized: the QP solver failed.
    SolverFailed,
    /// The time budget (`--time-budget`) was used up.
    TimeBudget,
    /// The progress callback asked to stop (Ctrl-C in Python, a caller's deadline); the plan
    /// is the best iterate so far.
    Interrupted,
    /// A distributed plan lost one of its agents (a dead process, a timeout): the plan is the
    /// best iterate every agent knew, and incomplete.
    PeerLost,
}

impl StopReason {
    /// The name written in plan.json and `stlc bench`'s output.
    pub fn name(self) -> &'static str {
        match self {
            StopReason::MaxIter => "MaxIter",
            StopReason::Budget => "Budget",
            StopReason::Stalled => "Stalled",
            StopReason::Converged => "Converged",
            StopReason::LineSearch => "LineSearch",
            StopReason::SolverFailed => "SolverFailed",
            StopReason::TimeBudget => "TimeBudget",
            StopReason::Interrupted => "Interrupted",
            StopReason::PeerLost => "PeerLost",
        }
    }

    /// The reason named `name` ([`StopReason::name`]).
    pub fn from_name(name: &str) -> Option<StopReason> {
        use StopReason::*;
        [
            MaxIter,
            Budget,
            Stalled,
            Converged,
            LineSearch,
            SolverFailed,
            TimeBudget,
            Interrupted,
            PeerLost,
        ]
        .into_iter()
        .find(|r| r.name() == name)
    }
}

/// One line of a plan's history.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HistoryEntry {
    /// Iteration (0: the initial point).
    pub iter: usize,
    /// Exact robustness of the iterate.
    pub robustness: f64,
    /// Smooth robustness of the iterate.
    pub smooth_robustness: f64,
    /// Wall-clock time since the start of the solve, s.
    pub time_s: f64,
}

/// Subproblems the solver could not solve, by the solver's status (clarabel's
/// `MaxIterations`, `NumericalError`, ..., or `NonFinite` for an answer with NaN or ±inf).
/// The agent then kept its waypoints for that axis (FBDL), or the solve stopped (centralized).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct QpFailures(pub BTreeMap<String, usize>);

impl QpFailures {
    /// Counts one failure with `status`.
    pub fn add(&mut self, status: &str) {
        *self.0.entry(status.to_string()).or_insert(0) += 1;
    }

    /// Adds every count of `other`.
    pub fn merge(&mut self, other: &QpFailures) {
        for (s, n) in &other.0 {
            *self.0.entry(s.clone()).or_insert(0) += n;
        }
    }

    /// All failures.
    pub fn total(&self) -> usize {
        self.0.values().sum()
    }
}

/// How FBDL's projections were solved ([`super::qp::AxisQp`]): the `projections` of plan.json.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Projections {
    /// The point was inside the polytope: no solve.
    pub inside: usize,
    /// Solved by the active-set method.
    pub active_set: usize,
    /// Solved by clarabel (the `clarabel` projector).
    pub clarabel: usize,
    /// Active-set failures that clarabel then solved, by failure
    /// (`ActiveSetStepLimit`, `ActiveSetInfeasible`, `ActiveSetNonFinite`).
    pub fallbacks: BTreeMap<String, usize>,
}

impl Projections {
    /// Counts one projection solved `how`.
    pub fn add(&mut self, how: super::qp::Solved) {
        use super::qp::Solved;
        match how {
            Solved::Inside => self.inside += 1,
            Solved::ActiveSet => self.active_set += 1,
            Solved::Clarabel => self.clarabel += 1,
            Solved::Fallback(f) => *self.fallbacks.entry(f.name().to_string()).or_insert(0) += 1,
        }
    }

    /// Adds every count of `other`.
    pub fn merge(&mut self, other: &Projections) {
        self.inside += other.inside;
        self.active_set += other.active_set;
        self.clarabel += other.clarabel;
        for (s, n) in &other.fallbacks {
            *self.fallbacks.entry(s.clone()).or_insert(0) += n;
        }
    }

    /// Every projection counted (fallbacks included).
    pub fn total(&self) -> usize {
        self.inside + self.active_set + self.clarabel + self.fallbacks.values().sum::<usize>()
    }
}

/// One phase of a solve: FBDL's Algorithm 1 (with its continuation and restarts), or the
/// centralized solver (alone, or polishing FBDL's plan).
#[derive(Clone, Debug, PartialEq)]
pub struct Phase {
    /// `fbdl` or `centralized`.
    pub solver: &'static str,
    /// Iterations of this phase.
    pub iterations: usize,
    /// Why it stopped.
    pub stop: StopReason,
    /// The best exact robustness when it stopped.
    pub robustness: f64,
    /// Its wall-clock time, s.
    pub time_s: f64,
}

/// A finished plan: the best iterate by exact robustness.
#[derive(Clone, Debug)]
pub struct Plan {
    /// Waypoints of every agent: `[agent][j] = [x, y, z]`, `j = 0 .. N`.
    pub waypoints: Vec<Vec<[f64; 3]>>,
    /// The sampled signals of the plan.
    pub signals: Signals,
    /// Exact robustness.
    pub robustness: f64,
    /// Smooth robustness.
    pub smooth_robustness: f64,
    /// The bound `δ` at the plan's `k`.
    pub delta: f64,
    /// Iterations run, every phase included.
    pub iterations: usize,
    /// The iteration the plan comes from.
    pub best_iter: usize,
    /// Time to the first iterate with robustness > 0, s.
    pub t_sat: Option<f64>,
    /// The iteration of `t_sat`.
    pub sat_iter: Option<usize>,
    /// Time of the whole solve, s.
    pub t_term: f64,
    /// Why the last phase stopped.
    pub stop: StopReason,
    /// The phases, in order: one, or FBDL then the centralized polish.
    pub phases: Vec<Phase>,
    /// Subproblems the solver failed on, by status.
    pub qp_failures: QpFailures,
    /// How FBDL's projections were solved (all zero for the centralized solver).
    pub projections: Projections,
    /// Time in the subproblems (gradient pull-back and QPs), s.
    pub qp_s: f64,
    /// Time in the tape (signals, smooth gradient, exact robustness), s.
    pub tape_s: f64,
    /// Every iterate's robustness.
    pub history: Vec<HistoryEntry>,
}

impl Plan {
    /// Whether the plan satisfies the mission: exact robustness above 0.
    pub fn satisfied(&self) -> bool {
        satisfies(self.robustness)
    }

    /// Whether the centralized solver polished an FBDL plan.
    pub fn polished(&self) -> bool {
        self.phases
            .first()
            .is_some_and(|f| f.solver == super::Solver::Fbdl.name())
            && self
                .phases
                .iter()
                .any(|ph| ph.solver == super::Solver::Centralized.name())
    }
}

pub use crate::ir::satisfies;
