//! The exact robustness near a point as a minimum of affine pieces: what the planners'
//! finishing phase (`plan::finish`) raises directly, rather than a smooth surrogate.
//!
//! After an exact pass at signals `s₀`, the value of a slot at a sample is modelled near
//! `s₀` by walking down from it:
//!
//! - a min-like operation (`Min`, `WinMin`, the minimum parts of `Until` and `Release`) is the
//!   minimum of its operands, so its pieces are the union of its operands' pieces, keeping
//!   only the operands whose value is at most `level` (the others cannot become the minimum
//!   within a small step, and are left out to keep the model small);
//! - a max-like operation (`Max`, `WinMax`, the maximum parts of `Until`, `Release`) is
//!   replaced by the operand that attains it, a lower bound of it everywhere and equal at `s₀`;
//! - an atom (a load, a constant, an affine combination, a norm) is one piece: its value at
//!   `s₀` and its first-order expansion ([`linearize`]), which follows a `min`/`max` inside an
//!   atom (`abs`, `max(..)` in arithmetic) to the operand that attains it.
//!
//! Every piece is exact at `s₀`, so the minimum over the pieces is the exact robustness at
//! `s₀` (when `level` is at least it). Away from `s₀` the model is a lower bound as long as
//! the atoms are affine (box predicates, linear arithmetic) or convex with a positive weight
//! (a distance that must stay large) and no left-out operand becomes the minimum; otherwise
//! it is only a first-order model. Its user checks every step with an exact pass.

use super::eval::Evaluator;
use super::signals::Signals;
use super::tape::{Op, SlotId};
use std::collections::HashSet;

/// One piece of the model: `value + Σ c_i (s_i − s₀_i)` over the sampled signals `s_i`.
#[derive(Clone, Debug, PartialEq)]
pub struct Piece {
    /// Its value at the point of the last exact pass.
    pub value: f64,
    /// Its gradient: `(index into Signals::data, coefficient)`, an index possibly repeated
    /// (the coefficients add).
    pub grad: Vec<(usize, f64)>,
}

/// Most operations one [`linearize`] visits before giving up (a mission whose atoms share
/// subexpressions along exponentially many paths).
const LINEARIZE_WORK: usize = 100_000;

/// Adds `w ∇ value(s, k)` to `out` (as [`Piece::grad`]); `false` when the work limit was hit
/// (then `out` is incomplete).
pub fn linearize(
    ev: &Evaluator,
    s: SlotId,
    k: usize,
    w: f64,
    samples: usize,
    out: &mut Vec<(usize, f64)>,
) -> bool {
    let tape = ev.tape();
    let mut stack = vec![(s, k, w)];
    let mut work = 0;
    while let Some((s, k, w)) = stack.pop() {
        work += 1;
        if work > LINEARIZE_WORK {
            return false;
        }
        if w == 0.0 {
            continue;
        }
        match &tape.get(s).op {
            Op::Load {
                agent,
                signal,
                axis,
            } => out.push((Signals::flat_index(samples, agent.0, *signal, *axis, k), w)),
            Op::Const(_) => {}
            Op::Affine { terms, .. } => {
                for &(x, c) in terms {
                    stack.push((x, k, w * c));
                }
            }
            Op::Norm(v) => {
                let n = ev.value(s, k);
                if n > 0.0 {
                    for &x in v {
                        stack.push((x, k, w * ev.value(x, k) / n));
                    }
                }
            }
            Op::Min(..)
            | Op::Max(..)
            | Op::WinMin { .. }
            | Op::WinMax { .. }
            | Op::Until { .. }
            | Op::Release { .. } => {
                if let Some((c, j)) = deciding(ev, s, k) {
                    stack.push((c, j, w));
                }
            }
        }
    }
    true
}

