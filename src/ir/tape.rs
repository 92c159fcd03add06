//! The tape: a flat list of instructions over whole signals, operands before users.

use crate::sema::{AgentId, Axis, Signal};
use crate::span::Span;

/// The id of an instruction's result (its index in [`Tape::instrs`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct SlotId(pub u32);

impl SlotId {
    /// The index.
    pub fn index(self) -> usize {
        self.0 as usize
    }
}

impl std::fmt::Display for SlotId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "%{}", self.0)
    }
}

/// How a min-like or max-like instruction is smoothed (the exact pass ignores it).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Soft {
    /// Log-sum-exp: soft-min under-approximates min, soft-max over-approximates max.
    Lse,
    /// Boltzmann-weighted mean: under-approximates max (and over-approximates min).
    Mean,
}

/// One operation. Every operation maps its operands' signals to one signal; at sample `k`
/// (absolute sample index) pointwise operations read their operands at `k`.
#[derive(Clone, Debug, PartialEq)]
pub enum Op {
    /// An agent's signal component (always over all samples).
    Load {
        /// The agent.
        agent: AgentId,
        /// Position, velocity or acceleration.
        signal: Signal,
        /// The component.
        axis: Axis,
    },
    /// A constant signal (possibly ±∞).
    Const(f64),
    /// `c + Σ w_i x_i`: arithmetic, predicates (`lhs - rhs`) and negation.
    Affine {
        /// Constant part.
        c: f64,
        /// Weighted operands.
        terms: Vec<(SlotId, f64)>,
    },
    /// Euclidean norm of three components (smooth except at 0, where the gradient is taken as 0).
    Norm([SlotId; 3]),
    /// Pointwise n-ary minimum: conjunction, box membership, `min(..)`.
    Min(Vec<SlotId>, Soft),
    /// Pointwise n-ary maximum: disjunction, negated membership, `max(..)`, `abs`, `norm_inf`.
    Max(Vec<SlotId>, Soft),
    /// `v[k] = min over j in [k+a, k+b] of x[j]` (always).
    WinMin {
        /// Operand.
        x: SlotId,
        /// Window start offset, samples.
        a: usize,
        /// Window end offset (inclusive), samples.
        b: usize,
        /// Smoothing.
        soft: Soft,
    },
    /// `v[k] = max over j in [k+a, k+b] of x[j]` (eventually).
    WinMax {
        /// Operand.
        x: SlotId,
        /// Window start offset, samples.
        a: usize,
        /// Window end offset (inclusive), samples.
        b: usize,
        /// Smoothing.
        soft: Soft,
    },
    /// `v[k] = max over j in [k+a, k+b] of min(r[j], min over i in [k, j] of l[i])`.
    Until {
        /// Must hold up to and including the instant `r` is met.
        l: SlotId,
        /// Must be met in the window.
        r: SlotId,
        /// Window start offset, samples.
        a: usize,
        /// Window end offset (inclusive), samples.
        b: usize,
        /// Smoothing of the max-like parts (the min-like parts are always LSE).
        soft: Soft,
    },
    /// The dual of until (negated until in negation normal form):
    /// `v[k] = min over j in [k+a, k+b] of max(r[j], max over i in [k, j] of l[i])`.
    Release {
        /// Left operand (negated).
        l: SlotId,
        /// Right operand (negated).
        r: SlotId,
        /// Window start offset, samples.
        a: usize,
        /// Window end offset (inclusive), samples.
        b: usize,
        /// Smoothing of the max-like parts.
        soft: Soft,
    },
}

impl Op {
    /// The operands, in order.
    pub fn operands(&self) -> Vec<SlotId> {
        match self {
            Op::Load { .. } | Op::Const(_) => vec![],
            Op::Affine { terms, .. } => terms.iter().map(|t| t.0).collect(),
            Op::Norm(v) => v.to_vec(),
            Op::Min(xs, _) | Op::Max(xs, _) => xs.clone(),
            Op::WinMin { x, .. } | Op::WinMax { x, .. } => vec![*x],
            Op::Until { l, r, .. } | Op::Release { l, r, .. } => vec![*l, *r],
        }
    }

    /// Calls `f` on each operand, in order (as [`Op::operands`], without allocating).
    pub fn visit_operands(&self, mut f: impl FnMut(SlotId)) {
        match self {
            Op::Load { .. } | Op::Const(_) => {}
            Op::Affine { terms, .. } => terms.iter().for_each(|t| f(t.0)),
            Op::Norm(v) => v.iter().for_each(|s| f(*s)),
            Op::Min(xs, _) | Op::Max(xs, _) => xs.iter().for_each(|s| f(*s)),
            Op::WinMin { x, .. } | Op::WinMax { x, .. } => f(*x),
            Op::Until { l, r, .. } | Op::Release { l, r, .. } => {
                f(*l);
                f(*r);
            }
        }
    }

