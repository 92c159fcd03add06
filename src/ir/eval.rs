//! Forward passes (exact and smooth robustness) and the adjoint pass over a tape.
//!
//! An [`Evaluator`] owns every buffer an evaluation needs (values, adjoints, scratch), sized
//! once from the tape and reused by every call: the planner evaluates thousands of times.
//!
//! **Incremental passes** ([`Evaluator::incremental`], what the planner uses). Every
//! instruction reads the signals of a set of agents (a load reads one; any other instruction
//! the union of its operands'). The evaluator keeps the values of its last exact pass and of
//! its last smooth pass (for one `k`), with the signals each read; a new pass compares the
//! signals agent by agent and recomputes only the instructions that read an agent whose
//! signals changed. The others keep their values, which are what a whole pass would compute
//! again from the same operands, so the result is bit-identical to a whole pass. When FBDL
//! moves one group, the terms of the mission that read only other agents are not touched.
//! The adjoint pass can be restricted the same way to the agents whose gradient is wanted
//! ([`Evaluator::gradient_for`]): an instruction that reads none of them cannot reach their
//! loads, and every user of one that does also does, so the wanted gradients are the whole
//! pass's, bit for bit.
//!
//! **Visited by term.** So that a pass costs what it recomputes, not the size of the tape,
//! the instructions are grouped by the term of the mission's top-level conjunction whose
//! subtree alone holds them ([`Groups`]; what several terms read is *shared*). A pass visits
//! the shared instructions and the groups that read an agent that moved, never the others; a
//! culled or skipped pass visits only the groups it keeps, and knows a group it leaves out to
//! be behind by epochs (each agent's last move against the group's last update, `Stale`), so
//! that group is recomputed when next needed without being visited in between. The values
//! are laid out shared first, then group by group (the terms themselves together), so that
//! two threads can compute runs of groups, each writing its own part
//! ([`Evaluator::set_parallel`]: eight runs of about equal size, each thread taking the next
//! until none is left); the interval bounds of the exact pass's skipping are laid out the
//! same way and computed the same way. The adjoint of two threads splits the wanted agents in
//! two halves instead (the first half's indices below the second's), each with its own
//! adjoint buffer and writing its own agents' part of the gradient: by the argument above
//! each half's gradient is the whole pass's. So the results do not depend on the number of
//! threads.

use super::signals::Signals;
use super::soft::*;
use super::tape::*;
use crate::sema::{AgentId, Axis, Signal};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

/// Which semantics a forward pass computes.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Mode {
    Exact,
    Smooth(f64),
}

/// Evaluates one tape; reuse it across evaluations.
pub struct Evaluator<'t> {
    tape: &'t Tape,
    /// Per instruction: whether it is transient ([`Tape::transient`]): not stored (no values
    /// in the buffers), recomputed by its one reader.
    transient: Vec<bool>,
    /// Per instruction: for a load whose readers take its values from the signals themselves
    /// instead of a copy in the value buffers ([`Evaluator::incremental`]: the shared loads
    /// that are not the root's operands, unless [`Evaluator::store_loads`]), its component's
    /// place among [`Signals`]' (agent, signal and axis: its run starts at that times the
    /// samples); [`NOT_FROM_SIG`] for every other instruction. Its adjoint is still stored.
    from_sig: Vec<u32>,
    offset: Vec<usize>,
    val: Vec<f64>,
    adj: Vec<f64>,
    sc: Scratch,
    /// Whether `val` holds a smooth forward pass (needed by the adjoint).
    smooth_k: Option<f64>,
    /// For incremental passes: the agents each instruction reads, and the second buffer.
    inc: Option<Incremental>,
    /// For one agent of a distributed plan: what it cannot compute ([`Evaluator::restrict`]).
    foreign: Option<Foreign>,
    /// Whether adjoint passes may use two threads ([`Evaluator::set_parallel`]), and the
    /// second one's buffers.
    parallel: bool,
    second: Option<Box<Second>>,
    /// Root operands the skipping and culling plans look at from which they do it on two
    /// threads ([`Evaluator::set_parallel_terms`]), and how often they did.
    parallel_terms: usize,
    parallel_plans: usize,
    /// Whether a gradient pass restricted to some agents leaves the others' parts of the
    /// gradient as they were instead of zeroing them ([`Evaluator::leave_unwanted`]).
    leave_unwanted: bool,
    /// Debug builds: a whole-tape evaluator that checks the drift bounds ([`Drift`]).
    check: Option<Box<Evaluator<'t>>>,
}

/// Scratch of the window, until and release instructions (forward and adjoint).
#[derive(Clone)]
struct Scratch {
    pre: Vec<f64>,
    suf: Vec<f64>,
    bpre: Vec<Boltz>,
    bsuf: Vec<Boltz>,
    belems: Vec<Boltz>,
    bout: Vec<Boltz>,
    spad: Vec<Shifted>,
    spad2: Vec<Shifted>,
    sout: Vec<Shifted>,
    sout2: Vec<Shifted>,
    spre: Vec<Shifted>,
    ssuf: Vec<Shifted>,
    /// Per-step scratch of until/release (prefix values, candidates, their adjoints).
    ua: Vec<f64>,
    ub: Vec<f64>,
    uc: Vec<f64>,
    ud: Vec<f64>,
    ubz: Vec<Boltz>,
    /// The transient operands of the instruction being computed ([`Tape::transient`]), one
    /// run of its samples each, and their adjoints.
    rows: Vec<f64>,
    radj: Vec<f64>,
    /// A run of shifted exponents for [`expn_batch`], the sums of an LSE's exponentials.
    eargs: Vec<f64>,
    esums: Vec<f64>,
}

impl Scratch {
    fn new(win: usize, pad: usize, until: usize, rows: usize, longest: usize) -> Scratch {
        Scratch {
            pre: vec![0.0; win],
            suf: vec![0.0; win],
            bpre: vec![Boltz::EMPTY; win],
            bsuf: vec![Boltz::EMPTY; win],
            belems: vec![Boltz::EMPTY; win],
            bout: vec![Boltz::EMPTY; win],
            spad: vec![Shifted::ZERO; pad],
            spad2: vec![Shifted::ZERO; pad],
            sout: vec![Shifted::ZERO; pad],
            sout2: vec![Shifted::ZERO; pad],
            spre: vec![Shifted::ZERO; pad],
            ssuf: vec![Shifted::ZERO; pad],
            ua: vec![0.0; until],
            ub: vec![0.0; until],
            uc: vec![0.0; until],
            ud: vec![0.0; until],
            ubz: vec![Boltz::EMPTY; until],
            rows: vec![0.0; rows],
            radj: vec![0.0; rows],
            eargs: vec![0.0; longest.max(win)],
            esums: vec![0.0; longest],
        }
    }
}

/// What the adjoint reads: the tape, where values go, the forward pass's values.
struct Ctx<'a> {
    tape: &'a Tape,
    transient: &'a [bool],
    from_sig: &'a [u32],
    offset: &'a [usize],
    val: &'a [f64],
    sig: &'a Signals,
    foreign: Option<&'a Foreign>,
}

/// What a forward pass reads besides the values.
struct Fwd<'a> {
    tape: &'a Tape,
    transient: &'a [bool],
    from_sig: &'a [u32],
    offset: &'a [usize],
    foreign: Option<&'a Foreign>,
}

/// [`Evaluator`]'s `from_sig` for an instruction whose values are stored.
const NOT_FROM_SIG: u32 = u32::MAX;

/// Samples `[from, from + len)` (absolute samples) of the signal component at place `comp`
/// ([`Evaluator`]'s `from_sig`).
#[inline(always)]
fn load_run(comp: u32, sig: &Signals, from: usize, len: usize) -> &[f64] {
    let b = comp as usize * sig.samples + from;
    &sig.data[b..b + len]
}

/// Where a forward pass reads operands: offsets below `low.len()` in `low` (the buffer's
/// start), the others in `high`, which starts at offset `base`.
struct Src<'a> {
    low: &'a [f64],
    high: &'a [f64],
    base: usize,
}

impl Src<'_> {
    fn at(&self, off: usize, len: usize) -> &[f64] {
        if off < self.low.len() {
            &self.low[off..off + len]
        } else {
            &self.high[off - self.base..off - self.base + len]
        }
    }
}

/// Up to this many operands, a min or max looks its operands' samples up once per pass
/// (on the stack), not once per sample.
const INLINE_OPERANDS: usize = 8;

/// The pointwise min (or max, `max`) of `it` in `mode`: exact, or smoothed by `soft`.
#[inline(always)]
fn min_max(it: impl Iterator<Item = f64> + Clone, mode: Mode, max: bool, soft: Soft) -> f64 {
    match (mode, max, soft) {
        (Mode::Exact, false, _) => it.fold(f64::INFINITY, f64::min),
        (Mode::Exact, true, _) => it.fold(f64::NEG_INFINITY, f64::max),
        (Mode::Smooth(kk), false, Soft::Lse) => lse_min(it, kk),
        (Mode::Smooth(kk), true, Soft::Lse) => lse_max(it, kk),
        (Mode::Smooth(kk), false, Soft::Mean) => -boltz_max(it.map(|x| -x), kk).value(),
        (Mode::Smooth(kk), true, Soft::Mean) => boltz_max(it, kk).value(),
    }
}

/// `out[i] = f(…f(f(init, ops[0][i]), ops[1][i])…)` for every sample `i`, operand by operand.
#[inline(always)]
fn fold_operands(out: &mut [f64], ops: &[&[f64]], init: f64, f: impl Fn(f64, f64) -> f64) {
    out.iter_mut().for_each(|o| *o = init);
    for x in ops {
        for (o, x) in out.iter_mut().zip(*x) {
            *o = f(*o, *x);
        }
    }
}

/// The adjoint of an LSE maximum (`sk = k`) or minimum (`sk = -k`) with smooth values `v`
/// over the operands whose samples start at `bases`: `ā[b + i] += ḡ[i] · d_i` wherever
/// `ḡ[i] ≠ 0`, `d_i = e^{sk (x[b + i] - v[i])}` ([`dlse_max`], [`dlse_min`]: 0 where `v` is
/// infinite or `x` is the operation's neutral ±∞), operand by operand, the exponentials of an
/// operand's samples in one batch ([`expn_batch`]; `args` its scratch). Each operand's
/// samples are its own slots (operands are distinct slots or one slot repeated), so each slot
/// receives its contributions in the operands' order, as sample by sample.
#[inline(always)]
fn adjoint_lse<'x>(
    ops: impl Iterator<Item = (&'x [f64], usize)>,
    abefore: &mut [f64],
    g: &[f64],
    v: &[f64],
    sk: f64,
    args: &mut [f64],
) {
    let n = g.len();
    let never = lse_neutral(sk);
    let args = &mut args[..n];
    for (xs, b) in ops {
        let (xs, ax) = (&xs[..n], &mut abefore[b..b + n]);
        // Every sample's exponent (most samples have a gradient: computing them all, in
        // vectors, is cheaper than gathering those that do), then a select per sample.
        for ((a, &x), &vi) in args.iter_mut().zip(xs).zip(v) {
            *a = sk * (x - vi);
        }
        expn_batch(args);
        for (((a, &x), (&vi, &gi)), &e) in
            ax.iter_mut().zip(xs).zip(v.iter().zip(g)).zip(args.iter())
        {
            let added = *a + gi * lse_weight(e, x, vi, never);
            *a = if gi != 0.0 { added } else { *a };
        }
    }
}

/// The neutral operand of an LSE maximum (`sk > 0`: −∞) or minimum (+∞).
#[inline(always)]
fn lse_neutral(sk: f64) -> f64 {
    if sk > 0.0 {
        f64::NEG_INFINITY
    } else {
        f64::INFINITY
    }
}

/// An LSE operand's softmax weight from its exponential `e = e^{sk (x - v)}`: as
/// [`dlse_max`] and [`dlse_min`], 0 where the value `v` is infinite or `x` is the neutral
/// operand `never`.
#[inline(always)]
fn lse_weight(e: f64, x: f64, v: f64, never: f64) -> f64 {
    if !v.is_finite() || x == never { 0.0 } else { e }
}

/// Transient `affine` `t` over samples `[from, from + buf.len())`, its operands read through
/// `stored(slot, from, len)`: what its own forward pass computes there, to the bit.
#[inline(always)]
fn affine_into<'a>(
    buf: &mut [f64],
    tape: &Tape,
    t: SlotId,
    from: usize,
    stored: impl Fn(SlotId, usize, usize) -> &'a [f64],
) {
    let Op::Affine { c, terms } = &tape.get(t).op else {
        unreachable!("only affines are transient")
    };
    let len = buf.len();
    match terms.as_slice() {
        [(s0, w0)] => affine1(buf, *c, stored(*s0, from, len), *w0),
        [(s0, w0), (s1, w1)] => affine2(
            buf,
            *c,
            stored(*s0, from, len),
            *w0,
            stored(*s1, from, len),
            *w1,
        ),
        _ => {
            buf.iter_mut().for_each(|x| *x = *c);
            for (s, w) in terms {
                for (x, y) in buf.iter_mut().zip(stored(*s, from, len)) {
                    *x += w * y;
                }
            }
        }
    }
}

/// `buf = c + w x`, as an `affine` of one operand computes it (`c`, then `+= w x`: the same
/// rounding).
#[inline(always)]
fn affine1(buf: &mut [f64], c: f64, x: &[f64], w: f64) {
    for (o, x) in buf.iter_mut().zip(x) {
        *o = c + w * x;
    }
}

/// `buf = (c + w x) + v y`, as an `affine` of two operands computes it.
#[inline(always)]
fn affine2(buf: &mut [f64], c: f64, x: &[f64], w: f64, y: &[f64], v: f64) {
    for ((o, x), y) in buf.iter_mut().zip(x).zip(y) {
        *o = c + w * x + v * y;
    }
}

/// The second thread's adjoint buffers ([`Evaluator::set_parallel`]).
struct Second {
    adj: Vec<f64>,
    sc: Scratch,
    /// Scratch: the wanted agents of each half, and the second half's instructions (and
    /// what [`adjoint_order`] lists them with).
    first: Vec<bool>,
    want: Vec<bool>,
    weights: Vec<usize>,
    order: Vec<u32>,
    list: Listing,
    /// Adjoint and forward passes run on two threads.
    passes: usize,
    forward: usize,
}

impl Second {
    fn new(len: usize, sc: &Scratch, list: &Listing) -> Box<Second> {
        Box::new(Second {
            adj: vec![0.0; len],
            sc: sc.clone(),
            want: Vec::new(),
            first: Vec::new(),
            weights: Vec::new(),
            order: Vec::new(),
            list: list.clone(),
            passes: 0,
            forward: 0,
        })
    }
}

/// Instructions of the groups a forward pass computes from which it uses two threads.
const PARALLEL_FORWARD: usize = 64;

/// Instructions of the groups whose bounds are recomputed from which two threads do it
/// (a bound is a few operations: a hand-over costs a few hundred).
const PARALLEL_BOUNDS: usize = 2048;

/// The runs of groups the two threads of a forward pass share out
/// ([`Evaluator::forward_groups_parallel`]).
const CHUNKS: usize = 8;

/// A run of groups to compute (with whether all their instructions), with the parts of a
/// buffer in the groups' layout they write: their bodies (from `bbase`) and their terms
/// (from `tbase`).
struct Chunk<'a, T> {
    work: &'a [(u32, bool)],
    body: &'a mut [T],
    bbase: usize,
    tops: &'a mut [T],
    tbase: usize,
}

impl<'a, T> Chunk<'a, T> {
    /// Its groups' instructions in order, each with whether all of its group's.
    fn instrs(&self, gr: &'a Groups) -> impl Iterator<Item = (u32, bool)> + use<'a, T> {
        let work = self.work;
        work.iter()
            .flat_map(move |&(g, all)| gr.instrs(g).iter().map(move |&i| (i, all)))
    }
}

/// `work` (sorted here by group) in up to [`CHUNKS`] runs of about equal instruction counts
/// (`size` in all), each with its groups' parts of `buf`, laid out as [`Groups::place`] lays
/// out (group `g`'s body from `bstart[g]`, its term from `tstart[g]`); and the part of `buf`
/// before the groups (the shared instructions'), which every run reads.
fn chunks<'a, T>(
    gr: &Groups,
    work: &'a mut [(u32, bool)],
    size: usize,
    (bstart, tstart): (&[usize], &[usize]),
    buf: &'a mut [T],
) -> (&'a [T], [Option<Chunk<'a, T>>; CHUNKS]) {
    work.sort_unstable_by_key(|w| w.0);
    let work = &*work;
    let ng = gr.count();
    let (b0, bn, tn) = (bstart[0], bstart[ng], tstart[ng]);
    let (shared, rest) = buf.split_at_mut(b0);
    let (bodies, rest) = rest.split_at_mut(bn - b0);
    let tops = &mut rest[..tn - bn];
    let mut chunks: [Option<Chunk<T>>; CHUNKS] = Default::default();
    let (mut body, mut tops) = (bodies, tops);
    let (mut from, mut acc) = (0, 0);
    for (c, chunk) in chunks.iter_mut().enumerate() {
        let mut to = from;
        while to < work.len() && CHUNKS * acc < (c + 1) * size {
            acc += gr.instrs(work[to].0).len();
            to += 1;
        }
        if c + 1 == CHUNKS {
            to = work.len();
        }
        if to == from {
            continue;
        }
        let g = work[from].0 as usize;
        let gend = work.get(to).map_or(ng, |w| w.0 as usize);
        let (bbase, tbase) = (bstart[g], tstart[g]);
        // (where the parts left start: `bn`, `tn` less their lengths)
        let (bskip, tskip) = (bbase - (bn - body.len()), tbase - (tn - tops.len()));
        let (_, b) = std::mem::take(&mut body).split_at_mut(bskip);
        let (bc, brest) = b.split_at_mut(bstart[gend] - bbase);
        body = brest;
        let (_, t) = std::mem::take(&mut tops).split_at_mut(tskip);
        let (tc, trest) = t.split_at_mut(tstart[gend] - tbase);
        tops = trest;
        *chunk = Some(Chunk {
            work: &work[from..to],
            body: bc,
            bbase,
            tops: tc,
            tbase,
        });
        from = to;
    }
    (shared, chunks)
}

/// Runs `run` on every chunk on two threads, each taking the next chunk until none is left
/// (the groups' costs differ: two halves by instruction count left one thread idle a fifth
/// of the time), each with its scratch.
fn share_out<'a, T: Send, S: Send>(
    chunks: [Option<Chunk<'a, T>>; CHUNKS],
    (s1, s2): (&mut S, &mut S),
    run: impl Fn(&mut S, Chunk<'a, T>) + Sync,
) {
    let chunks = chunks.map(Mutex::new);
    let next = AtomicUsize::new(0);
    let worker = |sc: &mut S| {
        loop {
            let c = next.fetch_add(1, Ordering::Relaxed);
            let Some(slot) = chunks.get(c) else { break };
            // (poisoned only by a panic of the other thread, which `join` raises)
            if let Some(ch) = slot.lock().ok().and_then(|mut ch| ch.take()) {
                run(sc, ch);
            }
        }
    };
    rayon::join(|| worker(s1), || worker(s2));
}

/// Instructions in the groups an adjoint pass visits (counted once per wanted agent reading
/// them) from which it runs in two halves on two threads.
const PARALLEL_ADJOINT: usize = 64;

/// Scratch of [`adjoint_order`]: the groups to visit and which are listed, and one bit per
/// instruction (all 0 between calls).
#[derive(Clone)]
struct Listing {
    visit: Vec<u32>,
    listed: Vec<bool>,
    marks: Vec<u64>,
}

/// The runs of the agents `first..` of a gradient buffer (laid out as [`Signals`]): the part
/// one thread's adjoint writes.
struct GradRuns<'g> {
    data: &'g mut [f64],
    first: usize,
    samples: usize,
}

impl GradRuns<'_> {
    fn of(g: &mut Signals) -> GradRuns<'_> {
        GradRuns {
            samples: g.samples,
            data: &mut g.data,
            first: 0,
        }
    }

    fn component_mut(&mut self, agent: AgentId, signal: Signal, axis: Axis) -> &mut [f64] {
        let b = Signals::flat_index(self.samples, agent.0 - self.first, signal, axis, 0);
        &mut self.data[b..b + self.samples]
    }
}

/// The part of the tape an agent of a distributed plan does not compute: the instructions that
/// read an agent whose signals it does not know. The root operands among them (terms of the
/// mission's conjunction) take the values their owners send ([`Evaluator::set_term`]).
struct Foreign {
    /// Per instruction: whether it reads only known agents.
    computable: Vec<bool>,
    /// Per instruction: the root operand it is, if it is one (its first position).
    term_of: Vec<Option<usize>>,
    /// The root operands ([`Evaluator::terms`]).
    terms: Vec<SlotId>,
    /// Per root operand: its given exact and smooth values at sample 0.
    exact: Vec<f64>,
    smooth: Vec<f64>,
}

/// What a pass's values are of.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Key {
    Exact,
    /// The smoothing constant's bits.
    Smooth(u64),
}

impl Key {
    fn of(mode: Mode) -> Key {
        match mode {
            Mode::Exact => Key::Exact,
            Mode::Smooth(k) => Key::Smooth(k.to_bits()),
        }
    }
}

/// The root's operands (the terms of the top-level conjunction) in one place each: where
/// their values start, their first sample, their smoothing bounds. The culling and skipping
/// scan them all at every pass; reading the instructions instead would touch one scattered
/// cache line per term.
struct RootTerms {
    off: Vec<usize>,
    lo: Vec<usize>,
    down: Vec<f64>,
    up: Vec<f64>,
}

