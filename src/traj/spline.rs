//! Min-jerk segments and the linear map from waypoints to samples (fbl-notes §2, FBDL eq. 1).
//!
//! Per axis, a trajectory of `N` segments of length `tau` joins waypoints `p^0 .. p^N`. Each
//! segment starts and ends with zero acceleration and a free end velocity:
//! `p(t) = p^j + v^j t + D_j S(t/tau)` with `D_j = p^{j+1} - p^j - tau v^j` and
//! `S(s) = 3/8 s^5 - 15/8 s^4 + 5/2 s^3`; `v^0 = 0` and
//! `v^{j+1} = 15/(8 tau) (p^{j+1} - p^j) - 7/8 v^j`. Everything is linear in the waypoints.

use faer::Mat;

/// `S(s)`, `S'(s)`, `S''(s)` of the min-jerk shape.
pub fn shape(s: f64) -> (f64, f64, f64) {
    let s2 = s * s;
    let s3 = s2 * s;
    (
        3.0 / 8.0 * s3 * s2 - 15.0 / 8.0 * s2 * s2 + 2.5 * s3,
        15.0 / 8.0 * s2 * (s - 2.0) * (s - 2.0),
        7.5 * s * (s - 1.0) * (s - 2.0),
    )
}

/// The maps from waypoints `[p^0 .. p^N]` (one axis) to sampled position, velocity and
/// acceleration at `t_k = k dt`, `k = 0 .. N tau/dt`. Built once per `(N, tau, dt)`; the same
/// for every axis and agent.
#[derive(Clone, Debug)]
pub struct SplineMap {
    /// Segments `N`.
    pub segments: usize,
    /// Segment length, s.
    pub tau: f64,
    /// Sampling time, s.
    pub dt: f64,
    /// Samples per segment, `tau / dt`.
    pub per_segment: usize,
    /// `N tau / dt + 1`.
    pub samples: usize,
    /// Position: `samples × (N + 1)`.
    pub lp: Mat<f64>,
    /// Velocity: `samples × (N + 1)`.
    pub lv: Mat<f64>,
    /// Acceleration: `samples × (N + 1)`.
    pub la: Mat<f64>,
    /// Waypoint velocities `v^j`: `(N + 1) × (N + 1)`.
    pub vw: Mat<f64>,
    /// `lp`, `lv`, `la` row-major, for the planner's inner loop ([`SplineMap::apply`],
    /// [`SplineMap::apply_transpose`]).
    rows: [Vec<f64>; 3],
    /// Per signal, the largest sum of a row's absolute entries (`‖L‖∞`), rounded up.
    abs_rows: [f64; 3],
    /// Each sample's row width ([`SplineMap::width`]), computed once.
    widths: Vec<usize>,
}

impl SplineMap {
    /// Builds the maps by running the segment recursion on coefficient vectors.
    pub fn new(segments: usize, tau: f64, dt: f64) -> Self {
        let per_segment = (tau / dt).round() as usize;
        let samples = segments * per_segment + 1;
        let n1 = segments + 1;
        let (mut lp, mut lv, mut la) = (
            Mat::zeros(samples, n1),
            Mat::zeros(samples, n1),
            Mat::zeros(samples, n1),
        );
        let mut vw = Mat::<f64>::zeros(n1, n1);
        lp[(0, 0)] = 1.0;
        let mut v = vec![0.0; n1]; // v^j as coefficients over the waypoints (v^0 = 0)
        let mut d = vec![0.0; n1];
        for j in 0..segments {
            for c in 0..n1 {
                vw[(j, c)] = v[c];
                d[c] = -tau * v[c];
            }
            d[j + 1] += 1.0;
            d[j] -= 1.0;
            for i in 1..=per_segment {
                let t = i as f64 * dt;
                let (s0, s1, s2) = shape(t / tau);
                let k = j * per_segment + i;
                for c in 0..n1 {
                    let e = if c == j { 1.0 } else { 0.0 };
                    lp[(k, c)] = e + t * v[c] + s0 * d[c];
                    lv[(k, c)] = v[c] + s1 / tau * d[c];
                    la[(k, c)] = s2 / (tau * tau) * d[c];
                }
            }
            // v^{j+1} = v^j + S'(1)/tau D_j, with S'(1) = 15/8.
            for c in 0..n1 {
                v[c] += 15.0 / 8.0 / tau * d[c];
            }
        }
        for c in 0..n1 {
            vw[(segments, c)] = v[c];
        }
        let row_major = |l: &Mat<f64>| {
            let mut r = vec![0.0; samples * n1];
            for k in 0..samples {
                for c in 0..n1 {
                    r[k * n1 + c] = l[(k, c)];
                }
            }
            r
        };
        let rows = [row_major(&lp), row_major(&lv), row_major(&la)];
        let mut map = SplineMap {
            segments,
            tau,
            dt,
            per_segment,
            samples,
            lp,
            lv,
            la,
            vw,
            rows,
            abs_rows: [0.0; 3],
            widths: Vec::new(),
        };
        map.widths = (0..samples).map(|k| map.width(k)).collect();
        map.abs_rows = [0, 1, 2].map(|w| {
            let most = (0..samples)
                .map(|k| map.row(w, k).iter().map(|a| a.abs()).sum::<f64>())
                .fold(0.0, f64::max);
            most * (1.0 + 1e-9)
        });
        map
    }

