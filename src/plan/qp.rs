//! The per-agent subproblem of Algorithm 1, line 6: a Euclidean projection onto the agent's
//! polytope, one small QP per axis.
//!
//! With `f_d(y) = -∇ᵀ(y - y₀) + α/2 ‖y - y₀‖²` (FBDL eq. 3) the minimiser over `Y_d` is the
//! projection of `z = y₀ + ∇/α` onto `Y_d`, and `Y_d = Y_x × Y_y × Y_z`, so each axis is a QP
//! `min ½‖x − z‖²  s.t.  A x ≤ b` in the waypoints `p¹ .. p^N` of that axis (`p⁰` is the
//! fixed start). The rows ([`Rows`]) are:
//!
//! - velocity: `v^{j+1} ∈ [v_min, v_max]` for `j = 0 .. N-1` — with `v⁰ = 0` this is FBDL eq. 8's
//!   velocity interval on `Δ_j = p^{j+1} - p^j`, since the speed on a segment moves
//!   monotonically from `v^j` to `v^{j+1}` (fbl-notes §3.1);
//! - acceleration: `Δ_j - τ v^j ∈ [a_min/K4(t'), a_max/K4(t')]`, `K4(t') = 5/(√3 τ²)`
//!   (eq. 8 with the `t' = argmax K4` typo fixed);
//! - workspace: every sampled position after the first, `L_p[k]·p ∈ [lo, hi]`.
//!
//! The kinematic rows are tightened by 1e-9 relative so the bounds hold in continuous time
//! after rounding. The polytope is fixed; an iteration only changes `z`.
//!
//! [`AxisQp`] solves it with the [`Projector`] chosen:
//!
//! - `ActiveSet` (the default): the dense dual active-set method of [`super::active_set`],
//!   warm-started from the previous call's active set; a `z` inside the polytope is returned
//!   as it is. If the method fails (counted by failure in plan.json's `projections`), the
//!   same QP goes to clarabel, dense, built on first use.
//! - `Clarabel`: clarabel's interior-point method on the banded form ([`lifted`]), as before
//!   the active-set method existed; kept as the reference and for comparisons.
//!
//! Either answer is then pulled back towards the hover point (all waypoints at the start,
//! strictly feasible for the kinematic rows) until it satisfies every row exactly
//! ([`Rows::pull_back`]): a no-op or a 1e-12-sized shrink for the active-set answer, about
//! 1e-8 for clarabel's.

use super::active_set::{ActiveSet, Failure, PRODS, Polytope, share_run};
use crate::traj::SplineMap;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus};
use std::sync::Arc;

/// Per-axis bounds of one agent.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits {
    /// Velocity `[lo, hi]`, m/s.
    pub vel: (f64, f64),
    /// Acceleration `[lo, hi]`, m/s².
    pub acc: (f64, f64),
    /// Workspace `[lo, hi]` on this axis, m, if any.
    pub workspace: Option<(f64, f64)>,
}

/// The dense rows `A x ≤ b` of one agent's polytope on one axis, over its waypoints
/// `x = [p¹ .. p^N]`: what every answer is checked and pulled back against. `A` depends on
/// the spline map only (and on whether the axis has a workspace), so every agent and axis of
/// a plan can hold one reference-counted copy of it ([`AxisQp::share`]); `b` and `A` times the
/// hover point depend on the start coordinate too, so agents that start at the same
/// coordinate on an axis (a row of UAVs at one height) can hold one copy of those.
#[derive(Clone, Debug)]
pub struct Rows {
    n: usize,
    /// `A` (`m × n`, row-major): each two-sided row as its upper side, then its negation.
    a: Arc<[f64]>,
    /// The upper sides again, column by column (`cols[c * m/2 + i]` is pair `i`'s entry `c`):
    /// every pair's product with a point in one pass vectorized across rows.
    cols: Arc<[f64]>,
    b: Arc<[f64]>,
    /// The start: the hover point is `x = p⁰` everywhere.
    p0: f64,
    /// `A` times the hover point.
    a_hover: Arc<[f64]>,
}

/// How far (m) the relaxed answer may leave the workspace at a sample before the full QP is
/// solved: smaller excursions are removed by the exact pull-back (a shrink towards hover of
/// the same relative size), as the solver's own rounding is.
pub const WORKSPACE_SLACK: f64 = 1e-6;

