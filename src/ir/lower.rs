//! Lowering: checked mission → tape.
//!
//! - Negations are pushed to the predicates (negation normal form), where they become affine
//!   weights; `¬G = F¬`, `¬(A U B)` is a release. For LSE this changes no value
//!   (`-smax(x) = smin(-x)`); the under-approximating smoothing needs it to stay sound.
//! - Each subformula is computed over exactly the samples its users read (windows shift them).
//! - Identical instructions over identical ranges are shared; `&&`/`||` chains are flattened
//!   into one n-ary node; ±∞ constants (`true`/`false`) are folded away.
//! - The static smoothing error bound of every slot is computed on the way (fbl-notes §1.1).

use super::tape::*;
use crate::sema::AgentId;
use crate::sema::{
    Axis, Cmp, Formula, FormulaKind as F, Mission, Shape, Signal, Term, TermKind as T,
};
use crate::span::Span;
use std::collections::{HashMap, HashSet};

use foldhash::fast::FixedState;

/// Lowering's tables, hashed fast (deterministically: a fixed seed).
type Map<K, V> = HashMap<K, V, FixedState>;
type Set<K> = HashSet<K, FixedState>;

/// The largest tape accepted, in stored values (128 Mi f64 = 1 GiB a buffer; a planner's
/// incremental evaluator keeps three or four such buffers).
pub const MAX_VALUES: usize = 128 << 20;

/// Why a mission cannot be lowered.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum LowerError {
    /// The tape would need more than [`MAX_VALUES`] values.
    TooLarge {
        /// Values needed.
        values: usize,
    },
    /// A coefficient or constant of the mission's arithmetic is infinite or NaN once the
    /// terms are combined: `a.x + 1e308 + 1e308`.
    NonFinite {
        /// The term it comes from.
        span: Span,
    },
}

impl std::fmt::Display for LowerError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LowerError::TooLarge { values } => write!(
                f,
                "the mission needs {values} stored values per evaluation, more than the limit of {MAX_VALUES}"
            ),
            LowerError::NonFinite { .. } => f.write_str(
                "this term's coefficients overflow f64 once combined (beyond about ±1.8e308)",
            ),
        }
    }
}

impl LowerError {
    /// As a diagnostic of `m` (`stlc::formula-too-large` at the mission, `stlc::non-finite` at
    /// the term).
    pub fn diagnostic(&self, m: &Mission) -> crate::diag::Diagnostic {
        use crate::diag::{Code, Diagnostic};
        match self {
            LowerError::TooLarge { .. } => Diagnostic::new(
                Code::FormulaTooLarge,
                m.formula.span,
                self.to_string(),
            )
            .label("lowering this mission")
            .help(
                "shorten the intervals, sample more coarsely (a larger `dt`), or use fewer agents",
            ),
            LowerError::NonFinite { span } => {
                Diagnostic::new(Code::NonFinite, *span, self.to_string())
                    .label("an infinite or NaN coefficient")
                    .help("use smaller numbers: every constant and coefficient must be finite")
            }
        }
    }
}

/// A value during lowering: a constant (folded) or a slot.
#[derive(Clone, Copy, Debug, PartialEq)]
enum V {
    Const(f64),
    Slot(SlotId),
}

/// A linear combination of slots: `c + Σ w s`.
#[derive(Clone, Debug, Default)]
struct Lin {
    c: f64,
    terms: Vec<(SlotId, f64)>,
}

impl Lin {
    fn scale(mut self, w: f64) -> Lin {
        self.c *= w;
        for t in &mut self.terms {
            t.1 *= w;
        }
        self
    }

    fn add(mut self, other: Lin) -> Lin {
        self.c += other.c;
        for (s, w) in other.terms {
            match self.terms.iter_mut().find(|t| t.0 == s) {
                Some(t) => t.1 += w,
                None => self.terms.push((s, w)),
            }
        }
        self.terms.retain(|t| t.1 != 0.0);
        self
    }

