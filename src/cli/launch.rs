//! `stlc plan --distributed`: starts one `stlc agent` process per vehicle on loopback, shows
//! the coordinator's progress, and puts the agents' parts together into the usual plan.
//!
//! The agents are this executable (`stlc agent`), each in its own process group (a Ctrl-C at
//! the terminal reaches the launcher only, which then asks the coordinator to stop everyone),
//! agent `i` listening on `tcp/127.0.0.1:PORT_i` and connecting to every agent before it.
//! Their reports go to a fresh directory under the system's temporary directory, removed at
//! the end.

use super::plan::{Args, Setup};
use super::{Exit, values::plan_error};
use std::io::BufRead;
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};
use stlc::plan::peer::Report;
use stlc::plan::{self, Method, Plan, Problem, Progress};
use stlc::traj::plan_file::{AgentTraffic, Distributed as Record, PlanFile, Traffic};

/// Set while a launcher runs: Ctrl-C then only sets [`INTERRUPTED`].
pub static LAUNCHING: AtomicBool = AtomicBool::new(false);
/// Ctrl-C while [`LAUNCHING`].
pub static INTERRUPTED: AtomicBool = AtomicBool::new(false);

/// What the launcher adds to the plan: plan.json's `distributed`, the summary's lines, the
/// exit status.
pub struct Distributed {
    record: Record,
    interrupted: bool,
    /// Agents whose waypoints did not come from themselves (a lost agent).
    guessed: Vec<String>,
    processes: usize,
}

impl Distributed {
    /// Adds `distributed` (and `complete: false` for a run cut short) to plan.json.
    pub fn annotate(&self, doc: &mut PlanFile) {
        doc.distributed = Some(self.record.clone());
        if self.record.lost.is_some() || self.interrupted {
            doc.complete = Some(false);
        }
    }

    /// The summary's lines about processes and messages.
    pub fn summary(&self) -> String {
        let r = &self.record;
        let mut s = format!(
            "distributed: {} agent processes over Zenoh (mission {}), coupling: {}\n",
            self.processes, r.mission, r.coupling
        );
        s.push_str(&format!(
            "  per agent per iteration: {:.2} messages, {:.0} bytes sent\n",
            r.per_agent_per_iteration.messages, r.per_agent_per_iteration.bytes
        ));
        let heard: Vec<usize> = r.agents.iter().map(|a| a.heard.len()).collect();
        if let (Some(lo), Some(hi)) = (heard.iter().min(), heard.iter().max()) {
            s.push_str(&format!(
                "  each agent heard the waypoints of {lo}..{hi} of the other {} agents\n",
                r.agents.len().saturating_sub(1)
            ));
        }
        let dropped: u64 = r.agents.iter().flat_map(|a| a.dropped.values()).sum();
        if dropped > 0 {
            s.push_str(&format!("  dropped {dropped} messages (see plan.json)\n"));
        }
        if let Some(l) = &r.lost {
            s.push_str(&format!("  lost an agent: {l}; the plan is incomplete\n"));
        }
        if !self.guessed.is_empty() {
            s.push_str(&format!(
                "  waypoints of {} as their neighbours last knew them (or their hover point)\n",
                self.guessed.join(", ")
            ));
        }
        s
    }

    /// The exit status that overrides the plan's: 4 for a lost agent, 130 for an interrupt.
    pub fn exit(&self) -> Option<Exit> {
        if self.record.lost.is_some() {
            Some(Exit::Lost)
        } else if self.interrupted {
            Some(Exit::Interrupted)
        } else {
            None
        }
    }
}

/// A fresh directory for the agents' reports, removed on drop.
struct Scratch(PathBuf);

