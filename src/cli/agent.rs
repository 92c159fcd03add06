//! `stlc agent SPEC --id NAME`: one vehicle of a distributed FBDL plan, talking to its peers
//! over Eclipse Zenoh (peer mode, TCP, no router). The algorithm is `stlc::plan::peer`'s; this
//! module is its transport and its I/O.
//!
//! Key expressions, all under `stlc/<mission id, 16 hex digits>/`:
//! `waypoints/<i>`, `terms/<i>`, `halt/0` (the messages of `plan::peer`), and the liveliness
//! tokens `alive/<i>` (declared once the agent's subscribers are, removed when its process
//! ends or its link breaks) and `done/<i>` (declared when its run ended).

use super::plan::{SolveArgs, setup};
use super::values::plan_error;
use super::{Color, Exit};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, mpsc};
use std::time::{Duration, Instant};
use stlc::plan::fbdl::Lost;
use stlc::plan::peer::{self, Kind, Link, PeerOptions, Report};
use stlc::plan::{self, Method, Problem};
use zenoh::Wait;

/// Arguments of `stlc agent`.
#[derive(clap::Args)]
#[command(allow_negative_numbers = true)]
#[command(after_long_help = "\
Every agent of a mission is started with the same file and the same planner flags (as \
`stlc plan` takes them): it computes the same starts and schedule, owns only its own \
waypoints, and exchanges with its peers only what the mission couples. `stlc plan \
--distributed` starts them for you on one machine; on several, give each agent --listen and \
--connect endpoints (tcp/HOST:PORT) so that they can reach each other. An agent writes its \
part of FBDL's plan: the finishing phase (--finish) and the polish (--polish) work on the \
gathered plan, so only `stlc plan --distributed` runs them (its launcher gathers the parts); \
`stlc agent` ignores them.

Exit status: 0 when the plan satisfies the mission, 3 when it does not, 4 when a peer was lost \
or never showed up (the agent still writes the best plan it knew, marked incomplete), 130 when \
the coordinator was interrupted, 1 when the mission file is rejected, 2 for usage and I/O \
errors.")]
pub struct Args {
    #[command(flatten)]
    solve: SolveArgs,
    /// The vehicle this process flies: an agent's name (`stlc check` lists them).
    #[arg(
        long,
        value_name = "NAME",
        required_unless_present = "ids",
        conflicts_with = "ids"
    )]
    id: Option<String>,
    /// Several vehicles in this process (comma-separated names), one thread and one Zenoh
    /// session each.
    #[arg(long, value_name = "NAMES", value_delimiter = ',')]
    ids: Vec<String>,
    /// Zenoh endpoint to listen on, e.g. `tcp/127.0.0.1:7447` (with --ids: once per id, in
    /// order, or not at all).
    #[arg(long, value_name = "ENDPOINT")]
    listen: Vec<String>,
    /// Zenoh endpoint of a peer to connect to; may be repeated.
    #[arg(long, value_name = "ENDPOINT")]
    connect: Vec<String>,
    /// How long to wait for a peer (to show up, or for its next message) before giving up.
    #[arg(long, value_name = "DURATION", value_parser = super::values::duration,
          default_value = "10s")]
    peer_timeout: f64,
    /// Write the agent's part of the plan and its record (JSON) to this file; `{id}` is
    /// replaced by the agent's name (needed with --ids).
    #[arg(long, short, value_name = "FILE")]
    out: Option<String>,
    /// A Zenoh configuration file (JSON5) to start from, e.g. for TLS or user/password
    /// authentication (docs/distributed.md); --listen and --connect are added to it.
    #[arg(long, value_name = "FILE")]
    zenoh_config: Option<String>,
    /// (For `stlc plan --distributed`.) Print `progress ...` lines on stdout.
    #[arg(long, hide = true)]
    progress_lines: bool,
    /// (For `stlc plan --distributed`.) Stop, as if interrupted, when stdin closes.
    #[arg(long, hide = true)]
    stop_on_stdin: bool,
}

fn usage(msg: impl std::fmt::Display) -> Exit {
    eprintln!("error: {msg}");
    Exit::Usage
}