    fn of(v: V) -> Lin {
        match v {
            V::Const(c) => Lin { c, terms: vec![] },
            V::Slot(s) => Lin {
                c: 0.0,
                terms: vec![(s, 1.0)],
            },
        }
    }
}

struct Lower<'m> {
    m: &'m Mission,
    tape: Tape,
    cse: Map<Vec<u64>, SlotId>,
    /// Slots that are formula-level conjunctions / disjunctions (flattened into their parent).
    ands: Set<SlotId>,
    ors: Set<SlotId>,
    smoothing: Smoothing,
}

/// Lowers a checked mission to a tape for the given smoothing.
pub fn lower(m: &Mission, smoothing: Smoothing) -> Result<Tape, LowerError> {
    let names = m.agents.iter().map(|a| a.name.clone()).collect();
    let mut l = Lower {
        m,
        tape: Tape::new(names, m.samples, m.planner.dt, smoothing),
        cse: Map::default(),
        ands: Set::default(),
        ors: Set::default(),
        smoothing,
    };
    // Top-level conjuncts are lowered one by one so that an evaluation can be explained.
    let parts: Vec<&Formula> = match &m.formula.kind {
        F::And(xs) => xs.iter().collect(),
        F::True
        | F::False
        | F::Pred { .. }
        | F::In { .. }
        | F::Not(_)
        | F::Or(_)
        | F::Implies(..)
        | F::Iff(..)
        | F::Always { .. }
        | F::Eventually { .. }
        | F::Until { .. } => vec![&m.formula],
    };
    let mut vals = Vec::with_capacity(parts.len());
    for p in &parts {
        let v = l.formula(p, false, 0, 1);
        let slot = l.slot(v, 0, 1, p.span);
        l.tape.conjuncts.push(Conjunct {
            slot,
            text: crate::sema::print::formula(m, p),
            span: p.span,
        });
        vals.push(V::Slot(slot));
    }
    let root = if vals.len() == 1 {
        vals[0]
    } else {
        l.nary(false, vals, Soft::Lse, 0, 1, m.formula.span, true)
    };
    l.tape.root = l.slot(root, 0, 1, m.formula.span);
    for ins in &l.tape.instrs {
        if let Op::Affine { c, terms } = &ins.op {
            if !c.is_finite() || terms.iter().any(|(_, w)| !w.is_finite()) {
                return Err(LowerError::NonFinite { span: ins.span });
            }
        }
    }
    let values = l.tape.value_count();
    if values > MAX_VALUES {
        return Err(LowerError::TooLarge { values });
    }
    Ok(l.tape)
}

/// Samples `[ka, kb]` covered by the interval `[a, b]` seconds (within 1e-9 s).
pub fn window(a: f64, b: f64, dt: f64) -> (usize, usize) {
    let ka = ((a - 1e-9) / dt).ceil().max(0.0) as usize;
    let kb = ((b + 1e-9) / dt).floor().max(0.0) as usize;
    (ka, kb)
}

fn key(op: &Op, lo: usize, hi: usize) -> Vec<u64> {
    let soft = |s: &Soft| *s as u64;
    let mut k = vec![lo as u64, hi as u64];
    match op {
        Op::Load {
            agent,
            signal,
            axis,
        } => k.extend([0, agent.0 as u64, *signal as u64, *axis as u64]),
        Op::Const(c) => k.extend([1, c.to_bits()]),
        Op::Affine { c, terms } => {
            k.extend([2, c.to_bits()]);
            for (s, w) in terms {
                k.extend([s.0 as u64, w.to_bits()]);
            }
        }
        Op::Norm(v) => k.extend([3, v[0].0 as u64, v[1].0 as u64, v[2].0 as u64]),
        Op::Min(xs, s) | Op::Max(xs, s) => {
            k.extend([if matches!(op, Op::Min(..)) { 4 } else { 5 }, soft(s)]);
            k.extend(xs.iter().map(|x| x.0 as u64));
        }
        Op::WinMin { x, a, b, soft: s } | Op::WinMax { x, a, b, soft: s } => k.extend([
            if matches!(op, Op::WinMin { .. }) {
                6
            } else {
                7
            },
            x.0 as u64,
            *a as u64,
            *b as u64,
            soft(s),
        ]),
        Op::Until {
            l,
            r,
            a,
            b,
            soft: s,
        }
        | Op::Release {
            l,
            r,
            a,
            b,
            soft: s,
        } => k.extend([
            if matches!(op, Op::Until { .. }) { 8 } else { 9 },
            l.0 as u64,
            r.0 as u64,
            *a as u64,
            *b as u64,
            soft(s),
        ]),
    }
    k
}

