//! The limited-memory BFGS metric of the centralized solver: `B = σI + Q(Λ − σI)Qᵀ` with `Q`
//! orthonormal (`n × r`, `r ≤ 2·MEMORY`), built from the last steps and gradient changes.

use nalgebra::{DMatrix, DVector, SymmetricEigen};
use std::collections::VecDeque;

pub(super) fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// `B = σI + Q(Λ − σI)Qᵀ`.
pub(super) struct Metric {
    pub(super) sigma: f64,
    /// Columns of `Q`.
    pub(super) q: Vec<Vec<f64>>,
    pub(super) lambda: Vec<f64>,
}

impl Metric {
    pub(super) fn scaled(sigma: f64) -> Metric {
        Metric {
            sigma,
            q: Vec::new(),
            lambda: Vec::new(),
        }
    }

    pub(super) fn apply(&self, x: &[f64], out: &mut [f64]) {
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
    pub(super) fn from_pairs(pairs: &VecDeque<(Vec<f64>, Vec<f64>)>, sigma: f64) -> Metric {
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