impl Scratch {
    fn new() -> std::io::Result<Scratch> {
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos());
        let dir = std::env::temp_dir().join(format!("stlc-plan-{}-{nanos}", std::process::id()));
        std::fs::create_dir(&dir)?;
        Ok(Scratch(dir))
    }

    fn path(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn usage(msg: impl std::fmt::Display) -> Exit {
    eprintln!("error: {msg}");
    Exit::Usage
}

/// Free loopback ports, one per agent.
fn ports(n: usize) -> std::io::Result<Vec<u16>> {
    let listeners: Vec<std::net::TcpListener> = (0..n)
        .map(|_| std::net::TcpListener::bind("127.0.0.1:0"))
        .collect::<Result<_, _>>()?;
    listeners
        .iter()
        .map(|l| l.local_addr().map(|a| a.port()))
        .collect()
}

fn spawn(cmd: &mut Command) -> std::io::Result<Child> {
    #[cfg(unix)]
    {
        use std::os::unix::process::CommandExt;
        cmd.process_group(0);
    }
    cmd.spawn()
}

/// Parses a coordinator's `progress ITER R SMOOTH BEST` line.
fn progress_line(line: &str, max_iter: usize) -> Option<Progress> {
    let mut w = line.strip_prefix("progress ")?.split(' ');
    let iter = w.next()?.parse().ok()?;
    let robustness = w.next()?.parse().ok()?;
    let smooth_robustness = w.next()?.parse().ok()?;
    let best = w.next()?.parse().ok()?;
    Some(Progress {
        iter,
        robustness,
        smooth_robustness,
        best,
        max_iter,
    })
}

/// Runs the plan with one agent process per vehicle.
pub fn run(
    args: &Args,
    s: &Setup,
    p: &Problem,
    progress: &mut dyn FnMut(&Progress) -> ControlFlow<()>,
) -> Result<(Plan, Distributed), Exit> {
    let color = args.solve.color;
    let Method::Fbdl {
        settings,
        schedule,
        polish,
        sqp,
    } = &s.method
    else {
        return Err(usage(
            "--distributed runs FBDL: `--solver centralized` is one joint solve",
        ));
    };
    let exe = std::env::current_exe()
        .map_err(|e| usage(format!("cannot find this executable to start agents: {e}")))?;
    let scratch =
        Scratch::new().map_err(|e| usage(format!("cannot make a temporary directory: {e}")))?;
    let spec: PathBuf = if args.solve.file == "-" {
        let path = scratch.path("mission.stl");
        std::fs::write(&path, &s.src.text)
            .map_err(|e| usage(format!("cannot write `{}`: {e}", path.display())))?;
        path
    } else {
        PathBuf::from(&args.solve.file)
    };
    let n = p.agents();
    let ports = ports(n).map_err(|e| usage(format!("cannot find free loopback ports: {e}")))?;
    let endpoint = |i: usize| format!("tcp/127.0.0.1:{}", ports[i]);
    let mut flags = args.solve.flags();
    flags.extend(["--threads".into(), "1".into()]);
    flags.extend(["--color".into(), color_name(color).into()]);
    flags.extend(["--peer-timeout".into(), format!("{}s", args.peer_timeout)]);
    let report_path = |i: usize| scratch.path(&format!("agent-{i}.json"));
    LAUNCHING.store(true, Ordering::SeqCst);
    let mut children: Vec<Option<Child>> = Vec::with_capacity(n);
    for i in 0..n {
        let mut cmd = Command::new(&exe);
        cmd.arg("agent").arg(&spec).args(&flags);
        cmd.arg("--id").arg(&p.names[i]);
        cmd.arg("--listen").arg(endpoint(i));
        for j in 0..i {
            cmd.arg("--connect").arg(endpoint(j));
        }
        cmd.arg("--out").arg(report_path(i));
        if i == 0 {
            cmd.args(["--progress-lines", "--stop-on-stdin"]);
            cmd.stdin(Stdio::piped()).stdout(Stdio::piped());
        } else {
            cmd.stdin(Stdio::null()).stdout(Stdio::null());
        }
        match spawn(&mut cmd) {
            Ok(c) => children.push(Some(c)),
            Err(e) => {
                for c in children.iter_mut().flatten() {
                    let _ = c.kill();
                    let _ = c.wait();
                }
                LAUNCHING.store(false, Ordering::SeqCst);
                return Err(usage(format!("cannot start agent {}: {e}", p.names[i])));
            }
        }
    }
    let mut stdin = children[0].as_mut().and_then(|c| c.stdin.take());
    let stdout = children[0].as_mut().and_then(|c| c.stdout.take());
    let (tx, rx) = mpsc::channel();
    let max_iter = settings.budget;
    if let Some(out) = stdout {
        std::thread::spawn(move || {
            for line in std::io::BufReader::new(out).lines() {
                let Ok(line) = line else { break };
                if let Some(pr) = progress_line(&line, max_iter) {
                    let _ = tx.send(pr);
                }
            }
        });
    }
    // Wait for every agent; once one ended badly, the others get the peer timeout and a
    // margin to notice and write their reports, then they are stopped.
    let mut statuses: Vec<Option<std::process::ExitStatus>> = vec![None; n];
    let mut deadline: Option<Instant> = None;
    let grace = Duration::from_secs_f64(args.peer_timeout) + Duration::from_secs(5);
    let mut interrupted = false;
    while statuses.iter().any(|s| s.is_none()) {
        while let Ok(pr) = rx.try_recv() {
            let _ = progress(&pr);
        }
        if INTERRUPTED.load(Ordering::SeqCst) && !interrupted {
            interrupted = true;
            // The coordinator stops everyone when its stdin closes.
            drop(stdin.take());
            deadline.get_or_insert(Instant::now() + grace);
        }
        for (i, c) in children.iter_mut().enumerate() {
            if statuses[i].is_some() {
                continue;
            }
            if let Some(child) = c
                && let Ok(Some(st)) = child.try_wait()
            {
                statuses[i] = Some(st);
                if !matches!(st.code(), Some(0 | 3 | 130)) {
                    deadline.get_or_insert(Instant::now() + grace);
                }
            }
        }
        if deadline.is_some_and(|d| Instant::now() > d) {
            for (i, c) in children.iter_mut().enumerate() {
                if statuses[i].is_none()
                    && let Some(child) = c
                {
                    let _ = child.kill();
                    statuses[i] = child.wait().ok();
                }
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    while let Ok(pr) = rx.try_recv() {
        let _ = progress(&pr);
    }
    LAUNCHING.store(false, Ordering::SeqCst);
    let mut reports = Vec::new();
    for i in 0..n {
        let path = report_path(i);
        if let Some(r) = read_report(&path)? {
            reports.push(r);
        }
    }
    if reports.is_empty() {
        let lost = statuses.iter().flatten().any(|s| s.code() == Some(4));
        eprintln!("error: no agent finished its run (see the agents' errors above)");
        return Err(if lost { Exit::Lost } else { Exit::Usage });
    }
    let k = s.method.k();
    let (first, guessed) =
        plan::peer::assemble(p, k, &reports).map_err(|e| plan_error(e, color))?;
    let lost = reports.iter().find_map(|r| r.lost.clone()).or_else(|| {
        // An agent that ended without a report (killed) while the others did not notice.
        (reports.len() < n).then(|| {
            let missing: Vec<&str> = (0..n)
                .filter(|a| !reports.iter().any(|r| r.agent == *a))
                .map(|a| p.names[a].as_str())
                .collect();
            format!("{} ended without a report", missing.join(", "))
        })
    });
    let stopped = first.stop == plan::StopReason::Interrupted;
    let result = if lost.is_none() && !stopped {
        plan::after_fbdl(p, settings, *polish, sqp, first, progress)
            .map_err(|e| plan_error(e, color))?
    } else {
        first
    };
    let coupling = p.tape.coupling();
    let record = traffic_record(
        p,
        &reports,
        lost,
        coupling.conjunction,
        settings,
        schedule,
        s,
    );
    Ok((
        result,
        Distributed {
            record,
            interrupted: interrupted || stopped,
            guessed: guessed.iter().map(|&a| p.names[a].clone()).collect(),
            processes: n,
        },
    ))
}

fn color_name(c: super::Color) -> &'static str {
    match c {
        super::Color::Auto => "auto",
        super::Color::Always => "always",
        super::Color::Never => "never",
    }
}

fn read_report(path: &Path) -> Result<Option<Report>, Exit> {
    match std::fs::read_to_string(path) {
        Ok(text) => serde_json::from_str(&text).map(Some).map_err(|e| {
            usage(format!(
                "an agent's report `{}` does not read: {e}",
                path.display()
            ))
        }),
        Err(_) => Ok(None),
    }
}

#[allow(clippy::too_many_arguments)]
fn traffic_record(
    p: &Problem,
    reports: &[Report],
    lost: Option<String>,
    conjunction: bool,
    settings: &plan::Settings,
    schedule: &plan::Schedule,
    s: &Setup,
) -> Record {
    let count = |c: &stlc::plan::peer::Count| Traffic {
        messages: c.messages as f64,
        bytes: c.bytes as f64,
    };
    let mut agents = Vec::new();
    let (mut messages, mut bytes) = (0u64, 0u64);
    for r in reports {
        messages += r.traffic.sent.values().map(|c| c.messages).sum::<u64>();
        bytes += r.traffic.sent.values().map(|c| c.bytes).sum::<u64>();
        let mut dropped = std::collections::BTreeMap::new();
        dropped.insert("malformed".to_string(), r.traffic.malformed);
        dropped.insert("other_mission".to_string(), r.traffic.other_mission);
        dropped.insert("uncoupled".to_string(), r.traffic.uncoupled);
        agents.push(AgentTraffic {
            dropped,
            heard: r
                .traffic
                .heard
                .keys()
                .filter_map(|&b| p.names.get(b as usize).cloned())
                .collect(),
            name: r.name.clone(),
            received: r
                .traffic
                .received
                .iter()
                .map(|(k, c)| (k.clone(), count(c)))
                .collect(),
            sent: r
                .traffic
                .sent
                .iter()
                .map(|(k, c)| (k.clone(), count(c)))
                .collect(),
        });
    }
    agents.sort_by_key(|a| p.names.iter().position(|n| *n == a.name));
    let iters = reports.first().map_or(0, |r| r.iterations).max(1) as f64;
    let per = (reports.len().max(1) as f64) * iters;
    Record {
        agents,
        coupling: if conjunction {
            "conjunction".into()
        } else {
            "whole mission".into()
        },
        lost,
        mission: format!("{:016x}", s.mission_id(p, settings, schedule)),
        per_agent_per_iteration: Traffic {
            messages: messages as f64 / per,
            bytes: bytes as f64 / per,
        },
    }
}
