//! Numerical kernels: stable soft-min/soft-max, Boltzmann means, and O(n) sliding windows.
//!
//! Every exponent is shifted by the extreme value so it is ≤ 0: nothing overflows for any `k`
//! and any finite input; ±∞ inputs (from `true`/`false`) are handled explicitly.

/// `e^x` for the shifted exponents (`x ≤ 0`) of the sums below, with `x < -60` taken as 0:
/// such a term is below 1e-26 next to the sum's largest term (which is 1), far under its
/// rounding, and leaving it out avoids subnormal arithmetic, which is two orders of
/// magnitude slower than normal arithmetic on this hardware.
/// `x = 0` (the sum's largest term, one per sum) is 1 without a call: `e⁰ = 1` exactly.
#[inline]
pub fn expn(x: f64) -> f64 {
    if x < -60.0 {
        0.0
    } else if x == 0.0 {
        1.0
    } else {
        x.exp()
    }
}

/// `min(a, b) - ln(1 + e^{-k|a-b|}) / k`: the LSE soft-min of two values.
pub fn smin2(a: f64, b: f64, k: f64) -> f64 {
    let m = a.min(b);
    if m == f64::NEG_INFINITY || a.max(b) == f64::INFINITY {
        return m;
    }
    m - expn(-k * (a - b).abs()).ln_1p() / k
}

/// `max(a, b) + ln(1 + e^{-k|a-b|}) / k`: the LSE soft-max of two values.
pub fn smax2(a: f64, b: f64, k: f64) -> f64 {
    -smin2(-a, -b, k)
}

/// LSE soft-min `-(1/k) ln Σ e^{-k x_i}`, max-shifted. Empty input: +∞.
pub fn lse_min(xs: impl Iterator<Item = f64> + Clone, k: f64) -> f64 {
    let m = xs.clone().fold(f64::INFINITY, f64::min);
    if !m.is_finite() {
        return m;
    }
    let s: f64 = xs.map(|x| expn(-k * (x - m))).sum();
    m - s.ln() / k
}

/// LSE soft-max `(1/k) ln Σ e^{k x_i}`, max-shifted. Empty input: −∞.
pub fn lse_max(xs: impl Iterator<Item = f64> + Clone, k: f64) -> f64 {
    let m = xs.clone().fold(f64::NEG_INFINITY, f64::max);
    if !m.is_finite() {
        return m;
    }
    let s: f64 = xs.map(|x| expn(k * (x - m))).sum();
    m + s.ln() / k
}

/// Derivative of an LSE soft-min with value `v` with respect to an argument `x`:
/// `e^{-k (x - v)}` (the softmax weight; the weights sum to 1).
pub fn dlse_min(x: f64, v: f64, k: f64) -> f64 {
    if !v.is_finite() || x == f64::INFINITY {
        0.0
    } else {
        expn(-k * (x - v))
    }
}

/// Derivative of an LSE soft-max with value `v` with respect to `x`: `e^{k (x - v)}`.
pub fn dlse_max(x: f64, v: f64, k: f64) -> f64 {
    if !v.is_finite() || x == f64::NEG_INFINITY {
        0.0
    } else {
        expn(k * (x - v))
    }
}

/// Running sums of a Boltzmann mean: `Σ e^{k (x - m)}` and `Σ x e^{k (x - m)}` with shift `m`.
#[derive(Clone, Copy, Debug)]
pub struct Boltz {
    /// The shift (the largest `k x` so far).
    pub m: f64,
    /// `Σ e^{k x - m}`.
    pub s0: f64,
    /// `Σ x e^{k x - m}`.
    pub s1: f64,
}

impl Boltz {
    /// No element.
    pub const EMPTY: Boltz = Boltz {
        m: f64::NEG_INFINITY,
        s0: 0.0,
        s1: 0.0,
    };

    /// Adds `x` (for a max-like mean; use `-x` and negate the value for a min-like one).
    pub fn push(&mut self, x: f64, k: f64) {
        if x == f64::NEG_INFINITY {
            return;
        }
        if x == f64::INFINITY {
            *self = Boltz {
                m: f64::INFINITY,
                s0: 1.0,
                s1: f64::INFINITY,
            };
            return;
        }
        if self.m == f64::INFINITY {
            return;
        }
        let kx = k * x;
        if kx > self.m {
            let r = expn(self.m - kx);
            self.s0 = self.s0 * r + 1.0;
            self.s1 = self.s1 * r + x;
            self.m = kx;
        } else {
            let e = expn(kx - self.m);
            self.s0 += e;
            self.s1 += x * e;
        }
    }

    /// The mean `Σ x e^{k x} / Σ e^{k x}`; −∞ when empty.
    pub fn value(&self) -> f64 {
        if self.s0 == 0.0 {
            f64::NEG_INFINITY
        } else if self.m == f64::INFINITY {
            f64::INFINITY
        } else {
            self.s1 / self.s0
        }
    }

