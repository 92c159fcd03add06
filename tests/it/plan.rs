//! The planner: trajectory model, kinematic limits, Algorithm 1, `stlc plan`.

use super::common::{stlc_cli, tmpdir};
use nalgebra::Vector3;
use stlc::ir::{Evaluator, Signals, Smoothing, Tape};
use stlc::plan::{self, Problem, Schedule, Settings};
use stlc::sema::{AgentId, Axis, Mission, Signal};

fn mission_of(src: &str, agents: Option<usize>) -> (Mission, Tape) {
    let out = stlc::compile(src, &stlc::sema::Options { agents });
    let m = out
        .mission
        .unwrap_or_else(|| panic!("{:?}", out.diagnostics));
    let t = stlc::ir::lower(&m, Smoothing::Lse).unwrap();
    (m, t)
}

fn spec(name: &str, agents: Option<usize>) -> (Mission, Tape) {
    let src = std::fs::read_to_string(crate::common::root(&format!("specs/{name}.stl"))).unwrap();
    mission_of(&src, agents)
}

/// Checks the plan in continuous time (every millisecond) against every agent's limits, and
/// every sample against the workspace.
pub fn assert_flyable(m: &Mission, p: &Problem, plan: &plan::Plan) {
    let per = (m.planner.tau / 1e-3).round() as usize;
    for (i, a) in m.agents.iter().enumerate() {
        for l in 0..3 {
            let w: Vec<f64> = plan.waypoints[i].iter().map(|q| q[l]).collect();
            assert_eq!(w[0], p.starts[i][l], "the first waypoint is the start");
            p.map.sample_fine(&w, per, |t, _, v, acc| {
                assert!(
                    v >= a.vel.lo - 1e-9 && v <= a.vel.hi + 1e-9,
                    "{} axis {l}: v = {v} at t = {t}",
                    a.name
                );
                assert!(
                    acc >= a.acc.lo - 1e-9 && acc <= a.acc.hi + 1e-9,
                    "{} axis {l}: a = {acc} at t = {t}",
                    a.name
                );
            });
            if let Some((lo, hi)) = m.planner.workspace {
                let axis = [Axis::X, Axis::Y, Axis::Z][l];
                for (k, x) in plan
                    .signals
                    .component(AgentId(i), Signal::Pos, axis)
                    .iter()
                    .enumerate()
                {
                    assert!(
                        *x >= lo[l] - 1e-9 && *x <= hi[l] + 1e-9,
                        "{} axis {l}: p = {x} at sample {k} leaves the workspace",
                        a.name
                    );
                }
            }
        }
    }
}

fn run(m: &Mission, t: &Tape, seed: u64, s: &Settings) -> (plan::Plan, Vec<Vector3<f64>>) {
    let starts = plan::starts::resolve(m, seed).unwrap();
    let p = Problem::new(m, t, starts.clone()).unwrap();
    let plan = plan::fbdl::plan(&p, s, &Schedule::default_for(m), &mut plan::quiet).unwrap();
    assert_flyable(m, &p, &plan);
    (plan, starts)
}

#[test]
fn spline_samples_match_the_waypoints_map() {
    // The signals the planner feeds the tape are L times the waypoints.
    let (m, t) = spec("reach_avoid", Some(2));
    let starts = plan::starts::resolve(&m, 3).unwrap();
    let p = Problem::new(&m, &t, starts).unwrap();
    let mut y = p.hover();
    for (i, v) in y.iter_mut().enumerate() {
        *v += 0.1 * ((i * 7 % 11) as f64 - 5.0) / 5.0;
    }
    let n1 = p.n1();
    for (i, v) in y.iter_mut().enumerate() {
        if i % n1 == 0 {
            *v = p.starts[i / (3 * n1)][(i / n1) % 3];
        }
    }
    let sig = p.signals(&y);
    for a in 0..2 {
        for l in 0..3 {
            let w = &y[(a * 3 + l) * n1..(a * 3 + l + 1) * n1];
            let axis = [Axis::X, Axis::Y, Axis::Z][l];
            for k in 0..p.map.samples {
                let (pp, vv, aa) = p.map.eval(w, k as f64 * m.planner.dt);
                assert!((sig.component(AgentId(a), Signal::Pos, axis)[k] - pp).abs() < 1e-12);
                assert!((sig.component(AgentId(a), Signal::Vel, axis)[k] - vv).abs() < 1e-12);
                assert!((sig.component(AgentId(a), Signal::Acc, axis)[k] - aa).abs() < 1e-12);
            }
        }
    }
}

