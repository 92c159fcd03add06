//! Exact Euclidean projection onto a fixed polytope, by a dual active-set method
//! (Goldfarb and Idnani's, specialised to an identity Hessian) warm-started from the previous
//! call's active set.
//!
//! # The problem
//!
//! The polytope is `P = { x ∈ ℝⁿ : lᵢ ≤ rᵢ·x ≤ uᵢ, i = 1..m }`, built once; every call
//! projects a new point `z`: `min ½‖x − z‖²` over `P`. Each row is stored scaled to
//! `‖rᵢ‖ = 1` (the same set; violations are then distances). A side of a row is written as
//! `c·x ≤ d`: the upper side `c = rᵢ, d = uᵢ`, the lower one `c = −rᵢ, d = −lᵢ`.
//!
//! # Optimality
//!
//! `x` is the projection exactly when there are `λ ≥ 0` on a set `W` of active sides with
//! `x = z − Σ_{k∈W} λₖ cₖ`, `cₖ·x = dₖ` on `W`, and `x ∈ P` (KKT; the objective is
//! strictly convex, so the projection is unique).
//!
//! # The method
//!
//! A *dual-feasible pair* is a set `W` of linearly independent sides and the minimiser `x`
//! of `½‖x − z‖²` on the affine set `{cₖ·x = dₖ, k ∈ W}` whose multipliers are `≥ 0`:
//! with `C` the rows of `W`, `x = z − Cᵀλ` and `C Cᵀ λ = C z − d`. It is the projection as
//! soon as `x ∈ P`. Otherwise take the most violated side `p` (`c_p·x − d_p = e > 0`) and
//! raise its multiplier `t` from 0 while keeping `x` on `W`'s affine set and stationary:
//!
//! - `x(t) = x − t·s` with `s = c_p − Cᵀr`, `r = (C Cᵀ)⁻¹ C c_p`: `s` is `c_p` projected onto
//!   the null space of `C`;
//! - `λ(t) = λ − t·r` on `W`, `λ_p(t) = t`;
//! - the violation falls as `e − t‖s‖²`, so it is gone at `t₂ = e/‖s‖²` (a *full step*:
//!   `p` joins `W`);
//! - a multiplier of `W` reaches 0 first at `t₁ = min_{rₖ > 0} λₖ/rₖ` (a *partial step*:
//!   that side leaves `W`, and the raise goes on with the smaller `W`);
//! - `s = 0` means `c_p` is a combination of `W`'s rows: only the multipliers move (by
//!   `t₁`), and if none can (`r ≤ 0`), `P` is empty.
//!
//! The objective of the pair grows strictly at every full step, so no `W` repeats and the
//! method ends after finitely many steps (at most `n` sides are active at once); it stops
//! when no side is violated by more than [`TOL`]. Warm start: the previous call's `W` and its
//! factorisation are kept; for the new `z` the pair's multipliers are recomputed, and sides
//! with a negative multiplier are dropped one at a time (the most negative first) until the
//! pair is dual feasible. When the active set does not change, a call costs one pass over the
//! rows and two triangular solves. A `z` inside `P` is its own projection and costs one pass.
//!
//! # Linear algebra
//!
//! `Cᵀ = Q₁R` with `Q = [Q₁ Q₂]` an `n × n` orthogonal matrix and `R` upper triangular, kept
//! up to date by Givens rotations: adding a side appends the column `Qᵀc_p` (rotated so that
//! only its first `|W|+1` entries are nonzero); dropping one deletes a column of `R` and
//! rotates the Hessenberg rest back to triangular. Then `r = R⁻¹Q₁ᵀc_p`,
//! `s = Q₂Q₂ᵀc_p`, `‖s‖² = ‖Q₂ᵀc_p‖²`, and the warm start's `λ` solves `RᵀRλ = Cz − d`.
//! Every update is `O(n²)`; a pass over the rows is `O(mn)`. There is no Hessian to factor.
//!
//! The answer satisfies every row to within [`TOL`]; the caller ([`super::qp::AxisQp`]) keeps
//! its exact pull-back as a guard, so the point it returns satisfies every row exactly.

