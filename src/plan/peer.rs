//! One vehicle of a distributed FBDL plan: the agent's side of Algorithm 1 when every vehicle
//! is its own process, and what the processes say to each other.
//!
//! **Same algorithm, other exchange.** [`run`] drives the same Algorithm 1 as
//! [`super::fbdl::plan`] (its driver, [`super::fbdl::drive`], is shared) over a [`Peer`]
//! that holds one [`Agent`] instead of all of them. The plan the agents put together
//! ([`assemble`]) is bit-identical to the in-process plan for the same problem, settings and
//! schedule: every number is computed by the same code from the same operands.
//!
//! **What an agent knows.** The coupling of the mission ([`Coupling`]): its top-level
//! conjunction's terms and the agents each reads. Agent `d` knows its own waypoints and those
//! of its *neighbours* (the agents it shares a term with); its evaluator is
//! [`Evaluator::restrict`]ed to them. It computes every term that reads only agents it knows,
//! in particular every term that reads `d`, so its own gradient is the in-process gradient.
//! The other terms' values it is told.
//!
//! **One step** (an iteration, or the start of a run, where every agent "moves"):
//! 1. every agent that moves publishes its new waypoints ([`Kind::Waypoints`]); only its
//!    neighbours subscribe to them;
//! 2. a term that reads a moved agent changed; its *owner this step* is the lowest-index
//!    moved agent it reads (which knows every agent the term reads). Each owner evaluates its
//!    terms and publishes their exact and smooth values at sample 0 ([`Kind::Terms`]); every
//!    agent subscribes;
//! 3. every agent now has every term's value: it computes the exact and smooth robustness by
//!    the same soft-min as the in-process evaluator, so the stopping rule, the best iterate
//!    and the history are the same in every process;
//! 4. the coordinator (agent 0) says whether to stop now ([`Kind::Halt`]): the time budget
//!    and an interrupt are the only decisions that depend on a clock, so one process takes
//!    them for all.
//!
//! A mission whose top level is not a conjunction is one term that reads every agent it
//! mentions: everyone hears everyone it is coupled with ([`Coupling::conjunction`]).
//!
//! **Faults.** A message that does not decode, comes from another mission, or comes from an
//! agent the receiver is not coupled with is dropped and counted ([`Traffic`]). A peer that
//! says nothing for the peer timeout, or that the transport reports gone, ends the run with
//! [`StopReason::PeerLost`]: the agent keeps the best iterate it knew.
//!
//! The transport is a [`Link`]: Zenoh in `stlc agent`, in-memory channels in tests
//! ([`loopback`]). The library does no I/O; a link's owner does.

use super::agent::Agent;
use super::fbdl::{self, Driven, Fleet, Lost};
use super::outcome::{HistoryEntry, Plan, Progress, Projections, QpFailures, StopReason};
use super::record::Record;
use super::{PlanError, Problem, Schedule, Settings};
use crate::ir::{Coupling, Evaluator, Signals, SlotId};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashMap};
use std::ops::ControlFlow;
use std::rc::Rc;
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// What a message carries.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Kind {
    /// A moved agent's waypoints, `(N+1) × 3` column-major.
    Waypoints,
    /// Term values: the terms' positions and their exact and smooth values at sample 0.
    Terms,
    /// The coordinator's decision to go on (0), or to stop (1 interrupted, 2 time budget).
    Halt,
}

impl Kind {
    /// Every kind.
    pub const ALL: [Kind; 3] = [Kind::Waypoints, Kind::Terms, Kind::Halt];

    /// Its name in key expressions and reports.
    pub fn name(self) -> &'static str {
        match self {
            Kind::Waypoints => "waypoints",
            Kind::Terms => "terms",
            Kind::Halt => "halt",
        }
    }

    fn code(self) -> u8 {
        match self {
            Kind::Waypoints => 1,
            Kind::Terms => 2,
            Kind::Halt => 3,
        }
    }

    fn of(code: u8) -> Option<Kind> {
        Kind::ALL.into_iter().find(|k| k.code() == code)
    }
}

/// One message between agents.
#[derive(Clone, Debug, PartialEq)]
pub struct Message {
    /// What it carries.
    pub kind: Kind,
    /// The mission it belongs to ([`mission_id`]).
    pub mission: u64,
    /// The sender's agent index.
    pub from: u32,
    /// The step it belongs to (counted per kind, from 1).
    pub seq: u64,
    /// Integers (term positions; the halt code).
    pub ints: Vec<u32>,
    /// Numbers (waypoints; term values).
    pub values: Vec<f64>,
}