/// Tightening of the kinematic bounds against rounding: `lo + tight(lo)`, `hi - tight(hi)`.
fn tight(x: f64) -> f64 {
    x.abs() * 1e-9 + 1e-12
}

/// `K4(t') = 5/(√3 τ²)`: the peak acceleration of a segment per unit `D_j`.
fn k4(tau: f64) -> f64 {
    5.0 / (3f64.sqrt() * tau * tau)
}

/// Which QP clarabel is set up for ([`clarabel_settings`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum QpKind {
    /// FBDL's per-agent, per-axis projection ([`AxisQp`]).
    Projection,
    /// The centralized solver's stacked QP over every agent.
    Stacked,
}

/// The clarabel settings of every QP stlc solves, in one place. Both: quiet, one thread (the
/// agents run in parallel instead, and one thread keeps results independent of the machine),
/// at most 200 interior-point iterations, no iterative refinement (the KKT systems are banded
/// and well conditioned). The projections also turn off presolve and zero-dropping (the
/// matrices are built once and only `q` changes) and stop at 1e-7 gaps and feasibility: the
/// answer is pulled back onto the polytope exactly afterwards ([`Rows::pull_back`]). The
/// stacked QP keeps clarabel's default tolerances (1e-8).
pub fn clarabel_settings(kind: QpKind) -> DefaultSettings<f64> {
    let both = DefaultSettings {
        verbose: false,
        max_threads: 1,
        max_iter: 200,
        iterative_refinement_enable: false,
        ..DefaultSettings::default()
    };
    match kind {
        QpKind::Projection => DefaultSettings {
            presolve_enable: false,
            input_sparse_dropzeros: false,
            tol_gap_abs: 1e-7,
            tol_gap_rel: 1e-7,
            tol_feas: 1e-7,
            ..both
        },
        QpKind::Stacked => both,
    }
}

impl Rows {
    /// The rows for start coordinate `p0` on one axis; an error when the hover point violates
    /// one by more than rounding.
    pub fn new(map: &SplineMap, p0: f64, lim: &Limits) -> Result<Rows, String> {
        let n = map.segments;
        let n1 = n + 1;
        let tau = map.tau;
        // Rows over the full waypoint vector [p0 .. pN] with bounds [lo, hi].
        let mut rows: Vec<(Vec<f64>, f64, f64, bool)> = Vec::new();
        for j in 0..n {
            let v: Vec<f64> = (0..n1).map(|c| map.vw[(j + 1, c)]).collect();
            rows.push((
                v,
                lim.vel.0 + tight(lim.vel.0),
                lim.vel.1 - tight(lim.vel.1),
                true,
            ));
        }
        let peak = k4(tau);
        for j in 0..n {
            let mut d: Vec<f64> = (0..n1).map(|c| -tau * map.vw[(j, c)]).collect();
            d[j + 1] += 1.0;
            d[j] -= 1.0;
            let (lo, hi) = (lim.acc.0 / peak, lim.acc.1 / peak);
            rows.push((d, lo + tight(lo), hi - tight(hi), true));
        }
        if let Some((lo, hi)) = lim.workspace {
            for k in 1..map.samples {
                let r: Vec<f64> = (0..n1).map(|c| map.lp[(k, c)]).collect();
                rows.push((r, lo, hi, false));
            }
        }
        // A x <= b over x = [p1 .. pN]: the upper row, then the negated lower row.
        let m = 2 * rows.len();
        let mut a = Vec::with_capacity(m * n);
        let mut b = Vec::with_capacity(m);
        for (r, lo, hi, _) in &rows {
            let c = r[0] * p0;
            a.extend_from_slice(&r[1..]);
            b.push(hi - c);
            a.extend(r[1..].iter().map(|x| -x));
            b.push(-(lo - c));
        }
        let mut a_hover = vec![0.0; m];
        for (i, ah) in a_hover.iter_mut().enumerate() {
            *ah = (0..n).map(|c| a[i * n + c] * p0).sum();
        }
        // A row the hover point already fails (a start on the workspace's boundary, up to
        // rounding) is relaxed to where the hover point is, so the pull-back always works.
        for i in 0..m {
            if a_hover[i] > b[i] {
                if a_hover[i] - b[i] > 1e-9 * (1.0 + b[i].abs()) {
                    return Err(format!(
                        "the start {p0} violates {} by {}",
                        if rows[i / 2].3 {
                            "a kinematic limit"
                        } else {
                            "the workspace"
                        },
                        a_hover[i] - b[i]
                    ));
                }
                b[i] = a_hover[i];
            }
        }
        let pairs = m / 2;
        let cols = (0..n * pairs)
            .map(|j| a[2 * (j % pairs) * n + j / pairs])
            .collect();
        Ok(Rows {
            n,
            a: a.into(),
            cols,
            b: b.into(),
            p0,
            a_hover: a_hover.into(),
        })
    }

