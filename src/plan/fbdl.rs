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
//! Three additions, all off with `k_steps = 0`, `restarts = 0`, `improve = 0` (the paper's
//! algorithm): while the mission is unsatisfied, continuation on `k` (the run goes on from
//! its best iterate with `k × 4`, up to `k_steps` times), then multi-start (Algorithm 1 again
//! from a random feasible point: every agent's projection of a uniform workspace point, up
//! to `restarts` times); once it is satisfied, up to `improve` more such restarts for a
//! larger margin. `budget` bounds the iterations of all of them together.
//!
//! Each agent is an [`Agent`] (its waypoints, its projections, its step); they publish their
//! waypoints through an [`Exchange`] (here [`Shared`], in memory). The agents of a group
//! step in parallel; each writes only its own waypoints, so the result is bit-for-bit the
//! same whatever the thread count. The bookkeeping is the [`Recorder`] the centralized
//! solver uses too.

use super::active_set::same_bits;
use super::agent::{Agent, Exchange, Shared};
use super::outcome::{Plan, Progress, Projections, QpFailures, StopReason, satisfies};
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

/// One agent of a group, as its step takes it: the agent and its gradient buffer, its run of
/// the signals buffer, and its flags whether it moved and how far.
type Step<'a> = (
    (&'a mut Agent, &'a mut Vec<f64>),
    (&'a mut [f64], (&'a mut bool, &'a mut f64)),
);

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

/// What Algorithm 1's driver ([`drive`]) asks of the agents it runs: all of them in this
/// process ([`InProcess`]), or one vehicle of a distributed plan ([`super::peer`]). Every
/// method does the same arithmetic on the agents it holds; a distributed fleet also exchanges
/// what its neighbours need, and fails with the [`Lost`] peer when one is gone.
pub(crate) trait Fleet {
    /// Iterate 0, the hover point: its exact and smooth robustness (and the gradient).
    fn initial(&mut self, k: f64) -> Result<(f64, f64), Lost>;
    /// A restart: agent `a` flies towards `targets[a]`; the new point's exact robustness.
    fn restart(&mut self, targets: &[[f64; 3]], k: f64) -> Result<f64, Lost>;
    /// A continuation phase: every agent back at the run's best point (see
    /// [`Fleet::keep_run_best`]), evaluated with the phase's `k`; its exact robustness.
    fn back_to_run_best(&mut self, k: f64) -> Result<f64, Lost>;
    /// The current point is the run's best.
    fn keep_run_best(&mut self);
    /// One iteration: `group` steps, the iterate is evaluated, the gradient computed for
    /// `next`; its exact and smooth robustness.
    fn iterate(
        &mut self,
        group: &[usize],
        next: &[usize],
        alpha: f64,
        gamma: f64,
        k: f64,
    ) -> Result<(f64, f64), Lost>;
    /// Copies the current point (the part this fleet holds) into `best`, laid out as
    /// [`super::Problem::hover`].
    fn write(&self, best: &mut [f64]);
    /// Whether to stop now, decided the same way for every agent: `local` is this process's
    /// view (time budget, interrupt); a distributed fleet takes its coordinator's.
    fn agree(&mut self, local: Option<StopReason>) -> Result<Option<StopReason>, Lost>;
    /// Seconds spent in the subproblems and in the tape so far.
    fn times(&self) -> (f64, f64);
    /// The failed and the solved projections of the agents it holds.
    fn take_counts(&mut self) -> (QpFailures, Projections);
}

/// A distributed plan lost a peer: who and why (a dead process, a timeout).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Lost(pub String);

/// How a run of [`drive`] ended.
pub(crate) struct Driven<'f> {
    pub rec: Recorder<'f>,
    pub stop: StopReason,
    /// The peer a distributed plan lost, if it lost one.
    pub lost: Option<Lost>,
}