const MAGIC: &[u8; 4] = b"STLC";
const VERSION: u8 = 1;
const HEADER: usize = 4 + 1 + 1 + 2 + 8 + 4 + 8 + 4 + 4;

impl Message {
    /// Its encoding: `STLC`, version, kind, 2 reserved bytes, mission, sender, step, the
    /// counts of integers and numbers, then the integers (u32) and numbers (f64), all
    /// little-endian.
    pub fn encode(&self) -> Vec<u8> {
        let mut b = Vec::with_capacity(HEADER + 4 * self.ints.len() + 8 * self.values.len());
        b.extend_from_slice(MAGIC);
        b.push(VERSION);
        b.push(self.kind.code());
        b.extend_from_slice(&[0, 0]);
        b.extend_from_slice(&self.mission.to_le_bytes());
        b.extend_from_slice(&self.from.to_le_bytes());
        b.extend_from_slice(&self.seq.to_le_bytes());
        b.extend_from_slice(&(self.ints.len() as u32).to_le_bytes());
        b.extend_from_slice(&(self.values.len() as u32).to_le_bytes());
        for i in &self.ints {
            b.extend_from_slice(&i.to_le_bytes());
        }
        for v in &self.values {
            b.extend_from_slice(&v.to_le_bytes());
        }
        b
    }

    /// Decodes `b`, or says why it is not a message.
    pub fn decode(b: &[u8]) -> Result<Message, String> {
        if b.len() < HEADER {
            return Err(format!("{} bytes, shorter than a header", b.len()));
        }
        if &b[..4] != MAGIC {
            return Err("not an stlc message".into());
        }
        if b[4] != VERSION {
            return Err(format!("message version {}, expected {VERSION}", b[4]));
        }
        let kind = Kind::of(b[5]).ok_or_else(|| format!("unknown kind {}", b[5]))?;
        let u32_at = |o: usize| u32::from_le_bytes(b[o..o + 4].try_into().expect("4 bytes"));
        let u64_at = |o: usize| u64::from_le_bytes(b[o..o + 8].try_into().expect("8 bytes"));
        let (mission, from, seq) = (u64_at(8), u32_at(16), u64_at(20));
        let (ni, nv) = (u32_at(28) as usize, u32_at(32) as usize);
        let want = (HEADER as u64) + 4 * ni as u64 + 8 * nv as u64;
        if b.len() as u64 != want {
            return Err(format!("{} bytes, the header says {want}", b.len()));
        }
        let ints = (0..ni).map(|i| u32_at(HEADER + 4 * i)).collect();
        let o = HEADER + 4 * ni;
        let values = (0..nv)
            .map(|i| f64::from_le_bytes(b[o + 8 * i..o + 8 * i + 8].try_into().expect("8")))
            .collect();
        Ok(Message {
            kind,
            mission,
            from,
            seq,
            ints,
            values,
        })
    }
}

/// Whether agent `me` subscribes to the messages of `kind` sent by `from`: waypoints of its
/// neighbours, everyone's term values, the coordinator's halt.
pub fn subscribes(c: &Coupling, me: usize, kind: Kind, from: usize) -> bool {
    wants(kind, me, from, c.neighbours[me].iter().any(|b| b.0 == from))
}

/// [`subscribes`], given whether `from` is a neighbour of `me`.
fn wants(kind: Kind, me: usize, from: usize, neighbour: bool) -> bool {
    from != me
        && match kind {
            Kind::Waypoints => neighbour,
            Kind::Terms => true,
            Kind::Halt => from == 0,
        }
}

/// How an agent's messages travel. [`Link::send`] publishes to whoever subscribes (see
/// [`subscribes`]); [`Link::recv`] returns the next message that arrived.
pub trait Link {
    /// Publishes an encoded message of `kind`.
    fn send(&mut self, kind: Kind, bytes: Vec<u8>) -> Result<(), Lost>;
    /// The next message received, `Ok(None)` when none came within a short wait (a tenth of
    /// a second or so: the agent keeps track of the peer timeout), or the lost peer.
    fn recv(&mut self) -> Result<Option<Vec<u8>>, Lost>;
}

/// Messages and bytes of one kind.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Count {
    /// Messages.
    pub messages: u64,
    /// Bytes (encoded).
    pub bytes: u64,
}

impl Count {
    fn add(&mut self, bytes: usize) {
        self.messages += 1;
        self.bytes += bytes as u64;
    }
}