    /// Makes these rows hold `other`'s copy of `A` if it is the same, bit for bit, and
    /// `other`'s copies of `b` and `A` times the hover point if those are (then nothing else
    /// changes); returns whether `A` was.
    pub fn share(&mut self, other: &Rows) -> bool {
        let same = self.n == other.n && share_run(&mut self.a, &other.a);
        if same {
            self.cols = Arc::clone(&other.cols);
        }
        if self.p0.to_bits() == other.p0.to_bits() && share_run(&mut self.b, &other.b) {
            share_run(&mut self.a_hover, &other.a_hover);
        }
        same
    }

    /// The bits of `b` and of `A` times the hover point (what [`Rows::share`] compares to
    /// share them).
    pub(crate) fn bound_bits(&self) -> impl Iterator<Item = u64> + '_ {
        self.b
            .iter()
            .chain(self.a_hover.iter())
            .map(|x| x.to_bits())
    }

    /// Makes every one of `rows` hold one copy of each distinct `A` among them
    /// ([`Rows::share`]).
    pub fn share_all<'r>(rows: impl IntoIterator<Item = &'r mut Rows>) {
        let mut distinct: Vec<Rows> = Vec::new();
        for r in rows {
            if !distinct.iter().any(|d| r.share(d)) {
                distinct.push(r.clone());
            }
        }
    }

    /// `b` (for tests of [`Rows::share`]).
    #[cfg(test)]
    pub(crate) fn bound_data(&self) -> &[f64] {
        &self.b
    }

    /// `A` (for tests of [`Rows::share`]).
    #[cfg(test)]
    pub(crate) fn row_data(&self) -> &[f64] {
        &self.a
    }

    /// The number of waypoints per axis (the variables).
    pub fn dim(&self) -> usize {
        self.n
    }

    /// The hover point: every waypoint at the start (feasible).
    pub fn hover(&self) -> Vec<f64> {
        vec![self.p0; self.n]
    }

    /// The polytope as the active-set method takes it: each pair of sides as one two-sided
    /// row.
    pub fn polytope(&self) -> Polytope {
        let n = self.n;
        let pairs = self.b.len() / 2;
        let mut rows = Vec::with_capacity(pairs * n);
        let (mut lo, mut hi) = (Vec::with_capacity(pairs), Vec::with_capacity(pairs));
        for i in 0..pairs {
            rows.extend_from_slice(&self.a[2 * i * n..(2 * i + 1) * n]);
            hi.push(self.b[2 * i]);
            lo.push(-self.b[2 * i + 1]);
        }
        Polytope::new(n, &rows, &lo, &hi)
    }

    /// The projection as one dense clarabel QP: `min ½‖x‖² − zᵀx` s.t. `A x ≤ b`.
    pub fn dense_clarabel(
        &self,
        settings: DefaultSettings<f64>,
    ) -> Result<DefaultSolver<f64>, String> {
        let n = self.n;
        let m = self.b.len();
        let (mut ti, mut tj, mut tv) = (Vec::new(), Vec::new(), Vec::new());
        for i in 0..m {
            for c in 0..n {
                let v = self.a[i * n + c];
                if v != 0.0 {
                    ti.push(i);
                    tj.push(c);
                    tv.push(v);
                }
            }
        }
        let amat = CscMatrix::new_from_triplets(m, n, ti, tj, tv);
        let p = CscMatrix::new(n, n, (0..=n).collect(), (0..n).collect(), vec![1.0; n]);
        DefaultSolver::new(
            &p,
            &vec![0.0; n],
            &amat,
            &self.b,
            &[NonnegativeConeT(m)],
            settings,
        )
        .map_err(|e| format!("clarabel rejected the subproblem: {e}"))
    }

    /// Moves `x` towards the hover point until `A x ≤ b` holds row by row.
    pub fn pull_back(&self, x: &mut [f64]) {
        self.pull_back_with(x, &mut Vec::new());
    }

    /// [`Rows::pull_back`] with a scratch buffer for the rows' products.
    pub fn pull_back_with(&self, x: &mut [f64], prods: &mut Vec<f64>) {
        let mut theta: f64 = 1.0;
        let mut violated = false;
        // Rows come in pairs, the upper row and the lower one negated (exactly, by
        // [`Rows::new`]): the lower row's product is `−r` to the bit (negation is exact and
        // rounding symmetric), so each pair takes one product. The products are [`dot`]'s,
        // summed left to right from −0, all pairs side by side one column at a time.
        let pairs = self.b.len() / 2;
        prods.clear();
        prods.resize(pairs, -0.0);
        for (col, &xc) in self.cols.chunks_exact(pairs.max(1)).zip(x.iter()) {
            for (o, &r) in prods.iter_mut().zip(col) {
                *o += r * xc;
            }
        }
        for (i, &r) in prods.iter().enumerate() {
            for (side, r) in [(2 * i, r), (2 * i + 1, -r)] {
                let (b, h) = (self.b[side], self.a_hover[side]);
                if r > b {
                    // h <= b by construction; r(θ) = h + θ (r - h).
                    theta = theta.min(((b - h) / (r - h)).max(0.0));
                    violated = true;
                }
            }
        }
        if !violated {
            return;
        }
        // (a violation of an ulp gives θ = 1 after rounding)
        theta = theta.min(1.0 - f64::EPSILON);
        // The shrunk point can still miss a row by rounding: shrink a little more until no
        // row is violated as computed (the hover point itself, θ = 0, satisfies them all).
        let orig = x.to_vec();
        let mut margin = 1e-15;
        loop {
            for (x, o) in x.iter_mut().zip(&orig) {
                *x = self.p0 + theta * (o - self.p0);
            }
            if theta == 0.0 || self.violation(x) <= 0.0 {
                return;
            }
            theta = if margin < 1e-3 {
                theta * (1.0 - margin)
            } else {
                0.0
            };
            margin *= 16.0;
        }
    }

    /// The largest violation of the workspace rows of `A x ≤ b`, m (≤ 0 when inside).
    pub fn workspace_violation(&self, x: &[f64]) -> f64 {
        let n = self.n;
        // Rows: 2 per velocity and 2 per acceleration limit (4n), then the workspace.
        (4 * n..self.b.len())
            .map(|i| (0..n).map(|c| self.a[i * n + c] * x[c]).sum::<f64>() - self.b[i])
            .fold(f64::NEG_INFINITY, f64::max)
    }

    /// The largest violation of `A x ≤ b` (≤ 0 when feasible).
    pub fn violation(&self, x: &[f64]) -> f64 {
        self.a
            .chunks_exact(self.n.max(1))
            .zip(self.b.iter())
            .map(|(row, b)| dot(row, x) - b)
            .fold(f64::NEG_INFINITY, f64::max)
    }

    /// `½‖x − z‖²`.
    pub fn objective(x: &[f64], z: &[f64]) -> f64 {
        0.5 * x.iter().zip(z).map(|(x, z)| (x - z) * (x - z)).sum::<f64>()
    }
}