/// Runs Algorithm 1 on `p`.
pub fn plan(
    p: &Problem,
    s: &Settings,
    sched: &Schedule,
    progress: &mut dyn FnMut(&Progress) -> ControlFlow<()>,
) -> Result<Plan, PlanError> {
    validate(p, s, sched)?;
    let mut fleet = InProcess::new(p, s)?;
    let Driven { mut rec, stop, .. } = drive(p, s, sched, &mut fleet, progress);
    let (failures, projections) = fleet.take_counts();
    rec.failures.merge(&failures);
    rec.projections.merge(&projections);
    (rec.qp_s, rec.tape_s) = fleet.times();
    Ok(rec.finish(p, &mut fleet.ev, s.k, "fbdl", stop))
}

/// The restart targets of `attempt`, one per agent in order (every process draws them all).
fn restart_targets(p: &Problem, seed: u64, attempt: usize) -> Vec<[f64; 3]> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(attempt as u64);
    (0..p.agents())
        .map(|a| restart_target(p, a, &mut rng))
        .collect()
}

/// The initial point of restart `attempt` with `seed` (laid out as [`Problem::hover`]): every
/// agent flying as fast as its limits allow towards its target, as FBDL's restarts do (the
/// centralized solver's multi-start uses the same points).
pub(crate) fn restart_point(p: &Problem, seed: u64, attempt: usize) -> Result<Vec<f64>, PlanError> {
    let targets = restart_targets(p, seed, attempt);
    let mut y = Vec::with_capacity(p.agents() * 3 * p.n1());
    for (a, &target) in targets.iter().enumerate() {
        let mut agent = Agent::new(p, a, super::qp::Projector::ActiveSet)?;
        agent.fly_towards(target);
        y.extend_from_slice(agent.waypoints());
    }
    Ok(y)
}

/// Algorithm 1 with its continuation and restarts over `fleet` (settings checked).
pub(crate) fn drive<'f>(
    p: &Problem,
    s: &Settings,
    sched: &Schedule,
    fleet: &mut dyn Fleet,
    progress: &'f mut dyn FnMut(&Progress) -> ControlFlow<()>,
) -> Driven<'f> {
    let mut rec = Recorder::start(s.max_iter, progress);
    rec.set_time_budget(super::run_budget(s.time_budget, s.finish));
    match drive_runs(p, s, sched, fleet, &mut rec) {
        Ok(stop) => Driven {
            rec,
            stop,
            lost: None,
        },
        Err(lost) => Driven {
            rec,
            stop: StopReason::PeerLost,
            lost: Some(lost),
        },
    }
}

