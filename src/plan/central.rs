//! The centralized baseline (`stlc plan --solver centralized`): problem (2) of the FBDL paper
//! solved jointly over every agent's waypoints by sequential quadratic programming, as
//! Fly-by-Logic did with IPOPT, on the same polytope and the same smooth robustness as FBDL.
//!
//! The constraints are linear, so every iterate stays feasible and SQP is a projected
//! quasi-Newton method:
//!
//! 1. at the iterate `y` with gradient `g = ∇ρ̃(y)`, the QP
//!    `max gᵀd − ½ dᵀBd  s.t.  y + d ∈ Y` (every agent's polytope, workspace at every sample)
//!    is solved with clarabel;
//! 2. a backtracking (Armijo) line search on the smooth robustness along `d`, from step 1,
//!    halving up to 30 times (`y + t d ∈ Y` for `t ∈ [0, 1]` by convexity);
//! 3. `B` is a limited-memory BFGS matrix of the last [`MEMORY`] steps, Powell-damped so it
//!    stays positive definite on this non-concave objective, with `B₀ = σI`,
//!    `σ = rᵀr / sᵀr` of the newest pair (`‖g‖∞ / 0.5 m` before the first step).
//!
//! `B = σI + Q(Λ − σI)Qᵀ` with `Q` orthonormal (`n × r`, `r ≤ 2·MEMORY`), so the QP keeps
//! sparse: with `z = Qᵀx` and `w = x − Qz`, `xᵀBx = σ‖w‖² + Σ λᵢ zᵢ²`, two extra blocks of
//! variables tied by equalities, and a diagonal objective.
//!
//! Stopping rule (a local optimum): the predicted ascent `gᵀd` of the QP step is below
//! [`SqpSettings::tol`] (first-order stationarity on the polytope); or no step along `d`
//! increases the smooth robustness even after a restart of the memory; or the iteration
//! limit. As for FBDL, the plan is the iterate with the best *exact* robustness, and `T_sat`
//! is the time to the first iterate with positive exact robustness.

use super::qp::{AxisQp, lifted, solved};
use super::{HistoryEntry, Plan, PlanError, Problem, Progress, StopReason};
use crate::ir::{Evaluator, Signals};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SupportedConeT, ZeroConeT,
};
use nalgebra::{DMatrix, DVector, SymmetricEigen};
use std::collections::VecDeque;
use std::time::Instant;

/// Steps kept by the limited-memory Hessian (IPOPT's default is 6; Fly-by-Logic's setting is
/// not published).
pub const MEMORY: usize = 10;
/// Default iteration limit of the centralized solver.
pub const DEFAULT_MAX_ITER: usize = 500;
/// Default stationarity tolerance on the predicted ascent `gᵀd`, m.
pub const DEFAULT_TOL: f64 = 1e-7;

/// Settings of the centralized solver.
#[derive(Clone, Debug, PartialEq)]
pub struct SqpSettings {
    /// Smoothing constant `k`.
    pub k: f64,
    /// Iteration limit.
    pub max_iter: usize,
    /// Stop when the predicted ascent of the QP step is below this, m.
    pub tol: f64,
}

