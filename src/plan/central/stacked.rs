//! The centralized solver's QP: every agent's polytope stacked, with the metric's low-rank
//! part as two extra blocks of variables, so the KKT system stays sparse (see the module
//! doc of [`super`]).

use super::super::Problem;
use super::super::qp::{QpKind, clarabel_settings, lifted, solved};
use super::metric::Metric;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSolver, IPSolver, NonnegativeConeT, SupportedConeT, ZeroConeT};

/// One (agent, axis) block of the polytope in clarabel's lifted form.
pub(super) struct Block {
    /// `(row, col, value)` over `[p¹..p^N, v¹..v^N]`.
    triplets: Vec<(usize, usize, f64)>,
    b: Vec<f64>,
    eq: usize,
    ineq: usize,
}

pub(super) fn blocks(p: &Problem, all_samples: bool) -> Vec<Block> {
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

/// Solves `min ½xᵀBx − cᵀx  s.t.  x ∈ Y` (x: every block's waypoints `p¹..p^N`); the
/// solver's status when it fails.
pub(super) fn solve_qp(
    blocks: &[Block],
    n: usize,
    metric: &Metric,
    c: &[f64],
) -> Result<Vec<f64>, String> {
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
    let settings = clarabel_settings(QpKind::Stacked);
    let mut solver = DefaultSolver::new(&pmat, &q, &amat, &rhs, &cones, settings)
        .map_err(|_| "SetupRejected".to_string())?;
    solver.solve();
    let sol = &solver.solution;
    solved(sol)?;
    Ok((0..npos).map(|i| sol.x[pos(i)]).collect())
}
