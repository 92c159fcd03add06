//! The finishing phase: the *exact* robustness of a plan raised directly, by a trust-region
//! ascent on the minimum of its near-critical pieces (issue 13, part 1).
//!
//! Both solvers maximise the smooth robustness, whose optimum is not the exact one (at
//! k = 50 the gap δ is about 0.13 m for two agents). Near a plan `y₀` the exact robustness is
//! a minimum of affine pieces ([`crate::ir::model`]): the atoms below its min-like operations
//! whose value is within `level` of the lowest, each max-like operation by the operand that
//! attains it. A step of the phase, for a set `S` of agents (one agent for FBDL, every agent
//! for the centralized solver), solves the epigraph problem
//!
//! ```text
//!   max  t − ½ μ ‖y_S − y₀_S‖²
//!   s.t. t ≤ ρ_i + g_iᵀ (y_S − y₀_S)    for every piece i of a term that reads S
//!        y_S ∈ Y_S                       (each agent's polytope, workspace at every sample)
//!        |y_S − y₀_S| ≤ Δ                 (a trust region, per waypoint coordinate, m)
//! ```
//!
//! (one clarabel QP; the pieces' gradients are mapped from samples to waypoints by the
//! spline maps), pulls the answer back onto the polytopes exactly ([`super::qp::Rows`]), and
//! evaluates it exactly. A step may put samples on the workspace's faces, and the trajectory
//! can then leave it between samples; a set whose step does (checked every millisecond) steps
//! from then on with the workspace rows tightened by `A dt² / 8`, which keeps every instant
//! inside ([`block`]). The step is kept when the lowest exact value of the terms that read
//! `S` grew; then `Δ` doubles (up to [`MAX_DELTA`]), else it halves and the step is tried
//! again (up to [`TRIES`] times). Terms that do not read `S` keep their values, so a kept
//! step never lowers the mission's robustness: the phase is monotone. Each agent's step uses
//! only the terms it reads and its neighbours' trajectories, the same information as its
//! FBDL step. A sweep steps every set once, in order; the phase ends after a sweep that kept
//! no step, when every trust region is below [`MIN_DELTA`], after `sweeps` sweeps, or at
//! the time budget.
//!
//! With two threads, a set's first epigraph problem is solved beside the next set's, from the
//! same plan ([`Ahead`]); the next set takes that answer when its own first problem turns out
//! the same, bit for bit (the same pieces, trust region, rows and waypoints: the step before
//! did not change what it sees), and solves its own otherwise; and the evaluations run on
//! both threads ([`Evaluator::set_parallel`]). The phase's result is the same whatever the
//! threads.

use super::outcome::{HistoryEntry, Phase, Plan, Progress, StopReason, satisfies};
use super::qp::{QpKind, Rows, clarabel_settings, lifted, solved};
use super::{PlanError, Problem};
use crate::ir::model::{Piece, pieces};
use crate::ir::{Evaluator, Signals, SlotId};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSolver, IPSolver, NonnegativeConeT, SupportedConeT, ZeroConeT};
use std::ops::ControlFlow;
use std::time::Instant;

/// Initial trust region, m per waypoint coordinate.
pub const START_DELTA: f64 = 0.05;
/// Largest trust region, m.
pub const MAX_DELTA: f64 = 0.2;
/// A set whose trust region is below this is not stepped again, m.
pub const MIN_DELTA: f64 = 1e-5;
/// Tries per set and sweep (the trust region halves after each rejected one).
pub const TRIES: usize = 3;
/// Pieces kept per step at most.
pub const MAX_PIECES: usize = 4000;
/// Sets whose lowest term is more than this above the mission's robustness are not
/// stepped (m).
pub const FOCUS: f64 = 0.01;
/// The phase ends after a sweep that raised the robustness by less than this (m).
pub const GAIN: f64 = 5e-4;
/// The proximal weight `μ` that makes the step unique (1/m²).
const MU: f64 = 1e-4;
/// Pieces within `LEVEL × Δ` of the lowest are modelled: a piece moves by at most about
/// `Σ_j |g_j| Δ`, and the spline rows' weights sum to 1 per axis.
const LEVEL: f64 = 2.0;