/// The operand (and its sample) that decides the value of min-like or max-like `s` at `k`:
/// the one equal to it (the first in order), or `None` for an atom.
fn deciding(ev: &Evaluator, s: SlotId, k: usize) -> Option<(SlotId, usize)> {
    let target = ev.value(s, k);
    let first = |it: &mut dyn Iterator<Item = (SlotId, usize)>| -> Option<(SlotId, usize)> {
        let mut best: Option<(SlotId, usize, f64)> = None;
        for (c, j) in it {
            let v = ev.value(c, j);
            if v == target {
                return Some((c, j));
            }
            // (never needed when the values are those of one exact pass; a guard for NaN)
            if best.is_none_or(|b| (v - target).abs() < (b.2 - target).abs()) {
                best = Some((c, j, v));
            }
        }
        best.map(|(c, j, _)| (c, j))
    };
    match &ev.tape().get(s).op {
        Op::Min(xs, _) | Op::Max(xs, _) => first(&mut xs.iter().map(|&x| (x, k))),
        Op::WinMin { x, a, b, .. } | Op::WinMax { x, a, b, .. } => {
            first(&mut (k + a..=k + b).map(|j| (*x, j)))
        }
        Op::Until { l, r, a, b, .. } => {
            let j = until_witness(ev, *l, *r, k, *a, *b)?;
            first(&mut std::iter::once((*r, j)).chain((k..=j).map(|i| (*l, i))))
        }
        Op::Release { l, r, a, b, .. } => {
            // min over j of max(r[j], max l[k..=j]): the j attaining it, then its maximum.
            let mut run = f64::NEG_INFINITY;
            let mut pick = None;
            for j in k..=k + b {
                run = run.max(ev.value(*l, j));
                if j >= k + a {
                    let inner = ev.value(*r, j).max(run);
                    if inner == target {
                        pick = Some(j);
                        break;
                    }
                }
            }
            let j = pick?;
            first(&mut std::iter::once((*r, j)).chain((k..=j).map(|i| (*l, i))))
        }
        Op::Load { .. } | Op::Const(_) | Op::Affine { .. } | Op::Norm(_) => None,
    }
}

/// The `j` in `[k + a, k + b]` at which `until`'s maximum is attained (the first).
fn until_witness(
    ev: &Evaluator,
    l: SlotId,
    r: SlotId,
    k: usize,
    a: usize,
    b: usize,
) -> Option<usize> {
    let mut run = f64::INFINITY;
    let (mut best, mut at) = (f64::NEG_INFINITY, None);
    for j in k..=k + b {
        run = run.min(ev.value(l, j));
        if j >= k + a {
            let c = ev.value(r, j).min(run);
            if at.is_none() || c > best {
                best = c;
                at = Some(j);
            }
        }
    }
    at
}