impl RootTerms {
    fn of(tape: &Tape, offset: &[usize]) -> RootTerms {
        let xs = tape.get(tape.root).op.operands();
        let ins = |s: &SlotId| tape.get(*s);
        RootTerms {
            off: xs.iter().map(|s| offset[s.index()]).collect(),
            lo: xs.iter().map(|s| ins(s).lo).collect(),
            down: xs.iter().map(|s| ins(s).down).collect(),
            up: xs.iter().map(|s| ins(s).up).collect(),
        }
    }

    /// Operand `j`'s value at sample `k` in the buffer `val` (never a transient one's: the
    /// root's operands are stored).
    fn value(&self, val: &[f64], j: usize, k: usize) -> f64 {
        val[self.off[j] + k - self.lo[j]]
    }
}

/// The state of incremental passes: `Evaluator::val` holds the values of the pass `key`
/// computed from the signals `sig`; `other_*` is the previous pass of the other kind.
struct Incremental {
    deps: Deps,
    /// Where the root's operands are, for the scans over them.
    rterms: RootTerms,
    /// The part of the signals the tape reads.
    read: Read,
    /// During [`Evaluator::exact_and_gradient_moved`], when `hinting`: the only agents whose
    /// signals may differ from the last passes', taken as moved (none is compared, and their
    /// signal copies are left behind, see [`SigCopy`]). Kept between calls so that no
    /// iteration allocates it.
    hint: Vec<bool>,
    hinting: bool,
    /// Whether the last passes were an `exact_and_gradient` (so that every signal copy is the
    /// signals of that call where it is not behind, and a hint relative to it holds for all
    /// of them).
    hint_ok: bool,
    /// Within [`Evaluator::exact_and_gradient_moved`] told who moved: `moved` already holds
    /// the hint (every agent whose signals differ from its last call's, which every buffer's
    /// passes were of), so the exact and smooth passes take it as it is.
    moved_known: bool,
    key: Option<Key>,
    sig: SigCopy,
    other: Vec<f64>,
    other_key: Option<Key>,
    other_sig: SigCopy,
    /// The instructions by the term of the top-level conjunction that alone reads them.
    groups: Groups,
    /// Scratch: agents whose signals changed.
    moved: Vec<bool>,
    /// Scratch: groups to visit, and which are listed.
    visit: Vec<u32>,
    listed: Vec<bool>,
    /// Scratch: the instructions an adjoint pass visits, and what lists them; the groups a
    /// forward pass computes.
    order: Vec<u32>,
    list: Listing,
    /// Per agent: the instructions of the groups reading it (to decide on threads).
    ainstrs: Vec<usize>,
    work: Vec<(u32, bool)>,
    /// What of `val` (`other`) was left out of a pass while its inputs changed (culled).
    stale: Stale,
    other_stale: Stale,
    /// Of the last culled pass: which root operands it kept (flags, and their positions
    /// ascending), and which groups it needed (flags, and a list of them).
    kept: Vec<bool>,
    kept_list: Vec<u32>,
    /// Scratch of a culling plan on two threads: the second half's kept operands.
    kept_list2: Vec<u32>,
    live: Vec<bool>,
    live_list: Vec<u32>,
    /// Whether the last smooth pass culled (then `kept` and `live` apply to it and its adjoint).
    culling: bool,
    /// Bounds on each instruction's exact values over its samples (low, high), from the
    /// signals' ranges (see [`Evaluator::plan_skipping`]), and the signals they are of. They
    /// are laid out as the values are, one place per instruction: instruction `i`'s at
    /// `bpos[i]`, group `g`'s body from `bbody[g]`, its term at `bterm[g]` (so that two threads
    /// can write the groups' bounds, and the scans over the terms read one run); the root's
    /// operands' at `rpos`.
    bnd: Vec<[f64; 2]>,
    /// Each instruction's bound as a compact record over `bnd` (see [`Bounds`]).
    bprog: Bounds,
    bpos: Vec<usize>,
    bbody: Vec<usize>,
    bterm: Vec<usize>,
    rpos: Vec<usize>,
    /// Where the root operands' bounds start when they are one run (`rpos[j] = r + j`).
    rrun: Option<usize>,
    bsig: SigCopy,
    /// Bounds computed on two threads (times).
    parallel_bounds: usize,
    /// The loads, ascending; scratch: the agents some load's bound of changed.
    loads: Vec<u32>,
    widened: Vec<bool>,
    /// Per load (in the order of `loads`): its signal's range when last computed and its
    /// agent's drift total then ([`Drift::total`]; NaN: none holds). While the drifts told
    /// since cannot take the range out of the load's widened bound, the bound holds as it is
    /// and the range is not computed again.
    lrange: Vec<LoadRange>,
    /// Of the next exact pass: the root operands it keeps (the others are certainly above the
    /// minimum; flags, and their positions ascending), and the groups it needs.
    ekept: Vec<bool>,
    ekept_list: Vec<u32>,
    elive: Vec<bool>,
    elive_list: Vec<u32>,
    /// Whether the next (or last) exact pass skips (then `skip` and `elive` apply to it).
    skipping: bool,
    /// Root operands the last planned exact pass skipped.
    skipped: usize,
    /// Root operands culled by the last smooth pass.
    culled: usize,
    /// The `k` of the culling plans, and each root operand's `[up/k, down/k]` for it.
    per_k: (f64, Vec<[f64; 2]>),
    /// The largest `up` and `down` of a root operand (+∞ if one is NaN; divided by a `k > 0`,
    /// the largest of the quotients, rounding being monotone).
    most: [f64; 2],
    /// The skipping plan's candidates ([`Candidates`]), and per group its positions among the
    /// root's operands (`gpos[gstart[g]..gstart[g + 1]]`; those of a shared instruction are in
    /// `spos`).
    cands: Candidates,
    gstart: Vec<usize>,
    gpos: Vec<u32>,
    spos: Vec<u32>,
    drift: Drift,
}

/// The root operands that the skipping plan and the culling plan look at one by one. At its
/// last full scan the skipping plan drew a line `t` (the least upper bound `M` then, plus a
/// margin): the *candidates* are the operands whose lower bound is at most `t`. An operand's
/// bound changes only when it is re-bounded, and then its flag is renewed, so every other
/// operand's lower bound is above `t`. While the least upper bound over the candidates stays
/// at most `t` (and within half the margin of the scan's), it is `M` over all operands, the
/// others are all skipped (their lower bound is above `t`, so above `M`), and — the margin
/// being twice `(CUT + 1)/k` and the largest `up/k` and `down/k` — all of them are certainly
/// negligible in the culling plan (checked there, sample by sample). So both plans look at the
/// candidates only: in a D = 256 swarm about 1,000 of 33,000 terms, the pairs a few lanes
/// apart. Otherwise the plan scans every operand and draws the line again.
struct Candidates {
    flag: Vec<bool>,
    list: Vec<u32>,
    /// The line, the `M` of the full scan that drew it and the `k` of its margin (NaN before
    /// the first scan).
    t: f64,
    m: f64,
    k: f64,
    /// Full scans so far.
    scans: usize,
}

/// Skipping by the terms' last exact values, when the caller tells how far each agent's
/// signals moved ([`Evaluator::exact_and_gradient_drifted`]). Every instruction is Lipschitz
/// in the largest change of a signal value it reads (sup norm over the samples and the
/// agents; a load 1, an affine `Σ|w| L`, a Euclidean norm `√(Σ L²)`, min, max, windows,
/// until and release the largest of their operands'), and its evaluation in floating point
/// is within `R × max(1, magnitude)` of the same formula computed exactly on the same
/// inputs (`R` from the affines' and norms' roundings, the magnitude the largest of the
/// loads' bounds, see [`lipschitz`]). So a term whose value `v` was computed when its agents'
/// told drifts summed to `at`, with magnitudes `m₀` then and `m₁` now, is now within
/// `v ± (L × (Σ drift − at) + R (max(1, m₀) + max(1, m₁)))`: the *drift bound*. A term whose
/// drift bound is above the least upper bound is skipped like one whose interval bound is:
/// its value is left as it was, and stays the anchor of the next plans.
struct Drift {
    /// Per root operand: `L` and `R` (NaN for a shared term: never skipped by drift).
    lip: Vec<f64>,
    round: Vec<f64>,
    /// Per agent: the sum of the drifts it was told (rounded up).
    total: Vec<f64>,
    /// Per root operand: whether its value in the exact buffer is an anchor, the sum of its
    /// agents' totals when it was computed (rounded down), and the signals' magnitude then.
    anchored: Vec<bool>,
    at: Vec<f64>,
    mag: Vec<f64>,
    /// Whether any is anchored.
    some: bool,
    /// This call's drifts, and whether it told them.
    told: Vec<f64>,
    telling: bool,
    /// Whether the next exact pass is the one the last plan anchored its terms for.
    planned: bool,
    /// The root operands the last plan skipped by their drift bound (not by their interval),
    /// ascending, and per root operand its drift bound's low end if so (else −∞; for the
    /// culling plan, which looks up thousands per plan).
    low: Vec<u32>,
    lows: Vec<f64>,
    /// Drift plans so far.
    plans: usize,
    /// Scratch of a plan: per kept term, its drift bound and its agents' totals.
    scratch: Vec<[f64; 3]>,
    /// Debug builds: the signals of the last call, to check the told drifts.
    last: Vec<f64>,
}

/// Root operands from which the skipping plan computes its kept terms' drift bounds, and the
/// culling plan looks at its candidates, in two halves on two threads (a D = 256 swarm keeps
/// about 7,000 by their intervals once satisfied, 80 ns each; [`Evaluator::set_parallel_terms`]).
const PARALLEL_TERMS: usize = 2048;

/// Debug builds check the drift bounds against a whole exact pass on tapes of up to this many
/// instructions.
const DRIFT_CHECK: usize = 100_000;
/// ... one drift plan in this many.
const DRIFT_EVERY: usize = 4;

/// The next double above (`up`) or below a value, as `f64::next_up` and `f64::next_down`
/// (stable only since Rust 1.86; this crate builds with 1.85): ±∞ and NaN as they are.
pub(crate) trait Ulp {
    fn up(self) -> Self;
    fn down(self) -> Self;
}

impl Ulp for f64 {
    fn up(self) -> f64 {
        if self.is_nan() || self == f64::INFINITY {
            self
        } else if self == 0.0 {
            f64::from_bits(1)
        } else if self > 0.0 {
            f64::from_bits(self.to_bits() + 1)
        } else {
            f64::from_bits(self.to_bits() - 1)
        }
    }

    fn down(self) -> f64 {
        -(-self).up()
    }
}

/// The unit roundoff.
const UNIT: f64 = f64::EPSILON / 2.0;

/// `γₙ = n u / (1 − n u)`, the bound on the relative error of `n` roundings.
fn gamma(n: usize) -> f64 {
    let nu = n as f64 * UNIT;
    nu / (1.0 - nu)
}

/// Per instruction: its Lipschitz constant in the largest change of a signal value it reads,
/// and its rounding coefficient `R`: its exact-mode value in floating point is within `R ×
/// max(1, M)` of the formula computed exactly on the same inputs when every signal value it
/// reads is at most `M` in magnitude. `R` carries each value's own bound `A × max(1, M)` (a
/// load 1, a constant `|c|`, an affine `|c| + Σ|w| A`, a norm `√3 max A`, min, max, windows,
/// until and release their operands' largest) into the roundings of the affines and norms
/// that read it. All rounded up by far more than their own rounding.
fn lipschitz(tape: &Tape) -> (Vec<f64>, Vec<f64>) {
    let n = tape.instrs.len();
    let (mut lip, mut round, mut amp) = (vec![0.0f64; n], vec![0.0f64; n], vec![0.0f64; n]);
    let up = |x: f64| (x * (1.0 + 1e-9)).up();
    let largest =
        |xs: &[f64], ops: &[SlotId]| ops.iter().map(|x| xs[x.index()]).fold(0.0, f64::max);
    for (i, ins) in tape.instrs.iter().enumerate() {
        let (l, r, a) = match &ins.op {
            Op::Load { .. } => (1.0, 0.0, 1.0),
            Op::Const(c) => (0.0, 0.0, c.abs()),
            Op::Affine { c, terms } => {
                // c, then += w x for each: a product and a sum each
                let l: f64 = terms.iter().map(|(x, w)| w.abs() * lip[x.index()]).sum();
                let r: f64 = terms.iter().map(|(x, w)| w.abs() * round[x.index()]).sum();
                let a = c.abs()
                    + terms
                        .iter()
                        .map(|(x, w)| w.abs() * amp[x.index()])
                        .sum::<f64>();
                (l, r + gamma(2 * terms.len() + 2) * a, a)
            }
            Op::Norm(v) => {
                let l = v.iter().map(|x| lip[x.index()].powi(2)).sum::<f64>().sqrt();
                // (the norm moves by at most √3 times its components' largest move; three
                // squares, two sums and a root, each relative to at most √3 max A)
                let a = 3f64.sqrt() * largest(&amp, v);
                (l, 3f64.sqrt() * largest(&round, v) + gamma(6) * 3.0 * a, a)
            }
            op @ (Op::Min(..)
            | Op::Max(..)
            | Op::WinMin { .. }
            | Op::WinMax { .. }
            | Op::Until { .. }
            | Op::Release { .. }) => {
                let ops = op.operands();
                (
                    largest(&lip, &ops),
                    largest(&round, &ops),
                    largest(&amp, &ops),
                )
            }
        };
        lip[i] = up(l);
        round[i] = up(r);
        amp[i] = up(a);
    }
    (lip, round)
}

/// The sum of `xs`, rounded up (`down`: rounded down) at each step.
fn sum_dir(xs: impl Iterator<Item = f64>, down: bool) -> f64 {
    xs.fold(0.0, |s, x| if down { (s + x).down() } else { (s + x).up() })
}

/// The agents each instruction reads, in one array (instruction `i`'s are
/// `agents[start[i]..start[i + 1]]`): the incremental passes scan them for every instruction,
/// and one contiguous array keeps that scan in cache.
struct Deps {
    start: Vec<usize>,
    agents: Vec<u32>,
}

impl Deps {
    fn of(reads: &[Box<[u32]>]) -> Deps {
        let mut start = Vec::with_capacity(reads.len() + 1);
        let mut agents = Vec::new();
        start.push(0);
        for r in reads {
            agents.extend_from_slice(r);
            start.push(agents.len());
        }
        Deps { start, agents }
    }

    fn get(&self, i: usize) -> &[u32] {
        &self.agents[self.start[i]..self.start[i + 1]]
    }

    /// Whether instruction `i` reads an agent flagged in `agents`.
    fn any(&self, i: usize, agents: &[bool]) -> bool {
        self.get(i).iter().any(|&a| agents[a as usize])
    }
}

/// What of each agent's run of a signal buffer the tape reads: the components it loads
/// (`signal * 3 + axis`, ascending) over its first `samples` samples. Only that part of the
/// signals can change a value, so only that part is compared and kept.
struct Read {
    comps: Vec<usize>,
    samples: usize,
}

impl Read {
    fn of(tape: &Tape) -> Read {
        let mut comps: Vec<usize> = tape
            .instrs
            .iter()
            .filter_map(|i| {
                if let Op::Load { signal, axis, .. } = i.op {
                    Some(signal as usize * 3 + axis as usize)
                } else {
                    None
                }
            })
            .collect();
        comps.sort_unstable();
        comps.dedup();
        Read {
            comps,
            samples: tape.samples,
        }
    }

    /// The read ranges of agent `a`'s run, in a buffer of `per` values per agent.
    fn ranges(&self, a: usize, per: usize) -> impl Iterator<Item = std::ops::Range<usize>> + '_ {
        let stride = per / 9;
        self.comps.iter().map(move |&c| {
            let b = a * per + c * stride;
            b..b + self.samples.min(stride)
        })
    }
}

/// A copy of the signals a pass (or the bounds) was computed from, in the part the tape
/// reads ([`Read`]), to tell which agents' signals changed since. An agent is *behind* when
/// its run was not copied: a pass told who moved ([`Evaluator::exact_and_gradient_moved`])
/// takes that for the comparison and skips the copy (at D = 256, three copies and a
/// comparison of 128 moving UAVs' signals per iteration); the next comparison without that
/// word counts a behind agent as moved.
#[derive(Default)]
struct SigCopy {
    data: Vec<f64>,
    behind: Vec<bool>,
}

impl SigCopy {
    /// Whether the copy is of other signals' size (then nothing of it holds).
    fn stale(&self, new: &[f64]) -> bool {
        self.data.len() != new.len()
    }

    /// Flags in `moved` the agents whose signals in `new` differ from the copy (bit for bit,
    /// in the part the tape reads) or are behind in it; whether any does. With `hint`, the
    /// agents it flags are taken as moved and the others as unchanged without a comparison:
    /// the caller vouches for them (checked in debug builds where the copy is not behind).
    fn compare(&self, new: &[f64], moved: &mut [bool], read: &Read, hint: Option<&[bool]>) -> bool {
        let per = new.len() / moved.len().max(1);
        let old = &self.data;
        let differs = |a: usize| {
            read.ranges(a, per).any(|r| {
                new[r.clone()]
                    .iter()
                    .zip(&old[r])
                    .any(|(x, y)| x.to_bits() != y.to_bits())
            })
        };
        // (an agent the copy has no flag for counts as behind)
        let behind = |a: usize| self.behind.get(a).copied().unwrap_or(true);
        let mut any = false;
        for (a, m) in moved.iter_mut().enumerate() {
            *m = match hint {
                Some(h) => {
                    debug_assert!(
                        h[a] || behind(a) || !differs(a),
                        "agent {a}'s signals changed, but it was not said to have moved"
                    );
                    h[a]
                }
                None => behind(a) || differs(a),
            };
            any |= *m;
        }
        any
    }

    /// Brings the copy to `new`: all of it when `whole`, else the runs of the agents flagged
    /// in `moved` (the part the tape reads); with `told` (they were taken from a hint) those
    /// runs are left behind instead.
    fn update(&mut self, new: &[f64], moved: &[bool], whole: bool, read: &Read, told: bool) {
        if whole {
            self.data.clear();
            self.data.extend_from_slice(new);
            self.behind.clear();
            self.behind.resize(moved.len(), false);
            return;
        }
        let per = new.len() / moved.len().max(1);
        for (a, _) in moved.iter().enumerate().filter(|(_, m)| **m) {
            self.behind[a] = told;
            if !told {
                for r in read.ranges(a, per) {
                    self.data[r.clone()].copy_from_slice(&new[r]);
                }
            }
        }
    }
}

/// An instruction in no group ([`Groups::of`]).
const SHARED: u32 = u32::MAX;

/// The values of `pairs` (key, value) by key, in one array: key `k`'s are
/// `values[start[k]..start[k + 1]]`, in the order of `pairs`; keys below `keys`.
fn by_key(
    keys: usize,
    pairs: impl Iterator<Item = (usize, u32)> + Clone,
) -> (Vec<usize>, Vec<u32>) {
    let mut start = vec![0usize; keys + 1];
    for (k, _) in pairs.clone() {
        start[k + 1] += 1;
    }
    for k in 0..keys {
        start[k + 1] += start[k];
    }
    let mut fill = start.clone();
    let mut values = vec![0u32; start[keys]];
    for (k, v) in pairs {
        values[fill[k]] = v;
        fill[k] += 1;
    }
    (start, values)
}

/// The instructions grouped by term, so that a pass visits only the terms that read an agent
/// that moved (or that it needs) instead of every instruction. An instruction belongs to the
/// group of a term of the top-level conjunction when that term's subtree alone holds it; one
/// that several terms read (a load, a shared subexpression) is *shared*, and so are its
/// operands. A group's instructions read only its own and shared ones, so any order that
/// computes the shared instructions first, then the groups one by one (each in tape order),
/// then the root computes what tape order does. A mission whose top level is not a
/// conjunction is one group that holds the root.
struct Groups {
    /// Per instruction: its group, or [`SHARED`] (the root of a conjunction too).
    of: Vec<u32>,
    /// Group `g`'s instructions, ascending: `instrs[start[g]..start[g + 1]]`.
    start: Vec<usize>,
    instrs: Vec<u32>,
    /// The shared instructions, ascending (not the root).
    shared: Vec<u32>,
    /// The instructions the root does not read, ascending (computed last: one may read the
    /// root).
    dead: Vec<u32>,
    /// Per operand position of the root (a conjunction): the group of that term.
    pos: Vec<u32>,
    /// Per group: its term (an instruction of the group unless it is shared).
    top: Vec<u32>,
    /// Where group `g`'s values start in the value buffers ([`Groups::layout`]): its body
    /// (every instruction but the term) at `bstart[g]`, its term at `tstart[g]`.
    bstart: Vec<usize>,
    tstart: Vec<usize>,
    /// The groups reading agent `a`: `agroups[astart[a]..astart[a + 1]]`.
    astart: Vec<usize>,
    agroups: Vec<u32>,
    /// Whether the root is a conjunction, apart from the groups.
    conj: bool,
    /// Per group: whether an adjoint pass clears its body's adjoints when it reaches its term
    /// (stored and its own: then only the term reads the body, and the root, which comes
    /// first, only the term) rather than before the sweep, so that they are still in cache
    /// when the sweep reads them ([`Evaluator::adjoint`]).
    lazy: Vec<bool>,
}

