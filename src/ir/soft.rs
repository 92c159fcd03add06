//! Numerical kernels: stable soft-min/soft-max, Boltzmann means, and O(n) sliding windows.
//!
//! Every exponent is shifted by the extreme value so it is ≤ 0: nothing overflows for any `k`
//! and any finite input; ±∞ inputs (from `true`/`false`) are handled explicitly.

/// `e^x` for the shifted exponents (`x ≤ 0`) of the sums below, with `x < -CUT` (−37) taken
/// as 0: such a term is below 8.6e-17 next to the sum's largest term (which is 1), less than
/// half an ulp of it (alone it would not change the sum's rounding); leaving it out lets the
/// planner skip the far terms of a large fleet exactly (`ir::eval`'s culling) and avoids
/// subnormal arithmetic, which is two orders of magnitude slower than normal arithmetic on
/// this hardware.
///
/// Ours, not the platform's `exp`, for three reasons: it is inlined into the loops that call
/// it (a quarter of an iteration's instructions went into the C library's `exp`, 48
/// instructions a call with its error-handling wrapper); without a branch, so that the loops
/// over a run of exponents ([`expn_batch`]) vectorise; and its bits do not depend on the C
/// library (which picks an FMA or a plain variant by CPU, and whose results are not specified
/// to the bit; `ln` is still the C library's: our own took more instructions,
/// docs/performance.md). The method: with `k = round(64 x / ln 2)`, `k = 64 e + j`
/// (`0 ≤ j < 64`) and `r = x - k ln2/64` (`|r| ≤ ln2/128`, `ln2/64` split in a 32-bit head,
/// so `k × head` is exact, and a tail), `e^x = 2^e · 2^{j/64} · e^r`: `2^{j/64}` from a table
/// (the nearest doubles, computed to 60 digits), `e^r - 1` by its Taylor polynomial of degree
/// 6 (the remainder below 3e-20 relative), `2^e` (`-54 ≤ e ≤ 0`) built from its bits. Within
/// 1 ulp of the C library's `exp` over `[-37, 0]` (test `own_exp_is_within_an_ulp_of_exp`),
/// and `e⁰ = 1` exactly. A positive or NaN `x` (never a shifted exponent) goes to `f64::exp`.
#[inline]
pub fn expn(x: f64) -> f64 {
    if x > 0.0 || x.is_nan() {
        return x.exp();
    }
    expn_core(x)
}

/// [`expn`] of an `x ≤ 0`, without a branch (NaN gives NaN; a positive `x` below 709 is
/// within an ulp too, but only [`expn`] gives `f64::exp`'s bits there).
#[inline(always)]
fn expn_core(x: f64) -> f64 {
    // 1.5 · 2^52: adding it rounds `64 x / ln 2` to an integer, held in the low bits.
    const SHIFT: f64 = 6_755_399_441_055_744.0;
    const INV_STEP: f64 = 92.332_482_616_893_66; // 64 / ln 2
    const STEP_HI: f64 = f64::from_bits(0x3f86_2e42_fee0_0000); // ln2/64, 32 bits
    const STEP_LO: f64 = f64::from_bits(0x3d8a_39ef_3579_3c76); // ln2/64 - STEP_HI
    let below = x < -CUT;
    let x = if below { -CUT } else { x };
    let t = x * INV_STEP + SHIFT;
    let kf = t - SHIFT;
    // kf as an integer (two's complement): t and SHIFT have the same exponent.
    let k = t.to_bits().wrapping_sub(SHIFT.to_bits());
    let r = (x - kf * STEP_HI) - kf * STEP_LO;
    // Estrin's scheme (a shorter chain of dependent operations than Horner's).
    let r2 = r * r;
    let a = 0.5 + r * (1.0 / 6.0);
    let b = (1.0 / 24.0 + r * (1.0 / 120.0)) + r2 * (1.0 / 720.0);
    let p = r + (r2 * a + (r2 * r2) * b);
    let tj = f64::from_bits(EXP2_64THS[(k & 63) as usize]);
    // 2^e: e + 1023 = (k + 1023 · 64) / 64, rounded down (k ≥ -3416).
    let scale = f64::from_bits((k.wrapping_add(1023 * 64) >> 6) << 52);
    let y = (tj + tj * p) * scale;
    if below { 0.0 } else { y }
}

/// Every `x` of `xs` (shifted exponents: `x ≤ 0`) replaced by `expn(x)`, the same bits, in a
/// loop the compiler vectorises: the LSE passes gather their exponents in runs for it.
pub fn expn_batch(xs: &mut [f64]) {
    // The same loop compiled for the CPU's widest vectors (AVX2 on x86-64 when it has it):
    // only additions, multiplications and bit operations, never fused, so the same bits.
    arch().dispatch(|| {
        for x in xs {
            *x = expn_core(*x);
        }
    })
}