/// `a · b`, summed left to right (the order every row of this module is evaluated in).
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(a, b)| a * b).sum()
}

/// How FBDL's projections are solved.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Projector {
    /// The dense active-set method of [`super::active_set`], warm-started; clarabel only when
    /// it fails.
    #[default]
    ActiveSet,
    /// Clarabel's interior-point method on the banded (lifted) form, every time.
    Clarabel,
}

impl Projector {
    /// The name used by `--projection` and in plan.json.
    pub fn name(self) -> &'static str {
        match self {
            Projector::ActiveSet => "active-set",
            Projector::Clarabel => "clarabel",
        }
    }
}

/// How a projection was solved.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Solved {
    /// The point was inside the polytope already: no solve.
    Inside,
    /// By the active-set method.
    ActiveSet,
    /// By clarabel (the `clarabel` projector).
    Clarabel,
    /// By clarabel after the active-set method failed this way.
    Fallback(Failure),
}

/// What a projection did.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Outcome {
    /// Solved, and pulled back onto the polytope exactly.
    Solved(Solved),
    /// Every solver failed, the last with this status (see [`super::QpFailures`]); the answer
    /// is the current point, unchanged.
    Failed(String),
}

/// The clarabel solvers of the `clarabel` projector: the workspace at the segment ends only,
/// and at every sample (solved only when the first answer leaves it).
struct Lifted {
    relaxed: DefaultSolver<f64>,
    full: Option<DefaultSolver<f64>>,
}