impl Groups {
    fn of(tape: &Tape, deps: &Deps) -> Groups {
        const NONE: u32 = u32::MAX - 1;
        let n = tape.instrs.len();
        let root = tape.root.index();
        let (conj, tops) = tape.terms();
        let mut of = vec![NONE; n];
        let mut top = Vec::new();
        let mut pos = Vec::with_capacity(tops.len());
        for s in &tops {
            if of[s.index()] == NONE {
                of[s.index()] = top.len() as u32;
                top.push(s.index());
            }
            pos.push(of[s.index()]);
        }
        let merge = |a: u32, b: u32| if a == NONE || a == b { b } else { SHARED };
        for idx in (0..n).rev() {
            let g = of[idx];
            if g == NONE || (conj && idx == root) {
                continue;
            }
            tape.instrs[idx].op.visit_operands(|s| {
                let o = &mut of[s.index()];
                *o = merge(*o, g);
            });
        }
        // The root of a conjunction, and instructions the root does not read (dead).
        let mut dead = Vec::new();
        for (idx, o) in of.iter_mut().enumerate() {
            if *o == NONE {
                *o = SHARED;
                if !(conj && idx == root) {
                    dead.push(idx as u32);
                }
            }
        }
        let ng = top.len();
        let mut shared = Vec::new();
        for (idx, &g) in of.iter().enumerate() {
            if g == SHARED && !(conj && idx == root) && dead.binary_search(&(idx as u32)).is_err() {
                shared.push(idx as u32);
            }
        }
        let in_group = (of.iter().enumerate())
            .filter(|(_, g)| **g != SHARED)
            .map(|(idx, &g)| (g as usize, idx as u32));
        let (start, instrs) = by_key(ng, in_group);
        // A group reads what its term reads.
        let reading = (top.iter().enumerate())
            .flat_map(|(g, &t)| deps.get(t).iter().map(move |&a| (a as usize, g as u32)));
        let (astart, agroups) = by_key(tape.agents, reading);
        Groups {
            bstart: Vec::new(),
            tstart: Vec::new(),
            dead,
            top: top.iter().map(|&t| t as u32).collect(),
            of,
            start,
            instrs,
            shared,
            pos,
            astart,
            agroups,
            conj,
            lazy: Vec::new(),
        }
    }

    fn count(&self) -> usize {
        self.start.len() - 1
    }

    /// Where each instruction's values go in the value buffers: the shared instructions
    /// first, then the groups one after the other with the terms themselves last (so that the
    /// root and the culling read one contiguous run), then the root, then the dead
    /// instructions. Operands still come before the instructions reading them, as in tape
    /// order.
    fn layout(&mut self, tape: &Tape, transient: &[bool]) -> Vec<usize> {
        let size = |i: usize| {
            if transient[i] {
                0
            } else {
                tape.instrs[i].len()
            }
        };
        let (offset, bstart, tstart) = self.place(tape, size);
        (self.bstart, self.tstart) = (bstart, tstart);
        self.lazy = (self.top.iter().enumerate())
            .map(|(g, &t)| self.conj && self.of[t as usize] == g as u32 && !transient[t as usize])
            .collect();
        offset
    }

    /// Whether instruction `i`'s adjoint is cleared with its group's body when the sweep
    /// reaches the group's term ([`Groups::lazy`]), and the group whose term `i` is, if that
    /// group is cleared so.
    fn cleared_late(&self, i: usize) -> (bool, Option<usize>) {
        match self.of[i] {
            SHARED => (false, None),
            g if !self.lazy[g as usize] => (false, None),
            g if self.top[g as usize] as usize == i => (false, Some(g as usize)),
            _ => (true, None),
        }
    }

    /// The order of [`Groups::layout`] with instruction `i` taking `size(i)` places: where
    /// each instruction starts, and where each group's body and term start (and their ends).
    fn place(
        &self,
        tape: &Tape,
        size: impl Fn(usize) -> usize,
    ) -> (Vec<usize>, Vec<usize>, Vec<usize>) {
        let n = tape.instrs.len();
        let mut offset = vec![usize::MAX; n];
        let mut total = 0;
        let put = |i: usize, offset: &mut [usize], total: &mut usize| {
            if offset[i] == usize::MAX {
                offset[i] = *total;
                *total += size(i);
            }
        };
        let is_top = |i: usize, g: u32| self.conj && self.top[g as usize] as usize == i;
        for &i in &self.shared {
            put(i as usize, &mut offset, &mut total);
        }
        let (mut bstart, mut tstart) = (Vec::new(), Vec::new());
        for g in 0..self.count() as u32 {
            bstart.push(total);
            for &i in self.instrs(g) {
                if !is_top(i as usize, g) {
                    put(i as usize, &mut offset, &mut total);
                }
            }
        }
        bstart.push(total);
        for g in 0..self.count() as u32 {
            tstart.push(total);
            for &i in self.instrs(g) {
                put(i as usize, &mut offset, &mut total);
            }
        }
        tstart.push(total);
        // The root before the dead instructions: one may read it.
        put(tape.root.index(), &mut offset, &mut total);
        for &i in &self.dead {
            put(i as usize, &mut offset, &mut total);
        }
        (offset, bstart, tstart)
    }

    fn instrs(&self, g: u32) -> &[u32] {
        &self.instrs[self.start[g as usize]..self.start[g as usize + 1]]
    }

    fn reading(&self, a: usize) -> &[u32] {
        &self.agroups[self.astart[a]..self.astart[a + 1]]
    }

    /// Lists in `visit` (once each, marked in `listed`) the groups reading an agent flagged in
    /// `agents`, or every group when `all`.
    fn list(&self, all: bool, agents: &[bool], visit: &mut Vec<u32>, listed: &mut [bool]) {
        if all {
            visit.extend(0..self.count() as u32);
            listed.iter_mut().for_each(|x| *x = true);
            return;
        }
        for (a, _) in agents.iter().enumerate().filter(|(_, m)| **m) {
            for &g in self.reading(a) {
                if !listed[g as usize] {
                    listed[g as usize] = true;
                    visit.push(g);
                }
            }
        }
    }

    /// Per group: whether any of the root operand positions `kept` (ascending) is of it; and
    /// those groups in `list`, in the order of their first position. `live` and `list` are the
    /// last call's (or all false and empty): only the groups it listed are reset.
    fn live_from(&self, kept: &[u32], live: &mut Vec<bool>, list: &mut Vec<u32>) {
        if live.len() == self.count() {
            list.iter().for_each(|&g| live[g as usize] = false);
        } else {
            live.clear();
            live.resize(self.count(), false);
        }
        debug_assert!(!live.iter().any(|&l| l), "a group left live");
        list.clear();
        for &j in kept {
            let g = self.pos[j as usize];
            if !live[g as usize] {
                live[g as usize] = true;
                list.push(g);
            }
        }
    }
}

/// What of one value buffer is out of date. Groups by epochs: the buffer's passes are
/// numbered (`epoch`), each agent records the last pass its signals changed in
/// (`moved_at`), and each group the pass it was last brought up to date in
/// (`done_at`); a group is up to date if none of its agents moved since, and only needs what
/// reads this pass's movers recomputed if every agent of it that moved since is one of them
/// (see [`Stale::class`]).
/// So a culled or skipped pass never visits the groups it leaves out, however many of them
/// read an agent that moved (`lagging` says that some may be behind, for the next pass that
/// does not cull). Flagged by hand, to be recomputed whole when next needed: groups whose
/// inputs changed otherwise (a foreign term given a new value), and shared instructions (or
/// the root) one by one.
struct Stale {
    instr: Vec<bool>,
    group: Vec<bool>,
    /// The groups flagged in `group`.
    groups: Vec<u32>,
    /// Whether a shared instruction (or the root) is stale.
    shared: bool,
    epoch: u64,
    moved_at: Vec<u64>,
    done_at: Vec<u64>,
    lagging: bool,
}

/// What a group needs in a pass ([`Stale::class`]).
#[derive(Clone, Copy, PartialEq)]
enum Need {
    Nothing,
    /// The instructions that read an agent that moved in this pass.
    Moved,
    All,
}

impl Stale {
    fn new(instrs: usize, groups: usize, agents: usize) -> Stale {
        Stale {
            instr: vec![false; instrs],
            group: vec![false; groups],
            groups: Vec::new(),
            shared: false,
            epoch: 0,
            moved_at: vec![0; agents],
            done_at: vec![0; groups],
            lagging: false,
        }
    }

    /// A new pass in which the agents `moved` changed.
    fn next_pass(&mut self, moved: &[bool]) {
        self.epoch += 1;
        for (a, _) in moved.iter().enumerate().filter(|(_, m)| **m) {
            self.moved_at[a] = self.epoch;
        }
    }

    /// What group `g` (reading `agents`) needs in this pass: nothing if none of its agents
    /// moved since it was last brought up to date; what reads this pass's movers if every one
    /// of them that moved since is among those (an instruction reading one is recomputed, one
    /// reading none of them read only agents that did not move); else all (and all when
    /// flagged, or never computed since the buffer was last filled whole: `done_at` 0, passes
    /// count from 1).
    fn class(&self, g: usize, agents: &[u32]) -> Need {
        let done = self.done_at[g];
        // (0: never computed since the buffer was last filled whole)
        if self.group[g] || done == 0 {
            return Need::All;
        }
        let mut need = Need::Nothing;
        for &a in agents {
            let m = self.moved_at[a as usize];
            if m <= done {
                continue;
            }
            if m < self.epoch {
                // (moved since, but not now: what reads it is not in this pass's movers)
                return Need::All;
            }
            // (moved now, perhaps before too: all that reads it is recomputed anyway)
            need = Need::Moved;
        }
        need
    }

    fn mark(&mut self, idx: usize, of: u32) {
        if of == SHARED {
            self.instr[idx] = true;
            self.shared = true;
        } else if !self.group[of as usize] {
            self.group[of as usize] = true;
            self.groups.push(of);
        }
    }

    fn any(&self) -> bool {
        self.shared || !self.groups.is_empty()
    }
}

/// A term of the root's soft-min is left out when the bounds of the exact pass show that its
/// shifted exponent `-k (ρ̃_t - m)` is below this: `expn` takes it as 0 then (with 1e-6 to spare
/// for the rounding of the smooth values).
const CULL_EXPONENT: f64 = super::soft::CUT + 1e-6;

/// Whether `n` windows of `w` samples are cheaper computed one by one than by the O(n + w)
/// sliding algorithm (whose pairwise LSE combines cost about three times a direct term).
fn direct(n: usize, w: usize) -> bool {
    n * w <= 4 * (n + w)
}

fn combine_boltz(a: Boltz, b: Boltz) -> Boltz {
    let m = a.m.max(b.m);
    if m == f64::NEG_INFINITY {
        return Boltz::EMPTY;
    }
    if m == f64::INFINITY {
        return Boltz {
            m,
            s0: 1.0,
            s1: f64::INFINITY,
        };
    }
    // The larger shift's factor is `e⁰ = 1` (not computed: the same bits).
    let (ra, rb) = if a.m >= b.m {
        (1.0, expn(b.m - m))
    } else {
        (expn(a.m - m), 1.0)
    };
    Boltz {
        m,
        s0: a.s0 * ra + b.s0 * rb,
        s1: a.s1 * ra + b.s1 * rb,
    }
}

fn boltz_of(x: f64, k: f64) -> Boltz {
    let mut b = Boltz::EMPTY;
    b.push(x, k);
    b
}

impl<'t> Evaluator<'t> {
    /// Allocates every buffer the tape needs.
    pub fn new(tape: &'t Tape) -> Self {
        Self::with_transient(tape, tape.transient())
    }

    /// An evaluator that stores every instruction's values, the transient ones
    /// ([`Tape::transient`]) included: the reference that [`Evaluator::new`]'s passes equal bit
    /// for bit (tests and benchmarks).
    #[doc(hidden)]
    pub fn storing_all(tape: &'t Tape) -> Self {
        Self::with_transient(tape, vec![false; tape.instrs.len()])
    }

    fn with_transient(tape: &'t Tape, transient: Vec<bool>) -> Self {
        let mut offset = Vec::with_capacity(tape.instrs.len());
        let mut total = 0;
        let (mut win, mut pad, mut until, mut longest) = (1, 1, 1, 1);
        for (i, &t) in tape.instrs.iter().zip(&transient) {
            offset.push(total);
            if !t {
                total += i.len();
            }
            longest = longest.max(i.len());
            match i.op {
                Op::WinMin { a, b, .. } | Op::WinMax { a, b, .. } => {
                    let w = b - a + 1;
                    win = win.max(i.len() + w);
                    pad = pad.max(i.len() + 2 * w);
                }
                Op::Until { b, .. } | Op::Release { b, .. } => until = until.max(b + 2),
                Op::Load { .. }
                | Op::Const(_)
                | Op::Affine { .. }
                | Op::Norm(_)
                | Op::Min(..)
                | Op::Max(..) => {}
            }
        }
        // A transient operand's run: the samples its reader reads (a window's included).
        let rows = (INLINE_OPERANDS * longest).max(win);
        Evaluator {
            tape,
            transient,
            from_sig: vec![NOT_FROM_SIG; tape.instrs.len()],
            offset,
            val: vec![0.0; total],
            adj: vec![0.0; total],
            sc: Scratch::new(win, pad, until, rows, longest),
            smooth_k: None,
            inc: None,
            foreign: None,
            parallel: false,
            second: None,
            parallel_terms: PARALLEL_TERMS,
            parallel_plans: 0,
            leave_unwanted: false,
            check: None,
        }
    }

    /// Makes this evaluator one agent's in a distributed plan, which knows the signals of the
    /// agents `known` only: an instruction that reads any other agent is never computed, and
    /// the terms of the mission's top-level conjunction among them take the values given with
    /// [`Evaluator::set_term`] (NaN until then). Every instruction that reads only known agents
    /// computes what it does in a whole evaluator, so the robustness (exact and smooth) is the
    /// whole evaluator's, bit for bit, once every foreign term has its current value, and so is
    /// the gradient for any known agent that every term reading it is computable for.
    pub fn restrict(&mut self, known: &[bool]) {
        assert_eq!(known.len(), self.tape.agents, "one flag per agent");
        let reads = self.tape.reads();
        let mut computable: Vec<bool> = reads
            .iter()
            .map(|r| r.iter().all(|&a| known[a as usize]))
            .collect();
        // The root combines the terms, whoever computed them.
        computable[self.tape.root.index()] = true;
        let mut term_of = vec![None; self.tape.instrs.len()];
        let terms = self.terms();
        for (j, s) in terms.iter().enumerate().rev() {
            term_of[s.index()] = Some(j);
        }
        self.foreign = Some(Foreign {
            computable,
            term_of,
            exact: vec![f64::NAN; terms.len()],
            smooth: vec![f64::NAN; terms.len()],
            terms,
        });
        if let Some(inc) = self.inc.as_mut() {
            inc.key = None;
            inc.other_key = None;
        }
    }

    /// Makes an incremental evaluator store its loads' values as a whole evaluator does (so
    /// that [`Evaluator::value`] holds for every slot, as [`crate::ir::model`] needs) instead of
    /// reading them from the signals; the next pass is then a whole one.
    pub fn store_loads(&mut self) {
        self.from_sig.fill(NOT_FROM_SIG);
        if let Some(inc) = self.inc.as_mut() {
            inc.key = None;
            inc.other_key = None;
        }
    }

    /// With `on`, a gradient pass for some agents only ([`Evaluator::gradient_for`],
    /// [`Evaluator::exact_and_gradient`]) writes the wanted agents' parts of the gradient and
    /// leaves the others' as they were, instead of setting them to 0: a caller that reads
    /// only the wanted agents' gradients (the planner) saves clearing the whole buffer, which
    /// at D = 256 is 3 MB per iteration. Of a wanted agent's part, only the signal components
    /// the tape loads are written (the others' gradient is 0, and is left as it was: a buffer
    /// that starts at 0, as the planner's does, keeps them at 0). The wanted parts are the
    /// same either way for a buffer that starts at 0.
    pub fn leave_unwanted(&mut self, on: bool) {
        self.leave_unwanted = on;
    }

    /// Lets an incremental evaluator's passes run on two threads (rayon's, of the pool it is
    /// called in): the groups to recompute (and to bound) in runs the threads share out, the
    /// adjoint of the agents wanted in two halves, each with its own adjoint buffer (as large
    /// as the value buffer); a whole gradient is then that of every agent wanted. Same
    /// results, bit for bit.
    pub fn set_parallel(&mut self, on: bool) {
        self.parallel = on;
        if !on {
            self.second = None;
        }
    }

    /// With [`Evaluator::set_parallel`], the skipping plan's drift bounds and the culling
    /// plan's look at the candidates run on two threads from `n` root operands (in halves;
    /// 2,048 unless set: fewer are not worth the hand-over). Same results, bit for bit.
    pub fn set_parallel_terms(&mut self, n: usize) {
        self.parallel_terms = n.max(2);
    }

    /// How many of the plans of [`Evaluator::set_parallel_terms`] (drift bounds, culling)
    /// ran on two threads.
    pub fn parallel_plans(&self) -> usize {
        self.parallel_plans
    }

    /// How many adjoint and forward passes, and how many plans of the exact pass's skipping
    /// (their bounds), ran on two threads ([`Evaluator::set_parallel`]).
    pub fn parallel_passes(&self) -> (usize, usize, usize) {
        let (a, f) = (self.second.as_ref()).map_or((0, 0), |s| (s.passes, s.forward));
        (a, f, self.inc.as_ref().map_or(0, |i| i.parallel_bounds))
    }

    /// How many of the skipping plans scanned every term of the top-level conjunction (the
    /// others looked at its candidates only, see [`Evaluator::exact_and_gradient`]).
    pub fn full_scans(&self) -> usize {
        self.inc.as_ref().map_or(0, |i| i.cands.scans)
    }

    /// The terms of the mission's top-level conjunction (the root's operands when it is a
    /// `min`, else the root alone), in tape order: what [`crate::ir::Coupling::terms`] lists.
    pub fn terms(&self) -> Vec<SlotId> {
        self.tape.terms().1
    }

    /// Whether this evaluator computes instruction `s` itself (always, unless
    /// [`Evaluator::restrict`]ed).
    pub fn computes(&self, s: SlotId) -> bool {
        self.foreign
            .as_ref()
            .is_none_or(|f| f.computable[s.index()])
    }

    /// Gives foreign term `j` (position in [`Evaluator::terms`]) its exact and smooth values at
    /// sample 0, as its owner computed them; the next passes use them.
    pub fn set_term(&mut self, j: usize, exact: f64, smooth: f64) {
        let Some(f) = self.foreign.as_mut() else {
            return;
        };
        let (old_e, old_s) = (f.exact[j], f.smooth[j]);
        if old_e.to_bits() == exact.to_bits() && old_s.to_bits() == smooth.to_bits() {
            return;
        }
        f.exact[j] = exact;
        f.smooth[j] = smooth;
        let slot = f.terms[j].index();
        let root = self.tape.root.index();
        if let Some(inc) = self.inc.as_mut() {
            let (g, gr) = (inc.groups.of[slot], inc.groups.of[root]);
            for stale in [&mut inc.stale, &mut inc.other_stale] {
                stale.mark(slot, g);
                stale.mark(root, gr);
            }
        }
    }

