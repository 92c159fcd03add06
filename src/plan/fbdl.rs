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
//! Each agent is an [`Agent`] (its waypoints, its projections, its step); they publish their
//! waypoints through an [`Exchange`] (here [`Shared`], in memory). The agents of a group
//! step in parallel; each writes only its own waypoints, so the result is bit-for-bit the
//! same whatever the thread count. The bookkeeping is the [`Recorder`] the centralized
//! solver uses too.

use super::agent::{Agent, Exchange, Shared};
use super::outcome::{Plan, Progress, StopReason, satisfies};
use super::record::Recorder;
use super::{PlanError, Problem, Schedule, Settings};
use crate::ir::{Evaluator, Signals};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use std::ops::ControlFlow;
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

/// Copies every agent's published waypoints into `out`, laid out as [`Problem::hover`].
fn gather(ex: &dyn Exchange, agents: usize, out: &mut [f64]) {
    let per = out.len() / agents.max(1);
    for b in 0..agents {
        out[b * per..(b + 1) * per].copy_from_slice(ex.waypoints(b));
    }
}

/// Checks FBDL's settings and schedule against `p`.
pub fn validate(p: &Problem, s: &Settings, sched: &Schedule) -> Result<(), PlanError> {
    s.validate()?;
    if sched.block == 0 {
        return Err(PlanError::Invalid {
            setting: "block",
            rule: "must be at least 1".into(),
        });
    }
    let agents = p.agents();
    let mut seen = vec![false; agents];
    let partition = sched.groups.iter().all(|g| {
        !g.is_empty()
            && g.iter()
                .all(|&a| a < agents && !std::mem::replace(&mut seen[a], true))
    }) && seen.iter().all(|x| *x);
    if !partition {
        return Err(PlanError::Setting(
            "the groups are not a partition of the agents".into(),
        ));
    }
    Ok(())
}

