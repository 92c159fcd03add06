//! The per-agent subproblem of Algorithm 1, line 6: a Euclidean projection onto the agent's
//! polytope, one small QP per axis, solved with clarabel.
//!
//! With `f_d(y) = -∇ᵀ(y - y₀) + α/2 ‖y - y₀‖²` (FBDL eq. 3) the minimiser over `Y_d` is the
//! projection of `z = y₀ + ∇/α` onto `Y_d`, and `Y_d = Y_x × Y_y × Y_z`, so each axis is a QP
//! `min ½‖x‖² - zᵀx  s.t.  A x ≤ b` in the waypoints `p¹ .. p^N` of that axis (`p⁰` is the
//! fixed start). The rows are:
//!
//! - velocity: `v^{j+1} ∈ [v_min, v_max]` for `j = 0 .. N-1` — with `v⁰ = 0` this is FBDL eq. 8's
//!   velocity interval on `Δ_j = p^{j+1} - p^j`, since the speed on a segment moves
//!   monotonically from `v^j` to `v^{j+1}` (fbl-notes §3.1);
//! - acceleration: `Δ_j - τ v^j ∈ [a_min/K4(t'), a_max/K4(t')]`, `K4(t') = 5/(√3 τ²)`
//!   (eq. 8 with the `t' = argmax K4` typo fixed);
//! - workspace: every sampled position after the first, `L_p[k]·p ∈ [lo, hi]`.
//!
//! The solver is built once per agent and axis; an iteration only changes `q = -z`. An
//! interior-point answer is feasible to about 1e-8, so every answer is pulled back towards the
//! hover point (all waypoints at the start, strictly feasible for the kinematic rows) until
//! it satisfies every row exactly; the kinematic rows are tightened by 1e-9 relative so the
//! bounds hold in continuous time after rounding.

use crate::traj::SplineMap;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus};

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

/// One agent's projection on one axis.
pub struct AxisQp {
    n: usize,
    /// Dense rows `A` (`m × n`, row-major) and right-hand sides `b` of `A x ≤ b`.
    a: Vec<f64>,
    b: Vec<f64>,
    /// The start: the hover point is `x = p⁰` everywhere.
    p0: f64,
    /// `A` times the hover point.
    a_hover: Vec<f64>,
    q: Vec<f64>,
    /// The polytope with the workspace imposed at the waypoints only (segment ends).
    solver: DefaultSolver<f64>,
    /// With the workspace at every sample: solved only when the first answer leaves it.
    full: Option<DefaultSolver<f64>>,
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
/// answer is pulled back onto the polytope exactly afterwards ([`AxisQp::pull_back`]). The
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

/// What a projection did.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Outcome {
    /// Solved (possibly pulled back onto the polytope by rounding).
    Solved,
    /// The solver failed, with this status (see [`super::QpFailures`]); the answer is the
    /// current point, unchanged.
    Failed(String),
}

impl AxisQp {
    /// The QP for start coordinate `p0` on one axis.
    pub fn new(map: &SplineMap, p0: f64, lim: &Limits) -> Result<AxisQp, String> {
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
        let settings = clarabel_settings(QpKind::Projection);
        let build = |all_samples: bool| {
            let (p, amat, cones, bl) = lifted(map, p0, lim, all_samples);
            DefaultSolver::new(&p, &vec![0.0; 2 * n], &amat, &bl, &cones, settings.clone())
                .map_err(|e| format!("clarabel rejected the subproblem: {e}"))
        };
        let solver = build(false)?;
        let full = if lim.workspace.is_some() {
            Some(build(true)?)
        } else {
            None
        };
        let q = vec![0.0; 2 * n];
        Ok(AxisQp {
            n,
            a,
            b,
            p0,
            a_hover,
            q,
            solver,
            full,
        })
    }

    /// Projects `z` onto the polytope, writing the answer to `out`; `current` (a feasible
    /// point) is the answer when the solver fails.
    pub fn project(&mut self, z: &[f64], current: &[f64], out: &mut [f64]) -> Outcome {
        for (q, z) in self.q.iter_mut().zip(z) {
            *q = -z;
        }
        // (the velocity variables have no linear cost: q[n..] stays 0)
        // The relaxation first: when its answer is inside the workspace at every sample it
        // is the projection onto the full polytope too.
        if let Err(status) = solve(&mut self.solver, &self.q, out) {
            out.copy_from_slice(current);
            return Outcome::Failed(status);
        }
        let outside = self.full.is_some() && self.workspace_violation(out) > WORKSPACE_SLACK;
        if let Some(full) = self.full.as_mut().filter(|_| outside) {
            if let Err(status) = solve(full, &self.q, out) {
                out.copy_from_slice(current);
                return Outcome::Failed(status);
            }
        }
        self.pull_back(out);
        Outcome::Solved
    }

    /// Moves `x` towards the hover point until `A x ≤ b` holds row by row.
    pub fn pull_back(&self, x: &mut [f64]) {
        let n = self.n;
        let mut theta: f64 = 1.0;
        for (i, (&b, &h)) in self.b.iter().zip(&self.a_hover).enumerate() {
            let r: f64 = (0..n).map(|c| self.a[i * n + c] * x[c]).sum();
            if r > b {
                // h <= b by construction; r(θ) = h + θ (r - h).
                theta = theta.min(((b - h) / (r - h)).max(0.0));
            }
        }
        if theta < 1.0 {
            for x in x.iter_mut() {
                *x = self.p0 + theta * (*x - self.p0);
            }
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
        let n = self.n;
        self.b
            .iter()
            .enumerate()
            .map(|(i, b)| (0..n).map(|c| self.a[i * n + c] * x[c]).sum::<f64>() - b)
            .fold(f64::NEG_INFINITY, f64::max)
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
pub(super) fn lifted(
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
