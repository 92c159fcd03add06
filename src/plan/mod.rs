//! Phase 4: trajectory planning. A checked mission and its tape become waypoints per agent
//! that maximise the smooth robustness under the kinematic limits (FBDL, Algorithm 1).
//!
//! - [`starts`]: start positions (fixed, or drawn from the seed);
//! - [`qp`]: the per-agent, per-axis projection QPs (clarabel);
//! - [`fbdl`]: Algorithm 1 itself;
//! - [`central`]: the centralized baseline (SQP with a limited-memory BFGS Hessian);
//! - [`Problem`]: everything fixed for one plan — the spline map `L`, the starts, the limits,
//!   the tape.
//!
//! Like the rest of the library it does no I/O: progress is reported through a callback and
//! the result is a [`Plan`] value.

pub mod central;
pub mod fbdl;
pub mod qp;
pub mod starts;

use crate::ir::{Signals, Tape};
use crate::sema::{Axis, Mission, Signal};
use crate::traj::SplineMap;
use nalgebra::Vector3;

pub use fbdl::{Progress, StopReason, plan};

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
    /// A setting out of range.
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
            PlanError::Setting(s) => write!(f, "{s}"),
            PlanError::Starts(s) => write!(f, "{s}"),
        }
    }
}

impl std::error::Error for PlanError {}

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
    /// Threads for the agents of one group (0: all cores), at most [`MAX_THREADS`]. The result
    /// does not depend on it.
    pub threads: usize,
    /// Multi-start: when a run of Algorithm 1 ends without satisfying the mission, run it
    /// again (up to this many times) from a new random feasible initial point; the best plan
    /// over all runs is kept. 0 is the paper's algorithm.
    pub restarts: usize,
    /// Seed of the restarts' initial points.
    pub seed: u64,
    /// Continuation on `k`: when a run ends unsatisfied, continue it from its best iterate
    /// with `k × 4`, up to this many times, before any restart. 0 is the paper's algorithm.
    pub k_steps: usize,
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
            seed: 1,
            k_steps: DEFAULT_K_STEPS,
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
/// Default number of restarts (multi-start) after an unsatisfied run.
pub const DEFAULT_RESTARTS: usize = 10;
/// Default continuation steps on `k` after an unsatisfied run.
pub const DEFAULT_K_STEPS: usize = 1;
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
        debug_assert_eq!(map.samples, tape.samples);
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
        let (n1, s) = (self.n1(), self.map.samples);
        for (i, signal) in Signal::ALL.into_iter().enumerate() {
            let start = sig_base(a, signal, s);
            for l in 0..3 {
                let out = &mut sig.data[start + l * s..start + (l + 1) * s];
                self.map.apply(i, &y[l * n1..(l + 1) * n1], out);
            }
        }
    }

    /// The gradient with respect to agent `a`'s waypoints (`(N+1) × 3`, column-major) of a
    /// function whose gradient with respect to the samples is `grad`: `Lᵀ ∇`.
    pub fn pull_gradient(&self, a: usize, grad: &Signals, out: &mut [f64]) {
        let (n1, s) = (self.n1(), self.map.samples);
        out.fill(0.0);
        for (i, signal) in Signal::ALL.into_iter().enumerate() {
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
    /// Iterations run.
    pub iterations: usize,
    /// The iteration the plan comes from.
    pub best_iter: usize,
    /// Time to the first iterate with robustness > 0, s.
    pub t_sat: Option<f64>,
    /// The iteration of `t_sat`.
    pub sat_iter: Option<usize>,
    /// Time of the whole solve, s.
    pub t_term: f64,
    /// Why it stopped.
    pub stop: StopReason,
    /// Subproblems the solver failed on (the agent then kept its waypoints for that axis).
    pub qp_failures: usize,
    /// Time in the subproblems (gradient pull-back and QPs), s.
    pub qp_s: f64,
    /// Time in the tape (signals, smooth gradient, exact robustness), s.
    pub tape_s: f64,
    /// Every iterate's robustness.
    pub history: Vec<HistoryEntry>,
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