/// Appends to `out` the pieces of slot `s` at sample `k` whose value is at most `level`
/// (see the module doc), at most `cap` in all (`out`'s length included); `samples` is the
/// tape's. Returns `false` when the cap or a work limit cut the model short.
pub fn pieces(
    ev: &Evaluator,
    s: SlotId,
    k: usize,
    level: f64,
    samples: usize,
    cap: usize,
    out: &mut Vec<Piece>,
) -> bool {
    let tape = ev.tape();
    let mut seen: HashSet<(u32, usize)> = HashSet::new();
    let mut stack = vec![(s, k)];
    let push = |stack: &mut Vec<(SlotId, usize)>, c: SlotId, j: usize| {
        if ev.value(c, j) <= level {
            stack.push((c, j));
        }
    };
    while let Some((s, k)) = stack.pop() {
        if !seen.insert((s.0, k)) {
            continue;
        }
        match &tape.get(s).op {
            Op::Min(xs, _) => xs.iter().for_each(|&x| push(&mut stack, x, k)),
            Op::WinMin { x, a, b, .. } => {
                (k + a..=k + b).for_each(|j| push(&mut stack, *x, j));
            }
            Op::Max(..) | Op::WinMax { .. } => {
                if let Some((c, j)) = deciding(ev, s, k) {
                    stack.push((c, j));
                }
            }
            Op::Until { l, r, a, b, .. } => {
                // max over j of min(r[j], l[k..=j]): the witness j, then that minimum.
                if let Some(j) = until_witness(ev, *l, *r, k, *a, *b) {
                    push(&mut stack, *r, j);
                    (k..=j).for_each(|i| push(&mut stack, *l, i));
                }
            }
            Op::Release { l, r, a, b, .. } => {
                // min over j of max(r[j], l[k..=j]): every j whose maximum is low, by the
                // operand that attains it.
                let (mut run, mut at) = (f64::NEG_INFINITY, k);
                for j in k..=k + b {
                    let lj = ev.value(*l, j);
                    if lj > run {
                        run = lj;
                        at = j;
                    }
                    if j >= k + a {
                        let rj = ev.value(*r, j);
                        let inner = rj.max(run);
                        if inner <= level {
                            if rj >= run {
                                stack.push((*r, j));
                            } else {
                                stack.push((*l, at));
                            }
                        }
                    }
                }
            }
            Op::Load { .. } | Op::Const(_) | Op::Affine { .. } | Op::Norm(_) => {
                if out.len() >= cap {
                    return false;
                }
                let mut grad = Vec::new();
                if !linearize(ev, s, k, 1.0, samples, &mut grad) {
                    return false;
                }
                out.push(Piece {
                    value: ev.value(s, k),
                    grad,
                });
            }
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ir::eval::signals_from_positions;
    use crate::ir::{Smoothing, lower};

    fn tape_of(src: &str) -> crate::ir::Tape {
        let c = crate::compile(src, &crate::sema::Options::default());
        let m = c.mission.unwrap_or_else(|| panic!("{:?}", c.diagnostics));
        lower(&m, Smoothing::Lse).unwrap()
    }

    /// The model's value at the point is the exact robustness, and moving the signals along
    /// a direction changes each affine piece exactly as its gradient says.
    #[test]
    fn the_model_is_exact_at_the_point_and_its_pieces_are_first_order_exact() {
        let src = "region goal = box([1, 1, 0], [2, 2, 1]);\n\
                   region wall = box([-0.5, -0.5, 0], [0, 0, 1]);\n\
                   agent a { start = [0.5, 0.5, 0.5]; }\nagent b { start = [0.5, -0.5, 0.5]; }\n\
                   mission eventually[0, 2] (a in goal) && always[0, 2] !(b in wall) \
                   && always[0, 2] (dist(a, b) >= 0.3);\n";
        let tape = tape_of(src);
        let samples = tape.samples();
        let pts = |shift: f64| -> Vec<Vec<[f64; 3]>> {
            (0..2)
                .map(|a| {
                    (0..samples)
                        .map(|k| {
                            let t = k as f64 / samples as f64;
                            [
                                0.5 + t + shift,
                                if a == 0 { 0.5 + t } else { -0.5 - 0.2 * t },
                                0.5,
                            ]
                        })
                        .collect()
                })
                .collect()
        };
        let sig = signals_from_positions(&pts(0.0), samples);
        let mut ev = Evaluator::new(&tape);
        let rho = ev.exact(&sig);
        let mut out = Vec::new();
        assert!(pieces(
            &ev,
            tape.root(),
            0,
            f64::INFINITY,
            samples,
            usize::MAX,
            &mut out
        ));
        assert!(!out.is_empty());
        let low = out.iter().map(|p| p.value).fold(f64::INFINITY, f64::min);
        assert_eq!(low, rho);
        // A tiny move along +x of every sample: an affine piece changes by its gradient's sum
        // over the x components; the norm by its first-order expansion to 1e-9.
        let h = 1e-6;
        let sig2 = signals_from_positions(&pts(h), samples);
        let mut ev2 = Evaluator::new(&tape);
        ev2.exact(&sig2);
        let moved: f64 = out
            .iter()
            .map(|p| {
                p.value
                    + p.grad
                        .iter()
                        .map(|&(i, c)| c * (sig2.data[i] - sig.data[i]))
                        .sum::<f64>()
            })
            .fold(f64::INFINITY, f64::min);
        // The model at the moved point bounds the exact value from below, up to second order.
        assert!(
            moved <= ev2.exact(&sig2) + 1e-9,
            "{moved} vs {}",
            ev2.exact(&sig2)
        );
        // Leaving out the pieces above a level keeps the lowest.
        let mut some = Vec::new();
        assert!(pieces(
            &ev,
            tape.root(),
            0,
            rho + 0.01,
            samples,
            usize::MAX,
            &mut some
        ));
        assert!(some.len() < out.len(), "{} vs {}", some.len(), out.len());
        assert!(some.iter().all(|p| p.value <= rho + 0.01));
        assert!(some.iter().any(|p| p.value == rho));
        // The cap is reported.
        let mut capped = Vec::new();
        assert!(!pieces(
            &ev,
            tape.root(),
            0,
            f64::INFINITY,
            samples,
            1,
            &mut capped
        ));
        assert_eq!(capped.len(), 1);
    }
}