    /// Position, velocity and acceleration at time `t` (one axis), from the waypoints directly:
    /// for checks at any instant, not only at the samples.
    pub fn eval(&self, waypoints: &[f64], t: f64) -> (f64, f64, f64) {
        let tau = self.tau;
        let j_of_t = ((t / tau).floor().max(0.0) as usize).min(self.segments - 1);
        let (j, p0, v, dj) = self
            .walk(waypoints)
            .find(|seg| seg.0 == j_of_t)
            .expect("t is clamped to a segment");
        let tl = t - j as f64 * tau;
        let (s0, s1, s2) = shape(tl / tau);
        (
            p0 + v * tl + dj * s0,
            v + dj * s1 / tau,
            dj * s2 / (tau * tau),
        )
    }

    /// The segments of one axis (see [`segments`]).
    fn walk<'w>(&self, waypoints: &'w [f64]) -> impl Iterator<Item = (usize, f64, f64, f64)> + 'w {
        assert_eq!(waypoints.len(), self.segments + 1);
        segments(waypoints, self.tau)
    }
}

/// The segments of one axis through `waypoints` (`p^0 .. p^N`): `(j, p^j, v^j, D_j)` for
/// `j = 0 .. N-1`, running the end-velocity recursion from `v^0 = 0`. Segment `j` is
/// `p(t) = p^j + v^j t + D_j S(t/tau)` for local time `t` in `[0, tau]`.
pub fn segments(waypoints: &[f64], tau: f64) -> impl Iterator<Item = (usize, f64, f64, f64)> + '_ {
    let mut v = 0.0;
    (0..waypoints.len().saturating_sub(1)).map(move |j| {
        let (p0, p1) = (waypoints[j], waypoints[j + 1]);
        let seg = (j, p0, v, p1 - p0 - tau * v);
        v = 15.0 / (8.0 * tau) * (p1 - p0) - 7.0 / 8.0 * v;
        seg
    })
}

impl SplineMap {
    /// Columns of sample `k`'s row that can be non-zero: a sample on segment `j` depends on
    /// waypoints `0 ..= j + 1` only.
    fn width(&self, k: usize) -> usize {
        if k == 0 {
            1
        } else {
            ((k - 1) / self.per_segment + 2).min(self.segments + 1)
        }
    }

    /// Row `k` of `L` (`which` as in [`SplineMap::apply`]) up to its last nonzero: the weights
    /// of the waypoints `0 .. len` in sample `k`.
    pub fn row(&self, which: usize, k: usize) -> &[f64] {
        let n1 = self.segments + 1;
        &self.rows[which][k * n1..k * n1 + self.widths[k]]
    }

    /// `out = L w` for one axis, `which` = 0 (position), 1 (velocity) or 2 (acceleration).
    ///
    /// Plain loops over the triangular structure rather than a BLAS-style kernel: this runs
    /// between tape evaluations, and faer's AVX kernels leave the upper halves of the vector
    /// registers dirty, which made every later `exp` of the (SSE) tape code about 15× slower
    /// (docs/performance.md).
    pub fn apply(&self, which: usize, w: &[f64], out: &mut [f64]) {
        for (k, o) in out.iter_mut().enumerate().take(self.samples) {
            *o = self.row(which, k).iter().zip(w).map(|(a, b)| a * b).sum();
        }
    }

    /// A bound on how far [`SplineMap::apply`]'s values (signal `which`) move when the
    /// waypoints move from `old` to `new`: `‖L‖∞ max|new − old|` for the exact products, plus
    /// the rounding of both (`γ_{N+1} ‖L‖∞ (max|new| + max|old|)`), rounded up; +∞ when a
    /// waypoint is not a number.
    pub fn drift_bound(&self, which: usize, new: &[f64], old: &[f64]) -> f64 {
        let (mut dy, mut big, mut nan) = (0.0f64, 0.0f64, false);
        for (a, b) in new.iter().zip(old) {
            let d = (a - b).abs();
            nan |= d.is_nan();
            dy = dy.max(d);
            big = big.max(a.abs()).max(b.abs());
        }
        if nan {
            return f64::INFINITY;
        }
        let n = (self.segments + 2) as f64 * f64::EPSILON;
        // (the difference rounded: 2u more; the products' sums: γ_{N+1} of each magnitude)
        let b = self.abs_rows[which] * (dy * (1.0 + f64::EPSILON) + n * 2.0 * big);
        b * (1.0 + 1e-9)
    }

