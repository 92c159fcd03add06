//! A [`Plan`] as plan.json: the library's [`PlanFile`], the one type `stlc plan` writes and
//! every reader reads.

use super::{Method, Plan, Problem};
use crate::sema::{AgentId, Axis, Mission, Signal};
use crate::traj::plan_file::{Iterate, LowestTerm, PhaseRecord, PlanFile, Track};

/// How many of the lowest terms plan.json and the summary name.
pub const LOWEST_TERMS: usize = 5;

/// The `n` lowest terms of the mission's top-level conjunction on `plan` (lowest first), with
/// their agents and critical times: what limits the plan's margin.
pub fn lowest_terms(p: &Problem, plan: &Plan, n: usize) -> Vec<LowestTerm> {
    let mut ev = crate::ir::Evaluator::new(p.tape);
    ev.exact(&plan.signals);
    LowestTerm::list(&ev, n)
}

/// The plan file of `plan`, made for `m` (read from `spec`) with `seed` and `method`.
pub fn plan_file(
    spec: &str,
    seed: u64,
    m: &Mission,
    p: &Problem,
    method: &Method,
    plan: &Plan,
) -> PlanFile {
    let points = |a: usize, signal: Signal| -> Vec<[f64; 3]> {
        let c =
            [Axis::X, Axis::Y, Axis::Z].map(|ax| plan.signals.component(AgentId(a), signal, ax));
        (0..plan.signals.samples)
            .map(|k| [c[0][k], c[1][k], c[2][k]])
            .collect()
    };
    let agents = (0..p.agents())
        .map(|a| {
            let st = p.starts[a];
            Track {
                name: p.names[a].clone(),
                start: Some([st[0], st[1], st[2]]),
                waypoints: plan.waypoints[a].clone(),
                p: points(a, Signal::Pos),
                v: points(a, Signal::Vel),
                a: points(a, Signal::Acc),
            }
        })
        .collect();
    PlanFile {
        agents,
        alpha: Some(match method {
            Method::Fbdl { settings, .. } => Some(settings.alpha),
            Method::Centralized(_) => None,
        }),
        best_iteration: Some(plan.best_iter),
        complete: None,
        delta: Some(plan.delta),
        distributed: None,
        dt: m.planner.dt,
        history: plan
            .history
            .iter()
            .map(|h| Iterate {
                iter: h.iter,
                robustness: h.robustness,
                smooth_robustness: h.smooth_robustness,
                time_s: h.time_s,
            })
            .collect(),
        iterations: Some(plan.iterations),
        k: Some(method.k()),
        lowest: Some(lowest_terms(p, plan, LOWEST_TERMS)),
        phases: plan
            .phases
            .iter()
            .map(|ph| PhaseRecord {
                iterations: ph.iterations,
                robustness: ph.robustness,
                solver: ph.solver.to_string(),
                stop: ph.stop.name().to_string(),
                time_s: ph.time_s,
            })
            .collect(),
        polish: Some(plan.polished()),
        projections: match method {
            Method::Fbdl { .. } => Some(crate::traj::ProjectionCounts {
                active_set: plan.projections.active_set,
                clarabel: plan.projections.clarabel,
                fallbacks: plan.projections.fallbacks.clone(),
                inside: plan.projections.inside,
            }),
            Method::Centralized(_) => None,
        },
        qp_failures: plan.qp_failures.0.clone(),
        robustness: Some(plan.robustness),
        satisfied: Some(plan.satisfied()),
        seed: Some(seed),
        smooth_robustness: Some(plan.smooth_robustness),
        solver: Some(method.name().to_string()),
        spec: Some(spec.to_string()),
        stop: Some(plan.stop.name().to_string()),
        t_sat_s: Some(plan.t_sat),
        t_term_s: Some(plan.t_term),
        tau: Some(m.planner.tau),
    }
}