const INV_E: f64 = 1.0 / std::f64::consts::E;

impl Lower<'_> {
    /// Appends (or reuses) an instruction and computes its error bound.
    fn emit(&mut self, op: Op, lo: usize, hi: usize, span: Span) -> SlotId {
        let k = key(&op, lo, hi);
        if let Some(&s) = self.cse.get(&k) {
            return s;
        }
        let b = |s: &SlotId| {
            let i = self.tape.get(*s);
            (i.down, i.up)
        };
        let maxb = |xs: &[SlotId]| {
            xs.iter()
                .map(b)
                .fold((0.0f64, 0.0f64), |a, x| (a.0.max(x.0), a.1.max(x.1)))
        };
        let ln = |n: usize| (n as f64).ln();
        let mean = |n: usize| (n as f64 - 1.0) * INV_E;
        let (down, up) = match &op {
            Op::Load { .. } | Op::Const(_) => (0.0, 0.0),
            Op::Affine { terms, .. } => terms.iter().fold((0.0, 0.0), |(d, u), (s, w)| {
                let (sd, su) = b(s);
                if *w >= 0.0 {
                    (d + w * sd, u + w * su)
                } else {
                    (d - w * su, u - w * sd)
                }
            }),
            Op::Norm(v) => {
                let e: f64 = v
                    .iter()
                    .map(|s| {
                        let (d, u) = b(s);
                        d.max(u)
                    })
                    .sum();
                (e, e)
            }
            Op::Min(xs, s) => {
                let (d, u) = maxb(xs);
                match s {
                    Soft::Lse => (d + ln(xs.len()), u),
                    Soft::Mean => (d, u + mean(xs.len())),
                }
            }
            Op::Max(xs, s) => {
                let (d, u) = maxb(xs);
                match s {
                    Soft::Lse => (d, u + ln(xs.len())),
                    Soft::Mean => (d + mean(xs.len()), u),
                }
            }
            Op::WinMin { x, a, b: kb, soft } => {
                let (d, u) = b(x);
                let n = kb - a + 1;
                match soft {
                    Soft::Lse => (d + ln(n), u),
                    Soft::Mean => (d, u + mean(n)),
                }
            }
            Op::WinMax { x, a, b: kb, soft } => {
                let (d, u) = b(x);
                let n = kb - a + 1;
                match soft {
                    Soft::Lse => (d, u + ln(n)),
                    Soft::Mean => (d + mean(n), u),
                }
            }
            Op::Until {
                l,
                r,
                a,
                b: kb,
                soft,
            } => {
                // Inner soft-min over at most kb + 2 values, outer soft-max over kb - a + 1.
                let (d, u) = maxb(&[*l, *r]);
                let (d, u) = (d + ln(kb + 2), u);
                let n = kb - a + 1;
                match soft {
                    Soft::Lse => (d, u + ln(n)),
                    Soft::Mean => (d + mean(n), u),
                }
            }
            Op::Release {
                l,
                r,
                a,
                b: kb,
                soft,
            } => {
                let (d, u) = maxb(&[*l, *r]);
                let (d, u) = match soft {
                    Soft::Lse => (d, u + ln(kb + 2)),
                    Soft::Mean => (d + mean(kb + 2), u),
                };
                (d + ln(kb - a + 1), u)
            }
        };
        let s = self
            .tape
            .push(Instr {
                op,
                lo,
                hi,
                span,
                down,
                up,
            })
            .unwrap_or_else(|e| panic!("lowering produced an invalid tape: {e:?}"));
        self.cse.insert(k, s);
        s
    }

    fn slot(&mut self, v: V, lo: usize, hi: usize, span: Span) -> SlotId {
        match v {
            V::Slot(s) => s,
            V::Const(c) => self.emit(Op::Const(c), lo, hi, span),
        }
    }

    fn lin_slot(&mut self, l: Lin, lo: usize, hi: usize, span: Span) -> V {
        match l.terms.as_slice() {
            [] => V::Const(l.c),
            [(s, w)] if *w == 1.0 && l.c == 0.0 => V::Slot(*s),
            _ => V::Slot(self.emit(
                Op::Affine {
                    c: l.c,
                    terms: l.terms,
                },
                lo,
                hi,
                span,
            )),
        }
    }

    fn under(&self) -> bool {
        self.smoothing == Smoothing::Under
    }

    /// The smoothing of a max-like (`max = true`) or min-like node whose value enters the
    /// robustness with positive (`pos`) or negative sign.
    fn soft(&self, max: bool, pos: bool) -> Soft {
        // Under-approximation: a positive min uses LSE (below min), a positive max the mean
        // (below max); with negative sign, the other way round.
        if self.under() && (max == pos) {
            Soft::Mean
        } else {
            Soft::Lse
        }
    }

    /// n-ary min (`max = false`) or max. `formula`: a formula-level and/or, flattened.
    #[allow(clippy::too_many_arguments)]
    fn nary(
        &mut self,
        max: bool,
        vals: Vec<V>,
        soft: Soft,
        lo: usize,
        hi: usize,
        span: Span,
        formula: bool,
    ) -> V {
        let (absorb, neutral) = if max {
            (f64::INFINITY, f64::NEG_INFINITY)
        } else {
            (f64::NEG_INFINITY, f64::INFINITY)
        };
        let mut slots: Vec<SlotId> = Vec::new();
        // Operands already in `slots`, once there are many (a fleet's pairs): a linear
        // search each would make the root of a large conjunction quadratic.
        let mut seen: Set<SlotId> = Set::default();
        let mut fresh = |slots: &mut Vec<SlotId>, s: SlotId| {
            if slots.len() < 32 {
                if slots.contains(&s) {
                    return false;
                }
                if slots.len() == 31 {
                    seen.extend(slots.iter().copied());
                    seen.insert(s);
                }
                true
            } else {
                seen.insert(s)
            }
        };
        let mut konst: Option<f64> = None;
        for v in vals {
            match v {
                V::Const(c) if c == absorb => return V::Const(absorb),
                V::Const(c) if c == neutral => {}
                V::Const(c) => {
                    konst = Some(konst.map_or(c, |k| if max { k.max(c) } else { k.min(c) }))
                }
                V::Slot(s) => {
                    let nested = if max {
                        self.ors.contains(&s)
                    } else {
                        self.ands.contains(&s)
                    };
                    let same_soft = matches!((&self.tape.get(s).op, max), (Op::Min(_, x), false) | (Op::Max(_, x), true) if *x == soft);
                    if formula && nested && same_soft {
                        let inner = self.tape.get(s).op.operands();
                        for i in inner {
                            if fresh(&mut slots, i) {
                                slots.push(i);
                            }
                        }
                    } else if fresh(&mut slots, s) {
                        slots.push(s);
                    }
                }
            }
        }
        if let Some(c) = konst {
            slots.push(self.emit(Op::Const(c), lo, hi, span));
        }
        let out = match slots.len() {
            0 => return V::Const(neutral),
            1 => slots[0],
            _ => {
                let op = if max {
                    Op::Max(slots, soft)
                } else {
                    Op::Min(slots, soft)
                };
                self.emit(op, lo, hi, span)
            }
        };
        if formula {
            if max {
                self.ors.insert(out);
            } else {
                self.ands.insert(out);
            }
        }
        V::Slot(out)
    }

    fn load(&mut self, agent: AgentId, signal: Signal, axis: Axis, span: Span) -> SlotId {
        let samples = self.tape.samples;
        self.emit(
            Op::Load {
                agent,
                signal,
                axis,
            },
            0,
            samples,
            span,
        )
    }

    // ------------------------------------------------------------ formulas

    /// The robustness of `f` (of `!f` when `neg`) over samples `[lo, hi)`.
    fn formula(&mut self, f: &Formula, neg: bool, lo: usize, hi: usize) -> V {
        let span = f.span;
        match &f.kind {
            F::True => V::Const(if neg {
                f64::NEG_INFINITY
            } else {
                f64::INFINITY
            }),
            F::False => V::Const(if neg {
                f64::INFINITY
            } else {
                f64::NEG_INFINITY
            }),
            F::Pred { lhs, op, rhs } => {
                // rho = s (lhs - rhs) with s = +1 for >=, -1 for <=, negated under `!`.
                let s = if (*op == Cmp::Ge) != neg { 1.0 } else { -1.0 };
                let l = self.term(lhs, s > 0.0, lo, hi).scale(s);
                let r = self.term(rhs, s < 0.0, lo, hi).scale(-s);
                self.lin_slot(l.add(r), lo, hi, span)
            }
            F::In { agent, region } => {
                let shape = self.m.regions[*region].shape;
                let p: Vec<SlotId> = Axis::ALL
                    .iter()
                    .map(|&ax| self.load(*agent, Signal::Pos, ax, span))
                    .collect();
                match shape {
                    Shape::Box { lo: blo, hi: bhi } => {
                        let sgn = if neg { -1.0 } else { 1.0 };
                        let mut faces = Vec::with_capacity(6);
                        for l in 0..3 {
                            let lower = Lin {
                                c: -blo[l],
                                terms: vec![(p[l], 1.0)],
                            }
                            .scale(sgn);
                            let upper = Lin {
                                c: bhi[l],
                                terms: vec![(p[l], -1.0)],
                            }
                            .scale(sgn);
                            faces.push(self.lin_slot(lower, lo, hi, span));
                            faces.push(self.lin_slot(upper, lo, hi, span));
                        }
                        let soft = self.soft(neg, true);
                        self.nary(neg, faces, soft, lo, hi, span, false)
                    }
                    Shape::Ball { center, radius } => {
                        let d: Vec<SlotId> = (0..3)
                            .map(|l| {
                                let lin = Lin {
                                    c: -center[l],
                                    terms: vec![(p[l], 1.0)],
                                };
                                match self.lin_slot(lin, lo, hi, span) {
                                    V::Slot(s) => s,
                                    V::Const(_) => unreachable!("a load is never constant"),
                                }
                            })
                            .collect();
                        let norm = self.emit(Op::Norm([d[0], d[1], d[2]]), lo, hi, span);
                        let lin = Lin {
                            c: radius,
                            terms: vec![(norm, -1.0)],
                        }
                        .scale(if neg { -1.0 } else { 1.0 });
                        self.lin_slot(lin, lo, hi, span)
                    }
                }
            }
            F::Not(a) => self.formula(a, !neg, lo, hi),
            F::And(xs) | F::Or(xs) => {
                // De Morgan under negation.
                let max = matches!(f.kind, F::Or(_)) != neg;
                let vals = xs.iter().map(|x| self.formula(x, neg, lo, hi)).collect();
                let soft = self.soft(max, true);
                self.nary(max, vals, soft, lo, hi, span, true)
            }
            F::Implies(a, b) => {
                // a -> b = !a || b; negated: a && !b.
                let va = self.formula(a, !neg, lo, hi);
                let vb = self.formula(b, neg, lo, hi);
                let soft = self.soft(!neg, true);
                self.nary(!neg, vec![va, vb], soft, lo, hi, span, true)
            }
            F::Iff(a, b) => {
                // (a -> b) && (b -> a); negated: (a && !b) || (b && !a).
                let (pa, na) = (
                    self.formula(a, false, lo, hi),
                    self.formula(a, true, lo, hi),
                );
                let (pb, nb) = (
                    self.formula(b, false, lo, hi),
                    self.formula(b, true, lo, hi),
                );
                let (inner_max, outer_max) = if neg { (false, true) } else { (true, false) };
                let si = self.soft(inner_max, true);
                let so = self.soft(outer_max, true);
                let (x, y) = if neg {
                    ((pa, nb), (pb, na))
                } else {
                    ((na, pb), (nb, pa))
                };
                let x = self.nary(inner_max, vec![x.0, x.1], si, lo, hi, span, true);
                let y = self.nary(inner_max, vec![y.0, y.1], si, lo, hi, span, true);
                self.nary(outer_max, vec![x, y], so, lo, hi, span, true)
            }
            F::Always { lo: a, hi: b, body } | F::Eventually { lo: a, hi: b, body } => {
                let max = matches!(f.kind, F::Eventually { .. }) != neg;
                let (ka, kb) = window(*a, *b, self.tape.dt);
                if ka > kb {
                    // No sample in the window: min of nothing is +inf, max of nothing -inf.
                    return V::Const(if max {
                        f64::NEG_INFINITY
                    } else {
                        f64::INFINITY
                    });
                }
                let v = self.formula(body, neg, lo + ka, hi + kb);
                let x = match v {
                    V::Const(c) => return V::Const(c),
                    V::Slot(x) => x,
                };
                let soft = self.soft(max, true);
                let op = if max {
                    Op::WinMax {
                        x,
                        a: ka,
                        b: kb,
                        soft,
                    }
                } else {
                    Op::WinMin {
                        x,
                        a: ka,
                        b: kb,
                        soft,
                    }
                };
                V::Slot(self.emit(op, lo, hi, span))
            }
            F::Until {
                lo: a,
                hi: b,
                lhs,
                rhs,
            } => {
                let (ka, kb) = window(*a, *b, self.tape.dt);
                if ka > kb {
                    return V::Const(if neg {
                        f64::INFINITY
                    } else {
                        f64::NEG_INFINITY
                    });
                }
                let vl = self.formula(lhs, neg, lo, hi + kb);
                let vr = self.formula(rhs, neg, lo, hi + kb);
                self.until(neg, vl, vr, ka, kb, lo, hi, span)
            }
        }
    }

    /// Until (`release = false`) or its dual, with constants folded.
    #[allow(clippy::too_many_arguments)]
    fn until(
        &mut self,
        release: bool,
        l: V,
        r: V,
        ka: usize,
        kb: usize,
        lo: usize,
        hi: usize,
        span: Span,
    ) -> V {
        let (top, bottom) = if release {
            (f64::NEG_INFINITY, f64::INFINITY)
        } else {
            (f64::INFINITY, f64::NEG_INFINITY)
        };
        // `top` is the neutral value of the inner operation on l (min for until). The soft
        // flag is that of the max-like parts: the outer max of until, the inner max of release.
        let max_soft = self.soft(true, true);
        let win = |this: &mut Self, max: bool, x: SlotId, a: usize, b: usize| {
            let soft = this.soft(max, true);
            let op = if max {
                Op::WinMax { x, a, b, soft }
            } else {
                Op::WinMin { x, a, b, soft }
            };
            V::Slot(this.emit(op, lo, hi, span))
        };
        match (l, r) {
            (V::Const(cl), V::Const(cr)) => V::Const(if release { cl.max(cr) } else { cl.min(cr) }),
            // The prefix includes l at t itself: l = bottom absorbs everything.
            (V::Const(c), _) if c == bottom => V::Const(bottom),
            (_, V::Const(c)) if c == bottom => V::Const(bottom),
            // l never limits: until is eventually r (release is always r).
            (V::Const(c), V::Slot(rs)) if c == top => win(self, !release, rs, ka, kb),
            // r always met: the best j is the first one, so l must hold on [t, t + a].
            (V::Slot(ls), V::Const(c)) if c == top => win(self, release, ls, 0, ka),
            (l, r) => {
                let l = self.slot(l, lo, hi + kb, span);
                let r = self.slot(r, lo, hi + kb, span);
                let op = if release {
                    Op::Release {
                        l,
                        r,
                        a: ka,
                        b: kb,
                        soft: max_soft,
                    }
                } else {
                    Op::Until {
                        l,
                        r,
                        a: ka,
                        b: kb,
                        soft: max_soft,
                    }
                };
                V::Slot(self.emit(op, lo, hi, span))
            }
        }
    }

    // ------------------------------------------------------------ terms

    /// A term as a linear combination of slots. `pos`: the term enters the robustness with a
    /// positive sign (chooses the direction of smoothing under [`Smoothing::Under`]).
    fn term(&mut self, t: &Term, pos: bool, lo: usize, hi: usize) -> Lin {
        let span = t.span;
        match &t.kind {
            T::Const(c) => Lin {
                c: *c,
                terms: vec![],
            },
            T::Signal {
                agent,
                signal,
                axis,
            } => Lin::of(V::Slot(self.load(*agent, *signal, *axis, span))),
            T::Add(a, b) => self.term(a, pos, lo, hi).add(self.term(b, pos, lo, hi)),
            T::Sub(a, b) => {
                let a = self.term(a, pos, lo, hi);
                a.add(self.term(b, !pos, lo, hi).scale(-1.0))
            }
            T::Scale(c, a) => self.term(a, pos == (*c >= 0.0), lo, hi).scale(*c),
            T::Neg(a) => self.term(a, !pos, lo, hi).scale(-1.0),
            T::Abs(a) => {
                let x = self.term(a, pos, lo, hi);
                let nx = self.term(a, !pos, lo, hi).scale(-1.0);
                let vals = vec![
                    self.lin_slot(x, lo, hi, span),
                    self.lin_slot(nx, lo, hi, span),
                ];
                let soft = self.soft(true, pos);
                Lin::of(self.nary(true, vals, soft, lo, hi, span, false))
            }
            T::Min(xs) | T::Max(xs) => {
                let max = matches!(t.kind, T::Max(_));
                let vals = xs
                    .iter()
                    .map(|x| {
                        let l = self.term(x, pos, lo, hi);
                        self.lin_slot(l, lo, hi, span)
                    })
                    .collect();
                let soft = self.soft(max, pos);
                Lin::of(self.nary(max, vals, soft, lo, hi, span, false))
            }
            T::Norm(v) => {
                let comps: Vec<V> = v
                    .iter()
                    .map(|x| {
                        let l = self.term(x, true, lo, hi);
                        self.lin_slot(l, lo, hi, span)
                    })
                    .collect();
                if let [V::Const(a), V::Const(b), V::Const(c)] = comps[..] {
                    return Lin {
                        c: (a * a + b * b + c * c).sqrt(),
                        terms: vec![],
                    };
                }
                let s: Vec<SlotId> = comps
                    .into_iter()
                    .map(|c| self.slot(c, lo, hi, span))
                    .collect();
                Lin::of(V::Slot(self.emit(
                    Op::Norm([s[0], s[1], s[2]]),
                    lo,
                    hi,
                    span,
                )))
            }
            T::NormInf(v) => {
                let mut vals = Vec::with_capacity(6);
                for x in v.iter() {
                    let p = self.term(x, pos, lo, hi);
                    let n = self.term(x, !pos, lo, hi).scale(-1.0);
                    vals.push(self.lin_slot(p, lo, hi, span));
                    vals.push(self.lin_slot(n, lo, hi, span));
                }
                let soft = self.soft(true, pos);
                Lin::of(self.nary(true, vals, soft, lo, hi, span, false))
            }
        }
    }
}