/// What an agent sent and received, and what it dropped.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Traffic {
    /// Sent, by kind name.
    pub sent: BTreeMap<String, Count>,
    /// Received and used, by kind name.
    pub received: BTreeMap<String, Count>,
    /// Waypoints received per sender (agent index): who this agent heard.
    pub heard: BTreeMap<u32, u64>,
    /// Dropped: not a message.
    pub malformed: u64,
    /// Dropped: another mission's.
    pub other_mission: u64,
    /// Dropped: from an agent this one is not coupled with (or not expected to send it).
    pub uncoupled: u64,
}

/// How an agent talks to its peers.
#[derive(Clone, Debug, PartialEq)]
pub struct PeerOptions {
    /// The mission's id ([`mission_id`]): messages of others are dropped.
    pub mission: u64,
    /// How long to wait for a message before the peer that owes it counts as lost.
    pub peer_timeout: Duration,
}

/// A hash (FNV-1a, 64 bits) of what makes two processes' plans the same: the tape (its
/// printed form `tape_text`, as `stlc dump-ir` shows it), the starts, the settings and the
/// schedule. Two missions on one network never share an id unless they are the same plan.
pub fn mission_id(tape_text: &str, p: &Problem, s: &Settings, sched: &Schedule) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |b: &[u8]| {
        for &x in b {
            h ^= u64::from(x);
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
    };
    eat(tape_text.as_bytes());
    for st in &p.starts {
        for v in st.iter() {
            eat(&v.to_bits().to_le_bytes());
        }
    }
    eat(format!("{s:?}").as_bytes());
    eat(format!("{sched:?}").as_bytes());
    eat(p.names.join("\u{0}").as_bytes());
    h
}

/// What one agent of a distributed plan ends with: its own part of the best iterate and the
/// record every agent shares. [`assemble`] puts the agents' reports together into the plan.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// The mission's id.
    pub mission: u64,
    /// The agent's index and name.
    pub agent: usize,
    /// See `agent`.
    pub name: String,
    /// Why the run stopped (a [`StopReason`] name).
    pub stop: String,
    /// The lost peer, when the run lost one.
    pub lost: Option<String>,
    /// The best exact robustness of the run (every agent knows it).
    #[serde(
        serialize_with = "crate::traj::plan_file::extended::write",
        deserialize_with = "crate::traj::plan_file::extended::f64"
    )]
    pub robustness: f64,
    /// Iterations, the best one, and the first satisfying one (with its time).
    pub iterations: usize,
    /// See `iterations`.
    pub best_iter: usize,
    /// See `iterations`.
    pub sat_iter: Option<usize>,
    /// See `iterations`, s.
    pub t_sat: Option<f64>,
    /// Wall-clock time of the run, s.
    pub t_term: f64,
    /// Every iterate.
    pub history: Vec<Row>,
    /// This agent's waypoints in the best iterate, `[j] = [x, y, z]`.
    pub waypoints: Vec<[f64; 3]>,
    /// Its own trajectory in the best iterate, as plan.json's `agents` entry: start,
    /// waypoints, and p, v, a sampled every `dt`.
    pub track: crate::traj::plan_file::Track,
    /// Its neighbours' waypoints in the best iterate, as it knew them (what a plan that lost
    /// one of them falls back on).
    pub known: Vec<(usize, Vec<[f64; 3]>)>,
    /// Failed projections, by status.
    pub qp_failures: BTreeMap<String, usize>,
    /// Projections: inside, active set, clarabel, and fallbacks by failure.
    pub projections: (usize, usize, usize, BTreeMap<String, usize>),
    /// Time in the subproblems and in the tape, s.
    pub qp_s: f64,
    /// See `qp_s`.
    pub tape_s: f64,
    /// Its messages.
    pub traffic: Traffic,
    /// The agents it is coupled with.
    pub neighbours: Vec<usize>,
}

/// One iterate of a [`Report`]'s history.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Row {
    /// Iteration (0: the initial point).
    pub iter: usize,
    /// Exact robustness.
    #[serde(
        serialize_with = "crate::traj::plan_file::extended::write",
        deserialize_with = "crate::traj::plan_file::extended::f64"
    )]
    pub robustness: f64,
    /// Smooth robustness.
    #[serde(
        serialize_with = "crate::traj::plan_file::extended::write",
        deserialize_with = "crate::traj::plan_file::extended::f64"
    )]
    pub smooth_robustness: f64,
    /// Time since the start, s.
    pub time_s: f64,
}