/// One agent's projection on one axis.
pub struct AxisQp {
    rows: Rows,
    active: Option<ActiveSet>,
    lifted: Option<Lifted>,
    /// The dense clarabel QP the active-set method falls back to, built on first use.
    fallback: Option<DefaultSolver<f64>>,
    q: Vec<f64>,
}

impl AxisQp {
    /// The projection for start coordinate `p0` on one axis, solved by `projector`.
    pub fn new(
        map: &SplineMap,
        p0: f64,
        lim: &Limits,
        projector: Projector,
    ) -> Result<AxisQp, String> {
        let rows = Rows::new(map, p0, lim)?;
        let n = rows.n;
        let (active, lifted, q) = match projector {
            Projector::ActiveSet => (Some(ActiveSet::new(rows.polytope())), None, vec![0.0; n]),
            Projector::Clarabel => {
                let settings = clarabel_settings(QpKind::Projection);
                let build = |all_samples: bool| {
                    let (p, amat, cones, bl) = lifted(map, p0, lim, all_samples);
                    DefaultSolver::new(&p, &vec![0.0; 2 * n], &amat, &bl, &cones, settings.clone())
                        .map_err(|e| format!("clarabel rejected the subproblem: {e}"))
                };
                let relaxed = build(false)?;
                let full = if lim.workspace.is_some() {
                    Some(build(true)?)
                } else {
                    None
                };
                (None, Some(Lifted { relaxed, full }), vec![0.0; 2 * n])
            }
        };
        Ok(AxisQp {
            rows,
            active,
            lifted,
            fallback: None,
            q,
        })
    }

    /// Its rows.
    pub fn rows(&self) -> &Rows {
        &self.rows
    }

    /// Makes this projection hold `other`'s copies of the constraint matrices where they
    /// are the same, bit for bit ([`Rows::share`], [`Polytope::share`]): the same answers
    /// from less memory. Returns whether every matrix was shared.
    pub fn share(&mut self, other: &AxisQp) -> bool {
        self.share_with(&other.rows, other.active.as_ref().map(|a| a.polytope()))
    }

    /// [`AxisQp::share`] with the rows and the active-set polytope (if any) given apart.
    pub fn share_with(&mut self, rows: &Rows, poly: Option<&Polytope>) -> bool {
        let shared = self.rows.share(rows);
        let poly = match (self.active.as_mut(), poly) {
            (Some(a), Some(p)) => a.share(p),
            (None, None) => true,
            _ => false,
        };
        shared && poly
    }

    /// The bits of its bounds (the rows' and the polytope's, [`Rows::share`],
    /// [`Polytope::share`]): projections with the same can share them.
    pub fn bound_bits(&self) -> Vec<u64> {
        let poly = self.active.as_ref().map(|a| a.polytope());
        (self.rows.bound_bits())
            .chain(poly.into_iter().flat_map(|p| p.bound_bits()))
            .collect()
    }

    /// What [`AxisQp::share_with`] takes: its rows and polytope (reference-counted copies).
    pub fn matrices(&self) -> (Rows, Option<Polytope>) {
        (
            self.rows.clone(),
            self.active.as_ref().map(|a| a.polytope().clone()),
        )
    }

    /// Projects `z` onto the polytope, writing the answer to `out`; `current` (a feasible
    /// point) is the answer when every solver fails.
    pub fn project(&mut self, z: &[f64], current: &[f64], out: &mut [f64]) -> Outcome {
        let how = if let Some(active) = self.active.as_mut() {
            match active.project(z, out) {
                Ok(stats) if stats.inside => Solved::Inside,
                Ok(_) => Solved::ActiveSet,
                Err(failure) => {
                    if let Err(status) = self.solve_fallback(z, out) {
                        out.copy_from_slice(current);
                        return Outcome::Failed(status);
                    }
                    Solved::Fallback(failure)
                }
            }
        } else {
            if let Err(status) = self.solve_lifted(z, out) {
                out.copy_from_slice(current);
                return Outcome::Failed(status);
            }
            Solved::Clarabel
        };
        let mut prods = PRODS.take();
        self.rows.pull_back_with(out, &mut prods);
        PRODS.set(prods);
        Outcome::Solved(how)
    }

