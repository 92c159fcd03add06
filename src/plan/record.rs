//! The bookkeeping both solvers share: the history of iterates, the time and iteration of the
//! first satisfying iterate (`T_sat`), the best iterate by exact robustness, and the progress
//! callback. A solver reports each iterate once ([`Recorder::iterate`]) and ends with
//! [`Recorder::finish`].

use super::Problem;
use super::outcome::{
    HistoryEntry, Phase, Plan, Progress, Projections, QpFailures, StopReason, satisfies,
};
use crate::ir::Evaluator;
use std::ops::ControlFlow;
use std::time::Instant;

/// The record of one phase of a solve.
pub(crate) struct Recorder<'f> {
    t0: Instant,
    max_iter: usize,
    progress: &'f mut dyn FnMut(&Progress) -> ControlFlow<()>,
    /// The callback asked to stop.
    interrupted: bool,
    /// Seconds this phase may take.
    time_budget: Option<f64>,
    history: Vec<HistoryEntry>,
    /// The best iterate, laid out as [`Problem::hover`].
    best: Vec<f64>,
    best_r: f64,
    best_iter: usize,
    t_sat: Option<f64>,
    sat_iter: Option<usize>,
    iterations: usize,
    /// Time in the subproblems, s.
    pub qp_s: f64,
    /// Time in the tape, s.
    pub tape_s: f64,
    /// Failed subproblems.
    pub failures: QpFailures,
    /// How the projections were solved.
    pub projections: Projections,
}

impl<'f> Recorder<'f> {
    /// Starts the clock. Call [`Recorder::initial`] with the initial point next.
    pub fn start(
        max_iter: usize,
        progress: &'f mut dyn FnMut(&Progress) -> ControlFlow<()>,
    ) -> Self {
        Recorder {
            t0: Instant::now(),
            max_iter,
            progress,
            interrupted: false,
            time_budget: None,
            history: Vec::new(),
            best: Vec::new(),
            best_r: f64::NEG_INFINITY,
            best_iter: 0,
            t_sat: None,
            sat_iter: None,
            iterations: 0,
            qp_s: 0.0,
            tape_s: 0.0,
            failures: QpFailures::default(),
            projections: Projections::default(),
        }
    }

    /// Gives the phase a time budget, s ([`Recorder::halted`]).
    pub fn set_time_budget(&mut self, b: Option<f64>) {
        self.time_budget = b;
    }

    /// Why the solver must stop now, if it must: the progress callback asked to
    /// ([`StopReason::Interrupted`]) or the time budget is used up
    /// ([`StopReason::TimeBudget`]).
    pub fn halted(&self) -> Option<StopReason> {
        if self.interrupted {
            Some(StopReason::Interrupted)
        } else if self.time_budget.is_some_and(|b| self.elapsed() >= b) {
            Some(StopReason::TimeBudget)
        } else {
            None
        }
    }

    /// Seconds since [`Recorder::start`].
    pub fn elapsed(&self) -> f64 {
        self.t0.elapsed().as_secs_f64()
    }

    /// The initial point `y0` (iteration 0) and its robustness.
    pub fn initial(&mut self, y0: &[f64], exact: f64, smooth: f64) {
        let now = self.elapsed();
        self.history.push(HistoryEntry {
            iter: 0,
            robustness: exact,
            smooth_robustness: smooth,
            time_s: now,
        });
        self.best = y0.to_vec();
        self.best_r = exact;
        if satisfies(exact) {
            self.t_sat = Some(now);
            self.sat_iter = Some(0);
        }
        self.report(exact, smooth);
    }