use std::cell::RefCell;
use std::sync::Arc;

/// A side is violated when `c·x − d` exceeds this (rows have unit norm, so it is a distance:
/// 1e-14 m for the workspace rows; rounding in a row is about 1e-16 m).
pub const TOL: f64 = 1e-14;

/// `‖s‖²` below this (for a unit `c_p`) means `c_p` depends on the active rows.
const DEPENDENT: f64 = 1e-20;

/// The fixed polytope `l ≤ R x ≤ u`, rows scaled to unit norm. The rows are reference
/// counted: polytopes with the same rows (every agent's and axis's, in a plan) can hold one
/// copy ([`Polytope::share`]), so that a large fleet's projections read one matrix from the
/// cache instead of one per agent and axis.
#[derive(Clone, Debug)]
pub struct Polytope {
    n: usize,
    rows: Arc<[f64]>,
    /// The rows again, column by column (`cols[c * m + i]` is row `i`'s entry `c`): every
    /// row's product with a point in one pass that the compiler vectorizes across rows.
    cols: Arc<[f64]>,
    /// The bounds (reference counted too: polytopes of agents that start at the same
    /// coordinate have the same).
    lo: Arc<[f64]>,
    hi: Arc<[f64]>,
}

impl Polytope {
    /// `lo[i] ≤ rows[i]·x ≤ hi[i]` with `rows` row-major, `n` columns. A zero row (a bound that
    /// does not depend on `x`) is left out: it holds or fails whatever `x` is, which the caller
    /// checks. Bounds may be infinite.
    pub fn new(n: usize, rows: &[f64], lo: &[f64], hi: &[f64]) -> Polytope {
        assert_eq!(rows.len(), lo.len() * n, "rows and bounds disagree");
        assert_eq!(lo.len(), hi.len(), "lower and upper bounds disagree");
        let mut unit = Vec::with_capacity(rows.len());
        let (mut l, mut h) = (Vec::with_capacity(lo.len()), Vec::with_capacity(hi.len()));
        for (i, r) in rows.chunks_exact(n.max(1)).enumerate().take(lo.len()) {
            let norm = r.iter().map(|x| x * x).sum::<f64>().sqrt();
            if n == 0 || norm == 0.0 || !norm.is_finite() {
                continue;
            }
            unit.extend(r.iter().map(|x| x / norm));
            l.push(lo[i] / norm);
            h.push(hi[i] / norm);
        }
        let m = l.len();
        let cols = (0..n * m).map(|j| unit[(j % m) * n + j / m]).collect();
        Polytope {
            n,
            rows: unit.into(),
            cols,
            lo: l.into(),
            hi: h.into(),
        }
    }

    /// Makes this polytope hold `other`'s copy of the rows if they are the same, bit for bit,
    /// and `other`'s copies of the bounds if those are (then nothing else changes); returns
    /// whether the rows were.
    pub fn share(&mut self, other: &Polytope) -> bool {
        let same = self.n == other.n && share_run(&mut self.rows, &other.rows);
        if same {
            self.cols = Arc::clone(&other.cols);
        }
        if share_run(&mut self.lo, &other.lo) {
            share_run(&mut self.hi, &other.hi);
        }
        same
    }