    fn solve_fallback(&mut self, z: &[f64], out: &mut [f64]) -> Result<(), String> {
        if self.fallback.is_none() {
            self.fallback = Some(
                self.rows
                    .dense_clarabel(clarabel_settings(QpKind::Projection))?,
            );
        }
        let solver = self.fallback.as_mut().expect("built above");
        for (q, z) in self.q.iter_mut().zip(z) {
            *q = -z;
        }
        solve(solver, &self.q, out)
    }

    fn solve_lifted(&mut self, z: &[f64], out: &mut [f64]) -> Result<(), String> {
        let lifted = self.lifted.as_mut().expect("the clarabel projector");
        for (q, z) in self.q.iter_mut().zip(z) {
            *q = -z;
        }
        // (the velocity variables have no linear cost: q[n..] stays 0)
        // The relaxation first: when its answer is inside the workspace at every sample it
        // is the projection onto the full polytope too.
        solve(&mut lifted.relaxed, &self.q, out)?;
        if let Some(full) = lifted.full.as_mut()
            && self.rows.workspace_violation(out) > WORKSPACE_SLACK
        {
            solve(full, &self.q, out)?;
        }
        Ok(())
    }
}

/// Whether clarabel's answer can be used: solved (or almost) and finite. Else the status
/// it failed with: clarabel's (`MaxIterations`, `NumericalError`, ...), or `NonFinite`.
pub(super) fn solved(sol: &clarabel::solver::DefaultSolution<f64>) -> Result<(), String> {
    if !matches!(
        sol.status,
        SolverStatus::Solved | SolverStatus::AlmostSolved
    ) {
        return Err(format!("{:?}", sol.status));
    }
    if !sol.x.iter().all(|x| x.is_finite()) {
        return Err("NonFinite".into());
    }
    Ok(())
}

/// Sets `q`, solves, and copies the waypoints of the answer to `out`; the status on failure.
// `&Vec`: clarabel's `update_q` takes a sized container.
#[allow(clippy::ptr_arg)]
fn solve(solver: &mut DefaultSolver<f64>, q: &Vec<f64>, out: &mut [f64]) -> Result<(), String> {
    if solver.update_q(q).is_err() {
        return Err("UpdateRejected".into());
    }
    solver.solve();
    let sol = &solver.solution;
    solved(sol)?;
    out.copy_from_slice(&sol.x[..out.len()]);
    Ok(())
}

