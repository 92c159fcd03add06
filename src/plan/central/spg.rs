//! The centralized solver's iteration: a spectral projected gradient method (SPG, Birgin,
//! Martínez and Raydan 2000) on problem (2) over every agent's waypoints jointly.
//!
//! The polytope `Y` is a product of one polytope per (agent, axis), so the Euclidean
//! projection onto `Y` is one exact projection per block (FBDL's active-set projector,
//! [`super::super::qp`]), and each iteration is
//!
//! 1. `ŷ = Π_Y(y + g/σ)` with `g = ∇ρ̃(y)` over every free waypoint, and `d = ŷ − y`;
//! 2. a non-monotone backtracking line search on the smooth robustness along `d` (accept
//!    step `t` when `ρ̃(y + t d) ≥ min of the last [`MEMORY`] values + 1e-4 t gᵀd`, halving
//!    `t` from 1; `y + t d ∈ Y` by convexity);
//! 3. the spectral (Barzilai–Borwein) scale `σ = −sᵀr / sᵀs` of the step `s` and gradient
//!    change `r`, kept within `[SIGMA_MIN, SIGMA_MAX]` (`SIGMA_MIN`, the longest step, when
//!    `sᵀr ≤ 0`: no positive curvature along the step).
//!
//! It stops at a first-order point (the projected gradient `σ d` below [`PG_TOL`] in every
//! entry; it bounds the unit-step projected gradient `Π_Y(y + g) − y` from above), when the
//! best exact robustness has gained less than [`THRESHOLD`] in [`PATIENCE`] iterations, at
//! the iteration limit, or when no step of the line search raises the smooth robustness.
//! Unlike the SQP iteration ([`super::plan_from`]), whose QP
//! couples every agent through the quasi-Newton matrix and costs an interior-point solve of
//! the whole fleet's polytope (45 ms at D = 8), an iteration here costs one projection per
//! block and one or two tape passes (about 1 ms at D = 8), so it can afford many more
//! iterations and restarts.

use super::super::agent::Agent;
use super::super::outcome::{Plan, Progress, StopReason};
use super::super::qp::Projector;
use super::super::record::Recorder;
use super::super::{PlanError, Problem};
use super::SqpSettings;
use crate::ir::{Evaluator, Signals};
use std::collections::VecDeque;
use std::ops::ControlFlow;
use std::time::Instant;

/// Values of the smooth robustness the line search compares against (non-monotone): 30
/// measured best of 1, 4, 10, 30, 60 and 150 on the until and surveillance studies
/// (docs/performance.md).
pub const MEMORY: usize = 30;
/// Bounds of the spectral scale `σ` (1/m: the step is `g/σ`).
const SIGMA_MIN: f64 = 1e-3;
const SIGMA_MAX: f64 = 1e6;
/// A first-order point: the projected gradient's largest entry below this (m per m).
pub const PG_TOL: f64 = 1e-6;
/// Stop when the best exact robustness has gained less than this (m) ...
pub const THRESHOLD: f64 = 1e-4;
/// ... in this many iterations.
pub const PATIENCE: usize = 150;