impl Report {
    /// Whether the run ended normally (not interrupted, no peer lost).
    pub fn complete(&self) -> bool {
        self.lost.is_none() && self.stop != StopReason::Interrupted.name()
    }
}

/// Runs agent `me` of `p` over `link` until Algorithm 1 stops; its report.
pub fn run(
    p: &Problem,
    s: &Settings,
    sched: &Schedule,
    me: usize,
    link: &mut dyn Link,
    opts: &PeerOptions,
    progress: &mut dyn FnMut(&Progress) -> ControlFlow<()>,
) -> Result<Report, PlanError> {
    fbdl::validate(p, s, sched)?;
    if me >= p.agents() {
        return Err(PlanError::Setting(format!(
            "agent {me} of a fleet of {}",
            p.agents()
        )));
    }
    let coupling = p.tape.coupling();
    let mut peer = Peer::new(p, s, me, &coupling, link, opts)?;
    let Driven { rec, stop, lost } = fbdl::drive(p, s, sched, &mut peer, progress);
    let (failures, projections) = peer.take_counts();
    let (qp_s, tape_s) = peer.times();
    let (mut record, best) = rec.into_record();
    record.failures.merge(&failures);
    record.projections.merge(&projections);
    let per = 3 * p.n1();
    let neighbours: Vec<usize> = coupling.neighbours[me].iter().map(|a| a.0).collect();
    // (A run that lost a peer before its first iterate knew the hover point only.)
    let best = if best.len() == per * p.agents() {
        best
    } else {
        p.hover()
    };
    let n1 = p.n1();
    let rows = |a: usize| -> Vec<[f64; 3]> {
        let y = &best[a * per..(a + 1) * per];
        (0..n1).map(|j| [y[j], y[n1 + j], y[2 * n1 + j]]).collect()
    };
    Ok(Report {
        mission: opts.mission,
        agent: me,
        name: p.names[me].clone(),
        stop: stop.name().to_string(),
        lost: lost.map(|l| l.0),
        robustness: record.best_r,
        iterations: record.iterations,
        best_iter: record.best_iter,
        sat_iter: record.sat_iter,
        t_sat: record.t_sat,
        t_term: record.t_term,
        history: record
            .history
            .iter()
            .map(|h| Row {
                iter: h.iter,
                robustness: h.robustness,
                smooth_robustness: h.smooth_robustness,
                time_s: h.time_s,
            })
            .collect(),
        waypoints: rows(me),
        track: track(p, me, &best[me * per..(me + 1) * per]),
        known: neighbours.iter().map(|&b| (b, rows(b))).collect(),
        qp_failures: record.failures.0,
        projections: (
            record.projections.inside,
            record.projections.active_set,
            record.projections.clarabel,
            record.projections.fallbacks,
        ),
        qp_s,
        tape_s,
        traffic: peer.traffic,
        neighbours,
    })
}

/// Agent `a`'s trajectory for waypoints `y` (laid out as one agent of [`Problem::hover`]).
fn track(p: &Problem, a: usize, y: &[f64]) -> crate::traj::plan_file::Track {
    use crate::sema::{AgentId, Axis, Signal};
    let mut sig = Signals::zeros(p.agents(), p.map.samples);
    p.fill_signals(a, y, &mut sig);
    let points = |signal: Signal| -> Vec<[f64; 3]> {
        let c = [Axis::X, Axis::Y, Axis::Z].map(|ax| sig.component(AgentId(a), signal, ax));
        (0..p.map.samples)
            .map(|k| [c[0][k], c[1][k], c[2][k]])
            .collect()
    };
    let n1 = p.n1();
    let st = p.starts[a];
    crate::traj::plan_file::Track {
        a: points(Signal::Acc),
        name: p.names[a].clone(),
        p: points(Signal::Pos),
        start: Some([st[0], st[1], st[2]]),
        v: points(Signal::Vel),
        waypoints: (0..n1).map(|j| [y[j], y[n1 + j], y[2 * n1 + j]]).collect(),
    }
}