    /// One more iterate, of robustness `exact` and `smooth`; `write` copies it (laid out as
    /// [`Problem::hover`]) when it is the best so far.
    pub fn iterate(&mut self, exact: f64, smooth: f64, write: impl FnOnce(&mut [f64])) {
        let now = self.elapsed();
        self.iterations += 1;
        self.history.push(HistoryEntry {
            iter: self.iterations,
            robustness: exact,
            smooth_robustness: smooth,
            time_s: now,
        });
        if satisfies(exact) && self.t_sat.is_none() {
            self.t_sat = Some(now);
            self.sat_iter = Some(self.iterations);
        }
        if exact > self.best_r {
            self.best_r = exact;
            self.best_iter = self.iterations;
            write(&mut self.best);
        }
        self.report(exact, smooth);
    }

    fn report(&mut self, exact: f64, smooth: f64) {
        let flow = (self.progress)(&Progress {
            iter: self.iterations,
            robustness: exact,
            smooth_robustness: smooth,
            best: self.best_r,
            max_iter: self.max_iter,
        });
        self.interrupted |= flow.is_break();
    }

    /// Iterations so far.
    pub fn iterations(&self) -> usize {
        self.iterations
    }

    /// The best exact robustness so far.
    pub fn best_robustness(&self) -> f64 {
        self.best_r
    }

    /// The plan: the best iterate, evaluated once more (exactly, and smoothly with `k`).
    pub fn finish(
        self,
        p: &Problem,
        ev: &mut Evaluator,
        k: f64,
        solver: &'static str,
        stop: StopReason,
    ) -> Plan {
        let (record, best) = self.into_record();
        record.into_plan(p, &best, ev, k, solver, stop)
    }

    /// What it recorded, and the best iterate.
    pub fn into_record(self) -> (Record, Vec<f64>) {
        (
            Record {
                t_term: self.elapsed(),
                history: self.history,
                best_r: self.best_r,
                best_iter: self.best_iter,
                t_sat: self.t_sat,
                sat_iter: self.sat_iter,
                iterations: self.iterations,
                qp_s: self.qp_s,
                tape_s: self.tape_s,
                failures: self.failures,
                projections: self.projections,
            },
            self.best,
        )
    }
}

/// What a [`Recorder`] recorded, its best iterate aside (a distributed plan's agents each
/// hold their own part of it).
#[derive(Clone, Debug, PartialEq)]
pub struct Record {
    /// Every iterate's robustness.
    pub history: Vec<HistoryEntry>,
    /// The best exact robustness.
    pub best_r: f64,
    /// Its iteration.
    pub best_iter: usize,
    /// Time and iteration of the first satisfying iterate.
    pub t_sat: Option<f64>,
    /// See `t_sat`.
    pub sat_iter: Option<usize>,
    /// Iterations.
    pub iterations: usize,
    /// Wall-clock time, s.
    pub t_term: f64,
    /// Time in the subproblems, s.
    pub qp_s: f64,
    /// Time in the tape, s.
    pub tape_s: f64,
    /// Failed subproblems.
    pub failures: QpFailures,
    /// How the projections were solved.
    pub projections: Projections,
}

impl Record {
    /// The plan of the best iterate `best` (laid out as [`Problem::hover`]), evaluated once
    /// more (exactly, and smoothly with `k`).
    pub fn into_plan(
        self,
        p: &Problem,
        best: &[f64],
        ev: &mut Evaluator,
        k: f64,
        solver: &'static str,
        stop: StopReason,
    ) -> Plan {
        let t_term = self.t_term;
        let signals = p.signals(best);
        let robustness = ev.exact(&signals);
        let smooth_robustness = ev.smooth(&signals, k);
        Plan {
            waypoints: p.waypoints_of(best),
            signals,
            robustness,
            smooth_robustness,
            delta: p.tape.delta(k),
            iterations: self.iterations,
            best_iter: self.best_iter,
            t_sat: self.t_sat,
            sat_iter: self.sat_iter,
            t_term,
            stop,
            phases: vec![Phase {
                solver,
                iterations: self.iterations,
                stop,
                robustness,
                time_s: t_term,
            }],
            qp_failures: self.failures,
            projections: self.projections,
            qp_s: self.qp_s,
            tape_s: self.tape_s,
            history: self.history,
        }
    }
}