#[test]
fn an_iteration_fills_only_the_signals_the_tape_reads() {
    // reach_avoid reads positions only; a speed limit in the mission adds velocities.
    let (m, t) = spec("reach_avoid", Some(2));
    let starts = plan::starts::resolve(&m, 3).unwrap();
    let p = Problem::new(&m, &t, starts.clone()).unwrap();
    assert_eq!(p.loaded_signals(), [true, false, false]);
    let src = std::fs::read_to_string(crate::common::root("specs/reach_avoid.stl"))
        .unwrap()
        .replace(
            "mission (forall d in uav: reach_avoid(d))",
            "mission (forall d in uav: reach_avoid(d) && always[0, T] norm(d.vel) <= 1)",
        );
    let (m2, t2) = mission_of(&src, Some(2));
    let p2 = Problem::new(&m2, &t2, starts).unwrap();
    assert_eq!(p2.loaded_signals(), [true, true, false]);

    // The marked signals are written as `fill_agent` writes them, the others left alone.
    let mut y = p.hover();
    for (i, v) in y.iter_mut().enumerate() {
        *v += 0.05 * ((i * 5 % 13) as f64 - 6.0);
    }
    let per = 9 * p.map.samples;
    let mut full = vec![f64::NAN; per];
    p.fill_agent(&y[..3 * p.n1()], &mut full);
    let mut part = vec![7.0; per];
    p.fill_agent_only(&y[..3 * p.n1()], &mut part, [true, false, true]);
    let s3 = 3 * p.map.samples;
    assert!(full.iter().all(|x| x.is_finite()));
    assert_eq!(part[..s3], full[..s3]);
    assert!(part[s3..2 * s3].iter().all(|x| *x == 7.0));
    assert_eq!(part[2 * s3..], full[2 * s3..]);
}

#[test]
fn waypoint_gradient_is_l_transpose_times_the_adjoint() {
    // Lᵀ∇ against central finite differences of the smooth robustness in the waypoints.
    let (m, t) = spec("reach_avoid", Some(2));
    let starts = plan::starts::resolve(&m, 5).unwrap();
    let p = Problem::new(&m, &t, starts).unwrap();
    let n1 = p.n1();
    let mut y = p.hover();
    for (i, v) in y.iter_mut().enumerate() {
        if i % n1 != 0 {
            *v += 0.05 * (i % n1) as f64 * if i % 2 == 0 { 1.0 } else { -1.0 };
        }
    }
    let k = 10.0;
    let mut ev = Evaluator::new(&t);
    let mut grad = Signals::zeros(2, p.map.samples);
    ev.gradient(&p.signals(&y), k, &mut grad);
    let mut g = vec![0.0; 3 * n1];
    let mut only = vec![0.0; 3 * n1];
    let loaded = p.loaded_signals();
    assert_eq!(
        loaded,
        [true, false, false],
        "reach_avoid reads positions only"
    );
    for a in 0..2 {
        p.pull_gradient(a, &grad, &mut g);
        // From the signals the tape reads only: the same bits (the others' gradient is 0) ...
        p.pull_gradient_only(a, &grad, &mut only, loaded);
        assert!(g.iter().zip(&only).all(|(x, y)| x.to_bits() == y.to_bits()));
        // ... and they are not read: a velocity gradient there would change the whole pull.
        let mut vel = grad.clone();
        vel.data[a * 9 * p.map.samples + 3 * p.map.samples + 5] = 1.0;
        p.pull_gradient_only(a, &vel, &mut only, loaded);
        assert!(g.iter().zip(&only).all(|(x, y)| x.to_bits() == y.to_bits()));
        let mut all = vec![0.0; 3 * n1];
        p.pull_gradient(a, &vel, &mut all);
        assert!(all != g, "the velocity gradient counts in the whole pull");
        for c in (0..3 * n1).filter(|c| c % n1 != 0) {
            let i = a * 3 * n1 + c;
            let h = 1e-6;
            let mut yp = y.clone();
            yp[i] += h;
            let fp = ev.smooth(&p.signals(&yp), k);
            yp[i] -= 2.0 * h;
            let fm = ev.smooth(&p.signals(&yp), k);
            let fd = (fp - fm) / (2.0 * h);
            assert!(
                (fd - g[c]).abs() <= 1e-6 * (1.0 + fd.abs()),
                "agent {a} coordinate {c}: adjoint {} vs finite differences {fd}",
                g[c]
            );
        }
    }
}