/// What a finishing phase did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Finished {
    /// Sweeps over the sets.
    pub sweeps: usize,
    /// Epigraph problems solved.
    pub steps: usize,
    /// Steps kept.
    pub kept: usize,
    /// Epigraph problems clarabel did not solve (the step was then not taken).
    pub failures: usize,
    /// Sets that went over to the tightened workspace rows (a step of theirs left the
    /// workspace between samples).
    pub tightened: usize,
    /// The exact and the smooth robustness (at the `k` given) after each sweep.
    pub history: Vec<(f64, f64)>,
    /// Steps that took the answer solved ahead beside the set before theirs (two threads).
    pub ahead: usize,
    /// Whether `on_sweep` stopped the phase.
    pub stopped: bool,
}

/// Rows of a block: `(row, column, value)` entries and the right-hand sides.
struct Part {
    entries: Vec<(usize, usize, f64)>,
    b: Vec<f64>,
}

/// One (agent, axis) polytope in clarabel's lifted form, over `[p¹..p^N, v¹..v^N]`.
struct Block {
    eq: Part,
    ineq: Part,
}

/// Agent `a`'s polytope on axis `l`; with `tight`, its workspace rows tightened by `A dt² / 8`
/// (`A` the largest acceleration allowed): a trajectory whose acceleration stays within `A`
/// lies within that of the straight line between two samples, so samples that far inside keep
/// every instant between them inside too (a step of this phase tends to put samples on the
/// workspace's faces; the flight stack follows the trajectory between them). A side the start
/// itself is nearer to than that keeps the plain row. A set's steps use the plain rows until
/// one of them leaves the workspace between samples ([`between_samples_inside`]), the
/// tightened ones from then on.
fn block(p: &Problem, a: usize, l: usize, tight: bool) -> Block {
    let mut lim = p.limits[a][l];
    let start = p.starts[a][l];
    if tight {
        lim.workspace = tightened(p, a, l, p.map.dt);
    }
    let (_, amat, cones, b) = lifted(&p.map, start, &lim, true);
    let eq_rows = cones
        .iter()
        .map(|c| match c {
            SupportedConeT::ZeroConeT(k) => *k,
            _ => 0,
        })
        .next()
        .unwrap_or(0);
    let part = |b: &[f64]| Part {
        entries: Vec::new(),
        b: b.to_vec(),
    };
    let mut out = Block {
        eq: part(&b[..eq_rows]),
        ineq: part(&b[eq_rows..]),
    };
    for c in 0..amat.n {
        for k in amat.colptr[c]..amat.colptr[c + 1] {
            let r = amat.rowval[k];
            if r < eq_rows {
                out.eq.entries.push((r, c, amat.nzval[k]));
            } else {
                out.ineq.entries.push((r - eq_rows, c, amat.nzval[k]));
            }
        }
    }
    out
}

/// Agent `a`'s workspace on axis `l` moved inwards by `A h² / 8` (see [`block`]), a side
/// nearer to the start than that kept where the start is.
fn tightened(p: &Problem, a: usize, l: usize, h: f64) -> Option<(f64, f64)> {
    let lim = &p.limits[a][l];
    let start = p.starts[a][l];
    lim.workspace.map(|(lo, hi)| {
        let m = lim.acc.0.abs().max(lim.acc.1.abs()) * h * h / 8.0;
        ((lo + m).min(start), (hi - m).max(start))
    })
}

/// Time between the checks of [`between_samples_inside`], s.
const FINE: f64 = 1e-3;

/// Whether agent `a`'s trajectory on axis `l` (its waypoints `w`, the start first) stays in
/// the workspace between the samples: every millisecond (or finer) it is inside (to 1e-9 m,
/// as the tests and the export check), so at every instant within `A h² / 8` of it (0.125 µm
/// for `A` = 1 m/s², `h` = 1 ms).
fn between_samples_inside(p: &Problem, a: usize, l: usize, w: &[f64]) -> bool {
    let Some((lo, hi)) = p.limits[a][l].workspace else {
        return true;
    };
    let per = (p.map.tau / FINE).ceil().max(1.0) as usize;
    let mut inside = true;
    p.map.sample_fine(w, per, |_, x, _, _| {
        inside &= x >= lo - 1e-9 && x <= hi + 1e-9
    });
    inside
}