    /// An evaluator whose passes recompute only what reads agents whose signals changed
    /// since its last pass of the same kind (see the module doc). It keeps a second value
    /// buffer (one for the exact pass, one for the smooth), so it needs twice the memory.
    pub fn incremental(tape: &'t Tape) -> Self {
        let mut ev = Evaluator::new(tape);
        let deps = Deps::of(&tape.reads());
        let groups = Groups::of(tape, &deps);
        let (n, ng) = (tape.instrs.len(), groups.count());
        let mut groups = groups;
        ev.offset = groups.layout(tape, &ev.transient);
        // The shared loads are read from the signals (no copy of the moved UAVs' signals in
        // either value buffer per pass: at D = 256 a megabyte per iteration); not a root
        // operand, whose value the root's passes read by place.
        for &i in &groups.shared {
            if let Op::Load {
                agent,
                signal,
                axis,
            } = tape.instrs[i as usize].op
            {
                let comp = Signals::flat_index(1, agent.0, signal, axis, 0);
                ev.from_sig[i as usize] = comp as u32;
            }
        }
        for s in tape.get(tape.root).op.operands() {
            ev.from_sig[s.index()] = NOT_FROM_SIG;
        }
        let rterms = RootTerms::of(tape, &ev.offset);
        let (bpos, bbody, bterm) = groups.place(tape, |_| 1);
        let rpos: Vec<usize> = (tape.get(tape.root).op.operands().iter())
            .map(|s| bpos[s.index()])
            .collect();
        let bprog = Bounds::of(tape, &bpos, &groups, (&bbody, &bterm));
        // (each group's positions among the root's operands; a shared term's apart)
        let shared_term = |g: u32| groups.of[groups.top[g as usize] as usize] == SHARED;
        let spos = (groups.pos.iter().enumerate())
            .filter(|(_, g)| shared_term(**g))
            .map(|(j, _)| j as u32)
            .collect();
        let positions = (groups.pos.iter().enumerate())
            .filter(|(_, g)| !shared_term(**g))
            .map(|(j, &g)| (g as usize, j as u32));
        let (gstart, gpos) = by_key(ng, positions);
        let most = |xs: &[f64]| {
            let nan = xs.iter().any(|x| x.is_nan());
            let m = xs.iter().copied().fold(0.0, f64::max);
            if nan { f64::INFINITY } else { m }
        };
        let most = [most(&rterms.up), most(&rterms.down)];
        let ainstrs = (0..tape.agents)
            .map(|a| {
                groups
                    .reading(a)
                    .iter()
                    .map(|&g| groups.instrs(g).len())
                    .sum()
            })
            .collect();
        let (lip, round) = lipschitz(tape);
        let nterms = groups.pos.len();
        let terms = tape.get(tape.root).op.operands();
        // (no drift bound for a shared term, nor when the root is not a conjunction)
        let conj = groups.conj && terms.len() == nterms;
        let (tlip, tround) = (0..nterms)
            .map(|j| {
                if !conj || shared_term(groups.pos[j]) {
                    (f64::NAN, f64::NAN)
                } else {
                    (lip[terms[j].index()], round[terms[j].index()])
                }
            })
            .unzip();
        let drift = Drift {
            lip: tlip,
            round: tround,
            total: vec![0.0; tape.agents],
            anchored: vec![false; nterms],
            at: vec![0.0; nterms],
            mag: vec![0.0; nterms],
            some: false,
            told: Vec::new(),
            telling: false,
            planned: false,
            low: Vec::new(),
            lows: Vec::new(),
            scratch: Vec::new(),
            plans: 0,
            last: Vec::new(),
        };
        ev.inc = Some(Incremental {
            deps,
            rterms,
            read: Read::of(tape),
            hint: Vec::new(),
            hinting: false,
            hint_ok: false,
            moved_known: false,
            groups,
            key: None,
            sig: SigCopy::default(),
            other: Vec::new(),
            other_key: None,
            other_sig: SigCopy::default(),
            moved: vec![false; tape.agents],
            visit: Vec::new(),
            listed: vec![false; ng],
            order: Vec::new(),
            list: Listing {
                visit: Vec::new(),
                listed: vec![false; ng],
                marks: vec![0; n.div_ceil(64)],
            },
            ainstrs,
            work: Vec::new(),
            stale: Stale::new(n, ng, tape.agents),
            other_stale: Stale::new(n, ng, tape.agents),
            kept: Vec::new(),
            kept_list: Vec::new(),
            kept_list2: Vec::new(),
            live: vec![false; ng],
            live_list: Vec::new(),
            culling: false,
            culled: 0,
            bnd: vec![[0.0; 2]; n],
            bprog,
            bpos,
            bbody,
            bterm,
            rrun: (rpos.iter().enumerate())
                .all(|(j, &p)| p == rpos[0] + j)
                .then(|| rpos.first().copied())
                .flatten(),
            rpos,
            bsig: SigCopy::default(),
            parallel_bounds: 0,
            loads: (0..n as u32)
                .filter(|&i| matches!(tape.instrs[i as usize].op, Op::Load { .. }))
                .collect(),
            widened: vec![false; tape.agents],
            lrange: Vec::new(),
            ekept: Vec::new(),
            ekept_list: Vec::new(),
            elive: vec![false; ng],
            elive_list: Vec::new(),
            skipping: false,
            skipped: 0,
            per_k: (f64::NAN, Vec::new()),
            most,
            cands: Candidates {
                flag: Vec::new(),
                list: Vec::new(),
                t: f64::NAN,
                m: f64::NAN,
                k: f64::NAN,
                scans: 0,
            },
            gstart,
            gpos,
            spos,
            drift,
        });
        ev
    }

    /// The exact robustness, then the smooth robustness and its gradient for the agents
    /// `want` (as [`Evaluator::gradient_for`]): the planner's pass. An incremental evaluator
    /// also culls: a term of the mission's top-level conjunction whose weight in the smooth
    /// minimum is certainly below what [`expn`] takes as 0 (its exact value minus its
    /// smoothing bound exceeds the smallest exact value plus its bound by more than 37/k) is
    /// not evaluated at all, smooth or adjoint. Such a term contributes exactly 0 to the sum
    /// and to the gradient in a whole pass, so the result is bit-identical (docs/performance.md).
    /// Before that, its exact pass skips the terms whose interval bound is certainly above
    /// the minimum ([`Evaluator::skipped`]): the minimum of the others is the same, bit for
    /// bit, and culling counts a skipped term with its lower bound. Both plans look at the
    /// terms near the minimum only, scanning every term when those leave a line drawn at the
    /// last such scan ([`Evaluator::full_scans`]).
    pub fn exact_and_gradient(
        &mut self,
        sig: &Signals,
        k: f64,
        grad: &mut Signals,
        want: &[bool],
    ) -> (f64, f64) {
        self.exact_and_gradient_moved(sig, k, grad, want, None)
    }

    /// [`Evaluator::exact_and_gradient`], told that since its last call (with no other pass
    /// in between) only the signals of the agents flagged in `moved` changed: those are taken
    /// as moved and the others as unchanged, so no agent's signals are compared with their
    /// copies, nor copied (the next call that is not told compares them all, counting those
    /// not copied as moved). The same results, bit for bit, when that holds (checked in debug
    /// builds), and when a flagged agent did not move; when the last passes were others, or
    /// `moved` is `None`, every agent is compared.
    pub fn exact_and_gradient_moved(
        &mut self,
        sig: &Signals,
        k: f64,
        grad: &mut Signals,
        want: &[bool],
        moved: Option<&[bool]>,
    ) -> (f64, f64) {
        if let Some(inc) = self.inc.as_mut() {
            let hint = moved.filter(|m| inc.hint_ok && m.len() == self.tape.agents);
            inc.hinting = hint.is_some();
            inc.hint.clear();
            inc.hint.extend_from_slice(hint.unwrap_or(&[]));
        }
        self.plan_skipping(sig, k);
        let exact = self.exact(sig);
        self.plan_culling(k);
        let smooth = self.gradient_for(sig, k, grad, want);
        if let Some(inc) = self.inc.as_mut() {
            inc.culling = false;
            inc.skipping = false;
            inc.hinting = false;
            inc.moved_known = false;
            inc.hint_ok = true;
        }
        (exact, smooth)
    }

    /// [`Evaluator::exact_and_gradient_moved`] told, besides who moved, how far: `drift[a]` is
    /// at least the largest change of any signal value of agent `a` the tape reads since the
    /// last call (0 for one that did not move; checked in debug builds). Then the exact pass
    /// also skips the terms whose value when last computed, moved by at most what the drifts
    /// since allow (and the rounding), is certainly above the minimum ([`Drift`],
    /// [`Evaluator::drift_skipped`]): the same results, bit for bit, in fewer evaluations when
    /// the agents move little against the gaps between the terms.
    pub fn exact_and_gradient_drifted(
        &mut self,
        sig: &Signals,
        k: f64,
        grad: &mut Signals,
        want: &[bool],
        moved: &[bool],
        drift: &[f64],
    ) -> (f64, f64) {
        if let Some(inc) = self.inc.as_mut() {
            let d = &mut inc.drift;
            d.telling = drift.len() == self.tape.agents && self.foreign.is_none();
            d.told.clear();
            d.told.extend_from_slice(drift);
        }
        let r = self.exact_and_gradient_moved(sig, k, grad, want, Some(moved));
        if let Some(inc) = self.inc.as_mut() {
            inc.drift.telling = false;
        }
        r
    }

    /// Root operands the exact pass of the last [`Evaluator::exact_and_gradient_drifted`]
    /// skipped by their drift bound (those its interval bound skipped are not counted).
    pub fn drift_skipped(&self) -> usize {
        self.inc.as_ref().map_or(0, |i| i.drift.low.len())
    }

    /// Bounds every instruction's exact values from the ranges of the signals it reads
    /// (interval arithmetic, one pass over the instructions instead of their samples), and
    /// decides which terms of the top-level conjunction the next exact pass may skip: those
    /// whose lower bound exceeds the least upper bound of any term (`M`). Such a term is above
    /// the minimum, so the minimum over the others is the mission's exact robustness, bit
    /// for bit. The bounds are rigorous in floating point: each is computed with the same
    /// operations, in the same order, as the value it bounds, and rounding is monotone.
    fn plan_skipping(&mut self, sig: &Signals, k: f64) {
        let tape = self.tape;
        let Some(mut inc) = self.inc.take() else {
            return;
        };
        inc.skipping = false;
        inc.moved_known = false;
        if !matches!(tape.get(tape.root).op, Op::Min(..)) {
            self.inc = Some(inc);
            return;
        }
        // Only what reads an agent whose signals changed since the last bounds.
        let whole = inc.bsig.stale(&sig.data);
        if !whole {
            let hint = inc.hinting.then_some(&inc.hint[..]);
            inc.bsig.compare(&sig.data, &mut inc.moved, &inc.read, hint);
        }
        inc.moved_known = inc.hinting && !whole;
        // The told drifts count when the hint does (and the signals' layout is the last
        // call's); else no anchor holds past the next exact pass.
        let drifting = inc.drift.telling && inc.hinting && !whole;
        if cfg!(debug_assertions) {
            let d = &mut inc.drift;
            if drifting && d.last.len() == sig.data.len() {
                for a in 0..tape.agents {
                    for r in inc.read.ranges(a, sig.data.len() / tape.agents.max(1)) {
                        let most = (sig.data[r.clone()].iter().zip(&d.last[r]))
                            .map(|(x, y)| (x - y).abs())
                            .fold(0.0, f64::max);
                        debug_assert!(most <= d.told[a], "agent {a} drifted more than told");
                    }
                }
            }
            d.last.clear();
            d.last.extend_from_slice(&sig.data);
        }
        if drifting {
            let d = &mut inc.drift;
            for (t, &x) in d.total.iter_mut().zip(&d.told) {
                // (a NaN drift makes the total NaN: no drift bound of its terms holds again)
                if x != 0.0 {
                    *t = if x >= 0.0 { (*t + x).up() } else { f64::NAN };
                }
            }
        }
        inc.drift.planned = drifting;
        let d = &mut inc.drift;
        d.low
            .iter()
            .for_each(|&j| d.lows[j as usize] = f64::NEG_INFINITY);
        d.low.clear();
        {
            let Incremental {
                deps,
                groups,
                moved,
                visit,
                listed,
                work,
                bnd,
                bprog,
                bpos,
                bbody,
                bterm,
                loads,
                widened,
                lrange,
                parallel_bounds,
                drift,
                ..
            } = &mut inc;
            let bprog = &*bprog;
            // A load's bound is its signal's range widened (`widen`); it changes only when the
            // range leaves it, and then so do the bounds of what reads that agent.
            widened.iter_mut().for_each(|x| *x = whole);
            if lrange.len() != loads.len() {
                lrange.clear();
                lrange.resize(loads.len(), LoadRange::NONE);
            }
            for (&i, r) in loads.iter().zip(lrange.iter_mut()) {
                let ins = &tape.instrs[i as usize];
                let Op::Load { agent, .. } = ins.op else {
                    unreachable!("a load")
                };
                if whole || moved[agent.0] {
                    let b = &mut bnd[bpos[i as usize]];
                    // (every value moved by at most the drifts told since the range was
                    // computed, whose sum is at least the difference of the totals: the range
                    // widened by it, rounded outwards, still inside the bound leaves it as it is)
                    if drifting && !whole {
                        let moved_by = (drift.total[agent.0] - r.at).up();
                        if (r.lo - moved_by).down() >= b[0] && (r.hi + moved_by).up() <= b[1] {
                            continue;
                        }
                    }
                    let [l, h] = bound_one(ins, sig, |_| unreachable!("a load has no operand"));
                    // (a told drift holds from the next plan on only if the totals are kept)
                    let at = if drifting {
                        drift.total[agent.0]
                    } else {
                        f64::NAN
                    };
                    *r = LoadRange { lo: l, hi: h, at };
                    if whole || !(l >= b[0] && h <= b[1]) {
                        *b = widen(l, h);
                        widened[agent.0] = true;
                    }
                }
            }
            // (the loads' bounds are set above; every other bound from its record)
            let bound = |bnd: &mut [[f64; 2]], idx: usize| bprog.write(idx, bnd);
            if whole {
                (0..tape.instrs.len()).for_each(|i| bound(bnd, i));
            } else {
                for &i in &groups.shared {
                    if deps.any(i as usize, widened) {
                        bound(bnd, i as usize);
                    }
                }
                visit.clear();
                groups.list(false, widened, visit, listed);
                work.clear();
                let mut size = 0;
                for &g in visit.iter() {
                    listed[g as usize] = false;
                    work.push((g, false));
                    size += groups.instrs(g).len();
                }
                // A listed group's instructions are all recomputed: those that read no widened
                // agent get the bounds they had (their operands' are unchanged), and the check
                // of each instruction's agents would cost more memory traffic than it saves.
                let ng = groups.count();
                let (b0, bn) = (bbody[0], bbody[ng]);
                let serial = |bnd: &mut [[f64; 2]]| {
                    let (shared, rest) = bnd.split_at_mut(b0);
                    let (body, tops) = rest.split_at_mut(bn - b0);
                    for &(g, _) in work.iter() {
                        bprog.write_group(g as usize, shared, (body, b0), (tops, bn));
                    }
                };
                if self.parallel && work.len() >= 2 && size >= PARALLEL_BOUNDS {
                    // (debug builds check the threads' bounds against one thread's)
                    let check = cfg!(debug_assertions).then(|| {
                        let mut b = bnd.clone();
                        serial(&mut b);
                        b
                    });
                    // The groups' bounds on two threads, each writing its runs of the layout.
                    let (shared, chunks) = chunks(groups, work, size, (bbody, bterm), bnd);
                    let run = |_: &mut (), ch: Chunk<[f64; 2]>| {
                        for &(g, _) in ch.work {
                            let (body, tops) =
                                ((&mut *ch.body, ch.bbase), (&mut *ch.tops, ch.tbase));
                            bprog.write_group(g as usize, shared, body, tops);
                        }
                    };
                    share_out(chunks, (&mut (), &mut ()), run);
                    *parallel_bounds += 1;
                    if let Some(b) = check {
                        let bits = |b: &[[f64; 2]]| -> Vec<u64> {
                            b.iter().flatten().map(|x| x.to_bits()).collect()
                        };
                        debug_assert!(bits(&b) == bits(bnd), "bounds differ on two threads");
                    }
                } else {
                    serial(bnd);
                }
            }
            // (debug builds check every bound the root reads against the instruction's own
            // formula; what the root does not read is not bounded after the first plan)
            if cfg!(debug_assertions) {
                let all = (0..groups.count()).flat_map(|g| groups.instrs(g as u32));
                for &i in groups.shared.iter().chain(all) {
                    let (i, ins) = (i as usize, &tape.instrs[i as usize]);
                    if !matches!(ins.op, Op::Load { .. }) {
                        let b = bound_one(ins, sig, |s| bnd[bpos[s.index()]]);
                        let same = b[0].to_bits() == bnd[bpos[i]][0].to_bits()
                            && b[1].to_bits() == bnd[bpos[i]][1].to_bits();
                        debug_assert!(same, "the bounds program differs at {i}");
                    } else {
                        // (a load's bound holds its signal's range, recomputed or not)
                        let [l, h] = bound_one(ins, sig, |_| unreachable!("a load"));
                        let b = bnd[bpos[i]];
                        debug_assert!(l >= b[0] && h <= b[1], "load {i} left its bound");
                    }
                }
            }
        }
        let told = inc.hinting;
        (inc.bsig).update(&sig.data, &inc.moved, whole, &inc.read, told);
        let (bnd, rpos) = (&inc.bnd, &inc.rpos);
        // The candidates' margin (see [`Candidates`]): +∞ (all are candidates) without a
        // finite positive k or with unbounded smoothing.
        let margin = if k.is_finite() && k > 0.0 {
            2.0 * ((CUT + 1.0) / k + (inc.most[0] + inc.most[1]) / k)
        } else {
            f64::INFINITY
        };
        let (gstart, gpos) = (&inc.gstart, &inc.gpos);
        // (a full scan after bounding every instruction; else the terms re-bounded: those
        // of the groups bounded again, and the shared ones)
        let rebounded = (!whole).then(|| {
            (inc.work.iter())
                .flat_map(|&(g, _)| &gpos[gstart[g as usize]..gstart[g as usize + 1]])
                .chain(&inc.spos)
                .map(|&j| j as usize)
        });
        let out = (&mut inc.ekept, &mut inc.ekept_list);
        let plan = (&mut inc.cands, margin, k);
        match inc.rrun {
            // (the terms' bounds one run: read as it is, not through their places)
            Some(r0) => {
                let run = &bnd[r0..r0 + rpos.len()];
                plan_terms(rpos.len(), |j| run[j], rebounded, plan, out);
            }
            None => plan_terms(rpos.len(), |j| bnd[rpos[j]], rebounded, plan, out),
        }
        // The drift bounds of the terms the intervals keep (see [`Drift`]).
        let root = tape.get(tape.root);
        let exact_held = inc.key == Some(Key::Exact) || inc.other_key == Some(Key::Exact);
        if inc.drift.planned && root.hi - root.lo == 1 && exact_held {
            let in_val = inc.key == Some(Key::Exact);
            let parallel = self.parallel;
            let Incremental {
                other,
                most,
                drift: d,
                rterms: rt,
                ekept,
                ekept_list: list,
                deps,
                bnd,
                bpos,
                loads,
                rpos,
                rrun,
                ..
            } = &mut inc;
            let val = if in_val { &self.val[..] } else { &other[..] };
            // (borrowed: the root's operand list is the size of the mission)
            let Op::Min(terms, _) = &root.op else {
                unreachable!("skipping is planned for a conjunction root only")
            };
            let bound = |j: usize| match *rrun {
                Some(r0) => bnd[r0 + j],
                None => bnd[rpos[j]],
            };
            let now = |j: usize, down: bool| {
                sum_dir(
                    deps.get(terms[j].index())
                        .iter()
                        .map(|&a| d.total[a as usize]),
                    down,
                )
            };
            // The signals' magnitude: the largest of the loads' bounds (never NaN: `widen`).
            let size = |b: &[f64; 2]| b[0].abs().max(b[1].abs());
            let now_mag = (loads.iter())
                .map(|&i| size(&bnd[bpos[i as usize]]))
                .fold(0.0, f64::max);
            // Per kept term: the ends of its drift bound when anchored, and its agents' totals
            // now (rounded down, its anchor if it is computed).
            let sample = root.lo;
            // A kept term's entry, and the least of its upper ends (its interval's, and its
            // drift bound's: a NaN end is no bound, which min ignores).
            let entry = |j: u32| -> ([f64; 3], f64) {
                let j = j as usize;
                // (the intervals' least upper bound is over the kept terms, which hold it)
                let up = bound(j)[1];
                if d.lip[j].is_nan() {
                    return ([f64::NAN; 3], up);
                }
                let (mut lo, mut hi) = (f64::NAN, f64::NAN);
                if d.anchored[j] {
                    let moved = (now(j, false) - d.at[j]).up();
                    let r = d.round[j] * (d.mag[j].max(1.0) + now_mag.max(1.0));
                    let margin = ((d.lip[j] * moved + r) * (1.0 + 1e-9)).up();
                    let v = rt.value(val, j, sample);
                    (lo, hi) = ((v - margin).down(), (v + margin).up());
                }
                ([lo, hi, now(j, true)], up.min(hi))
            };
            let fill = |list: &[u32], out: &mut [[f64; 3]]| {
                (list.iter().zip(out)).fold(f64::INFINITY, |m, (&j, e)| {
                    let (x, up) = entry(j);
                    *e = x;
                    m.min(up)
                })
            };
            // (on two threads, halves of the list: the same entries, and the same least
            // value, min being exact and the order of its operands making no difference to
            // what the plan decides from it)
            let mut scratch = std::mem::take(&mut d.scratch);
            scratch.clear();
            scratch.resize(list.len(), [0.0; 3]);
            let m = if parallel && list.len() >= self.parallel_terms {
                self.parallel_plans += 1;
                let half = list.len() / 2;
                let ((l1, l2), (s1, s2)) = (list.split_at(half), scratch.split_at_mut(half));
                let (m1, m2) = rayon::join(|| fill(l1, s1), || fill(l2, s2));
                m1.min(m2)
            } else {
                fill(list, &mut scratch)
            };
            d.scratch = scratch;
            // (debug builds, on tapes of up to DRIFT_CHECK instructions, one plan in
            // DRIFT_EVERY: every drift bound against the term's value in a whole exact pass)
            d.plans += 1;
            if cfg!(debug_assertions)
                && tape.instrs.len() <= DRIFT_CHECK
                && d.plans % DRIFT_EVERY == 1
            {
                let whole = self
                    .check
                    .get_or_insert_with(|| Box::new(Evaluator::new(tape)));
                whole.exact(sig);
                for (&j, e) in list.iter().zip(d.scratch.iter()) {
                    let v = whole.value(terms[j as usize], sample);
                    let [lo, hi, _] = *e;
                    let holds = lo.is_nan() || hi.is_nan() || v.is_nan() || (lo <= v && v <= hi);
                    debug_assert!(holds, "term {j}'s drift bound [{lo}, {hi}] misses {v}");
                }
            }
            // A term is skipped when its drift bound is above that least upper bound, and so
            // far above it that the culling plan finds it negligible too (else the smooth pass
            // computes it anyway, and its exact value, cheaper, may let the culling drop it):
            // `k (lo − down/k − (m + max up/k)) > CUT`, `m + max up/k` being at least the
            // culling plan's `U*`.
            let cull = |j: usize, lo: f64| {
                k.is_finite() && k > 0.0 && {
                    let ustar = m + most[0] / k;
                    k * (lo - rt.down[j] / k - ustar) > CULL_EXPONENT
                }
            };
            let Drift {
                scratch,
                anchored,
                at,
                mag: amag,
                low,
                lows,
                some,
                lip,
                ..
            } = d;
            if lows.len() != terms.len() {
                lows.clear();
                lows.resize(terms.len(), f64::NEG_INFINITY);
            }
            let mut pos = 0;
            list.retain(|&j| {
                let (j, [lo, _, sum]) = (j as usize, scratch[pos]);
                pos += 1;
                if above(lo, m) && cull(j, lo) {
                    ekept[j] = false;
                    low.push(j as u32);
                    lows[j] = lo;
                    return false;
                }
                // (kept: computed by the coming pass, so anchored now)
                if !lip[j].is_nan() {
                    *some = true;
                    anchored[j] = true;
                    at[j] = sum;
                    amag[j] = now_mag;
                }
                true
            });
        } else {
            inc.drift.planned = false;
        }
        inc.skipped = inc.rpos.len() - inc.ekept_list.len();
        if inc.skipped > 0 {
            inc.groups
                .live_from(&inc.ekept_list, &mut inc.elive, &mut inc.elive_list);
            inc.skipping = true;
        }
        self.inc = Some(inc);
    }