#[test]
fn random_starts_are_deterministic_separated_and_outside_except() {
    let (m, _) = spec("reach_avoid", Some(8));
    let a = plan::starts::resolve(&m, 42).unwrap();
    assert_eq!(a, plan::starts::resolve(&m, 42).unwrap());
    assert_ne!(a, plan::starts::resolve(&m, 43).unwrap());
    let region = |n: &str| {
        m.regions
            .iter()
            .find(|r| r.name.as_deref() == Some(n))
            .unwrap()
            .shape
    };
    for (i, p) in a.iter().enumerate() {
        assert!(region("arena").robustness(p) >= 0.0);
        assert!(region("U").robustness(p) < 0.0 && region("G").robustness(p) < 0.0);
        for q in &a[..i] {
            assert!((p - q).amax() >= m.planner.start_separation);
        }
    }
    // A start region entirely inside an excepted one is refused by `check`...
    let out = stlc::compile(
        "region A = box([0,0,0],[1,1,1]); agent a { start in A except A; } mission eventually[0,2] (a in A);",
        &Default::default(),
    );
    assert_eq!(
        out.diagnostics[0].code,
        stlc::diag::Code::StartOutsideWorkspace
    );
    // ... and one that two excepted regions cover together cannot be sampled: an error from
    // the planner, not a hang.
    let (m, _) = mission_of(
        "region A = box([0,0,0],[1,1,1]); agent a { start in A except box([0,0,0],[0.5,1,1]), box([0.5,0,0],[1,1,1]); } mission eventually[0,2] (a in A);",
        None,
    );
    let e = plan::starts::resolve(&m, 1).unwrap_err();
    assert!(e.to_string().contains("`a`"), "{e}");
}

#[test]
fn a_start_outside_the_workspace_is_an_error() {
    // (A fixed start outside is already rejected by the checker; starts given from outside,
    // as `--starts` does, are checked here.)
    let (m, t) = mission_of(
        "region A = box([0,0,0],[1,1,1]); planner { workspace = box([0,0,0],[2,2,2]); }
         agent a { start = [1, 0, 0]; } mission eventually[0,2] (a in A);",
        None,
    );
    let e = Problem::new(&m, &t, vec![Vector3::new(3.0, 0.0, 0.0)])
        .err()
        .expect("rejected");
    assert!(e.to_string().contains("outside the workspace"), "{e}");
}

#[test]
fn a_start_on_the_workspace_boundary_is_fine() {
    // Taking off from the floor, z = 0 = the workspace's lower bound.
    let (m, t) = mission_of(
        "region A = box([1,1,1],[1.5,1.5,1.5]); planner { workspace = box([0,0,0],[2,2,2]); }
         agent a { start = [0.2, 0.2, 0]; } mission eventually[0,4] (a in A);",
        None,
    );
    let (plan, _) = run(&m, &t, 1, &Settings::default());
    assert!(plan.robustness > 0.0, "{}", plan.robustness);
}

