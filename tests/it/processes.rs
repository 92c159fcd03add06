//! `stlc plan --distributed` and `stlc agent` for real: agent processes over Zenoh on
//! loopback (built with `--features distributed`), and the clear refusal without it.

use crate::common::stlc_cli;

#[cfg(not(feature = "distributed"))]
#[test]
fn without_the_feature_distributed_is_refused_with_the_way_to_get_it() {
    let out = stlc_cli(&["plan", "specs/reach_avoid.stl", "--distributed"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--features distributed"), "{err}");
    let out = stlc_cli(&["agent", "specs/reach_avoid.stl", "--id", "uav[1]"]);
    assert_eq!(out.status.code(), Some(2), "no agent subcommand");
}

#[cfg(feature = "distributed")]
mod with_zenoh {
    use super::*;
    use crate::common::{root, tmpdir};
    use std::process::{Command, Stdio};
    use std::time::{Duration, Instant};

    fn read(path: &std::path::Path) -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
    }

    /// plan.json without what depends on the clock or on how it was run.
    fn timeless(mut v: serde_json::Value) -> serde_json::Value {
        let o = v.as_object_mut().unwrap();
        for k in ["t_sat_s", "t_term_s", "distributed"] {
            o.remove(k);
        }
        for list in ["history", "phases"] {
            for h in o[list].as_array_mut().unwrap() {
                h.as_object_mut().unwrap().remove("time_s");
            }
        }
        v
    }

    #[test]
    fn agent_processes_make_the_in_process_plan_bit_for_bit() {
        let dir = tmpdir("distributed-same");
        for (spec, extra) in [
            ("specs/reach_avoid.stl", vec!["--agents", "4"]),
            ("specs/reach_avoid_until.stl", vec![]),
            (
                "specs/surveillance.stl",
                vec!["--max-iter", "200", "--polish", "never"],
            ),
            // Restarts and continuation, and a polish by the launcher.
            (
                "specs/reach_avoid.stl",
                vec![
                    "--agents",
                    "3",
                    "--max-iter",
                    "30",
                    "--restarts",
                    "1",
                    "--k-steps",
                    "1",
                    "--polish",
                    "always",
                ],
            ),
        ] {
            let local = dir.join("local.json");
            let dist = dir.join("dist.json");
            let mut a = vec!["plan", spec, "--out", local.to_str().unwrap()];
            a.extend(&extra);
            let l = stlc_cli(&a);
            let mut b = vec![
                "plan",
                spec,
                "--distributed",
                "--out",
                dist.to_str().unwrap(),
            ];
            b.extend(&extra);
            let d = stlc_cli(&b);
            assert_eq!(
                l.status.code(),
                d.status.code(),
                "{spec}: {}",
                String::from_utf8_lossy(&d.stderr)
            );
            let (lv, dv) = (read(&local), read(&dist));
            let traffic = dv["distributed"].clone();
            assert_eq!(timeless(lv), timeless(dv), "{spec} {extra:?}");
            assert!(
                traffic["per_agent_per_iteration"]["messages"]
                    .as_f64()
                    .unwrap()
                    > 0.0
            );
            let text = String::from_utf8_lossy(&d.stdout);
            assert!(
                text.contains("agent processes over Zenoh")
                    && text.contains("per agent per iteration"),
                "{text}"
            );
        }
    }

    #[test]
    fn sub_fleets_hear_only_their_own_fleet() {
        let dir = tmpdir("distributed-fleets");
        let spec = dir.join("two.stl");
        std::fs::write(
            &spec,
            "
            region arena = box([-2, -2, 0], [2, 2, 2]);
            region G = box([1.5, 1.5, 0.5], [2, 2, 1]);
            region H = box([-2, -2, 0.5], [-1.5, -1.5, 1]);
            planner { tau = 1s; dt = 50ms; vel = [-0.75, 0.75]; acc = [-1, 1]; workspace = arena; }
            fleet red[2] { start in arena except G, H; }
            fleet blue[2] { start in arena except G, H; }
            mission (forall d in red: eventually[0, 8] (d in G))
                && (forall d in blue: eventually[0, 8] (d in H))
                && (forall pair (a, b) in red: always[0, 8] dist_inf(a, b) >= 0.2)
                && (forall pair (a, b) in blue: always[0, 8] dist_inf(a, b) >= 0.2);",
        )
        .unwrap();
        let out = dir.join("p.json");
        let r = stlc_cli(&[
            "plan",
            spec.to_str().unwrap(),
            "--distributed",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(
            matches!(r.status.code(), Some(0 | 3)),
            "{}",
            String::from_utf8_lossy(&r.stderr)
        );
        let v = read(&out);
        for a in v["distributed"]["agents"].as_array().unwrap() {
            let name = a["name"].as_str().unwrap();
            let fleet = &name[..name.find('[').unwrap()];
            let heard: Vec<&str> = a["heard"]
                .as_array()
                .unwrap()
                .iter()
                .map(|h| h.as_str().unwrap())
                .collect();
            assert_eq!(heard.len(), 1, "{name} heard {heard:?}");
            assert!(
                heard.iter().all(|h| h.starts_with(fleet)),
                "{name} heard {heard:?}"
            );
            assert_eq!(a["dropped"]["uncoupled"], 0);
        }
    }

    #[test]
    fn an_agent_that_never_shows_up_is_an_error_after_the_peer_timeout() {
        let t0 = Instant::now();
        let out = stlc_cli(&[
            "agent",
            "specs/reach_avoid.stl",
            "--agents",
            "2",
            "--id",
            "uav[1]",
            "--peer-timeout",
            "1s",
        ]);
        assert_eq!(out.status.code(), Some(4));
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("uav[2] did not show up within 1.0 s"), "{err}");
        assert!(t0.elapsed() < Duration::from_secs(30), "no hang");
        let out = stlc_cli(&["agent", "specs/reach_avoid.stl", "--id", "nobody"]);
        assert_eq!(out.status.code(), Some(2));
        assert!(
            String::from_utf8_lossy(&out.stderr)
                .contains("no agent `nobody`; its agents are uav[1]")
        );
        let out = stlc_cli(&[
            "agent",
            "specs/reach_avoid.stl",
            "--id",
            "uav[1]",
            "--solver",
            "centralized",
        ]);
        assert_eq!(out.status.code(), Some(2));
    }

    /// The agent processes of a launcher (its children).
    fn children(pid: u32) -> Vec<u32> {
        let mut out = Vec::new();
        for e in std::fs::read_dir("/proc").unwrap().flatten() {
            let Ok(p) = e.file_name().to_string_lossy().parse::<u32>() else {
                continue;
            };
            if let Ok(stat) = std::fs::read_to_string(format!("/proc/{p}/stat")) {
                // pid (comm) state ppid ...
                let after = &stat[stat.rfind(')').unwrap() + 2..];
                let ppid: u32 = after.split(' ').nth(1).unwrap().parse().unwrap();
                if ppid == pid {
                    out.push(p);
                }
            }
        }
        out.sort();
        out
    }

    /// A launcher of `agents` agents planning for minutes (until stopped), once every agent
    /// has started; and the agents' process ids.
    // (The caller waits for the launcher it gets.)
    #[allow(clippy::zombie_processes)]
    fn long_run(
        agents: usize,
        out: &std::path::Path,
        stdout: Stdio,
    ) -> (std::process::Child, Vec<u32>) {
        let n = agents.to_string();
        let mut launcher = Command::new(env!("CARGO_BIN_EXE_stlc"))
            .args([
                "plan",
                "specs/reach_avoid.stl",
                "--agents",
                &n,
                "--distributed",
            ])
            .args([
                "--max-iter",
                "1000000",
                "--budget",
                "1000000",
                "--patience",
                "1000000",
            ])
            .args(["--peer-timeout", "60s", "--out"])
            .arg(out)
            .current_dir(root(""))
            .stdout(stdout)
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let t0 = Instant::now();
        loop {
            let c = children(launcher.id());
            if c.len() == agents {
                return (launcher, c);
            }
            if t0.elapsed() > Duration::from_secs(30) {
                let _ = launcher.kill();
                let _ = launcher.wait();
                panic!("the agents did not start");
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    #[test]
    fn killing_one_agent_ends_the_others_cleanly_with_the_best_plan_they_knew() {
        let dir = tmpdir("distributed-kill");
        let out = dir.join("p.json");
        let (mut launcher, agents) = long_run(4, &out, Stdio::piped());
        // Let them plan for a while, then kill the third.
        std::thread::sleep(Duration::from_secs(3));
        assert!(launcher.try_wait().unwrap().is_none(), "still planning");
        let killed = Instant::now();
        assert!(
            Command::new("kill")
                .args(["-9", &agents[2].to_string()])
                .status()
                .unwrap()
                .success()
        );
        let status = loop {
            if let Some(s) = launcher.try_wait().unwrap() {
                break s;
            }
            assert!(
                killed.elapsed() < Duration::from_secs(50),
                "the others did not stop"
            );
            std::thread::sleep(Duration::from_millis(20));
        };
        let took = killed.elapsed();
        let output = launcher.wait_with_output().unwrap();
        let text = String::from_utf8_lossy(&output.stdout);
        eprintln!("stopped {took:?} after the kill\n{text}");
        assert_eq!(
            status.code(),
            Some(4),
            "{}",
            String::from_utf8_lossy(&output.stderr)
        );
        assert!(
            took < Duration::from_secs(3),
            "stopped {took:?} after the kill"
        );
        let v = read(&out);
        assert_eq!(v["complete"], false);
        assert_eq!(v["stop"], "PeerLost");
        let lost = v["distributed"]["lost"].as_str().unwrap();
        assert!(lost.contains("uav[3] is gone"), "{lost}");
        assert!(
            text.contains("lost an agent") && text.contains("uav[3]"),
            "{text}"
        );
        // The plan is the best the others knew: a real plan, every agent in it.
        assert_eq!(v["agents"].as_array().unwrap().len(), 4);
        assert!(v["iterations"].as_u64().unwrap() > 10);
    }

    #[test]
    fn ctrl_c_stops_every_agent_at_the_same_iteration_with_the_best_plan_so_far() {
        let dir = tmpdir("distributed-interrupt");
        let out = dir.join("p.json");
        let (mut launcher, _) = long_run(3, &out, Stdio::null());
        std::thread::sleep(Duration::from_secs(2));
        assert!(
            Command::new("kill")
                .args(["-INT", &launcher.id().to_string()])
                .status()
                .unwrap()
                .success()
        );
        let status = launcher.wait().unwrap();
        assert_eq!(status.code(), Some(130));
        let v = read(&out);
        assert_eq!(v["complete"], false);
        assert_eq!(v["stop"], "Interrupted");
        assert!(v["distributed"].get("lost").is_none(), "nobody was lost");
    }

    #[test]
    fn agents_started_by_hand_several_per_process_agree_with_the_in_process_plan() {
        let dir = tmpdir("distributed-by-hand");
        let ports: Vec<u16> = (0..2)
            .map(|_| {
                std::net::TcpListener::bind("127.0.0.1:0")
                    .unwrap()
                    .local_addr()
                    .unwrap()
                    .port()
            })
            .collect();
        let ep = |i: usize| format!("tcp/127.0.0.1:{}", ports[i]);
        let spawn = |args: Vec<String>| {
            Command::new(env!("CARGO_BIN_EXE_stlc"))
                .arg("agent")
                .args(["specs/reach_avoid.stl", "--agents", "3"])
                .args(args)
                .current_dir(root(""))
                .stdout(Stdio::piped())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap()
        };
        let pattern = dir.join("{id}.json").to_str().unwrap().to_string();
        let two = spawn(vec![
            "--ids".into(),
            "uav[1],uav[2]".into(),
            "--listen".into(),
            ep(0),
            "--listen".into(),
            ep(1),
            "--out".into(),
            pattern.clone(),
        ]);
        let one = spawn(vec![
            "--id".into(),
            "uav[3]".into(),
            "--connect".into(),
            ep(0),
            "--connect".into(),
            ep(1),
            "--out".into(),
            pattern.replace("{id}", "third"),
        ]);
        let (two, one) = (
            two.wait_with_output().unwrap(),
            one.wait_with_output().unwrap(),
        );
        assert_eq!(
            two.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&two.stderr)
        );
        assert_eq!(
            one.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&one.stderr)
        );
        // Agents started by hand write FBDL's plan: the finishing phase runs only where the
        // plan is gathered (`plan --distributed`'s launcher).
        let local = dir.join("local.json");
        stlc_cli(&[
            "plan",
            "specs/reach_avoid.stl",
            "--agents",
            "3",
            "--finish",
            "0",
            "--out",
            local.to_str().unwrap(),
        ]);
        let local = read(&local);
        for file in ["uav[1].json", "uav[2].json", "third.json"] {
            let r = read(&dir.join(file));
            assert_eq!(
                r["robustness"], local["robustness"],
                "{file}: every agent knows the final robustness"
            );
            assert_eq!(r["iterations"], local["iterations"], "{file}");
            let me = r["agent"].as_u64().unwrap() as usize;
            assert_eq!(
                r["waypoints"], local["agents"][me]["waypoints"],
                "{file}: its own part of the plan"
            );
            assert_eq!(
                r["track"], local["agents"][me],
                "{file}: its trajectory, sampled as in plan.json"
            );
        }
        let text = String::from_utf8_lossy(&two.stdout);
        assert!(
            text.contains("agent uav[1] (1 of 3): best robustness")
                && text.contains("agent uav[2] (2 of 3)"),
            "{text}"
        );
    }
}