/// Raises the exact robustness of the plan `y` (every agent's waypoints, laid out as
/// [`Problem::hover`]) in place by at most `sweeps` sweeps over `sets` (see the module doc),
/// stopping at `deadline`. `y` must be feasible; it stays feasible. After each sweep
/// `on_sweep` gets its exact and smooth robustness, and stops the phase by returning
/// `ControlFlow::Break` (then [`Finished::stopped`] is set).
#[allow(clippy::too_many_arguments)]
pub fn finish(
    p: &Problem,
    y: &mut [f64],
    sets: &[Vec<usize>],
    sweeps: usize,
    k: f64,
    threads: usize,
    deadline: Option<Instant>,
    on_sweep: &mut dyn FnMut(f64, f64) -> ControlFlow<()>,
) -> Result<Finished, PlanError> {
    let mut out = Finished::default();
    if sweeps == 0 || sets.is_empty() {
        return Ok(out);
    }
    // (two threads at most: one solves ahead; none when they cannot be started, with the
    // same result)
    let pool = (threads != 1 && sets.len() > 1)
        .then(|| rayon::ThreadPoolBuilder::new().num_threads(2).build().ok())
        .flatten()
        .filter(|_| {
            threads >= 2 || std::thread::available_parallelism().is_ok_and(|n| n.get() > 1)
        });
    let mut ahead: Option<Ahead> = None;
    let agents = p.agents();
    let n1 = p.n1();
    let n = n1 - 1;
    let samples = p.map.samples;
    let blocks: [Vec<[Block; 3]>; 2] = [false, true].map(|tight| {
        (0..agents)
            .map(|a| [0, 1, 2].map(|l| block(p, a, l, tight)))
            .collect()
    });
    // Whether each set steps with the tightened rows (see [`block`]).
    let mut tight = vec![false; sets.len()];
    let mut rows: Vec<[Rows; 3]> = (0..agents)
        .map(|a| {
            let r = |l: usize| Rows::new(&p.map, p.starts[a][l], &p.limits[a][l]);
            Ok([r(0)?, r(1)?, r(2)?])
        })
        .collect::<Result<_, String>>()
        .map_err(|why| PlanError::Setting(format!("the finishing phase's polytope: {why}")))?;
    Rows::share_all(rows.iter_mut().flatten());
    let coupling = p.tape.coupling();
    let terms: Vec<(SlotId, Vec<usize>)> = coupling
        .terms
        .iter()
        .map(|(s, ag)| (*s, ag.iter().map(|a| a.0).collect()))
        .collect();
    let mut sig = p.signals(y);
    // Incremental: a step recomputes the terms of the agents it moved (and of the last kept
    // step's, in the other evaluator), the same values as whole passes; storing the loads,
    // which the pieces read; on the two threads when there are (the same values).
    let incremental = || {
        let mut ev = Evaluator::incremental(p.tape);
        ev.store_loads();
        ev.set_parallel(pool.is_some());
        ev
    };
    let exact = |ev: &mut Evaluator, sig: &Signals| match &pool {
        Some(pool) => pool.install(|| ev.exact(sig)),
        None => ev.exact(sig),
    };
    let mut ev = incremental();
    let mut rho = exact(&mut ev, &sig);
    let mut cand_ev = incremental();
    let mut cand_sig = sig.clone();
    let mut cand_y = y.to_vec();
    let mut delta = vec![START_DELTA; sets.len()];
    let mut model: Vec<Piece> = Vec::new();
    // The terms each set reads.
    let mine_of: Vec<Vec<SlotId>> = sets
        .iter()
        .map(|set| {
            terms
                .iter()
                .filter(|(_, ag)| ag.iter().any(|a| set.contains(a)))
                .map(|(s, _)| *s)
                .collect()
        })
        .collect();
    for _ in 0..sweeps {
        if deadline.is_some_and(|d| Instant::now() >= d) || delta.iter().all(|&d| d < MIN_DELTA) {
            break;
        }
        // At its cap: the lowest value is a constant (a term decided at sample 0 by the
        // starts, say), which no step can raise.
        model.clear();
        pieces(&ev, p.tape.root(), 0, rho, samples, MAX_PIECES, &mut model);
        if model.iter().any(|pc| pc.value <= rho && pc.grad.is_empty()) {
            break;
        }
        out.sweeps += 1;
        let rho_start = rho;
        for (si, (set, mine)) in sets.iter().zip(&mine_of).enumerate() {
            if mine.is_empty() {
                continue;
            }
            // (solved ahead for this set from the plan before the last set's steps)
            let mut ahead_mine = ahead.take().filter(|a| a.set == si);
            // Only the sets near the lowest term: the others cannot raise it.
            if lowest(&ev, mine) > rho + FOCUS {
                continue;
            }
            let mut tries = 0;
            while tries < TRIES {
                if delta[si] < MIN_DELTA || deadline.is_some_and(|d| Instant::now() >= d) {
                    break;
                }
                let m = lowest(&ev, mine);
                if !m.is_finite() {
                    break;
                }
                model.clear();
                model_of(&ev, mine, m + LEVEL * delta[si], samples, &mut model);
                out.steps += 1;
                let rows_of = &blocks[usize::from(tight[si])];
                // (this problem's inputs only when an answer was solved ahead to compare with)
                let now = || Ahead::inputs(si, set, y, n1, m, delta[si], tight[si]);
                let x = match ahead_mine.take() {
                    Some(a) if a.same(&now(), &model) => {
                        out.ahead += 1;
                        a.x
                    }
                    _ => match (&pool, next_set(&mine_of, si, &delta)) {
                        // This set's problem and the next one's side by side, the next from
                        // this plan.
                        (Some(pool), Some(sj)) => {
                            let mj = lowest(&ev, &mine_of[sj]);
                            let mut mdl = Vec::new();
                            if mj.is_finite() {
                                let level = mj + LEVEL * delta[sj];
                                model_of(&ev, &mine_of[sj], level, samples, &mut mdl);
                            }
                            let rows_j = &blocks[usize::from(tight[sj])];
                            let (dj, yy, mm) = (delta[sj], &*y, &model);
                            let (x, xj) = pool.install(|| {
                                rayon::join(
                                    || epigraph(p, rows_of, set, yy, mm, delta[si]),
                                    || {
                                        mj.is_finite()
                                            .then(|| epigraph(p, rows_j, &sets[sj], yy, &mdl, dj))
                                            .flatten()
                                    },
                                )
                            });
                            if mj.is_finite() {
                                ahead = Some(Ahead {
                                    set: sj,
                                    inputs: Ahead::inputs(sj, &sets[sj], y, n1, mj, dj, tight[sj]),
                                    model: mdl,
                                    x: xj,
                                });
                            }
                            x
                        }
                        _ => epigraph(p, rows_of, set, y, &model, delta[si]),
                    },
                };
                let Some(x) = x else {
                    out.failures += 1;
                    delta[si] *= 0.5;
                    tries += 1;
                    continue;
                };
                // The answer, pulled back onto each polytope exactly.
                cand_y.copy_from_slice(y);
                for (i, &a) in set.iter().enumerate() {
                    for l in 0..3 {
                        let mut col: Vec<f64> = x[(i * 3 + l) * 2 * n..][..n].to_vec();
                        rows[a][l].pull_back(&mut col);
                        cand_y[(a * 3 + l) * n1 + 1..(a * 3 + l + 1) * n1].copy_from_slice(&col);
                    }
                }
                // Left the workspace between samples: the same step again with the
                // tightened rows, from now on.
                if !tight[si]
                    && !set.iter().all(|&a| {
                        (0..3).all(|l| {
                            between_samples_inside(p, a, l, &cand_y[(a * 3 + l) * n1..][..n1])
                        })
                    })
                {
                    tight[si] = true;
                    out.tightened += 1;
                    continue;
                }
                cand_sig.data.copy_from_slice(&sig.data);
                for &a in set {
                    p.fill_signals(a, &cand_y[a * 3 * n1..(a + 1) * 3 * n1], &mut cand_sig);
                }
                let r = exact(&mut cand_ev, &cand_sig);
                if lowest(&cand_ev, mine) > m {
                    std::mem::swap(&mut ev, &mut cand_ev);
                    std::mem::swap(&mut sig, &mut cand_sig);
                    y.copy_from_slice(&cand_y);
                    rho = r;
                    out.kept += 1;
                    delta[si] = (2.0 * delta[si]).min(MAX_DELTA);
                    break;
                }
                delta[si] *= 0.5;
                tries += 1;
            }
        }
        // (the candidate's evaluator is free until the next step, which refills it whole)
        let smooth = match &pool {
            Some(pool) => pool.install(|| cand_ev.smooth(&sig, k)),
            None => cand_ev.smooth(&sig, k),
        };
        out.history.push((rho, smooth));
        if on_sweep(rho, smooth).is_break() {
            out.stopped = true;
            break;
        }
        if rho - rho_start < GAIN {
            break;
        }
    }
    Ok(out)
}