/// The cut of [`expn`]: shifted exponents below `-CUT` count as 0. `e^{-37} ≈ 8.5e-17` is
/// below `2^{-53}`, half an ulp of 1 (the cut was 60 until 2026-12-24; docs/performance.md).
pub(crate) const CUT: f64 = 37.0;

/// The CPU's vector instructions, detected once.
fn arch() -> pulp::Arch {
    static ARCH: std::sync::OnceLock<pulp::Arch> = std::sync::OnceLock::new();
    *ARCH.get_or_init(pulp::Arch::new)
}

/// `2^{j/64}`, `j = 0..64`, the nearest doubles (their bits).
const EXP2_64THS: [u64; 64] = [
    0x3ff0000000000000,
    0x3ff02c9a3e778061,
    0x3ff059b0d3158574,
    0x3ff0874518759bc8,
    0x3ff0b5586cf9890f,
    0x3ff0e3ec32d3d1a2,
    0x3ff11301d0125b51,
    0x3ff1429aaea92de0,
    0x3ff172b83c7d517b,
    0x3ff1a35beb6fcb75,
    0x3ff1d4873168b9aa,
    0x3ff2063b88628cd6,
    0x3ff2387a6e756238,
    0x3ff26b4565e27cdd,
    0x3ff29e9df51fdee1,
    0x3ff2d285a6e4030b,
    0x3ff306fe0a31b715,
    0x3ff33c08b26416ff,
    0x3ff371a7373aa9cb,
    0x3ff3a7db34e59ff7,
    0x3ff3dea64c123422,
    0x3ff4160a21f72e2a,
    0x3ff44e086061892d,
    0x3ff486a2b5c13cd0,
    0x3ff4bfdad5362a27,
    0x3ff4f9b2769d2ca7,
    0x3ff5342b569d4f82,
    0x3ff56f4736b527da,
    0x3ff5ab07dd485429,
    0x3ff5e76f15ad2148,
    0x3ff6247eb03a5585,
    0x3ff6623882552225,
    0x3ff6a09e667f3bcd,
    0x3ff6dfb23c651a2f,
    0x3ff71f75e8ec5f74,
    0x3ff75feb564267c9,
    0x3ff7a11473eb0187,
    0x3ff7e2f336cf4e62,
    0x3ff82589994cce13,
    0x3ff868d99b4492ed,
    0x3ff8ace5422aa0db,
    0x3ff8f1ae99157736,
    0x3ff93737b0cdc5e5,
    0x3ff97d829fde4e50,
    0x3ff9c49182a3f090,
    0x3ffa0c667b5de565,
    0x3ffa5503b23e255d,
    0x3ffa9e6b5579fdbf,
    0x3ffae89f995ad3ad,
    0x3ffb33a2b84f15fb,
    0x3ffb7f76f2fb5e47,
    0x3ffbcc1e904bc1d2,
    0x3ffc199bdd85529c,
    0x3ffc67f12e57d14b,
    0x3ffcb720dcef9069,
    0x3ffd072d4a07897c,
    0x3ffd5818dcfba487,
    0x3ffda9e603db3285,
    0x3ffdfc97337b9b5f,
    0x3ffe502ee78b3ff6,
    0x3ffea4afa2a490da,
    0x3ffefa1bee615a27,
    0x3fff50765b6e4540,
    0x3fffa7c1819e90d8,
];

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