    /// Root operands the exact pass of the last [`Evaluator::exact_and_gradient`] skipped:
    /// their lower bound was above another term's upper bound.
    pub fn skipped(&self) -> usize {
        self.inc.as_ref().map_or(0, |i| i.skipped)
    }

    /// Root operands the last [`Evaluator::exact_and_gradient`] culled.
    pub fn culled(&self) -> usize {
        self.inc.as_ref().map_or(0, |i| i.culled)
    }

    /// From the exact values in `val`, decides which root operands the next smooth pass keeps
    /// and which instructions it needs.
    fn plan_culling(&mut self, k: f64) {
        let tape = self.tape;
        let Some(mut inc) = self.inc.take() else {
            return;
        };
        inc.culling = false;
        inc.culled = 0;
        let root = tape.get(tape.root);
        if let (Op::Min(xs, Soft::Lse), true) = (&root.op, k.is_finite() && k > 0.0) {
            // A term is kept when at some sample of the root it is not certainly negligible.
            // (the flags set are the last plan's list, see below)
            if inc.kept.len() == xs.len() {
                (inc.kept_list.iter()).for_each(|&j| inc.kept[j as usize] = false);
            } else {
                inc.kept.clear();
                inc.kept.resize(xs.len(), false);
            }
            debug_assert!(!inc.kept.iter().any(|&k| k), "a term left kept");
            // A term the exact pass skipped has no exact value: it counts with its lower
            // bound, and not in U* (a min over fewer terms is still at least m).
            let skipped = |j: usize| inc.skipping && !inc.ekept[j];
            // Each term's up/k and down/k, divided once per k (the same quotients).
            if inc.per_k.0.to_bits() != k.to_bits() {
                let rt = &inc.rterms;
                inc.per_k.0 = k;
                inc.per_k.1 = rt
                    .up
                    .iter()
                    .zip(&rt.down)
                    .map(|(u, d)| [u / k, d / k])
                    .collect();
            }
            let (rt, val, per_k) = (&inc.rterms, &self.val, &inc.per_k.1);
            let (elist, kept) = (&inc.ekept_list, &mut inc.kept);
            let one = root.hi - root.lo == 1;
            let (parallel, second_list) = (self.parallel, &mut inc.kept_list2);
            let parallel_plans = &mut self.parallel_plans;
            // A term's least smooth value at `sample`: from its exact value, or its lower
            // bound when the exact pass skipped it.
            // (a term skipped by its drift bound: the larger of its two lower bounds)
            let dlow = |j: usize| inc.drift.lows.get(j).copied().unwrap_or(f64::NEG_INFINITY);
            let low = |j: usize, sample: usize| {
                let exact = if skipped(j) {
                    inc.bnd[inc.rpos[j]][0].max(dlow(j))
                } else {
                    rt.value(val, j, sample)
                };
                exact - per_k[j][1]
            };
            inc.kept_list.clear();
            for sample in root.lo..root.hi {
                // U* = min over the terms of (exact + up/k): at least the smooth minimum m
                // (a skipped term is not in the min).
                let ustar = if inc.skipping {
                    least(elist.len(), |i| {
                        let j = elist[i] as usize;
                        rt.value(val, j, sample) + per_k[j][0]
                    })
                } else {
                    least(xs.len(), |j| rt.value(val, j, sample) + per_k[j][0])
                };
                // (`kept` from operand `base` on)
                let term = |j: usize, kept: &mut [bool], base: usize, list: &mut Vec<u32>| {
                    // (NaN compares false: kept)
                    let negligible = k * (low(j, sample) - ustar) > CULL_EXPONENT;
                    kept[j - base] |= !negligible;
                    if one && !negligible {
                        list.push(j as u32);
                    }
                };
                let list = &mut inc.kept_list;
                // When the exact pass skipped, the terms not candidates of its plan are all
                // skipped, with lower bounds above its line: each one's `low` is at least the
                // line less the largest down/k, and the test is monotone in `low` (in floating
                // point too), so when that passes they are all certainly negligible and only
                // the candidates are looked at.
                let line = inc.cands.t - inc.most[1] / k;
                let cands = &inc.cands.list;
                if inc.skipping && k * (line - ustar) > CULL_EXPONENT {
                    if parallel && one && cands.len() >= self.parallel_terms {
                        *parallel_plans += 1;
                        // (on two threads, halves of the candidates, ascending: each sets the
                        // flags of its own operands, and the second half's list follows the
                        // first's)
                        let (c1, c2) = cands.split_at(cands.len() / 2);
                        let (k1, k2) = kept.split_at_mut(c2[0] as usize);
                        let mut l2 = std::mem::take(second_list);
                        l2.clear();
                        let base = c2[0] as usize;
                        rayon::join(
                            || c1.iter().for_each(|&j| term(j as usize, k1, 0, list)),
                            || (c2.iter()).for_each(|&j| term(j as usize, k2, base, &mut l2)),
                        );
                        list.extend_from_slice(&l2);
                        *second_list = l2;
                    } else {
                        cands.iter().for_each(|&j| term(j as usize, kept, 0, list));
                    }
                } else {
                    (0..xs.len()).for_each(|j| term(j, kept, 0, list));
                }
            }
            if cfg!(debug_assertions) {
                // (every term, one by one: the same flags)
                let mut all = vec![false; xs.len()];
                for sample in root.lo..root.hi {
                    let ustar = least(xs.len(), |j| {
                        if skipped(j) {
                            f64::INFINITY
                        } else {
                            rt.value(val, j, sample) + per_k[j][0]
                        }
                    });
                    for (j, a) in all.iter_mut().enumerate() {
                        let negligible = k * (low(j, sample) - ustar) > CULL_EXPONENT;
                        *a |= !negligible;
                    }
                }
                debug_assert!(
                    all == *inc.kept,
                    "the culling plan's candidates kept otherwise"
                );
            }
            if !one {
                let list = &mut inc.kept_list;
                list.extend(
                    (inc.kept.iter().enumerate()).filter_map(|(j, &k)| k.then_some(j as u32)),
                );
            }
            inc.culled = xs.len() - inc.kept_list.len();
            if inc.culled > 0 {
                inc.groups
                    .live_from(&inc.kept_list, &mut inc.live, &mut inc.live_list);
                inc.culling = true;
            }
        }
        self.inc = Some(inc);
    }