/// The lowest value of the terms `mine` (their pieces within `LEVEL` times a set's trust
/// region of it are modelled).
fn lowest(ev: &Evaluator, mine: &[SlotId]) -> f64 {
    (mine.iter())
        .map(|&s| ev.value(s, 0))
        .fold(f64::INFINITY, f64::min)
}

/// The pieces of the terms `mine` whose value is at most `level` into `model`.
fn model_of(ev: &Evaluator, mine: &[SlotId], level: f64, samples: usize, model: &mut Vec<Piece>) {
    for &s in mine {
        if ev.value(s, 0) <= level {
            pieces(ev, s, 0, level, samples, MAX_PIECES, model);
        }
    }
}

/// The set after `si` that has terms and a trust region left, if it is the next one.
fn next_set(mine_of: &[Vec<SlotId>], si: usize, delta: &[f64]) -> Option<usize> {
    let sj = si + 1;
    (sj < mine_of.len() && !mine_of[sj].is_empty() && delta[sj] >= MIN_DELTA).then_some(sj)
}

/// A set's first epigraph problem solved ahead, beside the set before it's: what it was
/// solved from and its answer.
struct Ahead {
    set: usize,
    /// The bits of its lowest value, trust region, rows (tightened or not) and its agents'
    /// waypoints.
    inputs: Vec<u64>,
    model: Vec<Piece>,
    x: Option<Vec<f64>>,
}