    /// `out += Lᵀ g` for one axis (see [`SplineMap::apply`]).
    pub fn apply_transpose(&self, which: usize, g: &[f64], out: &mut [f64]) {
        for (k, gk) in g.iter().enumerate().take(self.samples) {
            if *gk != 0.0 {
                for (o, a) in out.iter_mut().zip(self.row(which, k)) {
                    *o += a * gk;
                }
            }
        }
    }

    /// Calls `f(t, p, v, a)` at `t = i tau / per`, `i = 0 ..= N per` (one axis), evaluating
    /// each segment's polynomials directly: for checks between the samples (every
    /// millisecond, say).
    pub fn sample_fine(
        &self,
        waypoints: &[f64],
        per: usize,
        mut f: impl FnMut(f64, f64, f64, f64),
    ) {
        let tau = self.tau;
        f(0.0, waypoints[0], 0.0, 0.0);
        for (j, p0, v, dj) in self.walk(waypoints) {
            for i in 1..=per {
                let s = i as f64 / per as f64;
                let (s0, s1, s2) = shape(s);
                f(
                    (j as f64 + s) * tau,
                    p0 + v * s * tau + dj * s0,
                    v + dj * s1 / tau,
                    dj * s2 / (tau * tau),
                );
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_drift_bound_holds_for_the_computed_samples() {
        // Waypoints of a far lane (large magnitudes, where rounding is largest) moved by
        // amounts from 1e-12 to 1 m, and the NaN case.
        let map = SplineMap::new(8, 1.0, 0.05);
        let n1 = map.segments + 1;
        for (t, step) in [1e-12, 1e-6, 1e-3, 0.1, 1.0].into_iter().enumerate() {
            let old: Vec<f64> = (0..n1)
                .map(|j| 600.0 + (j as f64 * 0.7 + t as f64).sin())
                .collect();
            let new: Vec<f64> = (0..n1)
                .map(|j| old[j] + step * ((j * 5 + t) as f64).cos())
                .collect();
            for which in 0..3 {
                let (mut a, mut b) = (vec![0.0; map.samples], vec![0.0; map.samples]);
                map.apply(which, &old, &mut a);
                map.apply(which, &new, &mut b);
                let most = a
                    .iter()
                    .zip(&b)
                    .map(|(x, y)| (x - y).abs())
                    .fold(0.0, f64::max);
                let bound = map.drift_bound(which, &new, &old);
                assert!(
                    most <= bound,
                    "signal {which}, step {step}: {most} > {bound}"
                );
                // (and not loose beyond the map's row norm: up to 21 times here)
                assert!(step < 1e-9 || bound < 40.0 * most, "{bound} against {most}");
            }
        }
        let mut bad = vec![0.0; n1];
        bad[3] = f64::NAN;
        assert_eq!(map.drift_bound(0, &bad, &vec![0.0; n1]), f64::INFINITY);
    }

    #[test]
    fn map_matches_direct_evaluation() {
        let m = SplineMap::new(4, 1.0, 0.05);
        let w = [0.0, 0.3, -0.2, 0.5, 0.45];
        for k in 0..m.samples {
            let (p, v, a) = m.eval(&w, k as f64 * m.dt);
            let row = |l: &Mat<f64>| (0..5).map(|c| l[(k, c)] * w[c]).sum::<f64>();
            assert!(
                (row(&m.lp) - p).abs() < 1e-12
                    && (row(&m.lv) - v).abs() < 1e-12
                    && (row(&m.la) - a).abs() < 1e-12,
                "k = {k}"
            );
        }
        // The sample at the end of segment j is waypoint j+1, with zero acceleration.
        assert!((m.lp[(20, 1)] - 1.0).abs() < 1e-12 && m.la[(20, 1)].abs() < 1e-12);
        // fbl-notes §2.2: row 3 of the waypoint velocities.
        let want = [-1.4355, 3.0762, -3.5156, 1.875];
        for (c, x) in want.iter().enumerate() {
            assert!((m.vw[(3, c)] - x).abs() < 1e-4, "{c}: {}", m.vw[(3, c)]);
        }
    }
}
