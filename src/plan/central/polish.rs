//! The polish of an FBDL plan: the centralized solver started from it, run to a local
//! optimum; and [`Polish`], the rule of when.

use super::super::outcome::{HistoryEntry, Plan, Progress, satisfies};
use super::super::{PlanError, Problem};
use super::{SqpSettings, run_from};
use std::ops::ControlFlow;

/// When FBDL's plan is polished by the centralized solver.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Polish {
    /// Never: FBDL's plan as it is.
    Never,
    /// Only when FBDL (with its continuation and restarts) ends without satisfying the
    /// mission: a last attempt before giving up.
    Unsatisfied,
    /// Always.
    Always,
}

impl Polish {
    /// Whether a plan of exact robustness `r` is polished.
    pub fn wanted(self, r: f64) -> bool {
        match self {
            Polish::Never => false,
            Polish::Unsatisfied => !satisfies(r),
            Polish::Always => true,
        }
    }
}

/// A final polish: the centralized solver started from `first`'s plan (FBDL's), run to a local
/// optimum. The result counts both: iterations and history follow on from `first`'s, times
/// are from the start of `first`, and the plan is the better of the two by exact robustness.
/// `progress` sees the polish's iterations numbered on from `first`'s.
pub fn polish(
    p: &Problem,
    first: Plan,
    s: &SqpSettings,
    progress: &mut dyn FnMut(&Progress) -> ControlFlow<()>,
) -> Result<Plan, PlanError> {
    let y0 = p.flat(&first.waypoints);
    follow(p, first, s, &y0, progress)
}

/// The centralized solver started from `y0` after `first` (a plan of the same problem), the
/// two put together as [`polish`] says.
pub(crate) fn follow(
    p: &Problem,
    first: Plan,
    s: &SqpSettings,
    y0: &[f64],
    progress: &mut dyn FnMut(&Progress) -> ControlFlow<()>,
) -> Result<Plan, PlanError> {
    let (it0, t0) = (first.iterations, first.t_term);
    let mut on = |pr: &Progress| {
        progress(&Progress {
            iter: pr.iter + it0,
            best: pr.best.max(first.robustness),
            max_iter: pr.max_iter + it0,
            ..*pr
        })
    };
    let second = run_from(p, s, y0, &mut on)?;
    let mut history = first.history;
    history.extend(second.history.iter().skip(1).map(|h| HistoryEntry {
        iter: h.iter + it0,
        time_s: h.time_s + t0,
        ..*h
    }));
    let better = second.robustness > first.robustness;
    let (t_sat, sat_iter) = match (first.t_sat, second.t_sat) {
        (Some(t), _) => (Some(t), first.sat_iter),
        (None, Some(t)) => (Some(t + t0), second.sat_iter.map(|i| i + it0)),
        (None, None) => (None, None),
    };
    Ok(Plan {
        waypoints: if better {
            second.waypoints
        } else {
            first.waypoints
        },
        signals: if better {
            second.signals
        } else {
            first.signals
        },
        robustness: first.robustness.max(second.robustness),
        smooth_robustness: if better {
            second.smooth_robustness
        } else {
            first.smooth_robustness
        },
        delta: first.delta,
        iterations: it0 + second.iterations,
        best_iter: if better {
            second.best_iter + it0
        } else {
            first.best_iter
        },
        t_sat,
        sat_iter,
        t_term: t0 + second.t_term,
        stop: second.stop,
        phases: first.phases.into_iter().chain(second.phases).collect(),
        qp_failures: {
            let mut f = first.qp_failures;
            f.merge(&second.qp_failures);
            f
        },
        projections: {
            let mut p = first.projections;
            p.merge(&second.projections);
            p
        },
        qp_s: first.qp_s + second.qp_s,
        tape_s: first.tape_s + second.tape_s,
        history,
    })
}