impl Ahead {
    fn inputs(si: usize, set: &[usize], y: &[f64], n1: usize, m: f64, d: f64, t: bool) -> Vec<u64> {
        let mut v = vec![si as u64, m.to_bits(), d.to_bits(), u64::from(t)];
        for &a in set {
            v.extend(y[a * 3 * n1..(a + 1) * 3 * n1].iter().map(|x| x.to_bits()));
        }
        v
    }

    /// Whether a problem from `inputs` and `model` is the one it solved.
    fn same(&self, inputs: &[u64], model: &[Piece]) -> bool {
        let piece = |a: &Piece, b: &Piece| {
            a.value.to_bits() == b.value.to_bits()
                && a.grad.len() == b.grad.len()
                && (a.grad.iter().zip(&b.grad))
                    .all(|(x, y)| x.0 == y.0 && x.1.to_bits() == y.1.to_bits())
        };
        self.inputs == inputs
            && self.model.len() == model.len()
            && self.model.iter().zip(model).all(|(a, b)| piece(a, b))
    }
}

/// Solves the epigraph problem of the module doc for `set` at `y` with `model`'s pieces and
/// trust region `delta`; the answer's variables `[p, v]` per (agent of the set, axis), or
/// `None` when clarabel does not solve it.
fn epigraph(
    p: &Problem,
    blocks: &[[Block; 3]],
    set: &[usize],
    y: &[f64],
    model: &[Piece],
    delta: f64,
) -> Option<Vec<f64>> {
    let n1 = p.n1();
    let n = n1 - 1;
    let samples = p.map.samples;
    let nb = set.len() * 3;
    let t = nb * 2 * n;
    let nvar = t + 1;
    // The current waypoint p^j (j >= 1) of block (i, l).
    let cur = |i: usize, l: usize, j: usize| y[(set[i] * 3 + l) * n1 + j];
    let (mut ti, mut tj, mut tv) = (Vec::new(), Vec::new(), Vec::new());
    let mut rhs = Vec::new();
    let mut row = 0;
    // Appends `part` with its columns from `c0` on.
    let mut append = |part: &Part, c0: usize, row: &mut usize, rhs: &mut Vec<f64>| {
        for &(r, c, v) in &part.entries {
            ti.push(*row + r);
            tj.push(c0 + c);
            tv.push(v);
        }
        rhs.extend_from_slice(&part.b);
        *row += part.b.len();
    };
    // Equalities first (clarabel's cones in row order), then inequalities.
    for (i, &a) in set.iter().enumerate() {
        for (l, blk) in blocks[a].iter().enumerate() {
            append(&blk.eq, (i * 3 + l) * 2 * n, &mut row, &mut rhs);
        }
    }
    let eq = row;
    for (i, &a) in set.iter().enumerate() {
        for (l, blk) in blocks[a].iter().enumerate() {
            let c0 = (i * 3 + l) * 2 * n;
            append(&blk.ineq, c0, &mut row, &mut rhs);
            // The trust region: p^j ≤ y0 + Δ, −p^j ≤ −(y0 − Δ).
            let mut trust = Part {
                entries: Vec::with_capacity(2 * n),
                b: Vec::with_capacity(2 * n),
            };
            for j in 1..=n {
                let y0 = cur(i, l, j);
                for (s, bound) in [(1.0, y0 + delta), (-1.0, -(y0 - delta))] {
                    trust.entries.push((trust.b.len(), j - 1, s));
                    trust.b.push(bound);
                }
            }
            append(&trust, c0, &mut row, &mut rhs);
        }
    }
    // The pieces: t − Σ c p ≤ ρ_i − Σ c p₀.
    let per_agent = 9 * samples;
    let mut coef = vec![0.0; nb * n];
    for piece in model {
        coef.iter_mut().for_each(|c| *c = 0.0);
        for &(idx, c) in &piece.grad {
            let a = idx / per_agent;
            let Some(i) = set.iter().position(|&b| b == a) else {
                continue;
            };
            let rem = idx % per_agent;
            let (signal, axis, k) = (rem / (3 * samples), (rem / samples) % 3, rem % samples);
            let w = p.map.row(signal, k);
            for (j, &wj) in w.iter().enumerate().skip(1) {
                coef[(i * 3 + axis) * n + j - 1] += c * wj;
            }
        }
        let mut b = piece.value;
        for (bi, chunk) in coef.chunks(n).enumerate() {
            let (i, l) = (bi / 3, bi % 3);
            for (j, &c) in chunk.iter().enumerate() {
                if c != 0.0 {
                    ti.push(row);
                    tj.push(bi * 2 * n + j);
                    tv.push(-c);
                    b -= c * cur(i, l, j + 1);
                }
            }
        }
        ti.push(row);
        tj.push(t);
        tv.push(1.0);
        rhs.push(b);
        row += 1;
    }
    let amat = CscMatrix::new_from_triplets(row, nvar, ti, tj, tv);
    // ½ μ ‖p − p₀‖² − t.
    let mut colptr = Vec::with_capacity(nvar + 1);
    let (mut rowval, mut nzval) = (Vec::new(), Vec::new());
    let mut q = vec![0.0; nvar];
    for (col, qc) in q.iter_mut().enumerate() {
        colptr.push(rowval.len());
        let (bi, j) = (col / (2 * n), col % (2 * n));
        if col < t && j < n {
            rowval.push(col);
            nzval.push(MU);
            *qc = -MU * cur(bi / 3, bi % 3, j + 1);
        }
    }
    colptr.push(rowval.len());
    q[t] = -1.0;
    let pmat = CscMatrix::new(nvar, nvar, colptr, rowval, nzval);
    let cones = [ZeroConeT(eq), NonnegativeConeT(row - eq)];
    let settings = clarabel_settings(QpKind::Stacked);
    let mut solver = DefaultSolver::new(&pmat, &q, &amat, &rhs, &cones, settings).ok()?;
    solver.solve();
    solved(&solver.solution).ok()?;
    Some(solver.solution.x[..t].to_vec())
}