    /// The bits of the bounds (what [`Polytope::share`] compares to share them).
    pub(crate) fn bound_bits(&self) -> impl Iterator<Item = u64> + '_ {
        self.lo.iter().chain(self.hi.iter()).map(|x| x.to_bits())
    }

    /// Every row's product with `x` into `out`, each summed left to right from −0, as
    /// [`dot`] sums (the same bits): the rows side by side, one column at a time.
    fn products(&self, x: &[f64], out: &mut Vec<f64>) {
        let m = self.lo.len();
        out.clear();
        out.resize(m, -0.0);
        for (col, &xc) in self.cols.chunks_exact(m.max(1)).zip(x) {
            for (o, &r) in out.iter_mut().zip(col) {
                *o += r * xc;
            }
        }
    }

    /// The unit rows, row-major (for tests of [`Polytope::share`]).
    #[cfg(test)]
    pub(crate) fn row_data(&self) -> &[f64] {
        &self.rows
    }

    /// The lower bounds (for tests of [`Polytope::share`]).
    #[cfg(test)]
    pub(crate) fn lower_data(&self) -> &[f64] {
        &self.lo
    }

    /// The number of variables.
    pub fn dim(&self) -> usize {
        self.n
    }

    /// The number of (two-sided) rows.
    pub fn rows(&self) -> usize {
        self.lo.len()
    }

    fn row(&self, i: usize) -> &[f64] {
        &self.rows[i * self.n..(i + 1) * self.n]
    }

    /// The normal `c` of a side: row `row`'s (upper) or its negation (lower).
    pub fn normal(&self, row: usize, upper: bool) -> Vec<f64> {
        let sign = if upper { 1.0 } else { -1.0 };
        self.row(row).iter().map(|x| sign * x).collect()
    }

    /// The largest violation of a side at `x` (distance; ≤ 0 inside).
    pub fn violation(&self, x: &[f64]) -> f64 {
        (0..self.rows())
            .map(|i| {
                let v = dot(self.row(i), x);
                (v - self.hi[i]).max(self.lo[i] - v)
            })
            .fold(f64::NEG_INFINITY, f64::max)
    }
}

/// Why a projection failed (the caller falls back to another solver).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Failure {
    /// More steps than the method can need without cycling (a numerical breakdown).
    StepLimit,
    /// A violated side depends on the active ones with no multiplier able to give way: the
    /// polytope is empty, or rounding made it look so.
    Infeasible,
    /// The point (or an intermediate value) is not finite.
    NonFinite,
}

impl Failure {
    /// The name counted in plan.json's `qp_failures`.
    pub fn name(self) -> &'static str {
        match self {
            Failure::StepLimit => "ActiveSetStepLimit",
            Failure::Infeasible => "ActiveSetInfeasible",
            Failure::NonFinite => "ActiveSetNonFinite",
        }
    }
}

/// What a successful projection did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Stats {
    /// `z` was inside the polytope (no step taken).
    pub inside: bool,
    /// Sides dropped by the warm start.
    pub dropped: usize,
    /// Full and partial steps taken.
    pub steps: usize,
    /// Sides active at the answer.
    pub active: usize,
}

/// An active side: row `row`, upper (`c = r`) or lower (`c = −r`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Side {
    row: usize,
    upper: bool,
}

/// The projector onto one [`Polytope`], with its working set kept between calls.
#[derive(Clone, Debug)]
pub struct ActiveSet {
    poly: Polytope,
    work: Vec<Side>,
    /// Steps allowed per call (`None`: the method's own bound, see [`ActiveSet::raise`]).
    step_limit: Option<usize>,
    /// Which side of each row is in `work` (0 none, 1 upper, 2 lower).
    in_work: Vec<u8>,
    lambda: Vec<f64>,
    /// The last answer was the point itself (the working set is kept for the next call, but
    /// is not that answer's).
    inside: bool,
    /// `Q`, `n × n`, column-major.
    q: Vec<f64>,
    /// `R`, column-major with leading dimension `n` (columns `0..|W|`).
    r: Vec<f64>,
    // Scratch.
    c: Vec<f64>,
    w: Vec<f64>,
    dir: Vec<f64>,
    dl: Vec<f64>,
    x: Vec<f64>,
}

thread_local! {
    /// Rows' products with a point — those [`ActiveSet::most_violated`] scans, and the
    /// pull-back's ([`super::qp::Rows::pull_back_with`]): scratch of the thread rather than of
    /// each set and projection, so that a fleet's projections reuse one buffer in cache
    /// instead of each agent and axis writing its own. Taken out for a use and put back (an
    /// empty one meanwhile), so no use can find it borrowed.
    pub(crate) static PRODS: RefCell<Vec<f64>> = const { RefCell::new(Vec::new()) };
}