    /// Derivative of the mean (value `v`) with respect to the element `x`:
    /// `w (1 + k (x - v))` with `w = e^{k x - m} / s0`.
    pub fn grad(&self, x: f64, v: f64, k: f64) -> f64 {
        if !v.is_finite() || !x.is_finite() || self.s0 == 0.0 {
            return 0.0;
        }
        expn(k * x - self.m) / self.s0 * (1.0 + k * (x - v))
    }
}

/// Boltzmann-weighted mean of `xs` (under-approximates the max). Empty input: −∞.
pub fn boltz_max(xs: impl Iterator<Item = f64>, k: f64) -> Boltz {
    let mut b = Boltz::EMPTY;
    for x in xs {
        b.push(x, k);
    }
    b
}

/// A signed sum with a shift, `s · e^{m}`: the monoid of windowed LSE adjoints.
#[derive(Clone, Copy, Debug)]
pub struct Shifted {
    /// The shift.
    pub m: f64,
    /// The scaled sum.
    pub s: f64,
}

impl Shifted {
    /// The empty sum.
    pub const ZERO: Shifted = Shifted {
        m: f64::NEG_INFINITY,
        s: 0.0,
    };

    /// `a + b`, with the larger shift.
    pub fn sum(a: Shifted, b: Shifted) -> Shifted {
        let m = a.m.max(b.m);
        if m == f64::NEG_INFINITY {
            return Shifted::ZERO;
        }
        Shifted {
            m,
            s: a.s * expn(a.m - m) + b.s * expn(b.m - m),
        }
    }
}

/// Sliding-window aggregation (van Herk / Gil-Werman): `out[i] = x[i] ⊕ .. ⊕ x[i + w - 1]`
/// for an associative `op`, in O(n) whatever `w`. `out.len()` must be `x.len() - w + 1`;
/// `pre` and `suf` are scratch of at least `x.len()`.
pub fn sliding<T: Copy>(
    x: &[T],
    w: usize,
    out: &mut [T],
    pre: &mut [T],
    suf: &mut [T],
    op: impl Fn(T, T) -> T,
) {
    let n = x.len();
    debug_assert!(w >= 1 && n >= w && out.len() == n - w + 1);
    if w == 1 {
        out.copy_from_slice(&x[..out.len()]);
        return;
    }
    for i in 0..n {
        pre[i] = if i % w == 0 {
            x[i]
        } else {
            op(pre[i - 1], x[i])
        };
    }
    for i in (0..n).rev() {
        suf[i] = if i % w == w - 1 || i == n - 1 {
            x[i]
        } else {
            op(x[i], suf[i + 1])
        };
    }
    for (i, o) in out.iter_mut().enumerate() {
        let j = i + w - 1;
        *o = if i % w == 0 {
            suf[i]
        } else {
            op(suf[i], pre[j])
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sliding_matches_naive_for_every_width() {
        let x: Vec<f64> = (0..37).map(|i| ((i * 7919) % 23) as f64 - 11.0).collect();
        for w in 1..=x.len() {
            let n_out = x.len() - w + 1;
            let (mut out, mut pre, mut suf) =
                (vec![0.0; n_out], vec![0.0; x.len()], vec![0.0; x.len()]);
            sliding(&x, w, &mut out, &mut pre, &mut suf, f64::min);
            for i in 0..n_out {
                let naive = x[i..i + w].iter().copied().fold(f64::INFINITY, f64::min);
                assert_eq!(out[i], naive, "w = {w}, i = {i}");
            }
        }
    }

    #[test]
    fn pairwise_lse_regroups_exactly() {
        let xs = [0.3, -1.2, 2.0, 0.31, 5.5];
        let k = 7.0;
        let whole = lse_min(xs.iter().copied(), k);
        let pairwise = xs.iter().copied().reduce(|a, b| smin2(a, b, k)).unwrap();
        assert!((whole - pairwise).abs() < 1e-12);
        assert!((lse_max(xs.iter().copied(), k) + lse_min(xs.iter().map(|x| -x), k)).abs() < 1e-12);
    }

    #[test]
    fn lse_is_stable_for_large_k_and_values() {
        for k in [1.0, 50.0, 1e4] {
            for s in [1.0, 1e4] {
                let v = lse_min([s, -s, 0.5 * s].into_iter(), k);
                assert!(
                    v.is_finite() && v <= -s && v >= -s - 3f64.ln() / k,
                    "{k} {s} {v}"
                );
                let b = boltz_max([s, -s, 0.5 * s].into_iter(), k).value();
                assert!(b.is_finite() && b <= s, "{k} {s} {b}");
            }
        }
        assert_eq!(smin2(f64::INFINITY, 3.0, 50.0), 3.0);
        assert_eq!(smin2(f64::NEG_INFINITY, 3.0, 50.0), f64::NEG_INFINITY);
    }
}