/// Runs Algorithm 1 on `p`.
pub fn plan(
    p: &Problem,
    s: &Settings,
    sched: &Schedule,
    progress: &mut dyn FnMut(&Progress) -> ControlFlow<()>,
) -> Result<Plan, PlanError> {
    validate(p, s, sched)?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(s.threads)
        .build()
        .map_err(|e| PlanError::Setting(format!("cannot start threads: {e}")))?;

    let agents = p.agents();
    let n1 = p.n1();
    let hover = p.hover();
    let mut fleet: Vec<Agent> = (0..agents)
        .map(|a| Agent::new(p, a, s.projector))
        .collect::<Result<_, _>>()?;
    let mut ex = Shared::new(hover.clone(), 3 * n1);
    let mut grads = vec![vec![0.0; 3 * n1]; agents];

    let mut rec = Recorder::start(s.max_iter, progress);
    rec.set_time_budget(s.time_budget);
    // Anytime: with a time budget, runs go on (restarts without limit) until it is used up,
    // satisfied or not; without, an unsatisfied run is followed by continuation, then restarts.
    let anytime = s.time_budget.is_some();
    let attempts = if anytime { usize::MAX } else { s.restarts };
    // Incremental: an iteration recomputes only what reads the group that moved, the adjoint
    // only what reads the next group, and neither for the terms whose weight in the smooth
    // minimum is exactly 0 (all bit-identical to whole passes).
    let mut ev = Evaluator::incremental(p.tape);
    let mut want = vec![false; agents];
    let mut sig = p.signals(&hover);
    let mut grad = Signals::zeros(agents, p.map.samples);
    let mut smooth = ev.gradient(&sig, s.k, &mut grad);
    let mut exact = ev.exact(&sig);
    rec.initial(&hover, exact, smooth);
    let mut abest = hover.clone();
    let mut in_group = vec![false; agents];
    let mut stop = StopReason::MaxIter;

    'attempts: for attempt in 0..=attempts {
        if let Some(why) = rec.halted() {
            stop = why;
            break;
        }
        if attempt > 0 {
            if satisfies(rec.best_robustness()) && !anytime {
                break;
            }
            // Multi-start: a new feasible initial point, each agent flying as fast as its
            // limits allow towards a random point of the workspace.
            let tq = Instant::now();
            let mut rng = ChaCha8Rng::seed_from_u64(s.seed);
            rng.set_stream(attempt as u64);
            for (a, agent) in fleet.iter_mut().enumerate() {
                agent.fly_towards(restart_target(p, a, &mut rng));
                ex.publish(a, agent.waypoints());
            }
            rec.qp_s += tq.elapsed().as_secs_f64();
            let tt = Instant::now();
            for a in 0..agents {
                p.fill_signals(a, ex.waypoints(a), &mut sig);
            }
            ev.gradient(&sig, s.k, &mut grad);
            exact = ev.exact(&sig);
            rec.tape_s += tt.elapsed().as_secs_f64();
        }
        let mut abest_r = exact;
        gather(&ex, agents, &mut abest);
        for phase in 0..=s.k_steps {
            // Continuation on k: an unsatisfied run goes on from its best iterate with a
            // sharper smoothing (k × 4 per step), the smooth optimum nearer the exact one.
            let k = s.k * 4f64.powi(phase as i32);
            if phase > 0 {
                if satisfies(rec.best_robustness()) && !anytime {
                    break;
                }
                for (a, agent) in fleet.iter_mut().enumerate() {
                    agent.set_waypoints(&abest[a * 3 * n1..(a + 1) * 3 * n1]);
                    ex.publish(a, agent.waypoints());
                    p.fill_signals(a, ex.waypoints(a), &mut sig);
                }
                let tt = Instant::now();
                ev.gradient(&sig, k, &mut grad);
                exact = ev.exact(&sig);
                rec.tape_s += tt.elapsed().as_secs_f64();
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
                let step = |(agent, g): (&mut Agent, &mut Vec<f64>)| {
                    p.pull_gradient(agent.index(), &grad, g);
                    agent.step(g, alpha, gamma);
                };
                if s.threads == 1 || group.len() == 1 {
                    // (no hand-over to the pool: one agent's step is tens of microseconds)
                    fleet
                        .iter_mut()
                        .zip(grads.iter_mut())
                        .filter(|(agent, _)| in_group[agent.index()])
                        .for_each(step);
                } else {
                    pool.install(|| {
                        fleet
                            .par_iter_mut()
                            .zip(grads.par_iter_mut())
                            .filter(|(agent, _)| in_group[agent.index()])
                            .for_each(step);
                    });
                }
                for &a in group {
                    ex.publish(a, fleet[a].waypoints());
                }
                rec.qp_s += tq.elapsed().as_secs_f64();
                let tt = Instant::now();
                for &a in group {
                    p.fill_signals(a, ex.waypoints(a), &mut sig);
                }
                // The gradient is used next by the next group only.
                want.iter_mut().for_each(|x| *x = false);
                for &a in sched.group(r + 1) {
                    want[a] = true;
                }
                (exact, smooth) = ev.exact_and_gradient(&sig, k, &mut grad, &want);
                rec.tape_s += tt.elapsed().as_secs_f64();
                rec.iterate(exact, smooth, |best| gather(&ex, agents, best));
                if let Some(why) = rec.halted() {
                    stop = why;
                    break 'attempts;
                }
                if exact > abest_r {
                    abest_r = exact;
                    gather(&ex, agents, &mut abest);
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
                if rec.iterations() >= s.budget && !anytime {
                    stop = StopReason::Budget;
                    break 'attempts;
                }
                if r >= s.max_iter {
                    stop = StopReason::MaxIter;
                    break;
                }
            }
        }
    }
    for agent in &mut fleet {
        rec.failures.merge(&agent.take_failures());
        rec.projections.merge(&agent.take_projections());
    }
    Ok(rec.finish(p, &mut ev, s.k, "fbdl", stop))
}