/// The phase's name in plan.json's `phases`.
pub const PHASE: &str = "finish";

/// `first` with its plan finished (see the module doc): at most `sweeps` sweeps over `sets`,
/// within `time_budget` seconds of the start of the whole solve when given. The result counts
/// both: a sweep is an iteration numbered on from `first`'s, with its history entry; times
/// are from the start of `first`; one more [`Phase`]. `first` comes back as it is when
/// `sweeps` is 0, when it was interrupted or lost an agent, or when no time is left.
#[allow(clippy::too_many_arguments)]
pub fn finish_plan(
    p: &Problem,
    first: Plan,
    sets: &[Vec<usize>],
    sweeps: usize,
    k: f64,
    time_budget: Option<f64>,
    threads: usize,
    progress: &mut dyn FnMut(&Progress) -> ControlFlow<()>,
) -> Result<Plan, PlanError> {
    if sweeps == 0
        || matches!(first.stop, StopReason::Interrupted | StopReason::PeerLost)
        || time_budget.is_some_and(|b| b <= first.t_term)
    {
        return Ok(first);
    }
    let start = Instant::now();
    let deadline = time_budget
        .map(|b| start + std::time::Duration::from_secs_f64((b - first.t_term).max(0.0)));
    let mut y = p.flat(&first.waypoints);
    let (it0, best0) = (first.iterations, first.robustness);
    let mut sweep = 0;
    let mut on_sweep = |r: f64, sm: f64| {
        sweep += 1;
        progress(&Progress {
            iter: it0 + sweep,
            robustness: r,
            smooth_robustness: sm,
            best: best0.max(r),
            max_iter: it0 + sweeps,
        })
    };
    let done = finish(p, &mut y, sets, sweeps, k, threads, deadline, &mut on_sweep)?;
    let time_s = start.elapsed().as_secs_f64();
    let signals = p.signals(&y);
    let mut ev = Evaluator::new(p.tape);
    let robustness = ev.exact(&signals);
    let smooth = ev.smooth(&signals, k);
    let (it0, t0) = (first.iterations, first.t_term);
    let stop = if done.stopped {
        StopReason::Interrupted
    } else if deadline.is_some_and(|d| Instant::now() >= d) {
        StopReason::TimeBudget
    } else if done.sweeps >= sweeps {
        StopReason::MaxIter
    } else {
        StopReason::Converged
    };
    let mut plan = first;
    let sweeps_run = done.history.len();
    for (i, &(r, sm)) in done.history.iter().enumerate() {
        plan.history.push(HistoryEntry {
            iter: it0 + i + 1,
            robustness: r,
            smooth_robustness: sm,
            time_s: t0 + time_s * (i + 1) as f64 / sweeps_run as f64,
        });
    }
    if plan.t_sat.is_none() && satisfies(robustness) {
        plan.t_sat = Some(t0 + time_s);
        plan.sat_iter = Some(it0 + sweeps_run);
    }
    if robustness > plan.robustness {
        plan.best_iter = it0 + sweeps_run;
    }
    plan.waypoints = p.waypoints_of(&y);
    plan.signals = signals;
    plan.robustness = robustness;
    plan.smooth_robustness = smooth;
    plan.iterations = it0 + sweeps_run;
    plan.t_term = t0 + time_s;
    // (the plan's stop stays the solver's unless the phase was stopped or used up the time
    // budget)
    if matches!(stop, StopReason::TimeBudget | StopReason::Interrupted) {
        plan.stop = stop;
    }
    plan.phases.push(Phase {
        solver: PHASE,
        iterations: sweeps_run,
        stop,
        robustness,
        time_s,
    });
    if done.failures > 0 {
        plan.qp_failures.add("FinishStep");
    }
    Ok(plan)
}