/// [`lse_max`] (`max`) or [`lse_min`] of a run, to the bit, its exponentials in one batch
/// ([`expn_batch`]) in `args` (at least as long as `xs`).
pub fn lse_run(xs: &[f64], k: f64, max: bool, args: &mut [f64]) -> f64 {
    let m = if max {
        xs.iter().copied().fold(f64::NEG_INFINITY, f64::max)
    } else {
        xs.iter().copied().fold(f64::INFINITY, f64::min)
    };
    if !m.is_finite() {
        return m;
    }
    let args = &mut args[..xs.len()];
    for (a, &x) in args.iter_mut().zip(xs) {
        *a = if max { k * (x - m) } else { -k * (x - m) };
    }
    expn_batch(args);
    let s: f64 = args.iter().sum();
    if max { m + s.ln() / k } else { m - s.ln() / k }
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
        // The larger shift's factor is `e⁰ = 1`: left out (the same bits).
        let s = if a.m >= b.m {
            a.s + b.s * expn(b.m - m)
        } else {
            a.s * expn(a.m - m) + b.s
        };
        Shifted { m, s }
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
    if out.len() == 1 {
        // One window (a top-level `G[0, T]`): `suf[0]` below, without the prefixes.
        let mut acc = x[n - 1];
        for &xi in x[..n - 1].iter().rev() {
            acc = op(xi, acc);
        }
        out[0] = acc;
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

    fn ulps(a: f64, b: f64) -> u64 {
        (a.to_bits() as i64 - b.to_bits() as i64).unsigned_abs()
    }

    #[test]
    fn own_exp_is_within_an_ulp_of_exp() {
        // The table: the doubles nearest 2^{j/64} (the C library's exp2 is within an ulp).
        for (j, &b) in EXP2_64THS.iter().enumerate() {
            let t = f64::from_bits(b);
            assert!(ulps(t, (j as f64 / 64.0).exp2()) <= 1, "2^({j}/64)");
        }
        // 2 million points over [-CUT, 0], the ends, the table's steps, tiny arguments.
        let mut worst = 0;
        let mut check = |x: f64| {
            let u = ulps(expn(x), x.exp());
            assert!(u <= 1, "expn({x:e}) = {:e}, exp = {:e}", expn(x), x.exp());
            worst = worst.max(u);
        };
        for i in 0..=2_000_000 {
            check(-CUT * i as f64 / 2e6);
        }
        for k in 0..=3417 {
            let x = -(k as f64) * std::f64::consts::LN_2 / 64.0;
            for d in [-1e-12, 0.0, 1e-12] {
                check((x + d).clamp(-CUT, 0.0));
            }
            check(x / 2.0 - std::f64::consts::LN_2 / 128.0);
        }
        for x in [-1e-300, -5e-324, -1e-17, -1e-9, -0.5, -1.0, -36.999_999_999] {
            check(x);
        }
        assert_eq!(
            worst, 1,
            "never differing would mean the test compares exp with itself"
        );
        // Exact where it must be; the cut; what is not a shifted exponent.
        assert_eq!(expn(0.0), 1.0);
        assert_eq!(expn(-0.0), 1.0);
        assert_eq!(expn(-37.0), (-37f64).exp());
        assert_eq!(expn(-37.000_000_1), 0.0);
        assert_eq!(expn(-60.0), 0.0);
        assert!((-CUT).exp() < f64::EPSILON / 2.0, "below half an ulp of 1");
        assert_eq!(expn(f64::NEG_INFINITY), 0.0);
        assert!(expn(f64::NAN).is_nan());
        assert_eq!(expn(1.5), 1.5f64.exp());
        assert_eq!(expn(800.0), f64::INFINITY);
    }

    #[test]
    fn an_lse_run_has_the_bits_of_lse_min_and_lse_max() {
        let mut args = vec![0.0; 64];
        for len in 1..=64 {
            let xs: Vec<f64> = (0..len)
                .map(|i| match (i * 7919 + len) % 29 {
                    0 if len % 5 == 0 => f64::INFINITY,
                    1 if len % 7 == 0 => f64::NEG_INFINITY,
                    r => (r as f64 - 14.0) * 0.037,
                })
                .collect();
            for k in [1.0, 50.0, 400.0] {
                let it = xs.iter().copied();
                let (max, min) = (lse_max(it.clone(), k), lse_min(it, k));
                assert_eq!(lse_run(&xs, k, true, &mut args).to_bits(), max.to_bits());
                assert_eq!(lse_run(&xs, k, false, &mut args).to_bits(), min.to_bits());
            }
        }
    }

    #[test]
    fn the_batch_exp_has_the_bits_of_expn() {
        // Every residue of the table, both sides of the cut, the ends; runs of every length
        // (the vectorised body and the remainder).
        let mut xs: Vec<f64> = (0..=200_000).map(|i| -61.0 * i as f64 / 2e5).collect();
        xs.extend([
            0.0,
            -0.0,
            -37.0,
            -37.000_000_1,
            -1e-300,
            f64::NEG_INFINITY,
            f64::NAN,
        ]);
        let want: Vec<u64> = xs.iter().map(|&x| expn(x).to_bits()).collect();
        for len in [0, 1, 2, 3, 5, 8, 13, xs.len()] {
            for start in [0, 1, 3] {
                let end = (start + len).min(xs.len());
                let mut got = xs[start..end].to_vec();
                expn_batch(&mut got);
                for (i, g) in got.iter().enumerate() {
                    let (x, w) = (xs[start + i], want[start + i]);
                    assert!(
                        g.to_bits() == w || (g.is_nan() && f64::from_bits(w).is_nan()),
                        "expn_batch({x:e}) = {g:e}, expn = {:e}",
                        f64::from_bits(w)
                    );
                }
            }
        }
    }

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