    /// The tape evaluated.
    pub fn tape(&self) -> &'t Tape {
        self.tape
    }

    /// Exact robustness of the mission (LANGUAGE.md "Meaning").
    pub fn exact(&mut self, sig: &Signals) -> f64 {
        self.forward(sig, Mode::Exact);
        self.root_value()
    }

    /// Smooth robustness with smoothing constant `k`; it lies within
    /// [`Tape::error_bound`]`(k)` of the exact robustness.
    pub fn smooth(&mut self, sig: &Signals, k: f64) -> f64 {
        self.forward(sig, Mode::Smooth(k));
        self.root_value()
    }

    /// Smooth robustness and its gradient with respect to every sampled signal value of every
    /// agent, written into `grad` (which must have the shape of `sig`).
    pub fn gradient(&mut self, sig: &Signals, k: f64, grad: &mut Signals) -> f64 {
        let v = self.smooth(sig, k);
        self.backward(sig, k, grad, None);
        v
    }

    /// As [`Evaluator::gradient`], with the gradient computed only for the agents `a` with
    /// `want[a]` (the others' are left 0); bit-identical for those.
    pub fn gradient_for(
        &mut self,
        sig: &Signals,
        k: f64,
        grad: &mut Signals,
        want: &[bool],
    ) -> f64 {
        assert_eq!(want.len(), self.tape.agents, "one flag per agent");
        let v = self.smooth(sig, k);
        self.backward(sig, k, grad, Some(want));
        v
    }

    /// The value of a slot at absolute sample `k` after the last forward pass. An incremental
    /// evaluator keeps no copy of the signals its shared loads read (the signals are read
    /// instead) unless told to ([`Evaluator::store_loads`]): there such a load, and a
    /// transient instruction over one, is NaN.
    pub fn value(&self, s: SlotId, k: usize) -> f64 {
        let i = self.tape.get(s);
        if self.from_sig[s.index()] != NOT_FROM_SIG {
            return f64::NAN;
        }
        if self.transient[s.index()] {
            // Recomputed as its reader does, to the bit.
            let Op::Affine { c, terms } = &i.op else {
                unreachable!("only affines are transient")
            };
            let mut v = *c;
            for (x, w) in terms {
                v += w * self.value(*x, k);
            }
            return v;
        }
        self.val[self.offset[s.index()] + k - i.lo]
    }

    fn root_value(&self) -> f64 {
        self.value(self.tape.root, 0)
    }

    fn forward(&mut self, sig: &Signals, mode: Mode) {
        assert_eq!(
            sig.agents, self.tape.agents,
            "signals for another number of agents"
        );
        assert!(
            sig.samples >= self.tape.samples,
            "signals shorter than the tape"
        );
        self.smooth_k = None;
        if self.inc.is_some() {
            self.forward_incremental(sig, mode);
        } else {
            for idx in 0..self.tape.instrs.len() {
                self.forward_one(idx, sig, mode);
            }
        }
        if let Mode::Smooth(k) = mode {
            self.smooth_k = Some(k);
        }
    }

    fn forward_incremental(&mut self, sig: &Signals, mode: Mode) {
        let key = Key::of(mode);
        let mut inc = self.inc.take().expect("an incremental evaluator");
        if inc.key != Some(key) {
            // Keep the current pass as the other one; take the other if it is this kind.
            std::mem::swap(&mut self.val, &mut inc.other);
            std::mem::swap(&mut inc.sig, &mut inc.other_sig);
            std::mem::swap(&mut inc.key, &mut inc.other_key);
            std::mem::swap(&mut inc.stale, &mut inc.other_stale);
            if self.val.len() != self.adj.len() {
                self.val = vec![0.0; self.adj.len()];
            }
            if inc.key != Some(key) {
                inc.key = None;
            }
        }
        // Culling applies to the smooth pass it was planned for, skipping to the exact one.
        let culling = inc.culling && matches!(mode, Mode::Smooth(_));
        let skipping = inc.skipping && mode == Mode::Exact;
        let whole = inc.key.is_none() || inc.sig.stale(&sig.data);
        if mode == Mode::Exact {
            // An exact pass that no drift plan anchored may change any term's value (and a
            // whole one leaves the skipped terms' unset): no anchor holds after it.
            if (whole || !inc.drift.planned) && inc.drift.some {
                inc.drift.anchored.fill(false);
                inc.drift.some = false;
            }
            inc.drift.planned = false;
        }
        if !inc.hinting {
            // Not within `exact_and_gradient`: its next call compares every agent.
            inc.hint_ok = false;
        }
        let any = whole
            || if inc.moved_known {
                // (the hint's: debug builds check the others against this buffer's copy)
                if cfg!(debug_assertions) {
                    let mut again = vec![false; inc.moved.len()];
                    inc.sig
                        .compare(&sig.data, &mut again, &inc.read, Some(&inc.hint));
                    debug_assert!(again == inc.moved, "the agents that moved differ");
                }
                inc.moved.iter().any(|m| *m)
            } else {
                let hint = inc.hinting.then_some(&inc.hint[..]);
                inc.sig.compare(&sig.data, &mut inc.moved, &inc.read, hint)
            };
        let root = self.tape.root.index();
        if any || culling || skipping || inc.stale.any() || inc.stale.lagging {
            let conj = inc.groups.conj;
            // The shared instructions, then the groups (see [`Groups`]): a culled or skipped
            // pass looks at the groups it keeps only, another at those that read an agent that
            // moved or are flagged (or at all of them when some may be behind, see [`Stale`]);
            // then the root.
            let filtered = culling || skipping;
            inc.stale.next_pass(if whole { &[] } else { &inc.moved });
            let mut visit = std::mem::take(&mut inc.visit);
            let mut listed = std::mem::take(&mut inc.listed);
            visit.clear();
            if whole {
                // (nothing in this buffer holds: a group is up to date once computed)
                inc.stale.done_at.fill(0);
            }
            if culling {
                visit.extend_from_slice(&inc.live_list);
            } else if skipping {
                visit.extend_from_slice(&inc.elive_list);
            } else if whole || inc.stale.lagging {
                visit.extend(0..inc.groups.count() as u32);
            } else {
                inc.groups.list(false, &inc.moved, &mut visit, &mut listed);
                for &g in &inc.stale.groups {
                    if !listed[g as usize] {
                        listed[g as usize] = true;
                        visit.push(g);
                    }
                }
                for &g in &visit {
                    listed[g as usize] = false;
                }
            }
            let shared = std::mem::take(&mut inc.groups.shared);
            for &i in &shared {
                let i = i as usize;
                let dirty = whole || inc.deps.any(i, &inc.moved);
                if dirty || inc.stale.instr[i] {
                    self.forward_one(i, sig, mode);
                    inc.stale.instr[i] = false;
                }
            }
            inc.groups.shared = shared;
            inc.stale.shared = false;
            // The groups to compute, and whether all of their instructions or what reads an
            // agent that moved.
            let mut work = std::mem::take(&mut inc.work);
            work.clear();
            let mut size = 0;
            let mut refreshed = false;
            for &g in &visit {
                let gu = g as usize;
                // (a group reads what its term reads)
                let reads = inc.deps.get(inc.groups.top[gu] as usize);
                let need = if whole {
                    Need::All
                } else {
                    inc.stale.class(gu, reads)
                };
                if need == Need::Nothing {
                    continue;
                }
                work.push((g, need == Need::All));
                size += inc.groups.instrs(g).len();
                refreshed |= inc.stale.group[gu];
                inc.stale.group[gu] = false;
                inc.stale.done_at[gu] = inc.stale.epoch;
            }
            // A culled or skipped pass leaves behind the groups it does not keep that read an
            // agent that moved; any other pass brings every group up to date.
            if filtered {
                inc.stale.lagging |= whole || inc.moved.iter().any(|m| *m);
            } else {
                inc.stale.lagging = false;
            }
            if self.parallel && work.len() >= 2 && size >= PARALLEL_FORWARD {
                self.forward_groups_parallel(&inc, &mut work, size, sig, mode);
            } else {
                for &(g, all) in &work {
                    for &i in inc.groups.instrs(g) {
                        let i = i as usize;
                        if all || inc.deps.any(i, &inc.moved) {
                            self.forward_one(i, sig, mode);
                        }
                    }
                }
            }
            inc.work = work;
            if refreshed {
                let flagged = &inc.stale.group;
                inc.stale.groups.retain(|&g| flagged[g as usize]);
            }
            inc.visit = visit;
            inc.listed = listed;
            if conj {
                let dirty = whole || inc.deps.any(root, &inc.moved);
                if culling {
                    self.root_culled(&inc.rterms, &inc.kept_list, mode);
                } else if skipping {
                    self.root_culled(&inc.rterms, &inc.ekept_list, mode);
                } else if dirty || inc.stale.instr[root] {
                    self.forward_one(root, sig, mode);
                }
                inc.stale.instr[root] = false;
            }
            // Last, what the root does not read (one may read the root).
            let dead = std::mem::take(&mut inc.groups.dead);
            for &i in &dead {
                let i = i as usize;
                if whole || inc.deps.any(i, &inc.moved) {
                    self.forward_one(i, sig, mode);
                }
            }
            inc.groups.dead = dead;
            let told = inc.hinting;
            (inc.sig).update(&sig.data, &inc.moved, whole, &inc.read, told);
        }
        // A root computed over the kept terms only must be recomputed over all of them by
        // the next pass that does not cull (or skip).
        if culling || skipping {
            let gr = inc.groups.of[root];
            inc.stale.mark(root, gr);
        }
        inc.key = Some(key);
        self.inc = Some(inc);
    }

    /// The root (a soft-min) over the `kept` operands only (their positions, ascending): the
    /// same sum as [`Evaluator::forward_one`] less terms that are exactly 0 in it.
    fn root_culled(&mut self, rt: &RootTerms, kept: &[u32], mode: Mode) {
        let tape = self.tape;
        let idx = tape.root.index();
        let ins = &tape.instrs[idx];
        let o = self.offset[idx];
        match (&ins.op, mode) {
            (Op::Min(_, Soft::Lse), Mode::Smooth(_)) | (Op::Min(..), Mode::Exact) => {}
            _ => unreachable!("culling is planned for an LSE soft-min root only"),
        }
        for i in 0..ins.hi - ins.lo {
            let k = ins.lo + i;
            let val = &self.val;
            let it = kept.iter().map(|&j| rt.value(val, j as usize, k));
            self.val[o + i] = match mode {
                Mode::Smooth(kk) => lse_min(it, kk),
                Mode::Exact => it.fold(f64::INFINITY, f64::min),
            };
        }
    }

    /// The groups `work` (with whether all their instructions or only what reads an agent
    /// that moved) on two threads: the groups in two runs of the layout, each thread writing
    /// its own (see [`Groups::layout`]) and reading the shared instructions'.
    fn forward_groups_parallel(
        &mut self,
        inc: &Incremental,
        work: &mut [(u32, bool)],
        size: usize,
        sig: &Signals,
        mode: Mode,
    ) {
        let gr = &inc.groups;
        let bn = gr.bstart[gr.count()];
        let second = self
            .second
            .get_or_insert_with(|| Second::new(self.adj.len(), &self.sc, &inc.list));
        let starts = (&gr.bstart[..], &gr.tstart[..]);
        let (shared, chunks) = chunks(gr, work, size, starts, &mut self.val);
        let cx = Fwd {
            tape: self.tape,
            transient: &self.transient,
            from_sig: &self.from_sig,
            offset: &self.offset,
            foreign: self.foreign.as_ref(),
        };
        let run = |sc: &mut Scratch, ch: Chunk<f64>| {
            let instrs = ch.instrs(gr);
            let (body, bbase) = (ch.body, ch.bbase);
            for (i, all) in instrs {
                let i = i as usize;
                if cx.transient[i] || !(all || inc.deps.any(i, &inc.moved)) {
                    continue;
                }
                let o = cx.offset[i];
                if o >= bn {
                    // A term: it reads its group's body.
                    let src = Src {
                        low: shared,
                        high: body,
                        base: bbase,
                    };
                    Self::forward_into(&cx, sc, &src, &mut ch.tops[o - ch.tbase..], i, sig, mode);
                } else {
                    let (before, after) = body.split_at_mut(o - bbase);
                    let src = Src {
                        low: shared,
                        high: before,
                        base: bbase,
                    };
                    Self::forward_into(&cx, sc, &src, after, i, sig, mode);
                }
            }
        };
        share_out(chunks, (&mut self.sc, &mut second.sc), run);
        second.forward += 1;
    }

    fn forward_one(&mut self, idx: usize, sig: &Signals, mode: Mode) {
        let o = self.offset[idx];
        let (before, after) = self.val.split_at_mut(o);
        let cx = Fwd {
            tape: self.tape,
            transient: &self.transient,
            from_sig: &self.from_sig,
            offset: &self.offset,
            foreign: self.foreign.as_ref(),
        };
        let src = Src {
            low: before,
            high: &[],
            base: o,
        };
        Self::forward_into(&cx, &mut self.sc, &src, after, idx, sig, mode);
    }

    /// Instruction `idx`'s values into `out` (which starts at its offset), its operands' read
    /// from `src`.
    fn forward_into(
        cx: &Fwd,
        sc: &mut Scratch,
        src: &Src,
        out: &mut [f64],
        idx: usize,
        sig: &Signals,
        mode: Mode,
    ) {
        let tape = cx.tape;
        let ins = &tape.instrs[idx];
        let (lo, hi) = (ins.lo, ins.hi);
        if cx.transient[idx] || cx.from_sig[idx] != NOT_FROM_SIG {
            // Its reader computes it, or reads the signals.
            return;
        }
        if let Some(f) = cx.foreign
            && !f.computable[idx]
        {
            // Only sample 0 of a term is read (by the root, which has that sample only).
            if let Some(j) = f.term_of[idx]
                && lo == 0
                && hi > 0
            {
                out[0] = match mode {
                    Mode::Exact => f.exact[j],
                    Mode::Smooth(_) => f.smooth[j],
                };
            }
            return;
        }
        let n = hi - lo;
        let out = &mut out[..n];
        let offs = cx.offset;
        let slice = |s: SlotId, from: usize, len: usize| match cx.from_sig[s.index()] {
            NOT_FROM_SIG => src.at(offs[s.index()] + from - tape.get(s).lo, len),
            comp => load_run(comp, sig, from, len),
        };
        let read = |s: SlotId, k: usize| slice(s, k, 1)[0];
        // A transient affine `t` over samples `[from, from + buf.len())`, as its own forward
        // pass would compute it (the same operations in the same order).
        let fill = |buf: &mut [f64], t: SlotId, from: usize| affine_into(buf, tape, t, from, slice);
        match &ins.op {
            Op::Load {
                agent,
                signal,
                axis,
            } => out.copy_from_slice(&sig.component(*agent, *signal, *axis)[lo..hi]),
            Op::Const(c) => out.iter_mut().for_each(|x| *x = *c),
            Op::Affine { c, terms } => {
                out.iter_mut().for_each(|x| *x = *c);
                for (s, w) in terms {
                    let xs = slice(*s, lo, n);
                    for (x, y) in out.iter_mut().zip(xs) {
                        *x += w * y;
                    }
                }
            }
            Op::Norm(v) => {
                let (a, b, c) = (slice(v[0], lo, n), slice(v[1], lo, n), slice(v[2], lo, n));
                for i in 0..n {
                    out[i] = (a[i] * a[i] + b[i] * b[i] + c[i] * c[i]).sqrt();
                }
            }
            Op::Min(xs, soft) | Op::Max(xs, soft) => {
                let max = matches!(ins.op, Op::Max(..));
                if xs.len() <= INLINE_OPERANDS {
                    // The transient operands recomputed, one run of `rows` each.
                    for (r, s) in xs.iter().enumerate() {
                        if cx.transient[s.index()] {
                            fill(&mut sc.rows[r * n..(r + 1) * n], *s, lo);
                        }
                    }
                    // The operands' samples looked up once, not at every sample (same values,
                    // same order of operations: same bits).
                    let rows = &sc.rows;
                    let mut ops: [&[f64]; INLINE_OPERANDS] = [&[]; INLINE_OPERANDS];
                    for (r, (op, s)) in ops.iter_mut().zip(xs).enumerate() {
                        *op = if cx.transient[s.index()] {
                            &rows[r * n..(r + 1) * n]
                        } else {
                            slice(*s, lo, n)
                        };
                    }
                    let ops = &ops[..xs.len()];
                    match (mode, max, soft) {
                        // Operand by operand over all samples: each sample's fold in the
                        // same order as at one sample at a time, in loops that vectorise.
                        (Mode::Exact, false, _) => fold_operands(out, ops, f64::INFINITY, f64::min),
                        (Mode::Exact, true, _) => {
                            fold_operands(out, ops, f64::NEG_INFINITY, f64::max)
                        }
                        // `lse_min` and `lse_max` with the shift computed operand by operand
                        // first (as above), then the same sum at each sample: `sk` is `-k`
                        // for a min (`(-k) (x - m)` is what `lse_min` computes, and
                        // `m + ln s / (-k)` is `m - ln s / k` to the bit).
                        (Mode::Smooth(kk), max, Soft::Lse) => {
                            let sk = if max {
                                fold_operands(out, ops, f64::NEG_INFINITY, f64::max);
                                kk
                            } else {
                                fold_operands(out, ops, f64::INFINITY, f64::min);
                                -kk
                            };
                            // Each sample's sum in the operands' order, as above, the
                            // exponentials of a whole operand's run at a time ([`expn_batch`]).
                            let (args, sums) = (&mut sc.eargs[..n], &mut sc.esums[..n]);
                            sums.iter_mut().for_each(|s| *s = -0.0);
                            for x in ops {
                                for ((a, &x), &m) in args.iter_mut().zip(*x).zip(out.iter()) {
                                    *a = sk * (x - m);
                                }
                                expn_batch(args);
                                for (s, &e) in sums.iter_mut().zip(args.iter()) {
                                    *s += e;
                                }
                            }
                            for (o, &s) in out.iter_mut().zip(sums.iter()) {
                                let m = *o;
                                if m.is_finite() {
                                    *o = m + s.ln() / sk;
                                }
                            }
                        }
                        (Mode::Smooth(_), _, Soft::Mean) => {
                            for (i, o) in out.iter_mut().enumerate() {
                                *o = min_max(ops.iter().map(|x| x[i]), mode, max, *soft);
                            }
                        }
                    }
                } else {
                    for (i, o) in out.iter_mut().enumerate() {
                        let k = lo + i;
                        *o = min_max(xs.iter().map(|s| read(*s, k)), mode, max, *soft);
                    }
                }
            }
            Op::WinMin { x, a, b, soft } | Op::WinMax { x, a, b, soft } => {
                let max = matches!(ins.op, Op::WinMax { .. });
                let w = b - a + 1;
                let nx = n + w - 1;
                let xs = if cx.transient[x.index()] {
                    fill(&mut sc.rows[..nx], *x, lo + a);
                    &sc.rows[..nx]
                } else {
                    slice(*x, lo + a, nx)
                };
                let (pre, suf) = (&mut sc.pre[..xs.len()], &mut sc.suf[..xs.len()]);
                match (mode, soft) {
                    (Mode::Exact, _) => {
                        if max {
                            sliding(xs, w, out, pre, suf, f64::max)
                        } else {
                            sliding(xs, w, out, pre, suf, f64::min)
                        }
                    }
                    (Mode::Smooth(kk), Soft::Lse) if direct(n, w) => {
                        // Few outputs (a top-level `G[0, T]`): one exp per element beats three
                        // pairwise combines.
                        let args = &mut sc.eargs[..w];
                        for (i, o) in out.iter_mut().enumerate() {
                            *o = lse_run(&xs[i..i + w], kk, max, args);
                        }
                    }
                    (Mode::Smooth(kk), Soft::Lse) => {
                        if max {
                            sliding(xs, w, out, pre, suf, |p, q| smax2(p, q, kk))
                        } else {
                            sliding(xs, w, out, pre, suf, |p, q| smin2(p, q, kk))
                        }
                    }
                    (Mode::Smooth(kk), Soft::Mean) => {
                        let sgn = if max { 1.0 } else { -1.0 };
                        let elems = &mut sc.belems[..xs.len()];
                        for (e, &v) in elems.iter_mut().zip(xs) {
                            *e = boltz_of(sgn * v, kk);
                        }
                        let bo = &mut sc.bout[..n];
                        sliding(
                            elems,
                            w,
                            bo,
                            &mut sc.bpre[..xs.len()],
                            &mut sc.bsuf[..xs.len()],
                            combine_boltz,
                        );
                        for (o, b) in out.iter_mut().zip(bo.iter()) {
                            *o = sgn * b.value();
                        }
                    }
                }
            }
            Op::Until { l, r, a, b, soft } | Op::Release { l, r, a, b, soft } => {
                let release = matches!(ins.op, Op::Release { .. });
                for (i, o) in out.iter_mut().enumerate() {
                    let k = lo + i;
                    let ls = slice(*l, k, b + 1);
                    let rs = slice(*r, k, b + 1);
                    *o = until_step(ls, rs, *a, release, mode, *soft);
                }
            }
        }
    }

    fn backward(&mut self, sig: &Signals, k: f64, grad: &mut Signals, want: Option<&[bool]>) {
        assert_eq!(
            self.smooth_k,
            Some(k),
            "the adjoint needs the smooth forward pass with the same k"
        );
        assert!(
            grad.agents == self.tape.agents && grad.samples >= self.tape.samples,
            "gradient buffer of the wrong shape"
        );
        // With threads, every agent's gradient is that of every agent wanted, which the
        // restricted pass below splits in two halves.
        let every;
        let want = match want {
            None if self.parallel && self.inc.is_some() => {
                every = vec![true; self.tape.agents];
                Some(&every[..])
            }
            w => w,
        };
        // Restricted to what reads a wanted agent (without the agents each instruction reads,
        // a plain evaluator computes every gradient).
        let culling = self.inc.as_ref().is_some_and(|i| i.culling);
        let root = self.tape.root.index();
        let restricted = self.inc.is_some() && (want.is_some() || culling);
        let cx = Ctx {
            tape: self.tape,
            transient: &self.transient,
            from_sig: &self.from_sig,
            offset: &self.offset,
            val: &self.val,
            sig,
            foreign: self.foreign.as_ref(),
        };
        if !restricted {
            grad.clear();
            let mut g = GradRuns::of(grad);
            self.adj.iter_mut().for_each(|x| *x = 0.0);
            self.adj[self.offset[root]] = 1.0;
            for idx in (0..self.tape.instrs.len()).rev() {
                Self::backward_one(&cx, &mut self.adj, &mut self.sc, idx, k, &mut g);
            }
            return;
        }
        let mut inc = self.inc.take().expect("restricted passes are incremental");
        let mut order = std::mem::take(&mut inc.order);
        let kept = culling.then_some(&inc.kept_list[..]);
        let parts = (&inc.deps, &inc.groups, &inc.live_list[..]);
        // With threads, the wanted agents in two halves (the first half's indices all below
        // the second's), each adjoint on a thread of its own with its own buffers and writing
        // its own agents' runs of the gradient: each half's gradient is what the whole pass
        // computes for it (see the module doc), so the result is the same, bit for bit,
        // however many threads.
        let wanted = want.map_or(0, |w| w.iter().filter(|x| **x).count());
        let size = want.map_or(0, |w| {
            (w.iter().zip(&inc.ainstrs))
                .filter(|(x, _)| **x)
                .map(|(_, n)| n)
                .sum::<usize>()
        });
        match want {
            Some(w) if self.parallel && wanted >= 2 && size >= PARALLEL_ADJOINT => {
                let second = self
                    .second
                    .get_or_insert_with(|| Second::new(self.adj.len(), &self.sc, &inc.list));
                // Halves of about equal work: each wanted agent weighs the instructions of
                // the groups reading it that the pass visits (the live ones, when culling:
                // summed from their list, a few per moved UAV, not from every pair of each).
                let gr = &inc.groups;
                let weight = |a: usize, live_only: bool| -> usize {
                    (gr.reading(a).iter())
                        .filter(|&&g| !live_only || inc.live[g as usize])
                        .map(|&g| gr.instrs(g).len())
                        .sum()
                };
                second.weights.clear();
                if culling {
                    second.weights.resize(w.len(), 0);
                    for &g in &inc.live_list {
                        let n = gr.instrs(g).len();
                        for &a in inc.deps.get(gr.top[g as usize] as usize) {
                            if w[a as usize] {
                                second.weights[a as usize] += n;
                            }
                        }
                    }
                    if cfg!(debug_assertions) {
                        // (each agent's live groups' instructions, the same sums)
                        let ok = (w.iter().enumerate()).all(|(a, &x)| {
                            second.weights[a] == if x { weight(a, true) } else { 0 }
                        });
                        debug_assert!(ok, "the adjoint's halves weighed otherwise");
                    }
                } else {
                    (second.weights).extend(
                        (w.iter().enumerate()).map(|(a, &x)| if x { weight(a, false) } else { 0 }),
                    );
                }
                let total: usize = second.weights.iter().sum();
                let (mut acc, mut split, mut any) = (0, w.len(), false);
                second.first.clear();
                second.want.clear();
                for (a, &x) in w.iter().enumerate() {
                    // (the first wanted agent always in the first half, the next ones in the
                    // second once the first holds half the weight)
                    let first = x && split == w.len() && (!any || 2 * acc < total);
                    any |= x;
                    acc += second.weights[a];
                    if x && !first && split == w.len() {
                        split = a;
                    }
                    second.first.push(first);
                    second.want.push(x && !first);
                }
                let Second {
                    adj,
                    sc,
                    first: w1,
                    want: w2,
                    order: o2,
                    list: l2,
                    passes,
                    ..
                } = &mut **second;
                let (adj1, sc1, l1) = (&mut self.adj, &mut self.sc, &mut inc.list);
                let leave = self.leave_unwanted;
                let read = &inc.read;
                let per = grad.data.len() / grad.agents.max(1);
                let samples = grad.samples;
                let (d1, d2) = grad.data.split_at_mut(split * per);
                let run = |adj: &mut [f64],
                           sc: &mut Scratch,
                           list: &mut Listing,
                           w: &[bool],
                           order: &mut Vec<u32>,
                           data: &mut [f64],
                           first: usize| {
                    clear_wanted(data, per, first, leave.then_some((w, read)));
                    adjoint_order(parts, list, Some(w), culling, root, order);
                    let mut g = GradRuns {
                        data,
                        first,
                        samples,
                    };
                    Self::adjoint(&cx, adj, sc, (order, parts.1), kept, k, &mut g);
                };
                rayon::join(
                    || run(adj1, sc1, l1, w1, &mut order, d1, 0),
                    || run(adj, sc, l2, w2, o2, d2, split),
                );
                *passes += 1;
            }
            _ => {
                let per = grad.data.len() / grad.agents.max(1);
                let only = want.filter(|_| self.leave_unwanted);
                clear_wanted(&mut grad.data, per, 0, only.map(|w| (w, &inc.read)));
                adjoint_order(parts, &mut inc.list, want, culling, root, &mut order);
                Self::adjoint(
                    &cx,
                    &mut self.adj,
                    &mut self.sc,
                    (&order, &inc.groups),
                    kept,
                    k,
                    &mut GradRuns::of(grad),
                );
            }
        }
        inc.order = order;
        self.inc = Some(inc);
    }

    /// The adjoint pass over the instructions `order` (ascending; visited in reverse), from
    /// the root's adjoint 1, if the root is among them. Every adjoint it visits is cleared
    /// before anything adds to it: the bodies of the groups [`Groups::lazy`] holds when the
    /// sweep reaches their term (which alone reads them), the rest first. (Clearing them all
    /// first touched the groups' adjoints twice, the second time after the clearing of the
    /// others had pushed them out of cache; the same sums in the same order either way.)
    fn adjoint(
        cx: &Ctx,
        adj: &mut [f64],
        sc: &mut Scratch,
        (order, groups): (&[u32], &Groups),
        kept: Option<&[u32]>,
        k: f64,
        grad: &mut GradRuns,
    ) {
        let root = cx.tape.root.index();
        for &idx in order {
            let idx = idx as usize;
            if !cx.transient[idx] && !groups.cleared_late(idx).0 {
                let (o, n) = (cx.offset[idx], cx.tape.instrs[idx].len());
                adj[o..o + n].iter_mut().for_each(|x| *x = 0.0);
            }
        }
        if order.last() == Some(&(root as u32)) {
            adj[cx.offset[root]] = 1.0;
            for &idx in order.iter().rev() {
                let idx = idx as usize;
                if let (_, Some(g)) = groups.cleared_late(idx) {
                    adj[groups.bstart[g]..groups.bstart[g + 1]].fill(0.0);
                }
                match kept {
                    Some(kept) if idx == root => Self::root_culled_backward(cx, adj, kept, k),
                    _ => Self::backward_one(cx, adj, sc, idx, k, grad),
                }
            }
        }
    }

    /// The root's adjoint to its `kept` operands only (their positions, ascending; the culled
    /// ones get exactly 0 from a whole pass): as [`Evaluator::backward_one`] for an LSE
    /// soft-min.
    fn root_culled_backward(cx: &Ctx, adj: &mut [f64], kept: &[u32], kk: f64) {
        let tape = cx.tape;
        let idx = tape.root.index();
        let ins = &tape.instrs[idx];
        let Op::Min(xs, Soft::Lse) = &ins.op else {
            unreachable!("culling is planned for an LSE soft-min root only");
        };
        let (lo, o) = (ins.lo, cx.offset[idx]);
        let n = ins.hi - lo;
        let (abefore, arest) = adj.split_at_mut(o);
        let g = &arest[..n];
        let offs = &cx.offset;
        let at = |s: SlotId, k: usize| offs[s.index()] + k - tape.get(s).lo;
        for (i, &gi) in g.iter().enumerate() {
            if gi == 0.0 {
                continue;
            }
            let k = lo + i;
            let v = cx.val[o + i];
            for &j in kept {
                let p = at(xs[j as usize], k);
                abefore[p] += gi * dlse_min(cx.val[p], v, kk);
            }
        }
    }

    fn backward_one(
        cx: &Ctx,
        adj: &mut [f64],
        sc: &mut Scratch,
        idx: usize,
        kk: f64,
        grad: &mut GradRuns,
    ) {
        let tape = cx.tape;
        let ins = &tape.instrs[idx];
        let (lo, hi, o) = (ins.lo, ins.hi, cx.offset[idx]);
        let n = hi - lo;
        if cx.transient[idx] || cx.foreign.as_ref().is_some_and(|f| !f.computable[idx]) {
            // (A transient instruction's reader takes its adjoint to its operands.)
            return;
        }
        let (abefore, arest) = adj.split_at_mut(o);
        let g = &arest[..n];
        if g.iter().all(|x| *x == 0.0) {
            return;
        }
        let val = &cx.val;
        let offs = &cx.offset;
        let at = |s: SlotId, k: usize| offs[s.index()] + k - tape.get(s).lo;
        let v = &val[o..o + n];
        let transient = cx.transient;
        // An operand's values over samples `[from, from + len)` (its adjoint is at `at`).
        let stored = |s: SlotId, from: usize, len: usize| match cx.from_sig[s.index()] {
            NOT_FROM_SIG => {
                let b = at(s, from);
                &val[b..b + len]
            }
            comp => load_run(comp, cx.sig, from, len),
        };
        let fill =
            |buf: &mut [f64], t: SlotId, from: usize| affine_into(buf, tape, t, from, stored);
        // A transient affine's adjoint `ga` (over samples `[from, ..)`) taken to its operands,
        // as its own adjoint step would (nothing when it is all zero).
        let spread = |abefore: &mut [f64], ga: &[f64], t: SlotId, from: usize| {
            if ga.iter().all(|x| *x == 0.0) {
                return;
            }
            let Op::Affine { terms, .. } = &tape.get(t).op else {
                unreachable!("only affines are transient")
            };
            for (s, w) in terms {
                let b = at(*s, from);
                for (i, gi) in ga.iter().enumerate() {
                    abefore[b + i] += w * gi;
                }
            }
        };
        match &ins.op {
            Op::Load {
                agent,
                signal,
                axis,
            } => {
                let gs = grad.component_mut(*agent, *signal, *axis);
                for i in 0..n {
                    gs[lo + i] += g[i];
                }
            }
            Op::Const(_) => {}
            Op::Affine { terms, .. } => {
                for (s, w) in terms {
                    let b = at(*s, lo);
                    for i in 0..n {
                        abefore[b + i] += w * g[i];
                    }
                }
            }
            Op::Norm(c) => {
                let b = [at(c[0], lo), at(c[1], lo), at(c[2], lo)];
                let xs = c.map(|s| stored(s, lo, n));
                for i in 0..n {
                    if v[i] > 0.0 && g[i] != 0.0 {
                        for (bj, x) in b.iter().zip(&xs) {
                            abefore[bj + i] += g[i] * x[i] / v[i];
                        }
                    }
                }
            }
            Op::Min(xs, Soft::Lse) | Op::Max(xs, Soft::Lse)
                if xs.iter().any(|s| transient[s.index()]) =>
            {
                // Some operands transient (at most INLINE_OPERANDS, all operands then): each
                // operand's adjoint as below, a transient one's into its run of `radj`, then
                // the transient ones taken to their operands, last instruction first (the
                // order of a whole reverse sweep, see [`Tape::transient`]).
                let sk = if matches!(ins.op, Op::Max(..)) {
                    kk
                } else {
                    -kk
                };
                let mut ts = [(0u32, 0usize); INLINE_OPERANDS];
                let mut nt = 0;
                for (r, s) in xs.iter().enumerate() {
                    let args = &mut sc.eargs;
                    if transient[s.index()] {
                        let run = r * n..(r + 1) * n;
                        fill(&mut sc.rows[run.clone()], *s, lo);
                        sc.radj[run].iter_mut().for_each(|x| *x = 0.0);
                        let row = std::iter::once((&sc.rows[r * n..(r + 1) * n], r * n));
                        adjoint_lse(row, &mut sc.radj, g, v, sk, args);
                        ts[nt] = (s.0, r);
                        nt += 1;
                    } else {
                        let op = std::iter::once((stored(*s, lo, n), at(*s, lo)));
                        adjoint_lse(op, abefore, g, v, sk, args);
                    }
                }
                let ts = &mut ts[..nt];
                ts.sort_unstable_by_key(|p| std::cmp::Reverse(p.0));
                for &(t, r) in ts.iter() {
                    spread(abefore, &sc.radj[r * n..(r + 1) * n], SlotId(t), lo);
                }
            }
            Op::Min(xs, soft) | Op::Max(xs, soft) => {
                let max = matches!(ins.op, Op::Max(..));
                // Where each operand's samples start (looked up once, not at every sample).
                // (and their values)
                let mut inline = [0usize; INLINE_OPERANDS];
                let mut vinline: [&[f64]; INLINE_OPERANDS] = [&[]; INLINE_OPERANDS];
                let (heap, vheap): (Vec<usize>, Vec<&[f64]>);
                let (bases, vs): (&[usize], &[&[f64]]) = if xs.len() <= INLINE_OPERANDS {
                    for ((b, x), s) in inline.iter_mut().zip(vinline.iter_mut()).zip(xs) {
                        (*b, *x) = (at(*s, lo), stored(*s, lo, n));
                    }
                    (&inline[..xs.len()], &vinline[..xs.len()])
                } else {
                    heap = xs.iter().map(|s| at(*s, lo)).collect();
                    vheap = xs.iter().map(|s| stored(*s, lo, n)).collect();
                    (&heap, &vheap)
                };
                match (max, soft) {
                    // Operand by operand over all samples ([`adjoint_operands`]).
                    (max, Soft::Lse) => {
                        let sk = if max { kk } else { -kk };
                        let ops = vs.iter().copied().zip(bases.iter().copied());
                        adjoint_lse(ops, abefore, g, v, sk, &mut sc.eargs)
                    }
                    (_, Soft::Mean) => {
                        for i in 0..n {
                            if g[i] == 0.0 {
                                continue;
                            }
                            let sgn = if max { 1.0 } else { -1.0 };
                            let ops = 0..bases.len();
                            let bz = boltz_max(ops.clone().map(|j| sgn * vs[j][i]), kk);
                            for j in ops {
                                let p = bases[j] + i;
                                let x = vs[j][i];
                                abefore[p] += g[i] * bz.grad(sgn * x, sgn * v[i], kk);
                            }
                        }
                    }
                }
            }
            Op::WinMin { x, a, b, soft } | Op::WinMax { x, a, b, soft } => {
                let max = matches!(ins.op, Op::WinMax { .. });
                let w = b - a + 1;
                let nx = n + w - 1;
                let xb = at(*x, lo + a);
                let pad = n + 2 * (w - 1);
                // The operand's values and adjoint: stored, or a transient one's recomputed
                // into `rows`, its adjoint gathered in `radj` and taken to its operands after.
                let tr = transient[x.index()];
                if tr {
                    fill(&mut sc.rows[..nx], *x, lo + a);
                    sc.radj[..nx].iter_mut().for_each(|x| *x = 0.0);
                }
                let (xs, ax): (&[f64], &mut [f64]) = if tr {
                    (&sc.rows[..nx], &mut sc.radj[..nx])
                } else {
                    (stored(*x, lo + a, nx), &mut abefore[xb..xb + nx])
                };
                let sgn = if max { 1.0 } else { -1.0 };
                match soft {
                    Soft::Lse if direct(n, w) => {
                        // (`dlse_max` and `dlse_min`, the exponentials in one batch.)
                        let sk = if max { kk } else { -kk };
                        let never = lse_neutral(sk);
                        let args = &mut sc.eargs[..w];
                        for i in 0..n {
                            if g[i] == 0.0 {
                                continue;
                            }
                            let vi = v[i];
                            for (a, &x) in args.iter_mut().zip(&xs[i..i + w]) {
                                *a = sk * (x - vi);
                            }
                            expn_batch(args);
                            for ((a, &x), &e) in
                                ax[i..i + w].iter_mut().zip(&xs[i..i + w]).zip(args.iter())
                            {
                                *a += g[i] * lse_weight(e, x, vi, never);
                            }
                        }
                    }
                    Soft::Lse => {
                        // x̄_j = Σ_{k: j in window k} ḡ_k e^{±k (x_j - v_k)}, as a sliding sum of
                        // shifted terms ḡ_k e^{∓k v_k}; every exponent stays <= 0.
                        let elems = &mut sc.spad[..pad];
                        elems.iter_mut().for_each(|e| *e = Shifted::ZERO);
                        for i in 0..n {
                            if g[i] != 0.0 && v[i].is_finite() {
                                elems[w - 1 + i] = Shifted {
                                    m: -sgn * kk * v[i],
                                    s: g[i],
                                };
                            }
                        }
                        let out = &mut sc.sout[..nx];
                        sliding(
                            elems,
                            w,
                            out,
                            &mut sc.spre[..pad],
                            &mut sc.ssuf[..pad],
                            Shifted::sum,
                        );
                        for (j, r) in out.iter().enumerate() {
                            let xj = xs[j];
                            if r.m != f64::NEG_INFINITY && xj.is_finite() {
                                ax[j] += r.s * expn(r.m + sgn * kk * xj);
                            }
                        }
                    }
                    Soft::Mean => {
                        // v_k = ±B(±x over window k); ∂v_k/∂x_j = e^{k y_j - m_k}/s0_k (1 + k (y_j - u_k))
                        // with y = ±x, u = ±v: two sliding sums of α_k e^{-m_k} and α_k u_k e^{-m_k}.
                        let belems = &mut sc.belems[..nx];
                        for (e, &xv) in belems.iter_mut().zip(xs) {
                            *e = boltz_of(sgn * xv, kk);
                        }
                        let bo = &mut sc.bout[..n];
                        sliding(
                            belems,
                            w,
                            bo,
                            &mut sc.bpre[..nx],
                            &mut sc.bsuf[..nx],
                            combine_boltz,
                        );
                        let (e1, e2) = (&mut sc.spad[..pad], &mut sc.spad2[..pad]);
                        e1.iter_mut()
                            .chain(e2.iter_mut())
                            .for_each(|e| *e = Shifted::ZERO);
                        for i in 0..n {
                            let bz = bo[i];
                            if g[i] != 0.0 && bz.m.is_finite() && bz.s0 > 0.0 {
                                let alpha = g[i] / bz.s0;
                                e1[w - 1 + i] = Shifted { m: -bz.m, s: alpha };
                                e2[w - 1 + i] = Shifted {
                                    m: -bz.m,
                                    s: alpha * sgn * v[i],
                                };
                            }
                        }
                        let (o1, o2) = (&mut sc.sout[..nx], &mut sc.sout2[..nx]);
                        sliding(
                            e1,
                            w,
                            o1,
                            &mut sc.spre[..pad],
                            &mut sc.ssuf[..pad],
                            Shifted::sum,
                        );
                        sliding(
                            e2,
                            w,
                            o2,
                            &mut sc.spre[..pad],
                            &mut sc.ssuf[..pad],
                            Shifted::sum,
                        );
                        for j in 0..nx {
                            let y = sgn * xs[j];
                            if !y.is_finite() {
                                continue;
                            }
                            let (r1, r2) = (o1[j], o2[j]);
                            let mut d = 0.0;
                            if r1.m != f64::NEG_INFINITY {
                                d += r1.s * (r1.m + kk * y).exp() * (1.0 + kk * y);
                            }
                            if r2.m != f64::NEG_INFINITY {
                                d -= kk * r2.s * (r2.m + kk * y).exp();
                            }
                            // d is ∂(Σ ḡ u)/∂y; x = ±y and v = ±u, so the two signs cancel.
                            ax[j] += d;
                        }
                    }
                }
                if tr {
                    spread(abefore, &sc.radj[..nx], *x, lo + a);
                }
            }
            Op::Until { l, r, a, b, soft } | Op::Release { l, r, a, b, soft } => {
                let release = matches!(ins.op, Op::Release { .. });
                for i in 0..n {
                    if g[i] == 0.0 {
                        continue;
                    }
                    let k = lo + i;
                    let (lb, rb) = (at(*l, k), at(*r, k));
                    let scratch = UntilScratch {
                        p: &mut sc.ua[..b + 1],
                        c: &mut sc.ub[..b + 1],
                        pbar: &mut sc.uc[..b + 1],
                        cbar: &mut sc.ud[..b + 1],
                        bz: &mut sc.ubz[..b + 1],
                    };
                    let (ls, rs) = (stored(*l, k, b + 1), stored(*r, k, b + 1));
                    until_adjoint(
                        ls,
                        rs,
                        *a,
                        release,
                        *soft,
                        kk,
                        g[i],
                        v[i],
                        scratch,
                        |j, gl, gr| {
                            abefore[lb + j] += gl;
                            abefore[rb + j] += gr;
                        },
                    );
                }
            }
        }
    }
}