    /// The samples of an operand needed to compute samples `[lo, hi)` of this operation.
    pub fn needs(&self, lo: usize, hi: usize) -> (usize, usize) {
        match self {
            Op::WinMin { a, b, .. } | Op::WinMax { a, b, .. } => (lo + a, hi - 1 + b + 1),
            Op::Until { b, .. } | Op::Release { b, .. } => (lo, hi - 1 + b + 1),
            Op::Load { .. }
            | Op::Const(_)
            | Op::Affine { .. }
            | Op::Norm(_)
            | Op::Min(..)
            | Op::Max(..) => (lo, hi),
        }
    }
}

/// A `min`/`max` with at most this many operands may recompute its `affine` operands instead
/// of reading them stored ([`Tape::transient`]).
pub const TRANSIENT_READER_OPERANDS: usize = 8;

/// An `affine` is transient only if its reader comes at most this many instructions after it
/// (so that checking the order condition stays cheap).
pub const TRANSIENT_REACH: usize = 64;

/// One instruction: an operation computed over the samples `[lo, hi)`.
#[derive(Clone, Debug, PartialEq)]
pub struct Instr {
    /// What it computes.
    pub op: Op,
    /// First sample computed.
    pub lo: usize,
    /// One past the last sample computed.
    pub hi: usize,
    /// The source text it came from.
    pub span: Span,
    /// Static bound on the smoothing error, as coefficients of `1/k`: the smooth value lies in
    /// `[exact - down/k, exact + up/k]` for every trajectory.
    pub down: f64,
    /// See [`Instr::down`].
    pub up: f64,
}

impl Instr {
    /// Number of samples computed.
    pub fn len(&self) -> usize {
        self.hi - self.lo
    }

    /// True if no sample is computed (never the case on a well-formed tape).
    pub fn is_empty(&self) -> bool {
        self.hi == self.lo
    }
}

/// A top-level conjunct of the mission, for explaining an evaluation.
#[derive(Clone, Debug, PartialEq)]
pub struct Conjunct {
    /// Its value (at sample 0).
    pub slot: SlotId,
    /// Its checked formula, printed.
    pub text: String,
    /// Where it came from.
    pub span: Span,
}

/// The lowered mission. Its fields are private to `ir` (the lowering builds it, the
/// evaluator reads it); everyone else reads it through the accessors.
#[derive(Clone, Debug, PartialEq)]
pub struct Tape {
    /// The instructions; operands always come first.
    pub(super) instrs: Vec<Instr>,
    /// The mission's robustness is this slot's value at sample 0.
    pub(super) root: SlotId,
    /// Samples per signal (`t_k = k dt`, k = 0 .. samples-1).
    pub(super) samples: usize,
    /// Sampling time, s.
    pub(super) dt: f64,
    /// Number of agents (the signal buffer's first dimension).
    pub(super) agents: usize,
    /// Agent names, for printing.
    pub(super) agent_names: Vec<String>,
    /// The mission's top-level conjuncts.
    pub(super) conjuncts: Vec<Conjunct>,
    /// How the tape is smoothed.
    pub(super) smoothing: Smoothing,
}

/// Which smooth semantics the tape was lowered for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Hash)]
pub enum Smoothing {
    /// Log-sum-exp soft-min and soft-max everywhere (FBL/FBDL). `|smooth - exact| <= delta`.
    #[default]
    Lse,
    /// Gilpin–Kurtz–Lin 2021: LSE soft-min and Boltzmann soft-max, negations pushed to the
    /// predicates. Under-approximates: `exact - delta <= smooth <= exact`, so smooth > 0 implies
    /// satisfaction.
    Under,
}

/// A problem with a tape under construction (a bug in lowering, not a user error).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum TapeError {
    /// An operand does not precede its user.
    OperandAfterUser {
        /// The new instruction's id.
        user: u32,
        /// The offending operand.
        operand: u32,
    },
    /// An operand does not cover the samples its user reads.
    RangeNotCovered {
        /// The new instruction's id.
        user: u32,
        /// The offending operand.
        operand: u32,
    },
    /// A range that is empty or past the end of the signals.
    BadRange {
        /// The new instruction's id.
        user: u32,
    },
}

