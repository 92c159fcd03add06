//! A planned trajectory as piecewise polynomials in the monomial basis: what flight stacks
//! upload (Crazyswarm's `uav_trajectory`) or sample (setpoint streams).
//!
//! Segment `j` of one axis is `p(t) = p^j + v^j t + D_j S(t/tau)` for local time
//! `t ∈ [0, tau]`, with `S(s) = 3/8 s^5 - 15/8 s^4 + 5/2 s^3` ([`super::spline`]). Expanding
//! `S` gives the coefficients in ascending powers of `t`, exactly (no fitting):
//!
//! ```text
//! c0 = p^j   c1 = v^j   c2 = 0   c3 = 5/2 D_j / tau^3   c4 = -15/8 D_j / tau^4   c5 = 3/8 D_j / tau^5
//! ```
//!
//! The velocity and acceleration are the polynomial's first and second derivatives.

use super::spline::segments;

/// Coefficients of one axis of one piece, ascending powers of local time: `c[0] + c[1] t + ...`.
pub type Coefficients = [f64; 6];

/// One segment of a trajectory: three quintics over `[0, duration]`.
#[derive(Clone, Debug, PartialEq)]
pub struct Piece {
    /// Length of the piece, s.
    pub duration: f64,
    /// x, y and z.
    pub axes: [Coefficients; 3],
}

/// `(p, v, a)` of `c` at `t`, by Horner's rule.
pub fn eval(c: &Coefficients, t: f64) -> (f64, f64, f64) {
    let p = c.iter().rev().fold(0.0, |acc, ci| acc * t + ci);
    let v = (1..6).rev().fold(0.0, |acc, i| acc * t + i as f64 * c[i]);
    let a = (2..6)
        .rev()
        .fold(0.0, |acc, i| acc * t + (i * (i - 1)) as f64 * c[i]);
    (p, v, a)
}

impl Piece {
    /// Position, velocity and acceleration at local time `t`.
    pub fn at(&self, t: f64) -> ([f64; 3], [f64; 3], [f64; 3]) {
        let mut out = ([0.0; 3], [0.0; 3], [0.0; 3]);
        for (ax, c) in self.axes.iter().enumerate() {
            let (p, v, a) = eval(c, t);
            out.0[ax] = p;
            out.1[ax] = v;
            out.2[ax] = a;
        }
        out
    }
}

/// The pieces of the min-jerk trajectory through `waypoints` (`p^0 .. p^N`, one every `tau`).
pub fn pieces(waypoints: &[[f64; 3]], tau: f64) -> Vec<Piece> {
    let n = waypoints.len().saturating_sub(1);
    let mut out = vec![
        Piece {
            duration: tau,
            axes: [[0.0; 6]; 3],
        };
        n
    ];
    let (t3, t4, t5) = (tau.powi(3), tau.powi(4), tau.powi(5));
    for ax in 0..3 {
        let w: Vec<f64> = waypoints.iter().map(|p| p[ax]).collect();
        for (j, p0, v, d) in segments(&w, tau) {
            out[j].axes[ax] = [p0, v, 0.0, 2.5 * d / t3, -1.875 * d / t4, 0.375 * d / t5];
        }
    }
    out
}

/// Position, velocity and acceleration at time `t` of the whole trajectory (clamped to
/// `[0, total duration]`).
pub fn at(pieces: &[Piece], t: f64) -> ([f64; 3], [f64; 3], [f64; 3]) {
    let mut start = 0.0;
    for (j, piece) in pieces.iter().enumerate() {
        if t < start + piece.duration || j + 1 == pieces.len() {
            return piece.at((t - start).clamp(0.0, piece.duration));
        }
        start += piece.duration;
    }
    ([0.0; 3], [0.0; 3], [0.0; 3])
}

/// The sum of the pieces' durations.
pub fn duration(pieces: &[Piece]) -> f64 {
    pieces.iter().map(|p| p.duration).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::traj::SplineMap;

    #[test]
    fn pieces_match_the_spline_map() {
        let w = [
            [0.0, 1.0, 0.5],
            [0.3, 0.8, 0.7],
            [-0.2, 0.4, 1.0],
            [0.5, 0.1, 0.9],
        ];
        for tau in [1.0, 0.5, 2.0] {
            let m = SplineMap::new(3, tau, tau / 20.0);
            let ps = pieces(&w, tau);
            assert_eq!(ps.len(), 3);
            for ax in 0..3 {
                let wa: Vec<f64> = w.iter().map(|p| p[ax]).collect();
                for k in 0..m.samples {
                    let t = k as f64 * m.dt;
                    let (p, v, a) = m.eval(&wa, t);
                    let (pp, vv, aa) = at(&ps, t);
                    assert!(
                        (p - pp[ax]).abs() < 1e-12
                            && (v - vv[ax]).abs() < 1e-12
                            && (a - aa[ax]).abs() < 1e-12,
                        "tau {tau} axis {ax} t {t}: {p} {v} {a} vs {pp:?} {vv:?} {aa:?}"
                    );
                }
            }
        }
    }
}