fn drive_runs(
    p: &Problem,
    s: &Settings,
    sched: &Schedule,
    fleet: &mut dyn Fleet,
    rec: &mut Recorder,
) -> Result<StopReason, Lost> {
    // Anytime: with a time budget, runs go on (restarts without limit) until it is used up,
    // satisfied or not; without, an unsatisfied run is followed by continuation, then restarts.
    // Restarts: up to `restarts` while unsatisfied (a rescue), then up to `improve` once
    // satisfied (for a larger margin), counted separately; every restart draws the targets
    // of its attempt number.
    let anytime = s.time_budget.is_some();
    let (mut exact, smooth) = fleet.initial(s.k)?;
    rec.initial(&p.hover(), exact, smooth);
    let mut stop = StopReason::MaxIter;
    let (mut rescues, mut improvements) = (0, 0);

    'attempts: for attempt in 0.. {
        if let Some(why) = fleet.agree(rec.halted())? {
            stop = why;
            break;
        }
        // The run's smoothing: `k`, or `2 k` for every other restart once the mission is
        // satisfied (diverse restarts: the sharper smoothing's optimum is nearer the exact
        // one, and on some instances a worse one; docs/performance.md).
        let mut k_run = s.k;
        if attempt > 0 {
            let (used, limit) = if satisfies(rec.best_robustness()) {
                if improvements % 2 == 0 {
                    k_run = 2.0 * s.k;
                }
                (&mut improvements, s.improve)
            } else {
                (&mut rescues, s.restarts)
            };
            if *used >= limit && !anytime {
                break;
            }
            *used += 1;
            // Multi-start: a new feasible initial point, each agent flying as fast as its
            // limits allow towards a random point of the workspace.
            exact = fleet.restart(&restart_targets(p, s.seed, attempt), k_run)?;
        }
        let mut abest_r = exact;
        fleet.keep_run_best();
        for phase in 0..=s.k_steps.max(1) {
            let satisfied = satisfies(rec.best_robustness()) && !anytime;
            let run_is_best = abest_r >= rec.best_robustness();
            let Some(k) = phase_k(s, phase, k_run, satisfied, run_is_best) else {
                break;
            };
            if phase > 0 {
                exact = fleet.back_to_run_best(k)?;
            }
            let (mut reference, mut last_gain) = (exact, 0);
            for r in 1.. {
                let smooth;
                (exact, smooth) = fleet.iterate(
                    sched.group(r),
                    sched.group(r + 1),
                    s.alpha,
                    s.step.gamma(r),
                    k,
                )?;
                rec.iterate(exact, smooth, |best| fleet.write(best));
                if let Some(why) = fleet.agree(rec.halted())? {
                    stop = why;
                    break 'attempts;
                }
                if exact > abest_r {
                    abest_r = exact;
                    fleet.keep_run_best();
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
    Ok(stop)
}

/// The smoothing of phase `phase` of a run smoothed with `k_run`, or `None` when the run
/// ends before it. Continuation on k: an unsatisfied run goes on from its best iterate with
/// a sharper smoothing (`k × 4` per phase, up to `k_steps`), the smooth optimum nearer the
/// exact one. Refinement: once satisfied (`satisfied`, never in anytime mode), a run whose
/// best is the best so far goes on from it once with `2 k` when improving.
fn phase_k(
    s: &Settings,
    phase: usize,
    k_run: f64,
    satisfied: bool,
    run_is_best: bool,
) -> Option<f64> {
    match phase {
        0 => Some(k_run),
        1 if satisfied => (s.improve > 0 && run_is_best).then_some(2.0 * k_run),
        _ if satisfied || phase > s.k_steps => None,
        _ => Some(k_run * 4f64.powi(phase as i32)),
    }
}

/// Runs `f` in `pool` (so that what it parallelises uses that pool's threads), the pool's
/// other threads kept awake meanwhile ([`awake`]), or here with one thread (no hand-over).
/// (The run itself stays on the caller's thread, and so do the progress callbacks: a
/// callback may need to be there, as Python's signal checks do, and it stops the run at the
/// iterate it is told of.)
fn on<R: Send>(pool: &rayon::ThreadPool, threads: usize, f: impl FnOnce() -> R + Send) -> R {
    if threads == 1 {
        f()
    } else {
        pool.install(|| awake(threads - 1, f))
    }
}

/// Runs `f` on this thread of a pool while `others` of its threads wait for work without
/// sleeping: each spins, taking any job `f` leaves for it ([`rayon::yield_now`]), until `f`
/// returns (or unwinds). An iteration alternates short serial parts (tens of microseconds)
/// with parallel ones, and a pool thread idle that long falls asleep: waking it cost about
/// 35 µs on the 2-core VM of docs/performance.md, as much as the parallel part it was woken
/// for. (No deadlock: the spinners are the oldest jobs on this thread's queue, so any thread
/// that takes a job of `f` has taken one of them first, and none of `f`'s jobs waits for a
/// spinner.)
fn awake<R: Send>(others: usize, f: impl FnOnce() -> R + Send) -> R {
    if others == 0 {
        return f();
    }
    use std::sync::atomic::{AtomicBool, Ordering};
    struct Done<'a>(&'a AtomicBool);
    impl Drop for Done<'_> {
        fn drop(&mut self) {
            self.0.store(true, Ordering::Release);
        }
    }
    let done = AtomicBool::new(false);
    rayon::scope(|s| {
        for _ in 0..others {
            s.spawn(|_| {
                while !done.load(Ordering::Acquire) {
                    if rayon::yield_now() != Some(rayon::Yield::Executed) {
                        // (the core to any other runnable thread: more threads than cores
                        // must not starve the one running `f`)
                        std::thread::yield_now();
                    }
                }
            });
        }
        let _done = Done(&done);
        f()
    })
}

/// Every agent in this process, sharing one flat copy of the waypoints ([`Shared`]) and one
/// incremental evaluator of the whole tape.
pub(crate) struct InProcess<'p, 't> {
    p: &'p Problem<'t>,
    threads: usize,
    pool: rayon::ThreadPool,
    fleet: Vec<Agent>,
    ex: Shared,
    grads: Vec<Vec<f64>>,
    pub ev: Evaluator<'t>,
    sig: Signals,
    /// The signals the tape reads ([`Problem::loaded_signals`]): the only ones of `sig` an
    /// iteration updates.
    loaded: [bool; 3],
    grad: Signals,
    want: Vec<bool>,
    in_group: Vec<bool>,
    /// Of an iteration: the agents of its group whose waypoints changed (a step can leave
    /// them as they were, e.g. with a zero gradient: then neither their signals nor what
    /// reads them is recomputed).
    moved: Vec<bool>,
    /// Scratch: how far each agent's signals moved in this iteration (0 if not).
    drift: Vec<f64>,
    /// The run's best point.
    abest: Vec<f64>,
    qp_s: f64,
    tape_s: f64,
}

impl<'p, 't> InProcess<'p, 't> {
    fn new(p: &'p Problem<'t>, s: &Settings) -> Result<Self, PlanError> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(s.threads)
            .build()
            .map_err(|e| PlanError::Setting(format!("cannot start threads: {e}")))?;
        // (`threads` 0 is every core: the evaluation then uses two threads too, when there are)
        let threads = pool.current_num_threads();
        let agents = p.agents();
        let n1 = p.n1();
        let hover = p.hover();
        let mut fleet: Vec<Agent> = (0..agents)
            .map(|a| Agent::new(p, a, s.projector))
            .collect::<Result<_, _>>()?;
        Agent::share_matrices(&mut fleet);
        // Incremental: an iteration recomputes only what reads the group that moved, the
        // adjoint only what reads the next group, and neither for the terms whose weight in
        // the smooth minimum is exactly 0 (all bit-identical to whole passes).
        Ok(InProcess {
            p,
            threads,
            pool,
            fleet,
            ex: Shared::new(hover.clone(), 3 * n1),
            grads: vec![vec![0.0; 3 * n1]; agents],
            ev: {
                let mut ev = Evaluator::incremental(p.tape);
                ev.set_parallel(threads > 1);
                // An iteration reads the gradients of the next group only.
                ev.leave_unwanted(true);
                ev
            },
            sig: p.signals(&hover),
            loaded: p.loaded_signals(),
            grad: Signals::zeros(agents, p.map.samples),
            want: vec![false; agents],
            in_group: vec![false; agents],
            moved: vec![false; agents],
            drift: vec![0.0; agents],
            abest: hover,
            qp_s: 0.0,
            tape_s: 0.0,
        })
    }

    /// The gradient for everyone and the exact robustness of the current signals (the
    /// planner's pass, skipping and culling as an iteration does: the same values as whole
    /// passes; at a D = 256 swarm's first point 21 ms instead of the whole passes' 343).
    fn evaluate_all(&mut self, k: f64) -> (f64, f64) {
        let tt = Instant::now();
        self.want.iter_mut().for_each(|x| *x = true);
        let (ev, sig, grad, want) = (&mut self.ev, &self.sig, &mut self.grad, &self.want);
        let (exact, smooth) = on(&self.pool, self.threads, || {
            ev.exact_and_gradient(sig, k, grad, want)
        });
        self.tape_s += tt.elapsed().as_secs_f64();
        (exact, smooth)
    }
}