/// The plan of a distributed run: every agent's report (in any order) put together, the best
/// iterate evaluated once more with `k`. The record (history, iterations, stop) is the
/// coordinator's (the lowest-index agent that reported); every agent's must agree with it,
/// bit for bit, or the run was not one plan. When a run lost an agent, the agents that did not
/// report take the waypoints a neighbour knew for them, else their hover point: the second
/// value lists those.
pub fn assemble(p: &Problem, k: f64, reports: &[Report]) -> Result<(Plan, Vec<usize>), PlanError> {
    let agents = p.agents();
    let mut by: Vec<Option<&Report>> = vec![None; agents];
    for r in reports {
        if r.agent >= agents || by[r.agent].is_some() {
            return Err(PlanError::Setting(format!(
                "a report for agent {} of a fleet of {agents}, or two",
                r.agent
            )));
        }
        if r.waypoints.len() != p.n1()
            || r.known
                .iter()
                .any(|(b, w)| *b >= agents || w.len() != p.n1())
        {
            return Err(PlanError::Setting(format!(
                "agent {} reports {} waypoints, expected {}",
                r.name,
                r.waypoints.len(),
                p.n1()
            )));
        }
        by[r.agent] = Some(r);
    }
    let lost = reports.iter().any(|r| r.lost.is_some());
    let missing: Vec<usize> = (0..agents).filter(|&a| by[a].is_none()).collect();
    if !missing.is_empty() && !lost {
        let names: Vec<&str> = missing.iter().map(|&a| p.names[a].as_str()).collect();
        return Err(PlanError::Setting(format!(
            "no report from {}",
            names.join(", ")
        )));
    }
    let Some(lead) = by.iter().flatten().next().copied() else {
        return Err(PlanError::Setting("no agent reported".into()));
    };
    for r in by.iter().flatten() {
        let same = r.mission == lead.mission
            && r.history.len() == lead.history.len()
            && r.history.iter().zip(&lead.history).all(|(a, b)| {
                a.robustness.to_bits() == b.robustness.to_bits()
                    && a.smooth_robustness.to_bits() == b.smooth_robustness.to_bits()
            });
        // Agents that lost a peer may have stopped a step apart.
        if !same && !lost {
            return Err(PlanError::Setting(format!(
                "agent {} disagrees with agent {} on the run's history",
                r.name, lead.name
            )));
        }
    }
    let n1 = p.n1();
    let mut best = p.hover();
    let put = |best: &mut [f64], a: usize, w: &[[f64; 3]]| {
        for (j, w) in w.iter().enumerate() {
            for l in 0..3 {
                best[a * 3 * n1 + l * n1 + j] = w[l];
            }
        }
    };
    let mut guessed = Vec::new();
    for &a in &missing {
        let told = by
            .iter()
            .flatten()
            .find_map(|r| r.known.iter().find(|(b, _)| *b == a));
        if let Some((_, w)) = told {
            put(&mut best, a, w);
        }
        guessed.push(a);
    }
    let (mut failures, mut projections) = (QpFailures::default(), Projections::default());
    for r in by.iter().flatten() {
        put(&mut best, r.agent, &r.waypoints);
        failures.merge(&QpFailures(r.qp_failures.clone()));
        projections.merge(&Projections {
            inside: r.projections.0,
            active_set: r.projections.1,
            clarabel: r.projections.2,
            fallbacks: r.projections.3.clone(),
        });
    }
    let stop = if lost {
        StopReason::PeerLost.name()
    } else {
        lead.stop.as_str()
    };
    let stop = StopReason::from_name(stop)
        .ok_or_else(|| PlanError::Setting(format!("unknown stop reason {stop}")))?;
    let record = Record {
        history: lead
            .history
            .iter()
            .map(|h| HistoryEntry {
                iter: h.iter,
                robustness: h.robustness,
                smooth_robustness: h.smooth_robustness,
                time_s: h.time_s,
            })
            .collect(),
        best_r: lead.robustness,
        best_iter: lead.best_iter,
        t_sat: lead.t_sat,
        sat_iter: lead.sat_iter,
        iterations: lead.iterations,
        t_term: lead.t_term,
        qp_s: lead.qp_s,
        tape_s: lead.tape_s,
        failures,
        projections,
    };
    let mut ev = Evaluator::new(p.tape);
    Ok((
        record.into_plan(p, &best, &mut ev, k, "fbdl", stop),
        guessed,
    ))
}

/// For one moved group: the terms an agent owns this step, and the other owners.
struct Owners {
    mine: Vec<usize>,
    others: Vec<usize>,
}