/// Runs the SPG iteration on `p` from the waypoints `y0` (feasible, laid out as
/// [`Problem::hover`], its size and `s` checked by [`super::run_from`]) with smoothing `s.k`,
/// at most `s.max_iter` iterations.
pub(super) fn spg_from(
    p: &Problem,
    s: &SqpSettings,
    y0: &[f64],
    progress: &mut dyn FnMut(&Progress) -> ControlFlow<()>,
) -> Result<Plan, PlanError> {
    let agents = p.agents();
    let n1 = p.n1();
    let per = 3 * n1;
    let mut fleet = (0..agents)
        .map(|a| Agent::new(p, a, Projector::ActiveSet))
        .collect::<Result<Vec<_>, _>>()?;
    Agent::share_matrices(&mut fleet);
    let mut rec = Recorder::start(s.max_iter, progress);
    rec.set_time_budget(s.time_budget);
    let mut ev = Evaluator::new(p.tape);
    let mut sig = p.signals(y0);
    let mut grad = Signals::zeros(agents, p.map.samples);
    let mut tape_s = 0.0;
    // The smooth and exact robustness at `y`, and the gradient (laid out as `y`; the
    // entries of waypoint 0, which is fixed, are not used).
    let mut eval = |y: &[f64], g: &mut [f64], tape_s: &mut f64| -> (f64, f64) {
        let tt = Instant::now();
        for a in 0..agents {
            p.fill_signals(a, &y[a * per..(a + 1) * per], &mut sig);
        }
        let f = ev.gradient(&sig, s.k, &mut grad);
        let e = ev.exact(&sig);
        for a in 0..agents {
            p.pull_gradient(a, &grad, &mut g[a * per..(a + 1) * per]);
        }
        *tape_s += tt.elapsed().as_secs_f64();
        (f, e)
    };
    // Only the free waypoints (j ≥ 1) count in inner products.
    let free_dot = |a: &[f64], b: &[f64]| -> f64 {
        let mut sum = 0.0;
        for (ca, cb) in a.chunks(n1).zip(b.chunks(n1)) {
            for j in 1..n1 {
                sum += ca[j] * cb[j];
            }
        }
        sum
    };
    let mut y = y0.to_vec();
    let mut g = vec![0.0; y.len()];
    let (mut f, mut exact) = eval(&y, &mut g, &mut tape_s);
    rec.initial(&y, exact, f);
    let mut sigma =
        (g.iter().fold(0.0f64, |m, x| m.max(x.abs())).max(1e-6) / 0.5).clamp(SIGMA_MIN, SIGMA_MAX);
    let mut recent: VecDeque<f64> = VecDeque::from([f]);
    let (mut trial, mut d) = (vec![0.0; y.len()], vec![0.0; y.len()]);
    let (mut y_new, mut g_new) = (y.clone(), vec![0.0; y.len()]);
    let mut stop = StopReason::MaxIter;
    let (mut reference, mut last_gain) = (exact, 0);
    for it in 1..=s.max_iter {
        if let Some(why) = rec.halted() {
            stop = why;
            break;
        }
        let tq = Instant::now();
        for (a, agent) in fleet.iter_mut().enumerate() {
            let block = a * per..(a + 1) * per;
            agent.set_waypoints(&y[block.clone()]);
            agent.step(&g[block.clone()], sigma, 1.0);
            trial[block].copy_from_slice(agent.waypoints());
        }
        rec.qp_s += tq.elapsed().as_secs_f64();
        for i in 0..y.len() {
            d[i] = trial[i] - y[i];
        }
        let ascent = free_dot(&g, &d);
        // First-order point: the projected gradient `σ d` (a bound on that of unit step, which
        // is the smaller) vanishes; `d` alone shrinks with a large `σ` and would stop early.
        let pg = d.iter().fold(0.0f64, |m, x| m.max(x.abs())) * sigma;
        if ascent.is_nan() || ascent <= 0.0 || pg <= PG_TOL {
            stop = StopReason::Converged;
            break;
        }
        let reference_f = recent.iter().copied().fold(f64::INFINITY, f64::min);
        let accepted = super::backtrack(reference_f, ascent, |t| {
            for i in 0..y.len() {
                y_new[i] = y[i] + t * d[i];
            }
            eval(&y_new, &mut g_new, &mut tape_s)
        });
        let Some((t, (fn_, en))) = accepted else {
            stop = StopReason::LineSearch;
            break;
        };
        // The spectral scale for −ρ̃: s = t d, r = −(g_new − g).
        let (mut ss, mut sr) = (0.0, 0.0);
        for (ca, (cn, co)) in d.chunks(n1).zip(g_new.chunks(n1).zip(g.chunks(n1))) {
            for j in 1..n1 {
                let sv = t * ca[j];
                ss += sv * sv;
                sr += sv * (co[j] - cn[j]);
            }
        }
        sigma = if sr > 0.0 && ss > 0.0 {
            (sr / ss).clamp(SIGMA_MIN, SIGMA_MAX)
        } else {
            SIGMA_MIN
        };
        std::mem::swap(&mut y, &mut y_new);
        std::mem::swap(&mut g, &mut g_new);
        f = fn_;
        exact = en;
        recent.push_back(f);
        if recent.len() > MEMORY {
            recent.pop_front();
        }
        rec.iterate(exact, f, |best| best.copy_from_slice(&y));
        if rec.best_robustness() > reference + THRESHOLD {
            reference = rec.best_robustness();
            last_gain = it;
        }
        if it - last_gain >= PATIENCE {
            stop = StopReason::Stalled;
            break;
        }
    }
    for agent in &mut fleet {
        rec.failures.merge(&agent.take_failures());
        rec.projections.merge(&agent.take_projections());
    }
    rec.tape_s = tape_s;
    Ok(rec.finish(p, &mut ev, s.k, "centralized", stop))
}