impl Fleet for InProcess<'_, '_> {
    fn initial(&mut self, k: f64) -> Result<(f64, f64), Lost> {
        Ok(self.evaluate_all(k))
    }

    fn restart(&mut self, targets: &[[f64; 3]], k: f64) -> Result<f64, Lost> {
        let tq = Instant::now();
        for (a, agent) in self.fleet.iter_mut().enumerate() {
            agent.fly_towards(targets[a]);
            self.ex.publish(a, agent.waypoints());
        }
        self.qp_s += tq.elapsed().as_secs_f64();
        let tt = Instant::now();
        for a in 0..self.fleet.len() {
            self.p.fill_signals(a, self.ex.waypoints(a), &mut self.sig);
        }
        self.tape_s += tt.elapsed().as_secs_f64();
        Ok(self.evaluate_all(k).0)
    }

    fn back_to_run_best(&mut self, k: f64) -> Result<f64, Lost> {
        let per = 3 * self.p.n1();
        for (a, agent) in self.fleet.iter_mut().enumerate() {
            agent.set_waypoints(&self.abest[a * per..(a + 1) * per]);
            self.ex.publish(a, agent.waypoints());
            self.p.fill_signals(a, self.ex.waypoints(a), &mut self.sig);
        }
        Ok(self.evaluate_all(k).0)
    }