/// One agent of a distributed plan as a [`Fleet`] of one.
struct Peer<'a, 'p, 't> {
    p: &'p Problem<'t>,
    me: usize,
    agent: Agent,
    ev: Evaluator<'t>,
    sig: Signals,
    /// The neighbours' waypoints as last received, laid out as [`Problem::hover`].
    theirs: Vec<f64>,
    grad: Signals,
    g: Vec<f64>,
    want: Vec<bool>,
    abest: Vec<f64>,
    /// Per term: its slot and the agents it reads.
    terms: Vec<(SlotId, Vec<usize>)>,
    neighbours: Vec<usize>,
    is_neighbour: Vec<bool>,
    link: &'a mut dyn Link,
    opts: PeerOptions,
    /// Steps so far, per kind of step counter: terms and waypoints share one, halts another.
    seq: u64,
    halt_seq: u64,
    /// Messages that came before they were wanted.
    inbox: HashMap<(Kind, u32, u64), Message>,
    /// Per moved group (its first agent and size): the terms this agent owns, and the other
    /// owners.
    owners: HashMap<(usize, usize), Rc<Owners>>,
    traffic: Traffic,
    qp_s: f64,
    tape_s: f64,
}

impl<'a, 'p, 't> Peer<'a, 'p, 't> {
    fn new(
        p: &'p Problem<'t>,
        s: &Settings,
        me: usize,
        c: &Coupling,
        link: &'a mut dyn Link,
        opts: &PeerOptions,
    ) -> Result<Self, PlanError> {
        let agents = p.agents();
        let agent = Agent::new(p, me, s.projector)?;
        let neighbours: Vec<usize> = c.neighbours[me].iter().map(|a| a.0).collect();
        let mut known = vec![false; agents];
        known[me] = true;
        for &b in &neighbours {
            known[b] = true;
        }
        let mut ev = Evaluator::incremental(p.tape);
        ev.restrict(&known);
        let hover = p.hover();
        let mut want = vec![false; agents];
        want[me] = true;
        Ok(Peer {
            p,
            me,
            abest: agent.waypoints().to_vec(),
            agent,
            ev,
            sig: p.signals(&hover),
            theirs: hover.clone(),
            grad: Signals::zeros(agents, p.map.samples),
            g: vec![0.0; 3 * p.n1()],
            want,
            terms: c
                .terms
                .iter()
                .map(|(s, r)| (*s, r.iter().map(|a| a.0).collect()))
                .collect(),
            is_neighbour: known,
            neighbours,
            link,
            opts: opts.clone(),
            seq: 0,
            halt_seq: 0,
            inbox: HashMap::new(),
            owners: HashMap::new(),
            traffic: Traffic::default(),
            qp_s: 0.0,
            tape_s: 0.0,
        })
    }

    fn send(&mut self, kind: Kind, seq: u64, ints: Vec<u32>, values: Vec<f64>) -> Result<(), Lost> {
        let bytes = Message {
            kind,
            mission: self.opts.mission,
            from: self.me as u32,
            seq,
            ints,
            values,
        }
        .encode();
        self.traffic
            .sent
            .entry(kind.name().to_string())
            .or_default()
            .add(bytes.len());
        self.link.send(kind, bytes)
    }

    /// Waits for the message of `kind` from `from` at step `seq`.
    fn wait(&mut self, kind: Kind, from: usize, seq: u64) -> Result<Message, Lost> {
        let key = (kind, from as u32, seq);
        let t0 = Instant::now();
        loop {
            if let Some(m) = self.inbox.remove(&key) {
                return Ok(m);
            }
            if t0.elapsed() >= self.opts.peer_timeout {
                return Err(Lost(format!(
                    "{} sent no {} for {:.1} s (the peer timeout)",
                    self.p.names[from],
                    kind.name(),
                    self.opts.peer_timeout.as_secs_f64()
                )));
            }
            let Some(bytes) = self.link.recv()? else {
                continue;
            };
            let m = match Message::decode(&bytes) {
                Ok(m) => m,
                Err(_) => {
                    self.traffic.malformed += 1;
                    continue;
                }
            };
            if m.mission != self.opts.mission {
                self.traffic.other_mission += 1;
                continue;
            }
            let sender = m.from as usize;
            let fits = match m.kind {
                Kind::Waypoints => m.values.len() == 3 * self.p.n1() && m.ints.is_empty(),
                Kind::Terms => {
                    m.values.len() == 2 * m.ints.len()
                        && m.ints.iter().all(|&j| (j as usize) < self.terms.len())
                }
                Kind::Halt => m.ints.len() == 1 && m.values.is_empty() && m.ints[0] <= 2,
            };
            if sender >= self.p.agents() || !fits {
                self.traffic.malformed += 1;
                continue;
            }
            if !self.subscribed(m.kind, sender) {
                self.traffic.uncoupled += 1;
                continue;
            }
            self.traffic
                .received
                .entry(m.kind.name().to_string())
                .or_default()
                .add(bytes.len());
            if m.kind == Kind::Waypoints {
                *self.traffic.heard.entry(m.from).or_default() += 1;
            }
            self.inbox.insert((m.kind, m.from, m.seq), m);
        }
    }

