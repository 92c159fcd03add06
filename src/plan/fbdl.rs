//! Algorithm 1 of the FBDL paper (§V), with the slips of fbl-notes §6.6 fixed:
//!
//! 1. `y[0]` is the hover point (every waypoint at the agent's start): always feasible
//!    (fbl-notes §3.2), no LP needed.
//! 2. At iteration `r` the group `S_i` of the schedule (cyclic, or block-cyclic) is updated;
//!    every agent of it takes the gradient `∇_{y_d} ρ̃(y[r-1])` of the smooth robustness at the
//!    whole previous iterate (Jacobi within the group), solves the projection
//!    `ŷ_d = Π_{Y_d}(y_d[r-1] + ∇/α)` (one QP per axis, [`super::qp`]) and moves
//!    `y_d[r] = y_d[r-1] + γ[r] (ŷ_d - y_d[r-1])`. Agents outside the group keep theirs.
//! 3. The best iterate so far by *exact* robustness is kept (against the best, not the
//!    previous iterate).
//! 4. Stop at `max_iter`, or when the best exact robustness has not grown by more than
//!    `threshold` in `patience` iterations.
//!
//! Two additions, both off with `k_steps = 0`, `restarts = 0` (the paper's algorithm), and
//! both only while the mission is unsatisfied: continuation on `k` (the run goes on from its
//! best iterate with `k × 4`, up to `k_steps` times), then multi-start (Algorithm 1 again
//! from a random feasible point: every agent's projection of a uniform workspace point, up
//! to `restarts` times). `budget` bounds the iterations of all of them together.
//!
//! The agents of a group solve in parallel; each writes only its own waypoints, so the result
//! is bit-for-bit the same whatever the thread count.

use super::qp::{AxisQp, Outcome};
use super::{HistoryEntry, Plan, PlanError, Problem, Schedule, Settings};
use crate::ir::{Evaluator, Signals};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use std::time::Instant;

/// A uniform point of the workspace (or of the 4 m cube around the start when there is
/// none), towards which agent `a` flies in a restart's initial point.
fn restart_target(p: &Problem, a: usize, rng: &mut ChaCha8Rng) -> [f64; 3] {
    [0, 1, 2].map(|l| {
        let (lo, hi) = p.limits[a][l]
            .workspace
            .unwrap_or((p.starts[a][l] - 2.0, p.starts[a][l] + 2.0));
        if hi > lo {
            rng.random_range(lo..hi)
        } else {
            lo
        }
    })
}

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

/// Why the iteration stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StopReason {
    /// The iteration limit was reached.
    MaxIter,
    /// The best robustness stopped improving (by the threshold, for the patience).
    Stalled,
    /// Centralized: the QP step predicts less ascent than the tolerance (a local optimum).
    Converged,
    /// Centralized: no step along the QP direction increases the smooth robustness.
    LineSearch,
    /// Centralized: the QP solver failed.
    SolverFailed,
}

/// Copies every agent's waypoints into the flat layout of [`Problem::hover`].
fn gather(states: &[AgentState], out: &mut [f64]) {
    let mut at = 0;
    for st in states {
        out[at..at + st.y.len()].copy_from_slice(&st.y);
        at += st.y.len();
    }
}

struct AgentState {
    qps: Vec<AxisQp>,
    /// Waypoints, `(N+1) × 3` column-major.
    y: Vec<f64>,
    g: Vec<f64>,
    z: Vec<f64>,
    out: Vec<f64>,
}