impl Default for SqpSettings {
    fn default() -> Self {
        SqpSettings {
            k: crate::ir::DEFAULT_K,
            max_iter: DEFAULT_MAX_ITER,
            tol: DEFAULT_TOL,
        }
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// `B = σI + Q(Λ − σI)Qᵀ`.
struct Metric {
    sigma: f64,
    /// Columns of `Q`.
    q: Vec<Vec<f64>>,
    lambda: Vec<f64>,
}

impl Metric {
    fn scaled(sigma: f64) -> Metric {
        Metric {
            sigma,
            q: Vec::new(),
            lambda: Vec::new(),
        }
    }

    fn apply(&self, x: &[f64], out: &mut [f64]) {
        for (o, x) in out.iter_mut().zip(x) {
            *o = self.sigma * x;
        }
        for (q, l) in self.q.iter().zip(&self.lambda) {
            let c = (l - self.sigma) * dot(q, x);
            for (o, q) in out.iter_mut().zip(q) {
                *o += c * q;
            }
        }
    }

    /// The BFGS matrix of `pairs` (oldest first) from `σI`, in the basis their span.
    fn from_pairs(pairs: &VecDeque<(Vec<f64>, Vec<f64>)>, sigma: f64) -> Metric {
        let mut basis: Vec<Vec<f64>> = Vec::new();
        for v in pairs.iter().flat_map(|(s, r)| [s, r]) {
            let norm0 = dot(v, v).sqrt();
            let mut w = v.clone();
            // Gram-Schmidt twice is enough for orthogonality to rounding.
            for _ in 0..2 {
                for q in &basis {
                    let c = dot(q, &w);
                    for (w, q) in w.iter_mut().zip(q) {
                        *w -= c * q;
                    }
                }
            }
            let nw = dot(&w, &w).sqrt();
            if nw > 1e-10 * norm0 && nw > 0.0 {
                w.iter_mut().for_each(|x| *x /= nw);
                basis.push(w);
            }
        }
        let r = basis.len();
        if r == 0 {
            return Metric::scaled(sigma);
        }
        let coords = |v: &[f64]| DVector::from_iterator(r, basis.iter().map(|q| dot(q, v)));
        let mut b = DMatrix::<f64>::identity(r, r) * sigma;
        for (s, y) in pairs {
            let (sh, yh) = (coords(s), coords(y));
            let bs = &b * &sh;
            let (sbs, sy) = (sh.dot(&bs), sh.dot(&yh));
            if sbs > 0.0 && sy > 0.0 {
                b -= &bs * bs.transpose() / sbs;
                b += &yh * yh.transpose() / sy;
            }
        }
        let b = (&b + b.transpose()) * 0.5;
        let eig = SymmetricEigen::new(b);
        let n = basis[0].len();
        let q: Vec<Vec<f64>> = (0..r)
            .map(|c| {
                let mut col = vec![0.0; n];
                for (k, basis_k) in basis.iter().enumerate() {
                    let v = eig.eigenvectors[(k, c)];
                    for (o, x) in col.iter_mut().zip(basis_k) {
                        *o += v * x;
                    }
                }
                col
            })
            .collect();
        let lambda = eig
            .eigenvalues
            .iter()
            .map(|l| l.max(1e-12 * sigma))
            .collect();
        Metric { sigma, q, lambda }
    }
}

/// One (agent, axis) block of the polytope in clarabel's lifted form.
struct Block {
    /// `(row, col, value)` over `[p¹..p^N, v¹..v^N]`.
    triplets: Vec<(usize, usize, f64)>,
    b: Vec<f64>,
    eq: usize,
    ineq: usize,
}

fn blocks(p: &Problem, all_samples: bool) -> Vec<Block> {
    let mut out = Vec::new();
    for a in 0..p.agents() {
        for l in 0..3 {
            let (_, amat, cones, b) = lifted(&p.map, p.starts[a][l], &p.limits[a][l], all_samples);
            let mut triplets = Vec::with_capacity(amat.nzval.len());
            for c in 0..amat.n {
                for k in amat.colptr[c]..amat.colptr[c + 1] {
                    triplets.push((amat.rowval[k], c, amat.nzval[k]));
                }
            }
            let (mut eq, mut ineq) = (0, 0);
            for cone in &cones {
                match cone {
                    SupportedConeT::ZeroConeT(k) => eq += k,
                    SupportedConeT::NonnegativeConeT(k) => ineq += k,
                    _ => unreachable!("the lifted form has equalities and inequalities only"),
                }
            }
            out.push(Block {
                triplets,
                b,
                eq,
                ineq,
            });
        }
    }
    out
}

/// Solves `min ½xᵀBx − cᵀx  s.t.  x ∈ Y` (x: every block's waypoints `p¹..p^N`).
fn solve_qp(blocks: &[Block], n: usize, metric: &Metric, c: &[f64]) -> Option<Vec<f64>> {
    let nb = blocks.len();
    let npos = nb * n;
    let r = metric.q.len();
    let (w0, z0) = (nb * 2 * n, nb * 2 * n + npos);
    let nvar = z0 + r;
    let (mut ti, mut tj, mut tv) = (Vec::new(), Vec::new(), Vec::new());
    let mut rhs = Vec::new();
    let mut cones = Vec::new();
    let mut row = 0;
    for (bi, blk) in blocks.iter().enumerate() {
        for &(i, j, v) in &blk.triplets {
            ti.push(row + i);
            tj.push(bi * 2 * n + j);
            tv.push(v);
        }
        rhs.extend_from_slice(&blk.b);
        row += blk.b.len();
        cones.push(ZeroConeT(blk.eq));
        cones.push(NonnegativeConeT(blk.ineq));
    }
    let pos = |i: usize| (i / n) * 2 * n + i % n;
    // w − x + Qz = 0
    for i in 0..npos {
        ti.push(row);
        tj.push(w0 + i);
        tv.push(1.0);
        ti.push(row);
        tj.push(pos(i));
        tv.push(-1.0);
        for (k, q) in metric.q.iter().enumerate() {
            if q[i] != 0.0 {
                ti.push(row);
                tj.push(z0 + k);
                tv.push(q[i]);
            }
        }
        rhs.push(0.0);
        row += 1;
    }
    // Qᵀx − z = 0
    for (k, q) in metric.q.iter().enumerate() {
        for (i, &qi) in q.iter().enumerate() {
            if qi != 0.0 {
                ti.push(row);
                tj.push(pos(i));
                tv.push(qi);
            }
        }
        ti.push(row);
        tj.push(z0 + k);
        tv.push(-1.0);
        rhs.push(0.0);
        row += 1;
    }
    cones.push(ZeroConeT(npos + r));
    let amat = CscMatrix::new_from_triplets(row, nvar, ti, tj, tv);
    // Diagonal objective: σ on w, λ on z.
    let mut colptr = Vec::with_capacity(nvar + 1);
    let (mut rowval, mut nzval) = (Vec::new(), Vec::new());
    for col in 0..nvar {
        colptr.push(rowval.len());
        let d = if col >= z0 {
            metric.lambda[col - z0]
        } else if col >= w0 {
            metric.sigma
        } else {
            0.0
        };
        if d != 0.0 {
            rowval.push(col);
            nzval.push(d);
        }
    }
    colptr.push(rowval.len());
    let pmat = CscMatrix::new(nvar, nvar, colptr, rowval, nzval);
    let mut q = vec![0.0; nvar];
    for i in 0..npos {
        q[pos(i)] = -c[i];
    }
    let settings = DefaultSettings {
        verbose: false,
        max_threads: 1,
        max_iter: 200,
        iterative_refinement_enable: false,
        ..DefaultSettings::default()
    };
    let mut solver = DefaultSolver::new(&pmat, &q, &amat, &rhs, &cones, settings).ok()?;
    solver.solve();
    let sol = &solver.solution;
    solved(sol).then(|| (0..npos).map(|i| sol.x[pos(i)]).collect())
}

/// Runs the centralized solver on `p` from the hover point.
pub fn plan(
    p: &Problem,
    s: &SqpSettings,
    progress: &mut dyn FnMut(&Progress),
) -> Result<Plan, PlanError> {
    plan_from(p, s, &p.hover(), progress)
}

/// Runs the centralized solver on `p` from the waypoints `y0` (laid out as
/// [`Problem::hover`]; feasible, e.g. another plan's). FBDL's `--polish` starts it from FBDL's
/// plan.
pub fn plan_from(
    p: &Problem,
    s: &SqpSettings,
    y0: &[f64],
    progress: &mut dyn FnMut(&Progress),
) -> Result<Plan, PlanError> {
    if !(s.k > 0.0 && s.k.is_finite()) {
        return Err(PlanError::Setting(format!(
            "k must be positive, not {}",
            s.k
        )));
    }
    let agents = p.agents();
    let n1 = p.n1();
    let n = n1 - 1;
    let nb = agents * 3;
    let npos = nb * n;
    // Dense rows of every block, for the exact pull-back onto the polytope.
    let mut exact_rows = Vec::with_capacity(nb);
    for a in 0..agents {
        for l in 0..3 {
            exact_rows.push(
                AxisQp::new(&p.map, p.starts[a][l], &p.limits[a][l]).map_err(|why| {
                    PlanError::InfeasibleStart {
                        agent: p.names[a].clone(),
                        why: format!("on the {} axis, {why}", ["x", "y", "z"][l]),
                    }
                })?,
            );
        }
    }
    // As for FBDL's subproblems: the workspace at the waypoints only first, every sample
    // when that answer leaves it.
    let relaxed = blocks(p, false);
    let full = blocks(p, true);
    let has_workspace = p
        .limits
        .iter()
        .any(|l| l.iter().any(|a| a.workspace.is_some()));

    // y: every waypoint, [agent][axis][j]; x: the free ones (j >= 1), [block][j - 1].
    if y0.len() != p.hover().len() {
        return Err(PlanError::Setting(
            "the initial point has the wrong size".into(),
        ));
    }
    let mut y = y0.to_vec();
    let free = |i: usize| (i / n) * n1 + 1 + i % n;
    let t0 = Instant::now();
    let (mut qp_s, mut tape_s) = (0.0, 0.0);
    let mut ev = Evaluator::new(p.tape);
    let mut sig = p.signals(&y);
    let mut grad = Signals::zeros(agents, p.map.samples);
    let mut gbuf = vec![0.0; 3 * n1];
    // The smooth robustness and its gradient over the free waypoints at `y`.
    let mut eval = |y: &[f64], g: &mut Vec<f64>, tape_s: &mut f64| -> (f64, f64) {
        let tt = Instant::now();
        for a in 0..agents {
            p.fill_signals(a, &y[a * 3 * n1..(a + 1) * 3 * n1], &mut sig);
        }
        let f = ev.gradient(&sig, s.k, &mut grad);
        let e = ev.exact(&sig);
        for a in 0..agents {
            p.pull_gradient(a, &grad, &mut gbuf);
            for l in 0..3 {
                for j in 1..n1 {
                    g[(a * 3 + l) * n + j - 1] = gbuf[l * n1 + j];
                }
            }
        }
        *tape_s += tt.elapsed().as_secs_f64();
        (f, e)
    };
    let mut g = vec![0.0; npos];
    let (mut f, mut exact) = eval(&y, &mut g, &mut tape_s);
    let mut history = vec![HistoryEntry {
        iter: 0,
        robustness: exact,
        smooth_robustness: f,
        time_s: t0.elapsed().as_secs_f64(),
    }];
    let mut best = y.clone();
    let (mut best_r, mut best_iter) = (exact, 0);
    let (mut t_sat, mut sat_iter) = if exact > 0.0 {
        (Some(t0.elapsed().as_secs_f64()), Some(0))
    } else {
        (None, None)
    };
    progress(&Progress {
        iter: 0,
        robustness: exact,
        smooth_robustness: f,
        best: best_r,
        max_iter: s.max_iter,
    });

    let mut pairs: VecDeque<(Vec<f64>, Vec<f64>)> = VecDeque::new();
    let initial_sigma = |g: &[f64]| g.iter().fold(0.0f64, |m, x| m.max(x.abs())).max(1e-6) / 0.5;
    let mut sigma = initial_sigma(&g);
    let mut stop = StopReason::MaxIter;
    let mut iterations = 0;
    let mut qp_failures = 0;
    let mut restarted = false;
    let (mut by, mut c) = (vec![0.0; npos], vec![0.0; npos]);
    let mut g_new = vec![0.0; npos];
    let mut y_new = y.clone();
    // `max_iter` bounds the QPs solved; `iterations` counts the accepted steps.
    'outer: for _ in 1..=s.max_iter {
        let tq = Instant::now();
        let metric = Metric::from_pairs(&pairs, sigma);
        let x: Vec<f64> = (0..npos).map(|i| y[free(i)]).collect();
        metric.apply(&x, &mut by);
        for i in 0..npos {
            c[i] = by[i] + g[i];
        }
        let mut xh = solve_qp(&relaxed, n, &metric, &c);
        let outside = |xh: &[f64]| {
            exact_rows.iter().enumerate().any(|(b, rows)| {
                rows.workspace_violation(&xh[b * n..(b + 1) * n]) > super::qp::WORKSPACE_SLACK
            })
        };
        if has_workspace && xh.as_deref().is_none_or(outside) {
            xh = solve_qp(&full, n, &metric, &c);
        }
        let Some(mut xh) = xh else {
            qp_failures += 1;
            qp_s += tq.elapsed().as_secs_f64();
            stop = StopReason::SolverFailed;
            break;
        };
        for (b, rows) in exact_rows.iter().enumerate() {
            rows.pull_back(&mut xh[b * n..(b + 1) * n]);
        }
        qp_s += tq.elapsed().as_secs_f64();
        let d: Vec<f64> = xh.iter().zip(&x).map(|(a, b)| a - b).collect();
        let ascent = dot(&g, &d);
        if ascent <= s.tol {
            stop = StopReason::Converged;
            break;
        }
        // Armijo backtracking.
        let mut t = 1.0;
        let accepted = loop {
            y_new.copy_from_slice(&y);
            for i in 0..npos {
                y_new[free(i)] = x[i] + t * d[i];
            }
            let (fn_, en) = eval(&y_new, &mut g_new, &mut tape_s);
            if fn_ >= f + 1e-4 * t * ascent {
                break Some((fn_, en));
            }
            t *= 0.5;
            if t < 1e-9 {
                break None;
            }
        };
        let Some((fn_, en)) = accepted else {
            if restarted || pairs.is_empty() {
                stop = StopReason::LineSearch;
                break 'outer;
            }
            // Forget the curvature model once and retry from a scaled gradient step.
            pairs.clear();
            sigma = initial_sigma(&g);
            restarted = true;
            continue;
        };
        restarted = false;
        // BFGS pair for F = −ρ̃: s = Δx, yv = −Δg, Powell-damped.
        let sv: Vec<f64> = (0..npos).map(|i| t * d[i]).collect();
        let yv: Vec<f64> = (0..npos).map(|i| g[i] - g_new[i]).collect();
        let mut bs = vec![0.0; npos];
        metric.apply(&sv, &mut bs);
        let (sbs, sy) = (dot(&sv, &bs), dot(&sv, &yv));
        let rv: Vec<f64> = if sy >= 0.2 * sbs {
            yv
        } else {
            let th = 0.8 * sbs / (sbs - sy);
            (0..npos).map(|i| th * yv[i] + (1.0 - th) * bs[i]).collect()
        };
        let sr = dot(&sv, &rv);
        if sr > 0.0 {
            sigma = dot(&rv, &rv) / sr;
            pairs.push_back((sv, rv));
            if pairs.len() > MEMORY {
                pairs.pop_front();
            }
        }
        std::mem::swap(&mut y, &mut y_new);
        std::mem::swap(&mut g, &mut g_new);
        f = fn_;
        exact = en;
        iterations += 1;
        let it = iterations;
        let now = t0.elapsed().as_secs_f64();
        history.push(HistoryEntry {
            iter: it,
            robustness: exact,
            smooth_robustness: f,
            time_s: now,
        });
        if exact > 0.0 && t_sat.is_none() {
            t_sat = Some(now);
            sat_iter = Some(it);
        }
        if exact > best_r {
            best_r = exact;
            best_iter = it;
            best.copy_from_slice(&y);
        }
        progress(&Progress {
            iter: it,
            robustness: exact,
            smooth_robustness: f,
            best: best_r,
            max_iter: s.max_iter,
        });
    }
    let t_term = t0.elapsed().as_secs_f64();
    let signals = p.signals(&best);
    let robustness = ev.exact(&signals);
    let smooth_robustness = ev.smooth(&signals, s.k);
    let waypoints = p.waypoints_of(&best);
    Ok(Plan {
        waypoints,
        signals,
        robustness,
        smooth_robustness,
        delta: p.tape.delta(s.k),
        iterations,
        best_iter,
        t_sat,
        sat_iter,
        t_term,
        stop,
        qp_failures,
        qp_s,
        tape_s,
        history,
    })
}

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
            Polish::Unsatisfied => r <= 0.0,
            Polish::Always => true,
        }
    }
}