    fn subscribed(&self, kind: Kind, from: usize) -> bool {
        wants(kind, self.me, from, self.is_neighbour[from])
    }

    /// The terms this agent owns when `moved` moves, and the other owners.
    fn owners(&mut self, moved: &[usize]) -> Rc<Owners> {
        let key = (moved.first().copied().unwrap_or(0), moved.len());
        if let Some(o) = self.owners.get(&key) {
            return Rc::clone(o);
        }
        let agents = self.p.agents();
        let mut is_moved = vec![false; agents];
        for &a in moved {
            is_moved[a] = true;
        }
        let (mut mine, mut others) = (Vec::new(), vec![false; agents]);
        for (j, (_, readers)) in self.terms.iter().enumerate() {
            if let Some(&owner) = readers.iter().find(|&&a| is_moved[a]) {
                if owner == self.me {
                    mine.push(j);
                } else {
                    others[owner] = true;
                }
            }
        }
        let others: Vec<usize> = (0..agents).filter(|&a| others[a]).collect();
        let o = Rc::new(Owners { mine, others });
        self.owners.insert(key, Rc::clone(&o));
        o
    }

    /// One step: the agents `moved` (sorted) have new waypoints; afterwards this agent knows
    /// its neighbours' and every term's value (for smoothing constant `k`).
    fn exchange(&mut self, moved: &[usize], k: f64) -> Result<(), Lost> {
        self.seq += 1;
        let seq = self.seq;
        let moving = moved.binary_search(&self.me).is_ok();
        if moving {
            if !self.neighbours.is_empty() {
                let y = self.agent.waypoints().to_vec();
                self.send(Kind::Waypoints, seq, Vec::new(), y)?;
            }
            self.p
                .fill_signals(self.me, self.agent.waypoints(), &mut self.sig);
        }
        for i in 0..self.neighbours.len() {
            let b = self.neighbours[i];
            if moved.binary_search(&b).is_ok() {
                let m = self.wait(Kind::Waypoints, b, seq)?;
                self.p.fill_signals(b, &m.values, &mut self.sig);
                let per = m.values.len();
                self.theirs[b * per..(b + 1) * per].copy_from_slice(&m.values);
            }
        }
        let owners = self.owners(moved);
        let (mine, others) = (&owners.mine, &owners.others);
        let tt = Instant::now();
        if !mine.is_empty() {
            // (exact, smooth) per term
            let mut values = vec![0.0; 2 * mine.len()];
            self.ev.exact(&self.sig);
            for (v, &j) in values.iter_mut().step_by(2).zip(mine) {
                *v = self.ev.value(self.terms[j].0, 0);
            }
            self.ev.smooth(&self.sig, k);
            for (v, &j) in values.iter_mut().skip(1).step_by(2).zip(mine) {
                *v = self.ev.value(self.terms[j].0, 0);
            }
            let ints = mine.iter().map(|&j| j as u32).collect();
            self.tape_s += tt.elapsed().as_secs_f64();
            self.send(Kind::Terms, seq, ints, values)?;
        }
        for &o in others {
            let m = self.wait(Kind::Terms, o, seq)?;
            for (i, &j) in m.ints.iter().enumerate() {
                let j = j as usize;
                if !self.ev.computes(self.terms[j].0) {
                    self.ev.set_term(j, m.values[2 * i], m.values[2 * i + 1]);
                }
            }
        }
        Ok(())
    }

    /// The exact and smooth robustness once every term is known, and this agent's gradient
    /// when `want` says so.
    fn evaluate(&mut self, k: f64, want: bool) -> (f64, f64) {
        let tt = Instant::now();
        let exact = self.ev.exact(&self.sig);
        let smooth = if want {
            self.ev
                .gradient_for(&self.sig, k, &mut self.grad, &self.want)
        } else {
            self.ev.smooth(&self.sig, k)
        };
        self.tape_s += tt.elapsed().as_secs_f64();
        (exact, smooth)
    }

    fn everyone(&self) -> Vec<usize> {
        (0..self.p.agents()).collect()
    }
}