/// Whether two runs hold the same numbers, bit for bit.
pub(crate) fn same_bits(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

/// Makes `mine` hold `other`'s copy of a run if they are the same, bit for bit; returns
/// whether they were.
pub(crate) fn share_run(mine: &mut Arc<[f64]>, other: &Arc<[f64]>) -> bool {
    let same = Arc::ptr_eq(mine, other) || same_bits(mine, other);
    if same {
        *mine = Arc::clone(other);
    }
    same
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(a, b)| a * b).sum()
}

/// The rotation `(c, s)` with `[c s; −s c]·[a; b] = [ρ; 0]`.
fn givens(a: f64, b: f64) -> (f64, f64) {
    if b == 0.0 {
        return (1.0, 0.0);
    }
    let h = a.hypot(b);
    (a / h, b / h)
}

impl ActiveSet {
    /// The projector onto `poly`, with an empty working set.
    pub fn new(poly: Polytope) -> ActiveSet {
        let n = poly.n;
        let m = poly.rows();
        let mut s = ActiveSet {
            work: Vec::with_capacity(n),
            in_work: vec![0; m],
            lambda: Vec::with_capacity(n),
            inside: false,
            step_limit: None,
            q: vec![0.0; n * n],
            r: vec![0.0; n * n],
            c: vec![0.0; n],
            w: vec![0.0; n],
            dir: vec![0.0; n],
            dl: vec![0.0; n],
            x: vec![0.0; n],
            poly,
        };
        s.reset();
        s
    }

    /// The polytope.
    pub fn polytope(&self) -> &Polytope {
        &self.poly
    }

    /// [`Polytope::share`] for its polytope.
    pub fn share(&mut self, other: &Polytope) -> bool {
        self.poly.share(other)
    }

    /// Caps the steps of a call (`None`: the method's own bound, `4(m + n) + 16`): a call that
    /// needs more fails with [`Failure::StepLimit`]. For tests of the fallback.
    pub fn set_step_limit(&mut self, limit: Option<usize>) {
        self.step_limit = limit;
    }

    /// Forgets the working set (the next call starts cold).
    pub fn reset(&mut self) {
        let n = self.poly.n;
        for &s in &self.work {
            self.in_work[s.row] = 0;
        }
        self.work.clear();
        self.lambda.clear();
        self.q.fill(0.0);
        for i in 0..n {
            self.q[i * n + i] = 1.0;
        }
    }