/// The plans of one seed on `threads[0]` and on `threads[1]` threads, settings `base`
/// otherwise; the waypoints, the robustness and the length of the history must agree.
fn plans_on_threads(
    name: &str,
    agents: usize,
    seed: u64,
    base: Settings,
    threads: [usize; 2],
) -> (plan::Plan, plan::Plan) {
    let (m, t) = spec(name, Some(agents));
    let [a, b] = threads.map(|threads| {
        run(
            &m,
            &t,
            seed,
            &Settings {
                threads,
                ..base.clone()
            },
        )
        .0
    });
    assert_eq!(a.waypoints, b.waypoints);
    assert_eq!(a.robustness.to_bits(), b.robustness.to_bits());
    assert_eq!(a.history.len(), b.history.len());
    (a, b)
}

#[test]
fn same_seed_same_plan_whatever_the_threads() {
    let base = Settings {
        max_iter: 40,
        ..Settings::default()
    };
    plans_on_threads("reach_avoid", 4, 7, base, [1, 3]);
}

#[test]
fn swarm_plan_is_the_same_on_one_and_two_threads() {
    // Two threads share the steps, the signals and the adjoint (each half of the wanted
    // agents on a thread of its own): the whole run, every iteration, is the same.
    let (a, b) = plans_on_threads("swarm", 16, 1, Settings::default(), [1, 2]);
    assert!(a.robustness > 0.0);
    for (x, y) in a.history.iter().zip(&b.history) {
        assert_eq!(x.robustness.to_bits(), y.robustness.to_bits());
        assert_eq!(x.smooth_robustness.to_bits(), y.smooth_robustness.to_bits());
    }
}

#[test]
fn swarm_plan_is_the_same_on_more_threads_than_cores() {
    // Seven of the eight threads wait for work without sleeping while the run goes on
    // (`awake`); they must neither change the plan nor keep the run from finishing.
    let base = Settings {
        max_iter: 60,
        ..Settings::default()
    };
    plans_on_threads("swarm", 16, 2, base, [1, 8]);
}

#[test]
fn with_threads_the_progress_callback_runs_on_the_callers_thread_and_stops_at_its_iterate() {
    // Python checks for Ctrl-C in its callback, which works on the main thread only; and a
    // callback that asks to stop gets no iterate after that one.
    let (m, t) = spec("swarm", Some(16));
    let starts = plan::starts::resolve(&m, 1).unwrap();
    let p = Problem::new(&m, &t, starts).unwrap();
    let s = Settings {
        threads: 2,
        ..Settings::default()
    };
    let here = std::thread::current().id();
    let mut calls = 0;
    let plan = plan::fbdl::plan(&p, &s, &Schedule::default_for(&m), &mut |pr| {
        assert_eq!(
            std::thread::current().id(),
            here,
            "a callback on another thread"
        );
        calls += 1;
        if pr.iter >= 12 {
            std::ops::ControlFlow::Break(())
        } else {
            std::ops::ControlFlow::Continue(())
        }
    })
    .unwrap();
    assert_eq!((calls, plan.iterations), (13, 12));
}

#[test]
fn every_projection_is_counted_by_how_it_was_solved() {
    // Algorithm 1 alone: each iteration projects 3 axes for each agent of its group (two of
    // the four).
    let (m, t) = spec("reach_avoid", Some(4));
    for projector in [
        plan::qp::Projector::ActiveSet,
        plan::qp::Projector::Clarabel,
    ] {
        let s = Settings {
            max_iter: 30,
            restarts: 0,
            k_steps: 0,
            projector,
            ..Settings::default()
        };
        let (plan, _) = run(&m, &t, 3, &s);
        let p = &plan.projections;
        assert_eq!(p.total(), 3 * 2 * plan.iterations, "{p:?}");
        assert!(p.fallbacks.is_empty(), "{p:?}");
        match projector {
            plan::qp::Projector::ActiveSet => {
                assert_eq!(p.clarabel, 0);
                assert!(p.active_set > 0, "{p:?}");
            }
            plan::qp::Projector::Clarabel => assert_eq!(p.clarabel, p.total()),
        }
    }
}