/// The QP clarabel solves: the same polytope written with the waypoint velocities as extra
/// variables, `x = [p¹ .. p^N, v¹ .. v^N]`, tied by `v^{j+1} = 15/(8τ)(p^{j+1} - p^j) - 7/8 v^j`.
/// Every row then touches at most three variables (a sample on segment `j` is
/// `(1 - S) p^j + S p^{j+1} + (t - τS) v^j`), so the KKT system is banded instead of dense.
/// Workspace rows that the velocity limit already implies (`|p(t) - p⁰| ≤ v_max t` cannot
/// reach the bound by time `t`) are left out; the dense check in [`AxisQp::pull_back`] keeps
/// all of them.
pub fn lifted(
    map: &SplineMap,
    p0: f64,
    lim: &Limits,
    all_samples: bool,
) -> (
    CscMatrix<f64>,
    CscMatrix<f64>,
    Vec<clarabel::solver::SupportedConeT<f64>>,
    Vec<f64>,
) {
    use clarabel::solver::ZeroConeT;
    let n = map.segments;
    let tau = map.tau;
    // Variable indices: p^j (j >= 1) at j - 1; v^j (j >= 1) at n + j - 1; p^0 and v^0 = 0 are constants.
    let pv = |j: usize| if j == 0 { None } else { Some(j - 1) };
    let vv = |j: usize| if j == 0 { None } else { Some(n + j - 1) };
    let (mut ti, mut tj, mut tv) = (Vec::new(), Vec::new(), Vec::new());
    let mut b = Vec::new();
    let mut row = 0;
    // Adds `Σ c_i x_i + (constant from p^0) ⋈ rhs` with the p^0 terms moved to the right.
    let mut push = |terms: &[(Option<usize>, f64, bool)], rhs: f64, b: &mut Vec<f64>| {
        let mut r = rhs;
        for &(var, c, is_p0) in terms {
            match var {
                Some(i) => {
                    ti.push(row);
                    tj.push(i);
                    tv.push(c);
                }
                None => {
                    if is_p0 {
                        r -= c * p0;
                    }
                }
            }
        }
        b.push(r);
        row += 1;
    };
    // Equalities: v^{j+1} - 15/(8τ) p^{j+1} + 15/(8τ) p^j + 7/8 v^j = 0.
    let k3 = 15.0 / (8.0 * tau);
    for j in 0..n {
        push(
            &[
                (vv(j + 1), 1.0, false),
                (pv(j + 1), -k3, true),
                (pv(j), k3, j == 0),
                (vv(j), 0.875, false),
            ],
            0.0,
            &mut b,
        );
    }
    let mut ineq = 0;
    // Velocity: v^j <= hi, -v^j <= -lo.
    for j in 1..=n {
        push(&[(vv(j), 1.0, false)], lim.vel.1 - tight(lim.vel.1), &mut b);
        push(
            &[(vv(j), -1.0, false)],
            -(lim.vel.0 + tight(lim.vel.0)),
            &mut b,
        );
        ineq += 2;
    }
    // Acceleration: D_j = p^{j+1} - p^j - τ v^j in [a_lo/K4, a_hi/K4].
    let (dlo, dhi) = (lim.acc.0 / k4(tau), lim.acc.1 / k4(tau));
    for j in 0..n {
        let t = [
            (pv(j + 1), 1.0, false),
            (pv(j), -1.0, j == 0),
            (vv(j), -tau, false),
        ];
        push(&t, dhi - tight(dhi), &mut b);
        push(&t.map(|(v, c, p)| (v, -c, p)), -(dlo + tight(dlo)), &mut b);
        ineq += 2;
    }
    // Workspace, at every sample after the first.
    if let Some((lo, hi)) = lim.workspace {
        let vmax = lim.vel.1.max(-lim.vel.0);
        for k in 1..map.samples {
            if !all_samples && k % map.per_segment != 0 {
                continue;
            }
            let t = k as f64 * map.dt;
            let j = ((k - 1) / map.per_segment).min(n - 1);
            let tl = t - j as f64 * tau;
            let (s0, _, _) = super::super::traj::spline::shape(tl / tau);
            let terms = [
                (pv(j), 1.0 - s0, j == 0),
                (pv(j + 1), s0, false),
                (vv(j), tl - tau * s0, false),
            ];
            if p0 + vmax * t > hi {
                push(&terms, hi, &mut b);
                ineq += 1;
            }
            if p0 - vmax * t < lo {
                push(&terms.map(|(v, c, p)| (v, -c, p)), -lo, &mut b);
                ineq += 1;
            }
        }
    }
    let amat = CscMatrix::new_from_triplets(row, 2 * n, ti, tj, tv);
    // P = I on the positions, 0 on the velocities (upper triangle, as clarabel wants).
    let colptr: Vec<usize> = (0..=2 * n).map(|c| c.min(n)).collect();
    let p = CscMatrix::new(2 * n, 2 * n, colptr, (0..n).collect(), vec![1.0; n]);
    (p, amat, vec![ZeroConeT(n), NonnegativeConeT(ineq)], b)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reach_avoid_axis(projector: Projector) -> (AxisQp, usize) {
        let map = SplineMap::new(8, 1.0, 0.05);
        let lim = Limits {
            vel: (-0.75, 0.75),
            acc: (-1.0, 1.0),
            workspace: Some((-2.0, 2.0)),
        };
        (AxisQp::new(&map, 0.5, &lim, projector).unwrap(), 8)
    }

    #[test]
    fn shared_matrices_give_the_same_answers_and_other_rows_are_not_shared() {
        let map = SplineMap::new(8, 1.0, 0.05);
        let lim = |ws: Option<(f64, f64)>| Limits {
            vel: (-0.75, 0.75),
            acc: (-1.0, 1.0),
            workspace: ws,
        };
        let ws = Some((-2.0, 2.0));
        let a = AxisQp::new(&map, 0.5, &lim(ws), Projector::ActiveSet).unwrap();
        let mut b = AxisQp::new(&map, -1.2, &lim(Some((-3.0, 1.0))), Projector::ActiveSet).unwrap();
        let mut own =
            AxisQp::new(&map, -1.2, &lim(Some((-3.0, 1.0))), Projector::ActiveSet).unwrap();
        assert!(!Arc::ptr_eq(&a.rows.a, &b.rows.a));
        assert!(b.share(&a), "the same map: the same rows");
        assert!(Arc::ptr_eq(&a.rows.a, &b.rows.a) && Arc::ptr_eq(&a.rows.cols, &b.rows.cols));
        let (pa, pb) = (a.active.as_ref().unwrap(), b.active.as_ref().unwrap());
        assert!(std::ptr::eq(
            pa.polytope().row_data(),
            pb.polytope().row_data()
        ));
        // Rows without a workspace, or of another map, are other matrices.
        let mut c = AxisQp::new(&map, 0.5, &lim(None), Projector::ActiveSet).unwrap();
        assert!(!c.share(&a));
        let other = SplineMap::new(8, 1.5, 0.05);
        let mut d = AxisQp::new(&other, 0.5, &lim(ws), Projector::ActiveSet).unwrap();
        assert!(!d.share(&a));
        assert!(!Arc::ptr_eq(&a.rows.a, &d.rows.a));
        // The bounds are shared by a projection with the same start and limits only.
        let lower = |q: &AxisQp| q.active.as_ref().unwrap().polytope().lower_data().as_ptr();
        assert!(!Arc::ptr_eq(&a.rows.b, &b.rows.b) && lower(&a) != lower(&b));
        let mut twin =
            AxisQp::new(&map, -1.2, &lim(Some((-3.0, 1.0))), Projector::ActiveSet).unwrap();
        assert!(!Arc::ptr_eq(&twin.rows.b, &b.rows.b) && lower(&twin) != lower(&b));
        assert_eq!(twin.bound_bits(), b.bound_bits());
        assert_ne!(a.bound_bits(), b.bound_bits());
        assert!(twin.share(&b));
        assert!(
            Arc::ptr_eq(&twin.rows.b, &b.rows.b)
                && Arc::ptr_eq(&twin.rows.a_hover, &b.rows.a_hover)
        );
        assert_eq!(lower(&twin), lower(&b));
        // The shared projections answer what their own matrices answer, bit for bit, warm
        // starts included.
        let n = map.segments;
        let current = b.rows().hover();
        for t in 0..50 {
            let z: Vec<f64> = (0..n)
                .map(|j| -1.2 + (0.37 * (t * n + j) as f64).sin() * 0.4 * (j + 1) as f64)
                .collect();
            let (mut x, mut y, mut w) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
            let mine = own.project(&z, &current, &mut y);
            assert_eq!(b.project(&z, &current, &mut x), mine);
            assert_eq!(twin.project(&z, &current, &mut w), mine);
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&x), bits(&y), "point {t}");
            assert_eq!(bits(&w), bits(&y), "point {t}");
        }
    }

    #[test]
    fn the_fallback_solves_what_the_active_set_method_gives_up_on() {
        let (mut reference, n) = reach_avoid_axis(Projector::ActiveSet);
        let (mut qp, _) = reach_avoid_axis(Projector::ActiveSet);
        qp.active.as_mut().unwrap().set_step_limit(Some(0));
        let z: Vec<f64> = (0..n).map(|j| 0.5 + 0.6 * (j + 1) as f64).collect();
        let current = reference.rows().hover();
        let (mut exact, mut out) = (vec![0.0; n], vec![0.0; n]);
        assert_eq!(
            reference.project(&z, &current, &mut exact),
            Outcome::Solved(Solved::ActiveSet)
        );
        assert_eq!(
            qp.project(&z, &current, &mut out),
            Outcome::Solved(Solved::Fallback(Failure::StepLimit))
        );
        assert!(qp.rows().violation(&out) <= 0.0);
        for (a, b) in out.iter().zip(&exact) {
            assert!((a - b).abs() < 1e-5, "{out:?} vs {exact:?}");
        }
        // A point inside needs no step, so no fallback.
        let inside: Vec<f64> = (0..n).map(|j| 0.5 + 0.01 * j as f64).collect();
        assert_eq!(
            qp.project(&inside, &current, &mut out),
            Outcome::Solved(Solved::Inside)
        );
        assert_eq!(out, inside);
    }

    #[test]
    fn a_non_finite_point_keeps_the_current_one() {
        let (mut qp, n) = reach_avoid_axis(Projector::ActiveSet);
        let current = qp.rows().hover();
        let mut out = vec![0.0; n];
        let z = vec![f64::NAN; n];
        assert!(matches!(
            qp.project(&z, &current, &mut out),
            Outcome::Failed(_)
        ));
        assert_eq!(out, current);
    }
}