impl Fleet for Peer<'_, '_, '_> {
    fn initial(&mut self, k: f64) -> Result<(f64, f64), Lost> {
        let all = self.everyone();
        self.exchange(&all, k)?;
        Ok(self.evaluate(k, true))
    }

    fn restart(&mut self, targets: &[[f64; 3]], k: f64) -> Result<f64, Lost> {
        let tq = Instant::now();
        self.agent.fly_towards(targets[self.me]);
        self.qp_s += tq.elapsed().as_secs_f64();
        let all = self.everyone();
        self.exchange(&all, k)?;
        Ok(self.evaluate(k, true).0)
    }

    fn back_to_run_best(&mut self, k: f64) -> Result<f64, Lost> {
        self.agent.set_waypoints(&self.abest);
        let all = self.everyone();
        self.exchange(&all, k)?;
        Ok(self.evaluate(k, true).0)
    }

    fn keep_run_best(&mut self) {
        self.abest.copy_from_slice(self.agent.waypoints());
    }

    fn iterate(
        &mut self,
        group: &[usize],
        next: &[usize],
        alpha: f64,
        gamma: f64,
        k: f64,
    ) -> Result<(f64, f64), Lost> {
        if group.contains(&self.me) {
            let tq = Instant::now();
            self.p.pull_gradient(self.me, &self.grad, &mut self.g);
            self.agent.step(&self.g, alpha, gamma);
            self.qp_s += tq.elapsed().as_secs_f64();
        }
        self.exchange(group, k)?;
        Ok(self.evaluate(k, next.contains(&self.me)))
    }

    fn write(&self, best: &mut [f64]) {
        let per = 3 * self.p.n1();
        best[self.me * per..(self.me + 1) * per].copy_from_slice(self.agent.waypoints());
        for &b in &self.neighbours {
            best[b * per..(b + 1) * per].copy_from_slice(&self.theirs[b * per..(b + 1) * per]);
        }
    }

    fn agree(&mut self, local: Option<StopReason>) -> Result<Option<StopReason>, Lost> {
        self.halt_seq += 1;
        if self.p.agents() == 1 {
            return Ok(local);
        }
        if self.me == 0 {
            let code = match local {
                None => 0,
                Some(StopReason::TimeBudget) => 2,
                Some(_) => 1,
            };
            self.send(Kind::Halt, self.halt_seq, vec![code], Vec::new())?;
            return Ok(local);
        }
        let m = self.wait(Kind::Halt, 0, self.halt_seq)?;
        Ok(match m.ints[0] {
            0 => None,
            2 => Some(StopReason::TimeBudget),
            _ => Some(StopReason::Interrupted),
        })
    }

    fn times(&self) -> (f64, f64) {
        (self.qp_s, self.tape_s)
    }

    fn take_counts(&mut self) -> (QpFailures, Projections) {
        (self.agent.take_failures(), self.agent.take_projections())
    }
}

/// In-memory links for `agents` agents coupled by `c`, one per agent (for tests, and to run a
/// distributed plan's agents as threads): a message goes to every agent that
/// [`subscribes`] to it. Dropping a link makes its peers' `recv` report it lost.
pub fn loopback(c: &Coupling, agents: usize) -> Vec<Loopback> {
    let (txs, rxs): (Vec<_>, Vec<_>) = (0..agents).map(|_| mpsc::channel()).unzip();
    rxs.into_iter()
        .enumerate()
        .map(|(me, rx)| Loopback {
            me,
            coupling: c.clone(),
            peers: txs.clone(),
            rx,
        })
        .collect()
}

/// One agent's in-memory link ([`loopback`]).
pub struct Loopback {
    me: usize,
    coupling: Coupling,
    peers: Vec<mpsc::Sender<Vec<u8>>>,
    rx: mpsc::Receiver<Vec<u8>>,
}

impl Loopback {
    /// Delivers raw bytes to agent `to`, as if they came over the network (for tests of
    /// what a receiver drops).
    pub fn inject(&self, to: usize, bytes: Vec<u8>) {
        let _ = self.peers[to].send(bytes);
    }
}

impl Link for Loopback {
    fn send(&mut self, kind: Kind, bytes: Vec<u8>) -> Result<(), Lost> {
        for (b, tx) in self.peers.iter().enumerate() {
            if subscribes(&self.coupling, b, kind, self.me) {
                // A peer that already ended is no reason to fail.
                let _ = tx.send(bytes.clone());
            }
        }
        Ok(())
    }

    fn recv(&mut self) -> Result<Option<Vec<u8>>, Lost> {
        match self.rx.recv_timeout(Duration::from_millis(100)) {
            Ok(b) => Ok(Some(b)),
            Err(mpsc::RecvTimeoutError::Timeout) => Ok(None),
            Err(mpsc::RecvTimeoutError::Disconnected) => Err(Lost("every peer is gone".into())),
        }
    }
}