#[test]
fn both_projectors_plan_the_same_first_iterations() {
    // The projections agree to clarabel's accuracy, so the first iterates do too (later ones
    // drift apart: the iteration is chaotic).
    let (m, t) = spec("reach_avoid", Some(2));
    let s = |projector| Settings {
        max_iter: 3,
        restarts: 0,
        k_steps: 0,
        projector,
        ..Settings::default()
    };
    let (a, _) = run(&m, &t, 1, &s(plan::qp::Projector::ActiveSet));
    let (b, _) = run(&m, &t, 1, &s(plan::qp::Projector::Clarabel));
    for (wa, wb) in a
        .waypoints
        .iter()
        .flatten()
        .zip(b.waypoints.iter().flatten())
    {
        for l in 0..3 {
            assert!((wa[l] - wb[l]).abs() < 1e-5, "{wa:?} vs {wb:?}");
        }
    }
}

#[test]
fn the_best_iterate_is_kept_and_reported() {
    let (m, t) = spec("reach_avoid", Some(2));
    let s = Settings {
        max_iter: 60,
        ..Settings::default()
    };
    let (plan, _) = run(&m, &t, 2, &s);
    let best = plan
        .history
        .iter()
        .map(|h| h.robustness)
        .fold(f64::NEG_INFINITY, f64::max);
    assert_eq!(plan.robustness, best);
    assert_eq!(plan.history[plan.best_iter].robustness, best);
    let mut ev = Evaluator::new(&t);
    assert_eq!(ev.exact(&plan.signals), plan.robustness);
    assert!((plan.delta - t.delta(s.k)).abs() == 0.0);
}

#[test]
fn reach_avoid_two_agents_solves_on_several_seeds() {
    let (m, t) = spec("reach_avoid", Some(2));
    for seed in 1..=3 {
        let (plan, _) = run(&m, &t, seed, &Settings::default());
        assert!(plan.robustness > 0.0, "seed {seed}: {}", plan.robustness);
        assert!(plan.t_sat.is_some() && plan.sat_iter.is_some());
    }
}

#[test]
fn reach_avoid_until_solves() {
    let (m, t) = spec("reach_avoid_until", None);
    let (plan, _) = run(&m, &t, 1, &Settings::default());
    assert!(plan.robustness > 0.0, "{}", plan.robustness);
}

#[test]
fn an_impossible_mission_is_reported_unsatisfied() {
    // The goal is 10 m away and the horizon 2 s at 0.75 m/s.
    let (m, t) = mission_of(
        "region G = box([10,10,1],[11,11,2]); agent a { start = [0, 0, 1]; }
         mission eventually[0,2] (a in G);",
        None,
    );
    let s = Settings {
        max_iter: 100,
        ..Settings::default()
    };
    let (plan, _) = run(&m, &t, 1, &s);
    assert!(plan.robustness < 0.0);
    assert!(plan.t_sat.is_none());
    // Without rescue restarts it is one run: the improvement restarts wait for a
    // satisfying plan.
    let one = Settings {
        restarts: 0,
        k_steps: 0,
        improve: 4,
        ..s
    };
    let (plan, _) = run(&m, &t, 1, &one);
    assert_eq!(plan.iterations, 100);
}