/// Runs Algorithm 1 on `p`.
pub fn plan(
    p: &Problem,
    s: &Settings,
    sched: &Schedule,
    progress: &mut dyn FnMut(&Progress),
) -> Result<Plan, PlanError> {
    if !(s.k > 0.0 && s.k.is_finite()) {
        return Err(PlanError::Setting(format!(
            "k must be positive, not {}",
            s.k
        )));
    }
    if !(s.alpha > 0.0 && s.alpha.is_finite()) {
        return Err(PlanError::Setting(format!(
            "alpha must be positive, not {}",
            s.alpha
        )));
    }
    let agents = p.agents();
    let mut seen = vec![false; agents];
    for g in &sched.groups {
        for &a in g {
            if a >= agents || std::mem::replace(&mut seen[a], true) {
                return Err(PlanError::Setting(
                    "the groups are not a partition of the agents".into(),
                ));
            }
        }
    }
    if seen.iter().any(|x| !x) || sched.groups.iter().any(|g| g.is_empty()) {
        return Err(PlanError::Setting(
            "the groups are not a partition of the agents".into(),
        ));
    }
    if s.threads > super::MAX_THREADS {
        return Err(PlanError::Setting(format!(
            "at most {} threads, not {}",
            super::MAX_THREADS,
            s.threads
        )));
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(s.threads)
        .build()
        .map_err(|e| PlanError::Setting(format!("cannot start threads: {e}")))?;

    let n1 = p.n1();
    let n = n1 - 1;
    let hover = p.hover();
    let mut states = Vec::with_capacity(agents);
    for a in 0..agents {
        let mut qps = Vec::with_capacity(3);
        for l in 0..3 {
            let qp = AxisQp::new(&p.map, p.starts[a][l], &p.limits[a][l]).map_err(|why| {
                PlanError::InfeasibleStart {
                    agent: p.names[a].clone(),
                    why: format!("on the {} axis, {why}", ["x", "y", "z"][l]),
                }
            })?;
            qps.push(qp);
        }
        states.push(AgentState {
            qps,
            y: hover[a * 3 * n1..(a + 1) * 3 * n1].to_vec(),
            g: vec![0.0; 3 * n1],
            z: vec![0.0; n],
            out: vec![0.0; n],
        });
    }

    let t0 = Instant::now();
    let mut ev = Evaluator::new(p.tape);
    let mut sig = p.signals(&hover);
    let mut grad = Signals::zeros(agents, p.map.samples);
    let mut smooth = ev.gradient(&sig, s.k, &mut grad);
    let mut exact = ev.exact(&sig);
    let mut history = vec![HistoryEntry {
        iter: 0,
        robustness: exact,
        smooth_robustness: smooth,
        time_s: t0.elapsed().as_secs_f64(),
    }];
    let mut best = hover.clone();
    let mut abest = hover.clone();
    let (mut best_r, mut best_iter) = (exact, 0);
    let (mut t_sat, mut sat_iter) = if exact > 0.0 {
        (Some(t0.elapsed().as_secs_f64()), Some(0))
    } else {
        (None, None)
    };
    let mut in_group = vec![false; agents];
    let mut qp_failures = 0;
    let mut stop = StopReason::MaxIter;
    let mut iterations = 0;
    let (mut qp_s, mut tape_s) = (0.0, 0.0);
    progress(&Progress {
        iter: 0,
        robustness: exact,
        smooth_robustness: smooth,
        best: best_r,
        max_iter: s.max_iter,
    });

    'attempts: for attempt in 0..=s.restarts {
        if attempt > 0 {
            if best_r > 0.0 {
                break;
            }
            // Multi-start: a new feasible initial point, each agent flying as fast as its
            // limits allow towards a random point of the workspace.
            let tq = Instant::now();
            let mut rng = ChaCha8Rng::seed_from_u64(s.seed);
            rng.set_stream(attempt as u64);
            for (a, st) in states.iter_mut().enumerate() {
                let target = restart_target(p, a, &mut rng);
                for (l, &goal) in target.iter().enumerate() {
                    let col = l * n1 + 1..(l + 1) * n1;
                    st.z.fill(goal);
                    let hover_col = &hover[a * 3 * n1 + col.start..a * 3 * n1 + col.end];
                    if st.qps[l].project(&st.z, hover_col, &mut st.out) == Outcome::Failed {
                        qp_failures += 1;
                    }
                    st.y[col].copy_from_slice(&st.out);
                }
            }
            qp_s += tq.elapsed().as_secs_f64();
            let tt = Instant::now();
            for (a, st) in states.iter().enumerate() {
                p.fill_signals(a, &st.y, &mut sig);
            }
            ev.gradient(&sig, s.k, &mut grad);
            exact = ev.exact(&sig);
            tape_s += tt.elapsed().as_secs_f64();
        }
        let mut abest_r = exact;
        gather(&states, &mut abest);
        for phase in 0..=s.k_steps {
            // Continuation on k: an unsatisfied run goes on from its best iterate with a
            // sharper smoothing (k × 4 per step), the smooth optimum nearer the exact one.
            let k = s.k * 4f64.powi(phase as i32);
            if phase > 0 {
                if best_r > 0.0 {
                    break;
                }
                for (a, st) in states.iter_mut().enumerate() {
                    st.y.copy_from_slice(&abest[a * 3 * n1..(a + 1) * 3 * n1]);
                    p.fill_signals(a, &st.y, &mut sig);
                }
                let tt = Instant::now();
                ev.gradient(&sig, k, &mut grad);
                exact = ev.exact(&sig);
                tape_s += tt.elapsed().as_secs_f64();
            }
            let (mut reference, mut last_gain) = (exact, 0);
            for r in 1.. {
                let group = sched.group(r);
                in_group.iter_mut().for_each(|x| *x = false);
                for &a in group {
                    in_group[a] = true;
                }
                let gamma = s.step.gamma(r);
                let tq = Instant::now();
                let alpha = s.alpha;
                let failures: usize = pool.install(|| {
                    states
                        .par_iter_mut()
                        .enumerate()
                        .filter(|(a, _)| in_group[*a])
                        .map(|(a, st)| {
                            p.pull_gradient(a, &grad, &mut st.g);
                            let mut failed = 0;
                            for l in 0..3 {
                                let col = l * n1 + 1..(l + 1) * n1;
                                for j in 0..n {
                                    st.z[j] = st.y[col.start + j] + st.g[col.start + j] / alpha;
                                }
                                if st.qps[l].project(&st.z, &st.y[col.clone()], &mut st.out)
                                    == Outcome::Failed
                                {
                                    failed += 1;
                                }
                                for (y, yh) in st.y[col].iter_mut().zip(&st.out) {
                                    *y += gamma * (yh - *y);
                                }
                            }
                            failed
                        })
                        .sum()
                });
                qp_failures += failures;
                qp_s += tq.elapsed().as_secs_f64();
                let tt = Instant::now();
                for &a in group {
                    p.fill_signals(a, &states[a].y, &mut sig);
                }
                smooth = ev.gradient(&sig, k, &mut grad);
                exact = ev.exact(&sig);
                tape_s += tt.elapsed().as_secs_f64();
                let now = t0.elapsed().as_secs_f64();
                iterations += 1;
                history.push(HistoryEntry {
                    iter: iterations,
                    robustness: exact,
                    smooth_robustness: smooth,
                    time_s: now,
                });
                if exact > 0.0 && t_sat.is_none() {
                    t_sat = Some(now);
                    sat_iter = Some(iterations);
                }
                if exact > best_r {
                    best_r = exact;
                    best_iter = iterations;
                    gather(&states, &mut best);
                }
                progress(&Progress {
                    iter: iterations,
                    robustness: exact,
                    smooth_robustness: smooth,
                    best: best_r,
                    max_iter: s.max_iter,
                });
                if exact > abest_r {
                    abest_r = exact;
                    gather(&states, &mut abest);
                }
                // The run's best: a phase starts from it, so this is the phase's best too.
                if abest_r > reference + s.threshold {
                    reference = abest_r;
                    last_gain = r;
                }
                if r - last_gain >= s.patience {
                    stop = StopReason::Stalled;
                    break;
                }
                if iterations >= s.budget {
                    stop = StopReason::MaxIter;
                    break 'attempts;
                }
                if r >= s.max_iter {
                    stop = StopReason::MaxIter;
                    break;
                }
            }
        }
    }
    let t_term = t0.elapsed().as_secs_f64();

    let signals = p.signals(&best);
    let robustness = ev.exact(&signals);
    let smooth_robustness = ev.smooth(&signals, s.k);
    let waypoints = p.waypoints_of(&best);
    Ok(Plan {
        waypoints,
        signals,
        robustness,
        smooth_robustness,
        delta: p.tape.delta(s.k),
        iterations,
        best_iter,
        t_sat,
        sat_iter,
        t_term,
        stop,
        qp_failures,
        qp_s,
        tape_s,
        history,
    })
}