/// [`polish`] when `when` wants it for `first`; the plan, and whether it was polished.
pub fn polish_when(
    p: &Problem,
    first: Plan,
    when: Polish,
    s: &SqpSettings,
) -> Result<(Plan, bool), PlanError> {
    if when.wanted(first.robustness) {
        Ok((polish(p, first, s)?, true))
    } else {
        Ok((first, false))
    }
}

/// A final polish: the centralized solver started from `first`'s plan (FBDL's), run to a local
/// optimum. The result counts both: iterations and history follow on from `first`'s, times
/// are from the start of `first`, and the plan is the better of the two by exact robustness.
pub fn polish(p: &Problem, first: Plan, s: &SqpSettings) -> Result<Plan, PlanError> {
    let second = plan_from(p, s, &p.flat(&first.waypoints), &mut |_| {})?;
    let (it0, t0) = (first.iterations, first.t_term);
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
        qp_failures: first.qp_failures + second.qp_failures,
        qp_s: first.qp_s + second.qp_s,
        tape_s: first.tape_s + second.tape_s,
        history,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The limited-memory matrix is the BFGS recursion: it meets the newest secant equation
    /// `B s = r`, is symmetric positive definite, and is `σI` off the pairs' span.
    #[test]
    fn metric_is_bfgs_on_the_span_and_sigma_off_it() {
        let n = 12;
        let mut pairs = VecDeque::new();
        for i in 0..4 {
            let s: Vec<f64> = (0..n)
                .map(|j| ((i * 7 + j * 3) % 5) as f64 - 2.0 + 0.1 * j as f64)
                .collect();
            // r = A s with A symmetric positive definite, so sᵀr > 0.
            let r: Vec<f64> = (0..n)
                .map(|j| 2.0 * s[j] + 0.5 * s[(j + 1) % n] + 0.5 * s[(j + n - 1) % n])
                .collect();
            assert!(dot(&s, &r) > 0.0);
            pairs.push_back((s, r));
        }
        let (s, r) = pairs.back().unwrap().clone();
        let sigma = dot(&r, &r) / dot(&s, &r);
        let m = Metric::from_pairs(&pairs, sigma);
        let mut bs = vec![0.0; n];
        m.apply(&s, &mut bs);
        for j in 0..n {
            assert!((bs[j] - r[j]).abs() < 1e-9, "{j}: {} vs {}", bs[j], r[j]);
        }
        assert!(m.lambda.iter().all(|l| *l > 0.0));
        // Symmetric: eᵢᵀ B eⱼ = eⱼᵀ B eᵢ.
        let col = |i: usize| {
            let mut e = vec![0.0; n];
            e[i] = 1.0;
            let mut out = vec![0.0; n];
            m.apply(&e, &mut out);
            out
        };
        for i in 0..n {
            let ci = col(i);
            for (j, cij) in ci.iter().enumerate() {
                assert!((cij - col(j)[i]).abs() < 1e-10);
            }
        }
        // A vector orthogonal to every pair is scaled by σ.
        let mut v: Vec<f64> = (0..n).map(|j| (j as f64).sin()).collect();
        for q in &m.q {
            let c = dot(q, &v);
            for (v, q) in v.iter_mut().zip(q) {
                *v -= c * q;
            }
        }
        let mut bv = vec![0.0; n];
        m.apply(&v, &mut bv);
        for j in 0..n {
            assert!((bv[j] - sigma * v[j]).abs() < 1e-10);
        }
    }
}