    fn keep_run_best(&mut self) {
        gather(&self.ex, self.fleet.len(), &mut self.abest);
    }

    fn iterate(
        &mut self,
        group: &[usize],
        next: &[usize],
        alpha: f64,
        gamma: f64,
        k: f64,
    ) -> Result<(f64, f64), Lost> {
        let p = self.p;
        self.in_group.iter_mut().for_each(|x| *x = false);
        self.moved.iter_mut().for_each(|x| *x = false);
        for &a in group {
            self.in_group[a] = true;
        }
        // The gradient is used next by the next group only.
        self.want.iter_mut().for_each(|x| *x = false);
        for &a in next {
            self.want[a] = true;
        }
        let threads = self.threads;
        let InProcess {
            pool,
            fleet,
            grads,
            ex,
            sig,
            loaded,
            grad,
            want,
            in_group,
            moved,
            drift,
            ev,
            ..
        } = self;
        let (in_group, want, loaded) = (&in_group[..], &want[..], *loaded);
        let serial = threads == 1 || group.len() == 1;
        // The whole iteration in the pool (one hand-over from this thread per iteration,
        // not one per parallel phase), or here with one thread.
        let (r, qp_s, tape_s) = on(pool, threads, || {
            let tq = Instant::now();
            // Each agent of the group steps, then (on the same thread, while its waypoints
            // are in cache) compares them with those it last published, bit for bit (the same
            // waypoints give the same signals), bounds how far its signals move (for the
            // evaluator's drift bounds) and refills its own run of the signals buffer (only
            // the signals the tape reads; the buffer is the evaluator's alone). The group's
            // members are listed first, so that two threads share out the group and not the
            // fleet (a group is often one contiguous half of it).
            let (g, old) = (&*grad, &*ex);
            let per = sig.data.len() / sig.agents.max(1);
            let runs = (sig.data.chunks_mut(per.max(1)))
                .chain(std::iter::repeat_with(<&mut [f64]>::default));
            drift.iter_mut().for_each(|d| *d = 0.0);
            let mine = (fleet.iter_mut().zip(grads.iter_mut()))
                .zip(runs.zip(moved.iter_mut().zip(drift.iter_mut())))
                .filter(|((agent, _), _)| in_group[agent.index()]);
            let step = |((agent, gs), (run, (moved, drift))): Step| {
                let a = agent.index();
                p.pull_gradient_only(a, g, gs, loaded);
                agent.step(gs, alpha, gamma);
                let (y, before) = (agent.waypoints(), old.waypoints(a));
                *moved = !same_bits(y, before);
                if *moved {
                    *drift = p.signal_drift(y, before, loaded);
                    p.fill_agent_only(y, run, loaded);
                }
            };
            if serial {
                // (no hand-over to the other thread: one agent's step is tens of
                // microseconds)
                mine.for_each(step);
            } else {
                mine.collect::<Vec<_>>().into_par_iter().for_each(step);
            }
            for &a in group {
                if moved[a] {
                    ex.publish(a, fleet[a].waypoints());
                }
            }
            let moved = &moved[..];
            let qp_s = tq.elapsed().as_secs_f64();
            let tt = Instant::now();
            // Only the signals of the group's agents that moved changed since the last
            // iteration's passes, each by at most its drift.
            let r = ev.exact_and_gradient_drifted(sig, k, grad, want, moved, drift);
            (r, qp_s, tt.elapsed().as_secs_f64())
        });
        self.qp_s += qp_s;
        self.tape_s += tape_s;
        Ok(r)
    }