    /// The active sides at the last answer: `(row, upper, multiplier)`, rows numbered as
    /// given to [`Polytope::new`] minus any zero rows before them.
    pub fn active(&self) -> impl Iterator<Item = (usize, bool, f64)> + '_ {
        let k = if self.inside { 0 } else { self.work.len() };
        self.work[..k]
            .iter()
            .zip(&self.lambda)
            .map(|(s, &l)| (s.row, s.upper, l))
    }

    /// Writes side `s`'s normal and bound to `c` and returns the bound.
    fn side(&self, s: Side, c: &mut [f64]) -> f64 {
        let r = self.poly.row(s.row);
        if s.upper {
            c.copy_from_slice(r);
            self.poly.hi[s.row]
        } else {
            for (c, r) in c.iter_mut().zip(r) {
                *c = -r;
            }
            -self.poly.lo[s.row]
        }
    }

    /// Projects `z` onto the polytope into `out` (within [`TOL`] of every row).
    pub fn project(&mut self, z: &[f64], out: &mut [f64]) -> Result<Stats, Failure> {
        let n = self.poly.n;
        debug_assert_eq!(z.len(), n);
        if !z.iter().all(|v| v.is_finite()) {
            return Err(Failure::NonFinite);
        }
        let mut stats = Stats::default();
        // Rows of the working set are skipped by the scan: check them too.
        self.inside = self.most_violated(z).is_none() && self.work_holds(z);
        if self.inside {
            out.copy_from_slice(z);
            stats.inside = true;
            return Ok(stats);
        }
        stats.dropped = self.warm_start(z);
        let mut x = std::mem::take(&mut self.x);
        let mut result = self.raise(&mut x, &mut stats);
        // The steps update x and λ incrementally; once the working set is final, both are
        // recomputed from it (removing the drift), and the raise resumes if that point
        // violates a side after all (rarely; at most twice more).
        for _ in 0..2 {
            if result.is_err() || stats.steps == 0 {
                break;
            }
            self.x = x;
            let before = stats.steps;
            stats.dropped += self.warm_start(z);
            x = std::mem::take(&mut self.x);
            result = self.raise(&mut x, &mut stats);
            if stats.steps == before {
                break;
            }
        }
        if result.is_ok() {
            if x.iter().all(|v| v.is_finite()) {
                out.copy_from_slice(&x);
            } else {
                self.x = x;
                self.reset();
                return Err(Failure::NonFinite);
            }
        }
        self.x = x;
        if result.is_err() {
            self.reset();
        }
        stats.active = self.work.len();
        result.map(|()| stats)
    }

    /// Whether `x` satisfies both sides of every row of the working set (within [`TOL`]).
    fn work_holds(&self, x: &[f64]) -> bool {
        self.work.iter().all(|s| {
            let v = dot(self.poly.row(s.row), x);
            v - self.poly.hi[s.row] <= TOL && self.poly.lo[s.row] - v <= TOL
        })
    }

    /// The most violated side at `x` outside the working set, with its violation, if any
    /// exceeds [`TOL`].
    fn most_violated(&mut self, x: &[f64]) -> Option<(Side, f64)> {
        let mut best: Option<(Side, f64)> = None;
        let mut worst = TOL;
        let mut prods = PRODS.take();
        self.poly.products(x, &mut prods);
        #[allow(clippy::needless_range_loop)]
        for i in 0..self.poly.rows() {
            if self.in_work[i] != 0 {
                continue;
            }
            let v = prods[i];
            let up = v - self.poly.hi[i];
            let down = self.poly.lo[i] - v;
            // (NaN compares false: a non-finite value is caught by the caller's check.)
            if up > worst {
                worst = up;
                best = Some((
                    Side {
                        row: i,
                        upper: true,
                    },
                    up,
                ));
            } else if down > worst {
                worst = down;
                best = Some((
                    Side {
                        row: i,
                        upper: false,
                    },
                    down,
                ));
            }
        }
        PRODS.set(prods);
        best
    }

    /// Recomputes the working set's multipliers for `z`, dropping sides with negative ones
    /// until all are `≥ 0`; leaves the pair's point in `self.x`. Returns how many it dropped.
    fn warm_start(&mut self, z: &[f64]) -> usize {
        let n = self.poly.n;
        let mut dropped = 0;
        loop {
            let k = self.work.len();
            // u = C z − d, then Rᵀ v = u, R λ = v.
            let mut c = std::mem::take(&mut self.c);
            for i in 0..k {
                let d = self.side(self.work[i], &mut c);
                self.w[i] = dot(&c, z) - d;
            }
            self.c = c;
            for i in 0..k {
                let mut s = self.w[i];
                for j in 0..i {
                    s -= self.r[i * n + j] * self.w[j];
                }
                self.w[i] = s / self.r[i * n + i];
            }
            self.lambda.clear();
            self.lambda.resize(k, 0.0);
            for i in (0..k).rev() {
                let mut s = self.w[i];
                for j in i + 1..k {
                    s -= self.r[j * n + i] * self.lambda[j];
                }
                self.lambda[i] = s / self.r[i * n + i];
            }
            let most_negative = (0..k)
                .filter(|&i| self.lambda[i] < 0.0 || self.lambda[i].is_nan())
                .min_by(|&a, &b| self.lambda[a].total_cmp(&self.lambda[b]));
            match most_negative {
                Some(i) => {
                    self.drop_side(i);
                    dropped += 1;
                }
                None => break,
            }
        }
        // x = z − Q₁ v (v is in w[..k]).
        let k = self.work.len();
        self.x.copy_from_slice(z);
        for j in 0..k {
            let vj = self.w[j];
            let col = &self.q[j * n..(j + 1) * n];
            for (x, q) in self.x.iter_mut().zip(col) {
                *x -= q * vj;
            }
        }
        dropped
    }

    /// The dual steps from the pair in `x` until no side is violated.
    fn raise(&mut self, x: &mut [f64], stats: &mut Stats) -> Result<(), Failure> {
        let n = self.poly.n;
        let limit = self.step_limit.unwrap_or(4 * (self.poly.rows() + n) + 16);
        while let Some((p, mut excess)) = self.most_violated(x) {
            let mut c = std::mem::take(&mut self.c);
            self.side(p, &mut c);
            let mut lp = 0.0;
            let added = loop {
                stats.steps += 1;
                if stats.steps > limit {
                    self.c = c;
                    return Err(Failure::StepLimit);
                }
                let k = self.work.len();
                // w = Qᵀ c.
                for i in 0..n {
                    self.w[i] = dot(&self.q[i * n..(i + 1) * n], &c);
                }
                // r = R⁻¹ w[..k] into dl.
                for i in (0..k).rev() {
                    let mut s = self.w[i];
                    for j in i + 1..k {
                        s -= self.r[j * n + i] * self.dl[j];
                    }
                    self.dl[i] = s / self.r[i * n + i];
                }
                // s = Q₂ w[k..] into dir, ‖s‖² = ‖w[k..]‖².
                let ns: f64 = self.w[k..n].iter().map(|v| v * v).sum();
                self.dir.fill(0.0);
                for i in k..n {
                    let wi = self.w[i];
                    let col = &self.q[i * n..(i + 1) * n];
                    for (d, q) in self.dir.iter_mut().zip(col) {
                        *d += q * wi;
                    }
                }
                // Partial step: the first multiplier of W to reach 0.
                let mut t1 = f64::INFINITY;
                let mut leave = None;
                for i in 0..k {
                    if self.dl[i] > 0.0 {
                        let t = self.lambda[i] / self.dl[i];
                        if t < t1 {
                            t1 = t;
                            leave = Some(i);
                        }
                    }
                }
                if ns.is_nan() || ns <= DEPENDENT {
                    // c_p depends on W: only the multipliers move.
                    let Some(i) = leave else {
                        self.c = c;
                        return Err(Failure::Infeasible);
                    };
                    for j in 0..k {
                        self.lambda[j] -= t1 * self.dl[j];
                    }
                    lp += t1;
                    self.drop_side(i);
                    continue;
                }
                let t2 = excess / ns;
                let (t, full) = if t1 < t2 { (t1, false) } else { (t2, true) };
                if !t.is_finite() {
                    self.c = c;
                    return Err(Failure::NonFinite);
                }
                for (x, d) in x.iter_mut().zip(&self.dir) {
                    *x -= t * d;
                }
                for j in 0..k {
                    self.lambda[j] -= t * self.dl[j];
                }
                lp += t;
                if full {
                    break lp;
                }
                excess -= t * ns;
                let i = leave.expect("a partial step has a side to drop");
                self.drop_side(i);
            };
            self.c = c;
            self.add_side(p, added);
        }
        Ok(())
    }

    /// Appends side `s` with multiplier `lambda` to the working set and its column to `R`.
    /// `self.w` must hold `Qᵀ c_s` (as [`ActiveSet::raise`] leaves it).
    fn add_side(&mut self, s: Side, lambda: f64) {
        let n = self.poly.n;
        let k = self.work.len();
        // Rotate w[k..] onto w[k], applying the rotations to Q's columns.
        for i in (k + 1..n).rev() {
            let (cs, sn) = givens(self.w[i - 1], self.w[i]);
            self.w[i - 1] = cs * self.w[i - 1] + sn * self.w[i];
            self.w[i] = 0.0;
            let (left, right) = self.q.split_at_mut(i * n);
            let qa = &mut left[(i - 1) * n..];
            let qb = &mut right[..n];
            for (a, b) in qa.iter_mut().zip(qb.iter_mut()) {
                let (va, vb) = (*a, *b);
                *a = cs * va + sn * vb;
                *b = -sn * va + cs * vb;
            }
        }
        self.r[k * n..k * n + k + 1].copy_from_slice(&self.w[..k + 1]);
        self.work.push(s);
        self.lambda.push(lambda);
        self.in_work[s.row] = if s.upper { 1 } else { 2 };
    }

    /// Removes the `i`-th side of the working set, keeping `Cᵀ = Q₁R`.
    fn drop_side(&mut self, i: usize) {
        let n = self.poly.n;
        let k = self.work.len();
        let s = self.work.remove(i);
        self.lambda.remove(i);
        self.in_work[s.row] = 0;
        // Shift R's columns i+1.. left, then rotate rows j, j+1 to clear the subdiagonal.
        for col in i..k - 1 {
            self.r
                .copy_within((col + 1) * n..(col + 1) * n + col + 2, col * n);
        }
        for j in i..k - 1 {
            let (cs, sn) = givens(self.r[j * n + j], self.r[j * n + j + 1]);
            for col in j..k - 1 {
                let (a, b) = (self.r[col * n + j], self.r[col * n + j + 1]);
                self.r[col * n + j] = cs * a + sn * b;
                self.r[col * n + j + 1] = -sn * a + cs * b;
            }
            self.r[j * n + j + 1] = 0.0;
            let (left, right) = self.q.split_at_mut((j + 1) * n);
            let qa = &mut left[j * n..];
            let qb = &mut right[..n];
            for (a, b) in qa.iter_mut().zip(qb.iter_mut()) {
                let (va, vb) = (*a, *b);
                *a = cs * va + sn * vb;
                *b = -sn * va + cs * vb;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The KKT residuals of the last answer `x` for `z`: stationarity, the smallest
    /// multiplier, the largest violation, the largest gap of an active side.
    fn kkt(s: &ActiveSet, z: &[f64], x: &[f64]) -> (f64, f64, f64, f64) {
        let n = s.poly.n;
        let mut g: Vec<f64> = x.iter().zip(z).map(|(x, z)| x - z).collect();
        let mut min_l = f64::INFINITY;
        let mut gap: f64 = 0.0;
        let mut c = vec![0.0; n];
        for (row, upper, l) in s.active() {
            let d = s.side(Side { row, upper }, &mut c);
            for (g, c) in g.iter_mut().zip(&c) {
                *g += l * c;
            }
            min_l = min_l.min(l);
            gap = gap.max((dot(&c, x) - d).abs());
        }
        let st = g.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        (st, min_l, s.poly.violation(x), gap)
    }

    #[test]
    fn the_rows_products_side_by_side_are_dot_products_bit_for_bit() {
        // Rows of mixed signs and magnitudes (zeros, negative zeros, cancellations) and points
        // with zero and negative-zero entries: `products` must give each row's `dot`, bits
        // and all (the scans and the plans rest on it).
        let mut x = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            match x % 7 {
                0 => 0.0,
                1 => -0.0,
                _ => {
                    ((x >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 10f64.powi((x % 9) as i32 - 4)
                }
            }
        };
        for (n, m) in [(1, 1), (3, 7), (9, 40), (16, 5)] {
            let rows: Vec<f64> = (0..n * m).map(|_| next()).collect();
            let lo = vec![-1.0; m];
            let hi = vec![1.0; m];
            let poly = Polytope::new(n, &rows, &lo, &hi);
            let mut out = Vec::new();
            for _ in 0..20 {
                let z: Vec<f64> = (0..n).map(|_| next()).collect();
                poly.products(&z, &mut out);
                assert_eq!(out.len(), poly.rows());
                for (i, v) in out.iter().enumerate() {
                    assert_eq!(
                        v.to_bits(),
                        dot(poly.row(i), &z).to_bits(),
                        "n {n}, row {i}"
                    );
                }
            }
        }
    }

    #[test]
    fn a_box_is_clamping() {
        // 0 ≤ x_i ≤ 1: the projection is the clamp.
        let n = 4;
        let mut rows = vec![0.0; n * n];
        for i in 0..n {
            rows[i * n + i] = 2.0;
        }
        let poly = Polytope::new(n, &rows, &[0.0; 4], &[2.0; 4]);
        let mut s = ActiveSet::new(poly);
        let mut x = vec![0.0; n];
        for z in [[3.0, -1.0, 0.5, 1.0], [-2.0, 0.25, 7.0, -0.0], [0.5; 4]] {
            s.project(&z, &mut x).unwrap();
            let want: Vec<f64> = z.iter().map(|v| v.clamp(0.0, 1.0)).collect();
            for (a, b) in x.iter().zip(&want) {
                assert!((a - b).abs() < 1e-15, "{x:?} vs {want:?}");
            }
        }
    }

    #[test]
    fn a_simplex_corner_and_a_dependent_row() {
        // x + y ≤ 1, x ≥ 0, y ≥ 0, and 2x + 2y ≤ 2 again (dependent on the first).
        let rows = [1.0, 1.0, 1.0, 0.0, 0.0, 1.0, 2.0, 2.0];
        let inf = f64::INFINITY;
        let poly = Polytope::new(2, &rows, &[-inf, 0.0, 0.0, -inf], &[1.0, inf, inf, 2.0]);
        let mut s = ActiveSet::new(poly);
        let mut x = [0.0; 2];
        s.project(&[2.0, 2.0], &mut x).unwrap();
        assert!(
            (x[0] - 0.5).abs() < 1e-15 && (x[1] - 0.5).abs() < 1e-15,
            "{x:?}"
        );
        s.project(&[3.0, -5.0], &mut x).unwrap();
        assert!((x[0] - 1.0).abs() < 1e-15 && x[1].abs() < 1e-15, "{x:?}");
        let (st, l, v, g) = kkt(&s, &[3.0, -5.0], &x);
        assert!(st < 1e-14 && l >= 0.0 && v <= TOL && g < 1e-14);
        s.project(&[-1.0, -1.0], &mut x).unwrap();
        assert!(x[0].abs() < 1e-15 && x[1].abs() < 1e-15, "{x:?}");
    }

    #[test]
    fn an_empty_polytope_is_reported() {
        // x ≤ 0 and x ≥ 1.
        let inf = f64::INFINITY;
        let poly = Polytope::new(1, &[1.0, 1.0], &[-inf, 1.0], &[0.0, inf]);
        let mut s = ActiveSet::new(poly);
        let mut x = [0.0];
        assert_eq!(s.project(&[0.5], &mut x), Err(Failure::Infeasible));
        assert_eq!(s.project(&[f64::NAN], &mut x), Err(Failure::NonFinite));
    }

    #[test]
    fn random_polytopes_satisfy_kkt_warm_and_cold() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for _ in 0..40 {
            let n = rng.random_range(1..9);
            let m = rng.random_range(1..40);
            let rows: Vec<f64> = (0..m * n).map(|_| rng.random_range(-1.0..1.0)).collect();
            // Around a feasible point: bounds on both sides of its row values.
            let x0: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
            let (mut lo, mut hi) = (vec![0.0; m], vec![0.0; m]);
            for i in 0..m {
                let v = dot(&rows[i * n..(i + 1) * n], &x0);
                lo[i] = v - rng.random_range(0.0..0.5);
                hi[i] = v + rng.random_range(0.0..0.5);
            }
            let poly = Polytope::new(n, &rows, &lo, &hi);
            let mut warm = ActiveSet::new(poly.clone());
            let mut cold = ActiveSet::new(poly);
            let (mut xw, mut xc) = (vec![0.0; n], vec![0.0; n]);
            let mut z: Vec<f64> = x0.clone();
            for _ in 0..50 {
                for v in z.iter_mut() {
                    *v += rng.random_range(-0.6..0.6);
                }
                warm.project(&z, &mut xw).unwrap();
                cold.reset();
                cold.project(&z, &mut xc).unwrap();
                let (st, l, v, g) = kkt(&warm, &z, &xw);
                assert!(
                    st < 1e-12 && l >= 0.0 && v <= TOL && g < 1e-12,
                    "{st} {l} {v} {g}"
                );
                for (a, b) in xw.iter().zip(&xc) {
                    assert!((a - b).abs() < 1e-10, "warm {xw:?} cold {xc:?}");
                }
            }
        }
    }
}