/// The coupling of a mission's agents through its tape: the terms of its top-level
/// conjunction and the agents each reads. Two agents are coupled when a term reads both: each
/// must hear the other's trajectory.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Coupling {
    /// Whether the mission's top level is a conjunction (a `min` of terms). When it is not,
    /// the whole mission is one term.
    pub conjunction: bool,
    /// Each term's slot and the agents it reads (sorted).
    pub terms: Vec<(SlotId, Vec<AgentId>)>,
    /// For each agent, the other agents it shares a term with (sorted).
    pub neighbours: Vec<Vec<AgentId>>,
}

impl Tape {
    /// The agents each instruction reads (sorted): a load its agent, any other instruction
    /// the union of its operands'.
    pub fn reads(&self) -> Vec<Box<[u32]>> {
        let mut deps: Vec<Box<[u32]>> = Vec::with_capacity(self.instrs.len());
        let mut set: Vec<u32> = Vec::new();
        for ins in &self.instrs {
            set.clear();
            if let Op::Load { agent, .. } = ins.op {
                set.push(agent.0 as u32);
            }
            for s in ins.op.operands() {
                set.extend_from_slice(&deps[s.index()]);
            }
            set.sort_unstable();
            set.dedup();
            deps.push(set.as_slice().into());
        }
        deps
    }

    /// The terms of the mission's top-level conjunction: the root's operands when it is a
    /// `min` (`true`), else the root alone (`false`).
    pub fn terms(&self) -> (bool, Vec<SlotId>) {
        match &self.get(self.root).op {
            Op::Min(xs, _) => (true, xs.clone()),
            Op::Load { .. }
            | Op::Const(_)
            | Op::Affine { .. }
            | Op::Norm(_)
            | Op::Max(..)
            | Op::WinMin { .. }
            | Op::WinMax { .. }
            | Op::Until { .. }
            | Op::Release { .. } => (false, vec![self.root]),
        }
    }

    /// Which agents the mission couples ([`Coupling`]).
    pub fn coupling(&self) -> Coupling {
        let deps = self.reads();
        let (conjunction, slots) = self.terms();
        let terms: Vec<(SlotId, Vec<AgentId>)> = slots
            .into_iter()
            .map(|s| {
                let agents = deps[s.index()]
                    .iter()
                    .map(|&a| AgentId(a as usize))
                    .collect();
                (s, agents)
            })
            .collect();
        let mut neighbours: Vec<Vec<AgentId>> = vec![Vec::new(); self.agents];
        for (_, agents) in &terms {
            for &a in agents {
                neighbours[a.0].extend(agents.iter().filter(|&&b| b != a));
            }
        }
        for n in &mut neighbours {
            n.sort_unstable();
            n.dedup();
        }
        Coupling {
            conjunction,
            terms,
            neighbours,
        }
    }

    /// The instructions; operands always come first.
    pub fn instrs(&self) -> &[Instr] {
        &self.instrs
    }

    /// The slot whose value at sample 0 is the mission's robustness.
    pub fn root(&self) -> SlotId {
        self.root
    }

    /// Samples per signal (`t_k = k dt`, k = 0 .. samples-1).
    pub fn samples(&self) -> usize {
        self.samples
    }

    /// Sampling time, s.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Number of agents (the signal buffer's first dimension).
    pub fn agents(&self) -> usize {
        self.agents
    }

    /// Agent names, for printing.
    pub fn agent_names(&self) -> &[String] {
        &self.agent_names
    }

    /// The mission's top-level conjuncts.
    pub fn conjuncts(&self) -> &[Conjunct] {
        &self.conjuncts
    }

    /// How the tape is smoothed.
    pub fn smoothing(&self) -> Smoothing {
        self.smoothing
    }

    /// An empty tape for `agents` agents and `samples` samples at `dt`.
    pub fn new(agent_names: Vec<String>, samples: usize, dt: f64, smoothing: Smoothing) -> Self {
        Tape {
            instrs: Vec::new(),
            root: SlotId(0),
            samples,
            dt,
            agents: agent_names.len(),
            agent_names,
            conjuncts: Vec::new(),
            smoothing,
        }
    }

    /// Appends an instruction, checking that its operands precede it and cover the samples it
    /// reads, and that its range lies within the signals.
    pub fn push(&mut self, instr: Instr) -> Result<SlotId, TapeError> {
        let id = self.instrs.len() as u32;
        if instr.lo >= instr.hi || instr.hi > self.samples {
            return Err(TapeError::BadRange { user: id });
        }
        let (need_lo, need_hi) = instr.op.needs(instr.lo, instr.hi);
        for s in instr.op.operands() {
            let Some(op) = self.instrs.get(s.index()) else {
                return Err(TapeError::OperandAfterUser {
                    user: id,
                    operand: s.0,
                });
            };
            if op.lo > need_lo || op.hi < need_hi {
                return Err(TapeError::RangeNotCovered {
                    user: id,
                    operand: s.0,
                });
            }
        }
        self.instrs.push(instr);
        Ok(SlotId(id))
    }