#[test]
fn plan_cli_writes_a_plan_that_eval_reproduces() {
    let d = tmpdir("eval");
    let out = d.join("plan.json");
    let o = stlc_cli(&[
        "plan",
        "specs/reach_avoid.stl",
        "--agents",
        "2",
        "--seed",
        "4",
        "--out",
        out.to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{stdout}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    for want in [
        "satisfied",
        "robustness",
        "T_sat",
        "T_term",
        "uav[1]",
        "uav[2]",
        "peak",
    ] {
        assert!(stdout.contains(want), "{want} missing from\n{stdout}");
    }
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(doc["solver"], "fbdl");
    assert_eq!(doc["seed"], 4);
    assert_eq!(doc["satisfied"], true);
    assert_eq!(doc["agents"].as_array().unwrap().len(), 2);
    assert_eq!(doc["agents"][0]["waypoints"].as_array().unwrap().len(), 9);
    assert_eq!(doc["agents"][0]["p"].as_array().unwrap().len(), 161);
    assert_eq!(doc["history"][0]["iter"], 0);
    assert_eq!(
        doc["history"].as_array().unwrap().len() as u64,
        doc["iterations"].as_u64().unwrap() + 1
    );
    let e = stlc_cli(&[
        "eval",
        "specs/reach_avoid.stl",
        out.to_str().unwrap(),
        "--agents",
        "2",
        "--json",
    ]);
    assert_eq!(e.status.code(), Some(0));
    let ev: serde_json::Value = serde_json::from_slice(&e.stdout).unwrap();
    assert_eq!(
        ev["robustness"].as_f64().unwrap().to_bits(),
        doc["robustness"].as_f64().unwrap().to_bits()
    );

    // --starts replays the starts of the plan: the same plan (the seed still draws the
    // restarts' initial points).
    let starts: Vec<serde_json::Value> = doc["agents"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| a["start"].clone())
        .collect();
    let sfile = d.join("starts.json");
    std::fs::write(&sfile, serde_json::json!({ "starts": starts }).to_string()).unwrap();
    let out2 = d.join("plan2.json");
    let o = stlc_cli(&[
        "plan",
        "specs/reach_avoid.stl",
        "--agents",
        "2",
        "--starts",
        sfile.to_str().unwrap(),
        "--seed",
        "4",
        "--out",
        out2.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0));
    let doc2: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out2).unwrap()).unwrap();
    assert_eq!(
        doc2["agents"][1]["waypoints"],
        doc["agents"][1]["waypoints"]
    );
}

#[test]
fn plan_cli_errors_and_exit_codes() {
    let d = tmpdir("errors");
    // Unsatisfiable: exit 3, and the best plan is still written.
    let f = d.join("far.stl");
    std::fs::write(&f, "region G = box([10,10,1],[11,11,2]); agent a { start = [0, 0, 1]; } mission eventually[0,2] (a in G);").unwrap();
    let out = d.join("far.json");
    let o = stlc_cli(&[
        "plan",
        f.to_str().unwrap(),
        "--max-iter",
        "20",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(3));
    assert!(String::from_utf8_lossy(&o.stdout).contains("NOT satisfied"));
    assert!(out.exists());
    // A start outside the workspace: exit 2 naming the agent.
    let f = d.join("outside.stl");
    std::fs::write(&f, "region G = box([1,1,1],[2,2,2]); planner { workspace = G; } agent a { start = [1.5, 1.5, 1.5]; } mission eventually[0,2] (a in G);").unwrap();
    let s = d.join("outside.json");
    std::fs::write(&s, r#"{"starts": [[0, 0, 1]]}"#).unwrap();
    let o = stlc_cli(&["plan", f.to_str().unwrap(), "--starts", s.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("`a`") && err.contains("outside the workspace"),
        "{err}"
    );
    // Bad options.
    for bad in [
        &["plan", "specs/reach_avoid.stl", "--groups", "9"][..],
        &["plan", "specs/reach_avoid.stl", "--alpha", "0"],
        &["plan", "specs/reach_avoid.stl", "--block", "0"],
        &["plan", "specs/reach_avoid.stl", "--max-iter", "0"],
        &["plan", "specs/reach_avoid.stl", "--gamma", "1.5"],
        &["plan", "no/such/file.stl"],
    ] {
        let o = stlc_cli(bad);
        assert_eq!(
            o.status.code(),
            Some(2),
            "{bad:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(!String::from_utf8_lossy(&o.stderr).contains("panicked"));
    }
    // Starts that do not match the agents.
    let s = d.join("starts.json");
    std::fs::write(&s, r#"{"starts": [[0, 0, 1]]}"#).unwrap();
    let o = stlc_cli(&[
        "plan",
        "specs/reach_avoid.stl",
        "--starts",
        s.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("4 agents"));
}