/// A load's signal range as the skipping plan last computed it ([`Incremental::lrange`]), and
/// its agent's drift total then (NaN: no drift holds).
#[derive(Clone, Copy, Debug)]
struct LoadRange {
    lo: f64,
    hi: f64,
    at: f64,
}

impl LoadRange {
    const NONE: LoadRange = LoadRange {
        lo: f64::NAN,
        hi: f64::NAN,
        at: f64::NAN,
    };
}

/// A signal's range `[l, h]` widened by its width on each side and a thousandth of its size,
/// so that the steps of a planner rarely leave it (an eighth of the width made 19 of a
/// D = 256 swarm's 128 moving UAVs leave it per iteration, the whole width 8, for the same
/// skipping; docs/performance.md; doubling the width at each exit, tried, made the bounds of a
/// long run with restarts so loose that an iteration took 25% longer): the bound of a load,
/// which holds as long as the signal stays in it. Every other bound is monotone under
/// inclusion (narrower operand bounds give narrower bounds, in floating point too: each
/// operation is monotone in each operand and rounding is monotone), so the bounds computed
/// from a widened range still hold for the signals inside it.
fn widen(l: f64, h: f64) -> [f64; 2] {
    let d = (h - l) + 1e-3 * (1.0 + l.abs().max(h.abs()));
    let (l, h) = (l - d, h + d);
    if l.is_nan() || h.is_nan() {
        [f64::NEG_INFINITY, f64::INFINITY]
    } else {
        [l, h]
    }
}

/// Zeroes the gradient runs (`per` values each) of the agents `first..` in `data`: all of
/// them, or with `only` the part the tape reads ([`Read`]: the rest no adjoint writes) of
/// those it flags.
fn clear_wanted(data: &mut [f64], per: usize, first: usize, only: Option<(&[bool], &Read)>) {
    let Some((want, read)) = only else {
        data.fill(0.0);
        return;
    };
    let base = first * per;
    for (a, _) in want.iter().enumerate().skip(first).filter(|(_, w)| **w) {
        for r in read.ranges(a, per) {
            data[r.start - base..r.end - base].fill(0.0);
        }
    }
}

/// The instructions an adjoint pass restricted to the agents `want` visits, ascending: what
/// reads a wanted agent, of the shared instructions, of the groups reading one (those the
/// smooth pass computed, when it culled) and the root.
fn adjoint_order(
    (deps, groups, live_list): (&Deps, &Groups, &[u32]),
    list: &mut Listing,
    want: Option<&[bool]>,
    culling: bool,
    root: usize,
    order: &mut Vec<u32>,
) {
    order.clear();
    let Listing {
        visit,
        listed,
        marks,
    } = list;
    let reads = |i: usize| want.is_none_or(|w| deps.any(i, w));
    // Marked, then read out in ascending order (a sort of the 150,000 instructions a D = 256
    // swarm's adjoint visits cost a third of its bookkeeping).
    let mut mark = |i: u32| marks[i as usize / 64] |= 1u64 << (i % 64);
    for &i in groups.shared.iter().filter(|&&i| reads(i as usize)) {
        mark(i);
    }
    // The groups reading a wanted agent (a group reads what its term reads), of those the
    // smooth pass computed when it culled: then from its list of them, a few per moved UAV,
    // rather than from every group of each wanted one (all its pairs).
    visit.clear();
    if culling {
        let wanted = |g: &&u32| reads(groups.top[**g as usize] as usize);
        visit.extend(live_list.iter().filter(wanted));
    } else {
        groups.list(want.is_none(), want.unwrap_or(&[]), visit, listed);
        for &g in visit.iter() {
            listed[g as usize] = false;
        }
    }
    for &g in visit.iter() {
        for &i in groups.instrs(g).iter().filter(|&&i| reads(i as usize)) {
            mark(i);
        }
    }
    if groups.conj && reads(root) {
        mark(root as u32);
    }
    for (w, m) in marks.iter_mut().enumerate() {
        let mut bits = std::mem::take(m);
        while bits != 0 {
            order.push((w * 64) as u32 + bits.trailing_zeros());
            bits &= bits - 1;
        }
    }
}

/// Whether a lower bound `l` is certainly above `x` (a NaN one never is).
fn above(l: f64, x: f64) -> bool {
    l > x
}

/// The skipping plan's scan of the `n` root operands' bounds (`bound(j)`): the least upper
/// bound `M`, and which operands are kept (flags, and their positions ascending): those whose
/// lower bound is not certainly above `M` (a NaN one never is).
fn skip_scan(
    n: usize,
    bound: impl Fn(usize) -> [f64; 2],
    (ekept, list): (&mut Vec<bool>, &mut Vec<u32>),
) -> f64 {
    let m = least(n, |j| bound(j)[1]);
    ekept.clear();
    list.clear();
    for j in 0..n {
        let skip = above(bound(j)[0], m);
        if !skip {
            list.push(j as u32);
        }
        ekept.push(!skip);
    }
    m
}

/// The skipping plan over the `n` root operands (`bound(j)`): which the exact pass keeps, as
/// [`skip_scan`] says, from the candidates ([`Candidates`]) when `rebounded` lists the
/// operands re-bounded since the last plan and the line still holds; else from a full scan,
/// which draws the line again (`M` plus `margin`, for the culling plans of `k`).
fn plan_terms(
    n: usize,
    bound: impl Fn(usize) -> [f64; 2],
    rebounded: Option<impl Iterator<Item = usize>>,
    (c, margin, k): (&mut Candidates, f64, f64),
    (ekept, list): (&mut Vec<bool>, &mut Vec<u32>),
) {
    let mut full = rebounded.is_none() || c.k.to_bits() != k.to_bits() || c.flag.len() != n;
    let mut m = f64::NAN;
    if let (false, Some(rebounded)) = (full, rebounded) {
        let mut changed = false;
        for j in rebounded {
            // (a NaN bound is never certainly above)
            let cand = !above(bound(j)[0], c.t);
            changed |= cand != c.flag[j];
            if cand && !c.flag[j] {
                c.list.push(j as u32);
            }
            c.flag[j] = cand;
        }
        if changed {
            let flag = &c.flag;
            c.list.retain(|&j| flag[j as usize]);
            c.list.sort_unstable();
            c.list.dedup();
        }
        m = least(c.list.len(), |i| bound(c.list[i] as usize)[1]);
        // (the line holds while the candidates' least upper bound is below it, and within half
        // the margin of the scan's, for the culling plan)
        full = !(m <= c.t && (m - c.m).abs() <= margin / 2.0);
    }
    if full {
        let m = skip_scan(n, &bound, (ekept, list));
        c.t = m + margin;
        (c.m, c.k) = (m, k);
        c.scans += 1;
        c.flag.clear();
        c.list.clear();
        for j in 0..n {
            let cand = !above(bound(j)[0], c.t);
            c.flag.push(cand);
            if cand {
                c.list.push(j as u32);
            }
        }
        return;
    }
    for &j in list.iter() {
        ekept[j as usize] = false;
    }
    list.clear();
    for &j in &c.list {
        if !above(bound(j as usize)[0], m) {
            list.push(j);
            ekept[j as usize] = true;
        }
    }
    if cfg!(debug_assertions) {
        // (every operand: the same `M` and the same kept ones; the others above the line)
        let (mut e, mut l) = (Vec::new(), Vec::new());
        let all = skip_scan(n, &bound, (&mut e, &mut l));
        debug_assert!(
            all == m && e == *ekept && l == *list,
            "the candidates plan otherwise"
        );
        let outside = (0..n).all(|j| c.flag[j] || above(bound(j)[0], c.t));
        debug_assert!(outside, "a term not a candidate is not above the line");
    }
}

/// The least and the largest of `xs` (NaNs ignored, as `f64::min` and `f64::max` ignore them;
/// `(∞, -∞)` when there is no other value): four independent runs of comparisons, then their
/// results, instead of one chain (the order does not change the answer, up to the sign of a
/// zero, which no bound comparison sees).
fn range(xs: &[f64]) -> (f64, f64) {
    let (mut l, mut h) = ([f64::INFINITY; 4], [f64::NEG_INFINITY; 4]);
    let mut chunks = xs.chunks_exact(4);
    for c in &mut chunks {
        for i in 0..4 {
            l[i] = l[i].min(c[i]);
            h[i] = h[i].max(c[i]);
        }
    }
    for &x in chunks.remainder() {
        l[0] = l[0].min(x);
        h[0] = h[0].max(x);
    }
    (
        l[0].min(l[1]).min(l[2].min(l[3])),
        h[0].max(h[1]).max(h[2].max(h[3])),
    )
}

/// `(0..n).map(f).fold(f64::INFINITY, f64::min)` in four independent runs of comparisons,
/// then their results, instead of one chain (as [`range`]: NaNs ignored, the same answer up to
/// the sign of a zero, which no comparison of the skipping and culling plans sees).
fn least(n: usize, f: impl Fn(usize) -> f64) -> f64 {
    let mut l = [f64::INFINITY; 4];
    let full = n - n % 4;
    for j in (0..full).step_by(4) {
        for (i, li) in l.iter_mut().enumerate() {
            *li = li.min(f(j + i));
        }
    }
    for j in full..n {
        l[0] = l[0].min(f(j));
    }
    l[0].min(l[1]).min(l[2].min(l[3]))
}

/// The bounds of [`bound_one`] as a compact program over the bounds' layout: each
/// instruction one record of 16-byte entries, in instruction order — its kind, where its own
/// bound goes and its constant, then each operand's place in the bounds and its weight. A
/// group's instructions are one run of records, so re-bounding the groups that read a UAV
/// that left its range reads a few contiguous cache lines per group instead of each
/// instruction, its operand list on the heap, the agents it reads and the operands' places
/// (at D = 256 that scattered reading was most of the evaluator's misses beyond the 32 MB
/// cache). Each kind computes what `bound_one` computes, with the same operations in the same
/// order (checked in debug builds, every instruction, every plan).
struct Bounds {
    /// Instruction `i`'s record: `code[start[i]..start[i + 1]]`.
    start: Vec<usize>,
    code: Vec<BoundOp>,
    /// Per group: its program as a template (the records of its instructions, in order, with
    /// places relative to the group's body and term, or the index of a shared place in its
    /// list) and where its body, term and list start. The groups of one formula differ only
    /// in the places of the shared loads they read, so a fleet's thousands of pair terms have
    /// one template: re-bounding a group reads one entry and a list of a few places instead
    /// of a record per instruction (at D = 256 those records were 46% of the evaluator's
    /// misses beyond the 32 MB cache).
    group: Vec<GroupBounds>,
    tstart: Vec<usize>,
    tcode: Vec<BoundOp>,
    ext: Vec<u32>,
}

/// A group's entry in [`Bounds`]: its template, where its places start in the bounds (body,
/// term) and in the list of shared places.
#[derive(Clone, Copy)]
struct GroupBounds {
    template: u32,
    ext: u32,
    body: u32,
    term: u32,
}

/// A place in a template: in the group's body, in its term, or in its list of shared places
/// (the tag in the top two bits).
const T_BODY: u32 = 0;
const T_TERM: u32 = 1 << 30;
const T_EXT: u32 = 2 << 30;
const T_TAG: u32 = 3 << 30;

#[derive(Clone, Copy)]
struct BoundOp {
    /// The record's first entry: its bound's place; an operand: the operand's.
    pos: u32,
    /// The record's first entry: the kind (`B_*`); an operand: 0.
    kind: u32,
    /// The record's first entry: the constant; an operand: its weight (affine).
    x: f64,
}

const B_LOAD: u32 = 0;
const B_CONST: u32 = 1;
const B_AFFINE: u32 = 2;
const B_NORM: u32 = 3;
const B_MIN: u32 = 4;
const B_MAX: u32 = 5;
/// A window's bound is its operand's.
const B_PASS: u32 = 6;
/// Until and release: between the least low and the largest high of the two.
const B_EITHER: u32 = 7;

impl Bounds {
    fn of(
        tape: &Tape,
        bpos: &[usize],
        groups: &Groups,
        (bbody, bterm): (&[usize], &[usize]),
    ) -> Bounds {
        let mut start = Vec::with_capacity(tape.instrs.len() + 1);
        let mut code = Vec::new();
        let at = |s: &SlotId| u32::try_from(bpos[s.index()]).expect("the tape's size is limited");
        for (i, ins) in tape.instrs.iter().enumerate() {
            start.push(code.len());
            let (kind, x) = match &ins.op {
                Op::Load { .. } => (B_LOAD, 0.0),
                Op::Const(c) => (B_CONST, *c),
                Op::Affine { c, .. } => (B_AFFINE, *c),
                Op::Norm(_) => (B_NORM, 0.0),
                Op::Min(..) => (B_MIN, 0.0),
                Op::Max(..) => (B_MAX, 0.0),
                Op::WinMin { .. } | Op::WinMax { .. } => (B_PASS, 0.0),
                Op::Until { .. } | Op::Release { .. } => (B_EITHER, 0.0),
            };
            let pos = u32::try_from(bpos[i]).expect("the tape's size is limited");
            code.push(BoundOp { pos, kind, x });
            let operand = |s: &SlotId, w: f64| BoundOp {
                pos: at(s),
                kind: 0,
                x: w,
            };
            match &ins.op {
                Op::Affine { terms, .. } => code.extend(terms.iter().map(|(s, w)| operand(s, *w))),
                Op::Until { l, r, .. } | Op::Release { l, r, .. } => {
                    code.extend([operand(l, 0.0), operand(r, 0.0)]);
                }
                op @ (Op::Load { .. }
                | Op::Const(_)
                | Op::Norm(_)
                | Op::Min(..)
                | Op::Max(..)
                | Op::WinMin { .. }
                | Op::WinMax { .. }) => {
                    code.extend(op.operands().iter().map(|s| operand(s, 0.0)));
                }
            }
        }
        start.push(code.len());
        let mut b = Bounds {
            start,
            code,
            group: Vec::with_capacity(groups.count()),
            tstart: vec![0],
            tcode: Vec::new(),
            ext: Vec::new(),
        };
        b.templates(groups, (bbody, bterm));
        b
    }