    /// The instruction behind a slot.
    pub fn get(&self, s: SlotId) -> &Instr {
        &self.instrs[s.index()]
    }

    /// The smoothing error bound at the root for smoothing constant `k`: the smooth robustness
    /// lies in `[exact - down, exact + up]`. `delta` of the issue and the paper is the max.
    pub fn error_bound(&self, k: f64) -> (f64, f64) {
        let r = self.get(self.root);
        (r.down / k, r.up / k)
    }

    /// `max(down, up)` of [`Tape::error_bound`].
    pub fn delta(&self, k: f64) -> f64 {
        let (d, u) = self.error_bound(k);
        d.max(u)
    }

    /// Which (agent, signal) pairs the tape reads.
    pub fn signals_used(&self) -> Vec<(AgentId, Signal)> {
        let mut out: Vec<(AgentId, Signal)> = self
            .instrs
            .iter()
            .filter_map(|i| match i.op {
                Op::Load { agent, signal, .. } => Some((agent, signal)),
                Op::Const(_)
                | Op::Affine { .. }
                | Op::Norm(_)
                | Op::Min(..)
                | Op::Max(..)
                | Op::WinMin { .. }
                | Op::WinMax { .. }
                | Op::Until { .. }
                | Op::Release { .. } => None,
            })
            .collect();
        out.sort();
        out.dedup();
        out
    }

    /// Total number of values stored for one evaluation: every instruction's samples but
    /// those of the transient ones ([`Tape::transient`]).
    pub fn value_count(&self) -> usize {
        let transient = self.transient();
        self.instrs
            .iter()
            .zip(&transient)
            .filter(|(_, t)| !**t)
            .map(|(i, _)| i.len())
            .sum()
    }

    /// Which instructions the evaluator does not store but recomputes inside their one
    /// reader (box faces, the components of an ∞-norm distance, a predicate's difference
    /// under a window): an `affine` whose only reader is an LSE `min`/`max` of at most
    /// [`TRANSIENT_READER_OPERANDS`] operands, or a `winmin`/`winmax`, and is neither the root
    /// nor one of its operands. So that the adjoint still adds every contribution to a slot
    /// in the same order (the same bits), no other instruction between it and its reader may
    /// read one of its operands, unless it is another transient operand of the same reader.
    pub fn transient(&self) -> Vec<bool> {
        let n = self.instrs.len();
        let root = self.root.index();
        // The one reader of each instruction (NONE: none yet, MANY: several).
        const NONE: u32 = u32::MAX;
        const MANY: u32 = u32::MAX - 1;
        let mut reader = vec![NONE; n];
        for (j, ins) in self.instrs.iter().enumerate() {
            ins.op.visit_operands(|s| {
                let r = &mut reader[s.index()];
                *r = if *r == NONE { j as u32 } else { MANY };
            });
        }
        let eligible = |r: usize| match &self.instrs[r].op {
            Op::Min(xs, Soft::Lse) | Op::Max(xs, Soft::Lse) => {
                r != root && xs.len() <= TRANSIENT_READER_OPERANDS
            }
            Op::WinMin { .. } | Op::WinMax { .. } => true,
            Op::Load { .. }
            | Op::Const(_)
            | Op::Affine { .. }
            | Op::Norm(_)
            | Op::Min(..)
            | Op::Max(..)
            | Op::Until { .. }
            | Op::Release { .. } => false,
        };
        let mut t: Vec<bool> = (0..n)
            .map(|i| {
                let r = reader[i];
                i != root
                    && r != NONE
                    && r != MANY
                    && (r as usize) != root
                    && (r as usize) - i <= TRANSIENT_REACH
                    && matches!(self.instrs[i].op, Op::Affine { .. })
                    && eligible(r as usize)
            })
            .collect();
        // The order condition, until no candidate fails it.
        loop {
            let mut changed = false;
            for i in 0..n {
                if !t[i] {
                    continue;
                }
                let r = reader[i] as usize;
                let Op::Affine { terms, .. } = &self.instrs[i].op else {
                    unreachable!("only affines are transient")
                };
                let ok = (i + 1..r).all(|j| {
                    (t[j] && reader[j] as usize == r) || {
                        let mut reads = false;
                        self.instrs[j]
                            .op
                            .visit_operands(|s| reads |= terms.iter().any(|(x, _)| *x == s));
                        !reads
                    }
                });
                if !ok {
                    t[i] = false;
                    changed = true;
                }
            }
            if !changed {
                return t;
            }
        }
    }
}
