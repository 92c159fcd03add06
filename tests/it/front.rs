//! The planner's front door as both front ends use it: [`plan::Request`], interrupting a solve
//! from its progress callback, trajectories from arrays, the lowest conjuncts.

use std::ops::ControlFlow;
use stlc::diag::Code;
use stlc::ir::{Evaluator, Smoothing};
use stlc::plan::{self, Method, Problem, Request, Solver, StopReason};

fn spec(name: &str, agents: Option<usize>) -> (stlc::sema::Mission, stlc::ir::Tape) {
    let src = std::fs::read_to_string(crate::common::root(&format!("specs/{name}.stl"))).unwrap();
    let m = stlc::compile(&src, &stlc::sema::Options { agents })
        .mission
        .unwrap();
    let t = stlc::ir::lower(&m, Smoothing::Lse).unwrap();
    (m, t)
}

#[test]
fn the_default_request_is_the_documented_default() {
    let (m, _) = spec("reach_avoid", Some(4));
    let Method::Fbdl {
        settings,
        schedule,
        polish,
        sqp,
    } = Request::default().method(&m).unwrap()
    else {
        panic!("FBDL is the default solver");
    };
    assert_eq!(
        settings,
        plan::Settings {
            k: m.planner.k.unwrap_or(stlc::ir::DEFAULT_K),
            seed: m.planner.seed.unwrap_or(1),
            ..plan::Settings::default()
        }
    );
    assert_eq!(schedule, plan::Schedule::default_for(&m));
    assert_eq!(polish, plan::Polish::Unsatisfied);
    assert_eq!(sqp.algorithm, plan::Algorithm::Spg);
    assert_eq!(sqp.max_iter, plan::central::DEFAULT_SPG_MAX_ITER);
    assert_eq!(sqp.improve, plan::DEFAULT_IMPROVE);
    let sqp_polish = Request {
        central: plan::Algorithm::Sqp,
        ..Request::default()
    };
    match sqp_polish.method(&m).unwrap() {
        Method::Fbdl { sqp, .. } => {
            assert_eq!(sqp.algorithm, plan::Algorithm::Sqp);
            assert_eq!(sqp.max_iter, plan::central::DEFAULT_MAX_ITER);
        }
        _ => panic!("still FBDL"),
    }
    let central = Request {
        solver: Solver::Centralized,
        max_iter: Some(7),
        k: Some(80.0),
        ..Request::default()
    };
    match central.method(&m).unwrap() {
        Method::Centralized(s) => {
            assert_eq!((s.max_iter, s.k), (7, 80.0));
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_bad_request_names_its_setting() {
    let (m, _) = spec("reach_avoid", Some(4));
    for (r, setting) in [
        (
            Request {
                groups: Some(5),
                ..Request::default()
            },
            "groups",
        ),
        (
            Request {
                block: 0,
                ..Request::default()
            },
            "block",
        ),
        (
            Request {
                alpha: f64::NAN,
                ..Request::default()
            },
            "alpha",
        ),
        (
            Request {
                k: Some(-1.0),
                ..Request::default()
            },
            "k",
        ),
        (
            Request {
                threads: Some(0),
                ..Request::default()
            },
            "threads",
        ),
    ] {
        match r.method(&m) {
            Err(plan::PlanError::Invalid { setting: s, rule }) => {
                assert_eq!(s, setting, "{rule}")
            }
            other => panic!("{setting}: {other:?}"),
        }
    }
    let e = Request {
        groups: Some(5),
        ..Request::default()
    }
    .method(&m)
    .unwrap_err();
    assert_eq!(
        e.to_string(),
        "`groups` must be between 1 and 4 (the agents), found 5"
    );
}

/// Plans reach_avoid with a callback that stops after `at` iterations.
fn interrupted(solver: Solver, polish: plan::Polish, at: usize) -> plan::Plan {
    let (m, t) = spec("reach_avoid", Some(2));
    let starts = plan::starts::resolve(&m, 3).unwrap();
    let p = Problem::new(&m, &t, starts).unwrap();
    let method = Request {
        solver,
        polish,
        threads: Some(1),
        ..Request::default()
    }
    .method(&m)
    .unwrap();
    let mut calls = 0;
    let plan = plan::solve(&p, &method, &mut |pr| {
        calls += 1;
        assert_eq!(
            pr.iter + 1,
            calls,
            "one call per iterate, the initial point first"
        );
        if pr.iter >= at {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    })
    .unwrap();
    assert_eq!(calls, at + 1, "no iterate after the callback asked to stop");
    plan
}

#[test]
fn a_callback_can_stop_either_solver_and_gets_the_best_plan_so_far() {
    for solver in Solver::ALL {
        let plan = interrupted(solver, plan::Polish::Always, 7);
        assert_eq!(plan.stop, StopReason::Interrupted, "{solver:?}");
        assert_eq!(plan.iterations, 7);
        assert_eq!(
            plan.phases.len(),
            1,
            "an interrupted FBDL run is not polished"
        );
        let best = plan
            .history
            .iter()
            .map(|h| h.robustness)
            .fold(f64::NEG_INFINITY, f64::max);
        assert_eq!(plan.robustness, best, "{solver:?}");
    }
    // Stopping at the initial point: no iteration at all.
    let plan = interrupted(Solver::Fbdl, plan::Polish::Never, 0);
    assert_eq!((plan.iterations, plan.stop), (0, StopReason::Interrupted));
}

#[test]
fn a_time_budget_keeps_improving_until_it_is_used_up() {
    let (m, t) = spec("reach_avoid", Some(2));
    let starts = plan::starts::resolve(&m, 3).unwrap();
    let p = Problem::new(&m, &t, starts).unwrap();
    let request = Request {
        polish: plan::Polish::Never,
        threads: Some(1),
        improve: 0,
        finish: 0,
        ..Request::default()
    };
    let plain = plan::solve(&p, &request.method(&m).unwrap(), &mut plan::quiet).unwrap();
    assert!(plain.satisfied(), "the plain run stops once satisfied");
    let budget = 1.0;
    let anytime = Request {
        time_budget: Some(budget),
        ..request.clone()
    };
    let more = plan::solve(&p, &anytime.method(&m).unwrap(), &mut plan::quiet).unwrap();
    assert_eq!(more.stop, StopReason::TimeBudget);
    assert!(more.t_term >= budget);
    assert!(
        more.iterations > plain.iterations,
        "satisfied, it went on: {} iterations against {}",
        more.iterations,
        plain.iterations
    );
    assert!(more.robustness >= plain.robustness);
    // With the finishing phase the runs use their share of the budget, the phase at most the
    // rest (it ends earlier when it converges).
    let finished = Request {
        finish: plan::DEFAULT_FINISH,
        ..anytime.clone()
    };
    let f = plan::solve(&p, &finished.method(&m).unwrap(), &mut plan::quiet).unwrap();
    assert_eq!(f.stop, StopReason::TimeBudget);
    assert_eq!(f.phases.last().unwrap().solver, plan::finish::PHASE);
    let runs = f.t_term - f.phases.last().unwrap().time_s;
    assert!(runs >= budget * plan::RUN_SHARE && runs < budget, "{runs}");
    assert!(f.t_term <= budget + 0.05, "{}", f.t_term);
    // The centralized solver stops at its budget too (or converges before it).
    let central = Request {
        solver: Solver::Centralized,
        time_budget: Some(0.05),
        ..request.clone()
    };
    let c = plan::solve(&p, &central.method(&m).unwrap(), &mut plan::quiet).unwrap();
    assert!(
        c.stop == StopReason::TimeBudget || c.t_term < 0.05,
        "{:?} after {} s",
        c.stop,
        c.t_term
    );
    // ... and, like FBDL, goes on from restart points after a satisfying run until it is used.
    let central = Request {
        solver: Solver::Centralized,
        ..request.clone()
    };
    let once = plan::solve(&p, &central.method(&m).unwrap(), &mut plan::quiet).unwrap();
    assert!(
        once.satisfied() && once.phases.len() == 1,
        "{:?}",
        once.phases
    );
    let anytime = Request {
        time_budget: Some(0.5),
        ..central
    };
    let c = plan::solve(&p, &anytime.method(&m).unwrap(), &mut plan::quiet).unwrap();
    assert_eq!(c.stop, StopReason::TimeBudget);
    assert!(c.phases.len() > 1 && c.t_term >= 0.5, "{:?}", c.phases);
    assert!(c.robustness >= once.robustness);
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let r = Request {
            time_budget: Some(bad),
            ..Request::default()
        };
        match r.method(&m) {
            Err(plan::PlanError::Invalid { setting, .. }) => assert_eq!(setting, "time_budget"),
            other => panic!("{bad}: {other:?}"),
        }
    }
}

/// A plan's samples as the arrays numpy would hold: `[agent][sample][axis]`.
fn arrays_of(sig: &stlc::ir::Signals, signal: stlc::sema::Signal) -> Vec<f64> {
    let mut out = Vec::new();
    for a in 0..sig.agents {
        for k in 0..sig.samples {
            for ax in stlc::sema::Axis::ALL {
                out.push(sig.component(stlc::sema::AgentId(a), signal, ax)[k]);
            }
        }
    }
    out
}

#[test]
fn arrays_read_as_the_json_file_does() {
    use stlc::sema::Signal;
    let (m, t) = spec("reach_avoid", Some(2));
    let starts = plan::starts::resolve(&m, 3).unwrap();
    let p = Problem::new(&m, &t, starts).unwrap();
    let method = Request {
        max_iter: Some(20),
        restarts: 0,
        k_steps: 0,
        polish: plan::Polish::Never,
        ..Request::default()
    }
    .method(&m)
    .unwrap();
    let plan = plan::solve(&p, &method, &mut plan::quiet).unwrap();
    let doc = plan::file::plan_file("x.stl", 3, &m, &p, &method, &plan);
    let json = serde_json::to_string(&doc).unwrap();
    let from_json = stlc::traj::parse(&json, &m, &t).unwrap();
    let (pos, vel, acc) = (
        arrays_of(&plan.signals, Signal::Pos),
        arrays_of(&plan.signals, Signal::Vel),
        arrays_of(&plan.signals, Signal::Acc),
    );
    let x = stlc::traj::Arrays {
        agents: 2,
        samples: t.samples(),
        p: &pos,
        v: Some(&vel),
        a: Some(&acc),
    };
    assert_eq!(stlc::traj::from_arrays(&x, &m, &t).unwrap(), from_json);

    let codes = |x: &stlc::traj::Arrays| -> Vec<Code> {
        stlc::traj::from_arrays(x, &m, &t)
            .unwrap_err()
            .into_iter()
            .map(|e| e.code)
            .collect()
    };
    assert_eq!(
        codes(&stlc::traj::Arrays { agents: 3, ..x }),
        [Code::TrajAgent]
    );
    assert_eq!(
        codes(&stlc::traj::Arrays {
            samples: 10,
            p: &pos[..2 * 10 * 3],
            ..x
        }),
        [Code::TrajShort]
    );
    let mut nan = pos.clone();
    nan[5] = f64::NAN;
    nan[9] = f64::INFINITY;
    let e = stlc::traj::from_arrays(&stlc::traj::Arrays { p: &nan, ..x }, &m, &t).unwrap_err();
    assert_eq!(e.len(), 2);
    assert_eq!(
        e[0].message,
        "positions[0, 1, 2] is NaN, not a finite number"
    );
    assert_eq!(
        codes(&stlc::traj::Arrays { p: &pos[1..], ..x }),
        [Code::TrajRagged]
    );
    // A mission that reads velocities needs them.
    let vm = stlc::compile(
        "agent a { start = [0, 0, 0]; }\nmission always[0, 1] a.vel.x <= 1;\n",
        &Default::default(),
    )
    .mission
    .unwrap();
    let vt = stlc::ir::lower(&vm, Smoothing::Lse).unwrap();
    let one = vec![0.0; vt.samples() * 3];
    let e = stlc::traj::from_arrays(
        &stlc::traj::Arrays {
            agents: 1,
            samples: vt.samples(),
            p: &one,
            v: None,
            a: None,
        },
        &vm,
        &vt,
    )
    .unwrap_err();
    assert_eq!(e[0].code, Code::TrajMissingSignal);
    assert_eq!(
        e[0].message,
        "the mission uses `a.vel`, but no velocities are given"
    );
}

#[test]
fn lowest_conjuncts_are_sorted_and_attained_where_they_say() {
    let (m, t) = spec("reach_avoid", Some(4));
    let starts = plan::starts::resolve(&m, 1).unwrap();
    let p = Problem::new(&m, &t, starts).unwrap();
    let sig = p.signals(&p.hover());
    let mut ev = Evaluator::new(&t);
    let exact = ev.exact(&sig);
    let all = stlc::ir::eval::lowest_conjuncts(&ev, usize::MAX);
    assert_eq!(all.len(), t.conjuncts().len());
    assert!(all.len() > 3);
    assert_eq!(all[0].value, exact, "the lowest conjunct is the robustness");
    assert!(all.windows(2).all(|w| w[0].value <= w[1].value));
    let three = stlc::ir::eval::lowest_conjuncts(&ev, 3);
    assert_eq!(three[..], all[..3]);
    for l in &all {
        assert!(l.sample < t.samples());
        let want = if l.conjunct.text.contains("norm_inf") {
            2
        } else {
            1
        };
        assert_eq!(l.agents.len(), want, "{}", l.conjunct.text);
        for a in &l.agents {
            assert!(
                l.conjunct.text.contains(&m.agents[a.0].name),
                "{}",
                l.conjunct.text
            );
        }
    }
}

#[test]
fn plan_json_eval_json_and_the_summary_name_the_same_lowest_terms() {
    let dir = crate::common::tmpdir("front-lowest");
    let plan = dir.join("plan.json");
    let out = crate::common::stlc_cli(&[
        "plan",
        "specs/reach_avoid.stl",
        "--agents",
        "3",
        "--seed",
        "2",
        "--max-iter",
        "40",
        "--restarts",
        "0",
        "--polish",
        "never",
        "--out",
        plan.to_str().unwrap(),
    ]);
    let summary = String::from_utf8(out.stdout).unwrap();
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&plan).unwrap()).unwrap();
    let lowest = doc["lowest"].as_array().unwrap();
    assert_eq!(lowest.len(), plan::file::LOWEST_TERMS);
    assert_eq!(lowest[0]["robustness"], doc["robustness"]);
    let values: Vec<f64> = lowest
        .iter()
        .map(|l| l["robustness"].as_f64().unwrap())
        .collect();
    assert!(values.windows(2).all(|w| w[0] <= w[1]));
    let eval = crate::common::stlc_cli(&[
        "eval",
        "specs/reach_avoid.stl",
        plan.to_str().unwrap(),
        "--json",
    ]);
    let ev: serde_json::Value = serde_json::from_slice(&eval.stdout).unwrap();
    assert_eq!(ev["lowest"], doc["lowest"]);
    // The summary's first line of them names the lowest term, its agent and time.
    let line = summary
        .lines()
        .find(|l| l.starts_with("lowest terms"))
        .unwrap();
    let term = lowest[0]["term"].as_str().unwrap();
    assert!(line.contains(term), "{line}");
    let agents: Vec<&str> = lowest[0]["agents"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| a.as_str().unwrap())
        .collect();
    assert!(
        line.contains(&format!("({}; t = ", agents.join(", "))),
        "{line}"
    );
}

#[test]
fn the_time_budget_flag() {
    let out = crate::common::stlc_cli(&[
        "plan",
        "specs/reach_avoid.stl",
        "--agents",
        "2",
        "--time-budget",
        "300ms",
        "--polish",
        "never",
    ]);
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("stopped: time budget used up"), "{text}");
    assert_eq!(out.status.code(), Some(0));
    for bad in ["0s", "-1", "abc", "1e400s", "5h"] {
        let out = crate::common::stlc_cli(&["plan", "specs/reach_avoid.stl", "--time-budget", bad]);
        assert_eq!(out.status.code(), Some(2), "{bad}");
        let err = String::from_utf8(out.stderr).unwrap();
        assert!(err.contains("expected a positive duration"), "{bad}: {err}");
    }
}