    /// Each group's template (`group`, see [`Bounds`]): its instructions' records with each place
    /// made relative, one template for the groups whose records are then the same.
    fn templates(&mut self, groups: &Groups, (bbody, bterm): (&[usize], &[usize])) {
        let place = |p: usize| u32::try_from(p).expect("the tape's size is limited");
        // (a relative place below the tag bits; a record's operand count below 2^24)
        let rel = |p: usize| {
            (u32::try_from(p).ok())
                .filter(|&v| v & T_TAG == 0)
                .expect("the tape's size is limited")
        };
        let count = |n: usize| u32::try_from(n).ok().filter(|&n| n < 1 << 24);
        let mut seen: std::collections::HashMap<Vec<(u32, u32, u64)>, u32> =
            std::collections::HashMap::new();
        let mut rec = Vec::new();
        for g in 0..groups.count() {
            let (b0, b1) = (bbody[g], bbody[g + 1]);
            let (t0, t1) = (bterm[g], bterm[g + 1]);
            let ext0 = self.ext.len();
            rec.clear();
            for &i in groups.instrs(g as u32) {
                let r = &self.code[self.start[i as usize]..self.start[i as usize + 1]];
                for (n, e) in r.iter().enumerate() {
                    let q = e.pos as usize;
                    let pos = if (b0..b1).contains(&q) {
                        T_BODY | rel(q - b0)
                    } else if (t0..t1).contains(&q) {
                        T_TERM | rel(q - t0)
                    } else {
                        // (a group reads its own instructions and shared ones, laid out first)
                        debug_assert!(q < bbody[0], "a group reads another's instruction");
                        self.ext.push(e.pos);
                        T_EXT | rel(self.ext.len() - 1 - ext0)
                    };
                    // (a record's head says how many operands follow)
                    let kind = if n == 0 {
                        let n = count(r.len() - 1).expect("the tape's size is limited");
                        e.kind | (n << 8)
                    } else {
                        e.kind
                    };
                    rec.push((pos, kind, e.x.to_bits()));
                }
            }
            let template = match seen.get(&rec) {
                Some(&t) => t,
                None => {
                    (self.tcode).extend(rec.iter().map(|&(pos, kind, x)| BoundOp {
                        pos,
                        kind,
                        x: f64::from_bits(x),
                    }));
                    self.tstart.push(self.tcode.len());
                    let t = seen.len() as u32;
                    seen.insert(rec.clone(), t);
                    t
                }
            };
            self.group.push(GroupBounds {
                template,
                ext: place(ext0),
                body: place(b0),
                term: place(t0),
            });
        }
    }

    /// Instruction `i`'s bound and its place, from its operands' bounds (`get` by place);
    /// `None` for a load (its bound is its signal's widened range, set apart).
    fn bound(&self, i: usize, get: impl Fn(usize) -> [f64; 2]) -> Option<(usize, [f64; 2])> {
        let rec = &self.code[self.start[i]..self.start[i + 1]];
        let b = Self::eval(rec[0].kind, rec, |e| get(e.pos as usize))?;
        Some((rec[0].pos as usize, b))
    }

    /// A record's bound (its kind `kind & 0xff`) from its operands' bounds (`get`); `None`
    /// for a load.
    fn eval(kind: u32, rec: &[BoundOp], get: impl Fn(&BoundOp) -> [f64; 2]) -> Option<[f64; 2]> {
        let (head, ops) = (rec[0], &rec[1..]);
        let b = match kind & 0xff {
            B_LOAD => return None,
            B_CONST => [head.x, head.x],
            B_AFFINE => affine_bound(head.x, ops.iter().map(|e| (get(e), e.x))),
            B_NORM => norm_bound([get(&ops[0]), get(&ops[1]), get(&ops[2])]),
            B_MIN => min_bound(ops.iter().map(get)),
            B_MAX => max_bound(ops.iter().map(get)),
            B_PASS => get(&ops[0]),
            _ => either_bound(get(&ops[0]), get(&ops[1])),
        };
        Some(no_nan(b))
    }

    /// Group `g`'s bounds from its template, each as [`Bounds::bound`] computes it, in the
    /// same order: its body's into `body` (which starts at place `bbase`), its term's into
    /// `tops` (from `tbase`), reading the shared instructions' in `shared` (from place 0).
    fn write_group(
        &self,
        g: usize,
        shared: &[[f64; 2]],
        (body, bbase): (&mut [[f64; 2]], usize),
        (tops, tbase): (&mut [[f64; 2]], usize),
    ) {
        let gb = self.group[g];
        let t = gb.template as usize;
        let code = &self.tcode[self.tstart[t]..self.tstart[t + 1]];
        let ext = &self.ext[gb.ext as usize..];
        let (bo, to) = (gb.body as usize - bbase, gb.term as usize - tbase);
        let mut c = 0;
        while c < code.len() {
            let head = code[c];
            let rec = &code[c..c + 1 + (head.kind >> 8) as usize];
            c += rec.len();
            let get = |e: &BoundOp| {
                let v = (e.pos & !T_TAG) as usize;
                match e.pos & T_TAG {
                    T_BODY => body[bo + v],
                    T_TERM => tops[to + v],
                    _ => shared[ext[v] as usize],
                }
            };
            let Some(b) = Self::eval(head.kind, rec, get) else {
                continue;
            };
            let v = (head.pos & !T_TAG) as usize;
            match head.pos & T_TAG {
                T_BODY => body[bo + v] = b,
                T_TERM => tops[to + v] = b,
                _ => unreachable!("a group's instruction is bounded in its own places"),
            }
        }
    }

    /// Instruction `i`'s bound into `bnd` (a load's is left as it is).
    fn write(&self, i: usize, bnd: &mut [[f64; 2]]) {
        if let Some((p, b)) = self.bound(i, |q| bnd[q]) {
            bnd[p] = b;
        }
    }
}

/// Bounds on instruction `ins`'s exact values over its samples, from the ranges of the
/// signals and the bounds `lo`, `hi` of its operands (see [`Evaluator::plan_skipping`]).
fn bound_one(ins: &Instr, sig: &Signals, bound: impl Fn(SlotId) -> [f64; 2]) -> [f64; 2] {
    let b = match &ins.op {
        Op::Load {
            agent,
            signal,
            axis,
        } => {
            let (l, h) = range(&sig.component(*agent, *signal, *axis)[ins.lo..ins.hi]);
            [l, h]
        }
        Op::Const(c) => [*c, *c],
        Op::Affine { c, terms } => affine_bound(*c, terms.iter().map(|(s, w)| (bound(*s), *w))),
        Op::Norm(v) => norm_bound(v.map(&bound)),
        Op::Min(ops, _) => min_bound(ops.iter().map(|s| bound(*s))),
        Op::Max(ops, _) => max_bound(ops.iter().map(|s| bound(*s))),
        Op::WinMin { x, .. } | Op::WinMax { x, .. } => bound(*x),
        Op::Until { l, r, .. } | Op::Release { l, r, .. } => either_bound(bound(*l), bound(*r)),
    };
    no_nan(b)
}

/// The bound of `c + Σ w·x` from the operands' bounds and weights, summed in their order.
fn affine_bound(c: f64, terms: impl Iterator<Item = ([f64; 2], f64)>) -> [f64; 2] {
    let (mut l, mut h) = (c, c);
    for ([sl, sh], w) in terms {
        if w >= 0.0 {
            l += w * sl;
            h += w * sh;
        } else {
            l += w * sh;
            h += w * sl;
        }
    }
    [l, h]
}

/// The bound of the Euclidean norm of three operands.
fn norm_bound(v: [[f64; 2]; 3]) -> [f64; 2] {
    let sq = |[l, h]: [f64; 2]| {
        let (a, b) = (l.abs(), h.abs());
        let least = if l <= 0.0 && h >= 0.0 { 0.0 } else { a.min(b) };
        (least, a.max(b))
    };
    let (a, b, c) = (sq(v[0]), sq(v[1]), sq(v[2]));
    [
        (a.0 * a.0 + b.0 * b.0 + c.0 * c.0).sqrt(),
        (a.1 * a.1 + b.1 * b.1 + c.1 * c.1).sqrt(),
    ]
}

fn min_bound(ops: impl Iterator<Item = [f64; 2]>) -> [f64; 2] {
    ops.fold([f64::INFINITY, f64::INFINITY], |[l, h], [sl, sh]| {
        [l.min(sl), h.min(sh)]
    })
}

fn max_bound(ops: impl Iterator<Item = [f64; 2]>) -> [f64; 2] {
    ops.fold(
        [f64::NEG_INFINITY, f64::NEG_INFINITY],
        |[l, h], [sl, sh]| [l.max(sl), h.max(sh)],
    )
}

/// Until and release: the value is one of the operands' (a min of maxes, or a max of mins).
fn either_bound([ll, lh]: [f64; 2], [rl, rh]: [f64; 2]) -> [f64; 2] {
    [ll.min(rl), lh.max(rh)]
}

/// No bound at all where one is NaN (from 0 × inf).
fn no_nan(b: [f64; 2]) -> [f64; 2] {
    if b[0].is_nan() || b[1].is_nan() {
        [f64::NEG_INFINITY, f64::INFINITY]
    } else {
        b
    }
}

/// One output sample of until (`release = false`) or release: `l` and `r` start at the
/// sample itself and cover the window's end; `a` is the window's start offset.
fn until_step(l: &[f64], r: &[f64], a: usize, release: bool, mode: Mode, soft: Soft) -> f64 {
    let b = l.len() - 1;
    match mode {
        Mode::Exact => {
            let (mut p, mut acc) = if release {
                (f64::NEG_INFINITY, f64::INFINITY)
            } else {
                (f64::INFINITY, f64::NEG_INFINITY)
            };
            for j in 0..=b {
                if release {
                    p = p.max(l[j]);
                    if j >= a {
                        acc = acc.min(r[j].max(p));
                    }
                } else {
                    p = p.min(l[j]);
                    if j >= a {
                        acc = acc.max(r[j].min(p));
                    }
                }
            }
            acc
        }
        Mode::Smooth(k) => {
            if !release {
                // Prefix soft-min of l (exact recursion), candidate soft-min with r, outer
                // soft-max (LSE) or Boltzmann mean.
                let mut p = l[0];
                let mut lse = f64::NEG_INFINITY;
                let mut bz = Boltz::EMPTY;
                for j in 0..=b {
                    if j > 0 {
                        p = smin2(p, l[j], k);
                    }
                    if j >= a {
                        let c = smin2(r[j], p, k);
                        match soft {
                            Soft::Lse => lse = smax2(lse, c, k),
                            Soft::Mean => bz.push(c, k),
                        }
                    }
                }
                if soft == Soft::Lse { lse } else { bz.value() }
            } else {
                // Prefix soft-max of l (LSE recursion, or a Boltzmann mean over the union with
                // r), outer soft-min.
                let mut p = l[0];
                let mut pb = boltz_of(l[0], k);
                let mut acc = f64::INFINITY;
                for j in 0..=b {
                    if j > 0 {
                        p = smax2(p, l[j], k);
                        pb.push(l[j], k);
                    }
                    if j >= a {
                        let c = match soft {
                            Soft::Lse => smax2(r[j], p, k),
                            Soft::Mean => {
                                let mut u = pb;
                                u.push(r[j], k);
                                u.value()
                            }
                        };
                        acc = smin2(acc, c, k);
                    }
                }
                acc
            }
        }
    }
}

struct UntilScratch<'s> {
    p: &'s mut [f64],
    c: &'s mut [f64],
    pbar: &'s mut [f64],
    cbar: &'s mut [f64],
    bz: &'s mut [Boltz],
}

/// Adjoint of one output sample of smooth until/release with value `v` and adjoint `g`; calls
/// `add(j, dl_j, dr_j)` for each window position.
#[allow(clippy::too_many_arguments)]
fn until_adjoint(
    l: &[f64],
    r: &[f64],
    a: usize,
    release: bool,
    soft: Soft,
    k: f64,
    g: f64,
    v: f64,
    s: UntilScratch,
    mut add: impl FnMut(usize, f64, f64),
) {
    let b = l.len() - 1;
    let (p, c, pbar, cbar) = (s.p, s.c, s.pbar, s.cbar);
    // Recompute the prefixes and candidates.
    let mut pb = boltz_of(l[0], k);
    for j in 0..=b {
        p[j] = if j == 0 {
            l[0]
        } else if release {
            smax2(p[j - 1], l[j], k)
        } else {
            smin2(p[j - 1], l[j], k)
        };
        if j > 0 {
            pb.push(l[j], k);
        }
        s.bz[j] = pb;
        c[j] = if release {
            match soft {
                Soft::Lse => smax2(r[j], p[j], k),
                Soft::Mean => {
                    let mut u = pb;
                    u.push(r[j], k);
                    u.value()
                }
            }
        } else {
            smin2(r[j], p[j], k)
        };
    }
    // Outer: soft-max (until) or soft-min (release) over candidates a..=b.
    let outer_bz = if !release && soft == Soft::Mean {
        boltz_max(c[a..].iter().copied(), k)
    } else {
        Boltz::EMPTY
    };
    for j in 0..=b {
        pbar[j] = 0.0;
        cbar[j] = if j < a {
            0.0
        } else if release {
            g * dlse_min(c[j], v, k)
        } else {
            match soft {
                Soft::Lse => g * dlse_max(c[j], v, k),
                Soft::Mean => g * outer_bz.grad(c[j], v, k),
            }
        };
    }
    if release && soft == Soft::Mean {
        // c_j = B(l_0..l_j, r_j): ∂c_j/∂x = e^{k x - m_j}/s0_j (1 + k (x - c_j)) for each element x.
        // l̄_q = Σ_{j >= q} (suffix sums of α_j e^{-m_j} and α_j c_j e^{-m_j}), α_j = c̄_j / s0_j.
        let mut t1 = Shifted::ZERO;
        let mut t2 = Shifted::ZERO;
        for j in (0..=b).rev() {
            if cbar[j] != 0.0 {
                let mut u = s.bz[j];
                u.push(r[j], k);
                if u.m.is_finite() && u.s0 > 0.0 {
                    add(j, 0.0, cbar[j] * u.grad(r[j], c[j], k));
                    let alpha = cbar[j] / u.s0;
                    t1 = Shifted::sum(t1, Shifted { m: -u.m, s: alpha });
                    t2 = Shifted::sum(
                        t2,
                        Shifted {
                            m: -u.m,
                            s: alpha * c[j],
                        },
                    );
                }
            }
            let y = l[j];
            if y.is_finite() {
                let mut d = 0.0;
                if t1.m != f64::NEG_INFINITY {
                    d += t1.s * (t1.m + k * y).exp() * (1.0 + k * y);
                }
                if t2.m != f64::NEG_INFINITY {
                    d -= k * t2.s * (t2.m + k * y).exp();
                }
                add(j, d, 0.0);
            }
        }
        return;
    }
    let d = |x: f64, v: f64| {
        if release {
            dlse_max(x, v, k)
        } else {
            dlse_min(x, v, k)
        }
    };
    for j in a..=b {
        if cbar[j] != 0.0 {
            add(j, 0.0, cbar[j] * d(r[j], c[j]));
            pbar[j] += cbar[j] * d(p[j], c[j]);
        }
    }
    for j in (1..=b).rev() {
        if pbar[j] != 0.0 {
            add(j, pbar[j] * d(l[j], p[j]), 0.0);
            pbar[j - 1] += pbar[j] * d(p[j - 1], p[j]);
        }
    }
    add(0, pbar[0], 0.0);
}

/// A conjunct of the mission's top level, with its value after the last exact pass and the
/// sample at which that value is attained (its critical time is `sample * dt`).
#[derive(Clone, Debug, PartialEq)]
pub struct Lowest<'t> {
    /// The conjunct.
    pub conjunct: &'t super::tape::Conjunct,
    /// Its exact robustness.
    pub value: f64,
    /// The sample that decides it (see [`critical_sample`]).
    pub sample: usize,
    /// The agents it reads (sorted).
    pub agents: Vec<crate::sema::AgentId>,
}

/// The `n` lowest conjuncts of the mission's top level after the last exact pass of `ev`
/// (a whole pass: not an incremental evaluator's), lowest first, ties in tape order.
pub fn lowest_conjuncts<'t>(ev: &Evaluator<'t>, n: usize) -> Vec<Lowest<'t>> {
    let mut all: Vec<Lowest<'t>> = ev
        .tape
        .conjuncts()
        .iter()
        .map(|c| Lowest {
            conjunct: c,
            value: ev.value(c.slot, 0),
            sample: 0,
            agents: Vec::new(),
        })
        .collect();
    all.sort_by(|a, b| a.value.total_cmp(&b.value));
    all.truncate(n);
    if !all.is_empty() {
        let reads = ev.tape.reads();
        for l in &mut all {
            l.sample = critical_sample(ev, l.conjunct.slot, 0).1;
            l.agents = reads[l.conjunct.slot.index()]
                .iter()
                .map(|&a| crate::sema::AgentId(a as usize))
                .collect();
        }
    }
    all
}

/// Samples and values of a slot, for explanations: the sample at which a min-like or max-like
/// slot attains its value, following the operand that decides it down to an atom.
pub fn critical_sample(ev: &Evaluator, mut s: SlotId, mut k: usize) -> (SlotId, usize) {
    let tape = ev.tape;
    loop {
        let ins = tape.get(s);
        let target = ev.value(s, k);
        let pick = |mut cands: Box<dyn Iterator<Item = (SlotId, usize)> + '_>| {
            cands.find(|&(c, j)| ev.value(c, j) == target)
        };
        let next = match &ins.op {
            Op::Min(xs, _) | Op::Max(xs, _) => pick(Box::new(xs.iter().map(|&x| (x, k)))),
            Op::WinMin { x, a, b, .. } | Op::WinMax { x, a, b, .. } => {
                pick(Box::new((k + a..=k + b).map(|j| (*x, j))))
            }
            // Atoms, and operations not followed further (the value is theirs).
            Op::Load { .. }
            | Op::Const(_)
            | Op::Affine { .. }
            | Op::Norm(_)
            | Op::Until { .. }
            | Op::Release { .. } => None,
        };
        match next {
            Some((c, j)) => {
                s = c;
                k = j;
            }
            None => return (s, k),
        }
    }
}

impl Evaluator<'_> {
    /// The values of a slot over its samples after the last forward pass (a transient one's
    /// recomputed).
    pub fn values(&self, s: SlotId) -> Vec<f64> {
        let i = self.tape.get(s);
        (i.lo..i.hi).map(|k| self.value(s, k)).collect()
    }
}

/// Loads a constant signal of every component from positions only (for tests and tools):
/// `p[agent][sample] = [x, y, z]`; velocity and acceleration are left at zero.
pub fn signals_from_positions(p: &[Vec<[f64; 3]>], samples: usize) -> Signals {
    let mut s = Signals::zeros(p.len(), samples);
    for (a, pts) in p.iter().enumerate() {
        for ax in Axis::ALL {
            let c = s.component_mut(crate::sema::AgentId(a), Signal::Pos, ax);
            for (k, pt) in pts.iter().enumerate().take(samples) {
                c[k] = pt[ax as usize];
            }
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::{least, range};

    #[test]
    fn ulp_steps_are_the_next_doubles() {
        use super::Ulp;
        assert_eq!(1.0f64.up(), 1.0 + f64::EPSILON);
        assert_eq!(1.0f64.down(), 1.0 - f64::EPSILON / 2.0);
        assert_eq!((-1.0f64).up(), -1.0 + f64::EPSILON / 2.0);
        assert_eq!(0.0f64.up().to_bits(), 1);
        assert_eq!((-0.0f64).up().to_bits(), 1);
        assert_eq!(0.0f64.down(), -f64::from_bits(1));
        assert_eq!(f64::MAX.up(), f64::INFINITY);
        assert_eq!(f64::NEG_INFINITY.up(), f64::MIN);
        assert_eq!(f64::INFINITY.up(), f64::INFINITY);
        assert_eq!(f64::NEG_INFINITY.down(), f64::NEG_INFINITY);
        assert!(f64::NAN.up().is_nan() && f64::NAN.down().is_nan());
        for x in [1e-300, 3.7, -2.5e10, f64::MIN_POSITIVE] {
            assert!(x.up() > x && x.down() < x);
            assert_eq!(x.up().down(), x);
        }
    }

    #[test]
    fn a_range_and_a_least_in_four_runs_are_the_one_chain_fold() {
        let fold = |xs: &[f64]| {
            xs.iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &x| {
                    (l.min(x), h.max(x))
                })
        };
        let mut state = 0x2545_f491_4f6c_dd1d_u64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        for n in 0..40 {
            for _ in 0..200 {
                let xs: Vec<f64> = (0..n)
                    .map(|_| match next() % 16 {
                        0 => f64::NAN,
                        1 => f64::INFINITY,
                        2 => f64::NEG_INFINITY,
                        _ => (next() % 2001) as f64 / 100.0 - 10.0,
                    })
                    .collect();
                let (a, b) = (range(&xs), fold(&xs));
                let c = least(xs.len(), |j| xs[j]);
                assert!(
                    c == b.0 || (c.is_nan() && b.0.is_nan()),
                    "{xs:?}: {c} vs {}",
                    b.0
                );
                // (equal as numbers, NaN when every value is; the sign of a zero may differ)
                let same = |x: f64, y: f64| x == y || (x.is_nan() && y.is_nan());
                assert!(same(a.0, b.0) && same(a.1, b.1), "{xs:?}: {a:?} vs {b:?}");
            }
        }
        assert_eq!(range(&[]), (f64::INFINITY, f64::NEG_INFINITY));
        // (NaNs alone: nothing to take, as the fold)
        assert_eq!(range(&[f64::NAN; 7]), fold(&[f64::NAN; 7]));
    }
}