/// Runs `stlc agent`.
pub fn run(args: Args) -> Exit {
    let ids: Vec<String> = match &args.id {
        Some(id) => vec![id.clone()],
        None => args.ids.clone(),
    };
    if ids.len() > 1 && !args.listen.is_empty() && args.listen.len() != ids.len() {
        return usage(format!(
            "--listen is given {} times for {} ids: once per id, or not at all",
            args.listen.len(),
            ids.len()
        ));
    }
    if ids.len() > 1 && args.out.as_ref().is_some_and(|o| !o.contains("{id}")) {
        return usage("with several --ids, --out must contain `{id}` (one file per agent)");
    }
    let outs: Vec<Option<String>> = ids
        .iter()
        .map(|id| args.out.as_ref().map(|o| o.replace("{id}", id)))
        .collect();
    for path in outs.iter().flatten() {
        if let Err(e) = super::check_output_file(path) {
            return usage(e);
        }
    }
    let s = match setup(&args.solve) {
        Ok(s) => s,
        Err(e) => return e,
    };
    let color = args.solve.color;
    let Method::Fbdl {
        settings, schedule, ..
    } = &s.method
    else {
        return usage(
            "an agent runs FBDL: `--solver centralized` is a joint solve, not a distributed one",
        );
    };
    let problem = Problem::new(&s.mission, &s.tape, s.starts.clone()).expect("checked by setup");
    let mut index = Vec::new();
    for id in &ids {
        match problem.names.iter().position(|n| n == id) {
            Some(i) if !index.contains(&i) => index.push(i),
            Some(_) => return usage(format!("agent `{id}` is given twice")),
            None => {
                return usage(format!(
                    "the mission has no agent `{id}`; its agents are {}",
                    list(&problem.names)
                ));
            }
        }
    }
    let mission = s.mission_id(&problem, settings, schedule);
    let stop = Arc::new(AtomicBool::new(false));
    if args.stop_on_stdin {
        let stop = stop.clone();
        std::thread::spawn(move || {
            use std::io::BufRead;
            for line in std::io::stdin().lock().lines() {
                if line.map_or(true, |l| l.trim() == "stop") {
                    break;
                }
            }
            stop.store(true, Ordering::SeqCst);
        });
    }
    let opts = PeerOptions {
        mission,
        peer_timeout: Duration::from_secs_f64(args.peer_timeout),
    };
    let listen_of = |k: usize| -> Vec<String> {
        if ids.len() == 1 {
            args.listen.clone()
        } else {
            args.listen.get(k).cloned().into_iter().collect()
        }
    };
    // Agents of this process connect to the ones it started before them.
    let runs: Vec<Result<Report, Exit>> = std::thread::scope(|scope| {
        let handles: Vec<_> = index
            .iter()
            .enumerate()
            .map(|(k, &me)| {
                let mut connect = args.connect.clone();
                for j in 0..k {
                    connect.extend(listen_of(j));
                }
                let listen = listen_of(k);
                let (problem, opts, stop) = (&problem, &opts, stop.clone());
                let (zc, progress) = (args.zenoh_config.clone(), args.progress_lines);
                scope.spawn(move || {
                    one(
                        problem,
                        settings,
                        schedule,
                        me,
                        &listen,
                        &connect,
                        zc.as_deref(),
                        opts,
                        progress,
                        &stop,
                        color,
                    )
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().unwrap_or(Err(Exit::Usage)))
            .collect()
    });
    let mut exits = Vec::new();
    let mut text = String::new();
    for (k, r) in runs.into_iter().enumerate() {
        let rep = match r {
            Ok(rep) => rep,
            Err(e) => {
                exits.push(e);
                continue;
            }
        };
        exits.push(if rep.lost.is_some() {
            Exit::Lost
        } else if rep.stop == plan::StopReason::Interrupted.name() {
            Exit::Interrupted
        } else if plan::satisfies(rep.robustness) {
            Exit::Ok
        } else {
            Exit::Unsatisfied
        });
        text.push_str(&line(&rep, &problem));
        if let Some(path) = &outs[k] {
            let body = serde_json::to_string(&rep).expect("JSON of a report") + "\n";
            match super::write_output(path, &body) {
                Ok(()) => text.push_str(&format!("wrote {path}\n")),
                Err(e) => {
                    eprintln!("error: cannot write `{path}`: {e}");
                    exits.push(Exit::Usage);
                }
            }
        }
    }
    super::out(&text);
    // A lost peer decides; otherwise the highest status.
    if exits.contains(&Exit::Lost) {
        return Exit::Lost;
    }
    exits
        .into_iter()
        .max_by_key(|e| *e as u8)
        .unwrap_or(Exit::Ok)
}

fn list(names: &[String]) -> String {
    if names.len() > 8 {
        format!("{}, ... ({} in all)", names[..8].join(", "), names.len())
    } else {
        names.join(", ")
    }
}

/// The line an agent prints at the end.
fn line(r: &Report, p: &Problem) -> String {
    let sent: u64 = r.traffic.sent.values().map(|c| c.messages).sum();
    let bytes: u64 = r.traffic.sent.values().map(|c| c.bytes).sum();
    let received: u64 = r.traffic.received.values().map(|c| c.messages).sum();
    let mut s = format!(
        "agent {} ({} of {}): best robustness {} after {} iterations ({}); sent {sent} messages ({bytes} bytes), received {received}\n",
        r.name,
        r.agent + 1,
        p.agents(),
        stlc::sema::print::num(r.robustness),
        r.iterations,
        r.stop,
    );
    if let Some(l) = &r.lost {
        s.push_str(&format!("agent {}: lost a peer: {l}\n", r.name));
    }
    s
}

/// What the Zenoh callbacks tell the agent's thread.
enum Event {
    Message(Vec<u8>),
    Up(usize),
    Down(usize),
    Done(usize),
}

/// One agent's Zenoh link: its session, publishers and subscribers.
struct ZenohLink {
    session: zenoh::Session,
    prefix: String,
    publishers: Vec<(Kind, zenoh::pubsub::Publisher<'static>)>,
    // Kept alive: dropping a subscriber undeclares it.
    _subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
    _alive: Option<zenoh::liveliness::LivelinessToken>,
    rx: mpsc::Receiver<Event>,
    names: Vec<String>,
    up: Vec<bool>,
    done: Vec<bool>,
    /// Messages that came while it waited for its peers.
    early: std::collections::VecDeque<Vec<u8>>,
    /// Since when each agent's liveliness token is gone.
    down: Vec<Option<Instant>>,
    me: usize,
}

/// How long a liveliness token may be gone before its agent counts as lost.
const FLAP: Duration = Duration::from_millis(300);

fn index_of(key: &str) -> Option<usize> {
    key.rsplit('/').next()?.parse().ok()
}

impl ZenohLink {
    #[allow(clippy::too_many_arguments)]
    fn open(
        p: &Problem,
        me: usize,
        mission: u64,
        listen: &[String],
        connect: &[String],
        config: Option<&str>,
        timeout: Duration,
    ) -> Result<ZenohLink, String> {
        let mut c = match config {
            Some(path) => zenoh::Config::from_file(path)
                .map_err(|e| format!("cannot read the Zenoh configuration `{path}`: {e}"))?,
            None => zenoh::Config::default(),
        };
        let json = |v: &[String]| serde_json::to_string(v).expect("strings");
        let set = |c: &mut zenoh::Config, key: &str, value: &str| {
            c.insert_json5(key, value)
                .map_err(|e| format!("Zenoh configuration `{key}`: {e}"))
        };
        set(&mut c, "mode", "\"peer\"")?;
        if config.is_none() {
            // No discovery: the launcher (or the user) connects every pair explicitly.
            set(&mut c, "scouting/multicast/enabled", "false")?;
            set(&mut c, "scouting/gossip/enabled", "false")?;
        }
        if !listen.is_empty() {
            set(&mut c, "listen/endpoints", &json(listen))?;
        }
        if !connect.is_empty() {
            set(&mut c, "connect/endpoints", &json(connect))?;
            set(
                &mut c,
                "connect/timeout_ms",
                &timeout.as_millis().to_string(),
            )?;
            set(&mut c, "connect/exit_on_failure", "false")?;
            set(
                &mut c,
                "connect/retry",
                "{period_init_ms: 50, period_max_ms: 500, period_increase_factor: 2}",
            )?;
        }
        let session = zenoh::open(c)
            .wait()
            .map_err(|e| format!("cannot start Zenoh: {e}"))?;
        let prefix = format!("stlc/{mission:016x}");
        let (tx, rx) = mpsc::channel();
        let coupling = p.tape.coupling();
        let mut subscribers = Vec::new();
        let mut subscribe = |key: String, tx: mpsc::Sender<Event>| -> Result<(), String> {
            let s = session
                .declare_subscriber(&key)
                .callback(move |sample| {
                    let _ = tx.send(Event::Message(sample.payload().to_bytes().into_owned()));
                })
                .wait()
                .map_err(|e| format!("cannot subscribe to `{key}`: {e}"))?;
            subscribers.push(s);
            Ok(())
        };
        for b in &coupling.neighbours[me] {
            subscribe(format!("{prefix}/waypoints/{}", b.0), tx.clone())?;
        }
        subscribe(format!("{prefix}/terms/*"), tx.clone())?;
        if me != 0 {
            subscribe(format!("{prefix}/halt/0"), tx.clone())?;
        }
        let mut publishers = Vec::new();
        for kind in Kind::ALL {
            let key = format!("{prefix}/{}/{me}", kind.name());
            let pb = session
                .declare_publisher(key.clone())
                .congestion_control(zenoh::qos::CongestionControl::Block)
                .express(true)
                .allowed_destination(zenoh::sample::Locality::Remote)
                .wait()
                .map_err(|e| format!("cannot publish on `{key}`: {e}"))?;
            publishers.push((kind, pb));
        }
        for (what, tx) in [("alive", tx.clone()), ("done", tx.clone())] {
            let key = format!("{prefix}/{what}/*");
            let alive = what == "alive";
            session
                .liveliness()
                .declare_subscriber(&key)
                .history(true)
                .callback(move |sample| {
                    if let Some(i) = index_of(sample.key_expr().as_str()) {
                        let e = match (alive, sample.kind()) {
                            (true, zenoh::sample::SampleKind::Put) => Event::Up(i),
                            (true, zenoh::sample::SampleKind::Delete) => Event::Down(i),
                            (false, zenoh::sample::SampleKind::Put) => Event::Done(i),
                            (false, zenoh::sample::SampleKind::Delete) => return,
                        };
                        let _ = tx.send(e);
                    }
                })
                .background()
                .wait()
                .map_err(|e| format!("cannot watch `{key}`: {e}"))?;
        }
        let alive = session
            .liveliness()
            .declare_token(format!("{prefix}/alive/{me}"))
            .wait()
            .map_err(|e| format!("cannot declare the liveliness token: {e}"))?;
        let n = p.agents();
        Ok(ZenohLink {
            session,
            prefix,
            publishers,
            _subscribers: subscribers,
            _alive: Some(alive),
            rx,
            names: p.names.clone(),
            up: vec![false; n],
            done: vec![false; n],
            down: vec![None; n],
            early: std::collections::VecDeque::new(),
            me,
        })
    }

    /// Takes note of a liveliness event. A token that went away and did not come back within
    /// [`FLAP`] means its agent is lost (a connection replaced by another may remove and
    /// restore a token at once).
    fn note(&mut self, e: &Event) {
        match *e {
            Event::Up(i) if i < self.up.len() => {
                self.up[i] = true;
                self.down[i] = None;
            }
            Event::Done(i) if i < self.done.len() => self.done[i] = true,
            Event::Down(i) if i < self.up.len() && i != self.me => {
                self.down[i].get_or_insert_with(Instant::now);
            }
            _ => {}
        }
    }

    /// The first agent lost for good, if any.
    fn lost(&self) -> Option<Lost> {
        let i = (0..self.down.len())
            .find(|&i| !self.done[i] && self.down[i].is_some_and(|t| t.elapsed() >= FLAP))?;
        Some(Lost(format!(
            "{} is gone (its liveliness token went away: the process ended or its link broke)",
            self.names[i]
        )))
    }

    fn gone(&self, i: usize) -> bool {
        self.down[i].is_some_and(|t| t.elapsed() >= FLAP)
    }

    /// Waits until every other agent has shown up.
    fn wait_for_peers(&mut self, timeout: Duration) -> Result<(), String> {
        let t0 = Instant::now();
        loop {
            let missing: Vec<&str> = (0..self.up.len())
                .filter(|&i| i != self.me && !self.up[i])
                .map(|i| self.names[i].as_str())
                .collect();
            if missing.is_empty() {
                return Ok(());
            }
            let left = timeout.saturating_sub(t0.elapsed());
            if left.is_zero() {
                return Err(format!(
                    "{} did not show up within {:.1} s (--peer-timeout)",
                    list(&missing.iter().map(|s| s.to_string()).collect::<Vec<_>>()),
                    timeout.as_secs_f64()
                ));
            }
            match self.rx.recv_timeout(left.min(Duration::from_millis(100))) {
                // Peers that are ready already may be planning: keep what they send.
                Ok(Event::Message(b)) => self.early.push_back(b),
                Err(_) => {}
                Ok(e) => self.note(&e),
            }
        }
    }

    /// Says this agent is done, and waits (at most `timeout`) until every other agent is
    /// done or gone, so that nobody still waiting for its last message sees it vanish.
    fn finish(mut self, timeout: Duration) {
        let done = self
            .session
            .liveliness()
            .declare_token(format!("{}/done/{}", self.prefix, self.me))
            .wait();
        let t0 = Instant::now();
        while (0..self.up.len()).any(|i| i != self.me && !self.done[i] && !self.gone(i))
            && t0.elapsed() < timeout
        {
            if let Ok(e) = self.rx.recv_timeout(Duration::from_millis(50)) {
                self.note(&e);
            }
        }
        drop(done);
        let _ = self.session.close().wait();
    }
}

impl Link for ZenohLink {
    fn send(&mut self, kind: Kind, bytes: Vec<u8>) -> Result<(), Lost> {
        let (_, p) = self
            .publishers
            .iter()
            .find(|(k, _)| *k == kind)
            .expect("a publisher per kind");
        p.put(bytes)
            .wait()
            .map_err(|e| Lost(format!("cannot publish: {e}")))
    }

    fn recv(&mut self) -> Result<Option<Vec<u8>>, Lost> {
        if let Some(b) = self.early.pop_front() {
            return Ok(Some(b));
        }
        if let Some(lost) = self.lost() {
            return Err(lost);
        }
        match self.rx.recv_timeout(Duration::from_millis(50)) {
            Ok(Event::Message(b)) => Ok(Some(b)),
            Ok(e) => {
                self.note(&e);
                Ok(None)
            }
            Err(_) => Ok(None),
        }
    }
}

/// Runs agent `me`: its Zenoh session, the wait for its peers, Algorithm 1, the goodbye.
#[allow(clippy::too_many_arguments)]
fn one(
    p: &Problem,
    s: &plan::Settings,
    sched: &plan::Schedule,
    me: usize,
    listen: &[String],
    connect: &[String],
    config: Option<&str>,
    opts: &PeerOptions,
    progress_lines: bool,
    stop: &AtomicBool,
    color: Color,
) -> Result<Report, Exit> {
    let mut link = ZenohLink::open(
        p,
        me,
        opts.mission,
        listen,
        connect,
        config,
        opts.peer_timeout,
    )
    .map_err(|e| {
        eprintln!("error: agent {}: {e}", p.names[me]);
        Exit::Usage
    })?;
    if let Err(e) = link.wait_for_peers(opts.peer_timeout) {
        eprintln!("error: agent {}: {e}", p.names[me]);
        link.finish(Duration::ZERO);
        return Err(Exit::Lost);
    }
    let mut last = Instant::now() - Duration::from_secs(1);
    let mut on_progress = |pr: &plan::Progress| {
        if progress_lines && (last.elapsed() >= Duration::from_millis(50) || pr.iter == 0) {
            last = Instant::now();
            super::out(&format!(
                "progress {} {:e} {:e} {:e}\n",
                pr.iter, pr.robustness, pr.smooth_robustness, pr.best
            ));
        }
        if me == 0 && stop.load(Ordering::SeqCst) {
            std::ops::ControlFlow::Break(())
        } else {
            std::ops::ControlFlow::Continue(())
        }
    };
    let r = peer::run(p, s, sched, me, &mut link, opts, &mut on_progress);
    link.finish(opts.peer_timeout);
    match r {
        Ok(rep) => Ok(rep),
        Err(e) => Err(plan_error(e, color)),
    }
}