    fn write(&self, best: &mut [f64]) {
        gather(&self.ex, self.fleet.len(), best);
    }

    fn agree(&mut self, local: Option<StopReason>) -> Result<Option<StopReason>, Lost> {
        Ok(local)
    }

    fn times(&self) -> (f64, f64) {
        (self.qp_s, self.tape_s)
    }

    fn take_counts(&mut self) -> (QpFailures, Projections) {
        let (mut f, mut pr) = (QpFailures::default(), Projections::default());
        for agent in &mut self.fleet {
            f.merge(&agent.take_failures());
            pr.merge(&agent.take_projections());
        }
        (f, pr)
    }
}

#[cfg(test)]
mod tests {
    use super::{Fleet, InProcess, awake};
    use crate::plan::{Problem, Settings};

    #[test]
    fn the_default_threads_are_every_core_and_the_evaluation_uses_two() {
        // `threads` 0 (the CLI's default): the pool has every core, and with two or more the
        // evaluation runs its passes on two threads.
        let study = &crate::bench::suite("scale:16").unwrap()[0];
        let inst = crate::bench::instance(study, 1).unwrap();
        let p = Problem::new(&inst.mission, &inst.tape, inst.starts.clone()).unwrap();
        for (asked, want) in [(0, rayon::current_num_threads()), (1, 1), (2, 2)] {
            let s = Settings {
                threads: asked,
                ..Settings::default()
            };
            let mut fleet = InProcess::new(&p, &s).unwrap();
            assert_eq!(fleet.threads, want);
            fleet.initial(s.k).unwrap();
            let (adjoints, _, _) = fleet.ev.parallel_passes();
            assert_eq!(adjoints > 0, want > 1, "threads {asked}");
        }
    }

    #[test]
    fn awake_returns_what_its_work_returns_and_lets_the_others_take_its_jobs() {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(3)
            .build()
            .unwrap();
        for others in 0..3 {
            let sums = pool.install(|| {
                awake(others, || {
                    // (parallel work inside: the spinners take its jobs or leave them)
                    let (a, b) = rayon::join(|| (1..=100u64).sum::<u64>(), || 7u64);
                    (a, b, rayon::current_num_threads())
                })
            });
            assert_eq!(sums, (5050, 7, 3));
        }
    }

    #[test]
    fn awake_lets_its_spinners_go_when_its_work_panics() {
        // Without the guard that flags the work done while it unwinds, the spinners would wait
        // for it for ever and this test would hang.
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        let r = pool.install(|| {
            std::panic::catch_unwind(|| awake(1, || -> u32 { panic!("the work fails") }))
        });
        assert!(r.is_err());
    }
}
