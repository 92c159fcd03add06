//! The centralized baseline, FBDL's multi-start, the benchmark's instances and summary, and
//! `stlc bench`.

use super::common::{stlc_cli, tmpdir};
use stlc::bench;
use stlc::plan::Solver;
use stlc::plan::{self, Problem, Settings};

/// Runs `f` on instance `seed` of `suite` (one study), with its problem and its default
/// schedule.
fn on_instance<R>(
    suite: &str,
    seed: u64,
    f: impl FnOnce(&bench::Instance, &Problem, &plan::Schedule) -> R,
) -> R {
    let study = &bench::suite(suite).unwrap()[0];
    let inst = bench::instance(study, seed).unwrap();
    let p = Problem::new(&inst.mission, &inst.tape, inst.starts.clone()).unwrap();
    let sched = plan::Schedule::default_for(&inst.mission);
    f(&inst, &p, &sched)
}

/// `b`'s history begins with all of `a`'s (same iterations, same exact robustness bits).
fn assert_starts_with(b: &plan::Plan, a: &plan::Plan) {
    let key = |h: &plan::HistoryEntry| (h.iter, h.robustness.to_bits());
    assert!(
        b.history.len() >= a.history.len()
            && a.history
                .iter()
                .map(key)
                .eq(b.history[..a.history.len()].iter().map(key))
    );
}

/// One run of the centralized `algorithm` from hover: no restarts, no finishing phase.
fn one_run(algorithm: plan::Algorithm) -> plan::SqpSettings {
    plan::SqpSettings {
        algorithm,
        max_iter: algorithm.default_max_iter(),
        restarts: 0,
        improve: 0,
        finish: 0,
        ..Default::default()
    }
}

#[test]
fn centralized_solves_reach_avoid_to_a_local_optimum_within_the_limits() {
    let study = &bench::suite("reach_avoid:2").unwrap()[0];
    let inst = bench::instance(study, 1).unwrap();
    let p = Problem::new(&inst.mission, &inst.tape, inst.starts.clone()).unwrap();
    // One run of each algorithm, as the paper's baseline: no restarts, no finishing phase.
    for algorithm in [plan::Algorithm::Sqp, plan::Algorithm::Spg] {
        let plan = plan::central::plan(&p, &one_run(algorithm), &mut plan::quiet).unwrap();
        assert!(plan.robustness > 0.0, "{algorithm:?}: {}", plan.robustness);
        assert!(
            matches!(
                plan.stop,
                plan::StopReason::Converged
                    | plan::StopReason::LineSearch
                    | plan::StopReason::Stalled
            ),
            "{algorithm:?}: {:?} after {} iterations",
            plan.stop,
            plan.iterations
        );
        assert_eq!(plan.qp_failures.total(), 0);
        assert!(plan.t_sat.is_some());
        assert_eq!(plan.phases.len(), 1);
        let iters: Vec<usize> = plan.history.iter().map(|h| h.iter).collect();
        assert_eq!(iters, (0..=plan.iterations).collect::<Vec<_>>());
        super::plan::assert_flyable(&inst.mission, &p, &plan);
        match algorithm {
            // Monotone: every accepted step increased the smooth robustness (Armijo).
            plan::Algorithm::Sqp => {
                for w in plan.history.windows(2) {
                    assert!(
                        w[1].smooth_robustness > w[0].smooth_robustness,
                        "{:?} -> {:?}",
                        w[0],
                        w[1]
                    );
                }
            }
            // Non-monotone: each accepted step is above the lowest of the last MEMORY values.
            plan::Algorithm::Spg => {
                let m = plan::central::SPG_MEMORY;
                let h = &plan.history;
                for i in 1..h.len() {
                    let low = h[i.saturating_sub(m)..i]
                        .iter()
                        .map(|e| e.smooth_robustness)
                        .fold(f64::INFINITY, f64::min);
                    assert!(h[i].smooth_robustness >= low, "iteration {i}: {:?}", h[i]);
                }
                // Not merely non-monotone: the smooth robustness rose overall.
                assert!(h.last().unwrap().smooth_robustness > h[0].smooth_robustness + 1.0);
            }
        }
    }
}

#[test]
fn spg_is_as_good_as_sqp_at_a_fraction_of_the_qp_time() {
    // reach_avoid D = 4, seed 1: both algorithms from hover alone. SPG's iterations cost one
    // projection per block instead of an interior-point QP of the fleet.
    let study = &bench::suite("reach_avoid:4").unwrap()[0];
    let inst = bench::instance(study, 1).unwrap();
    let p = Problem::new(&inst.mission, &inst.tape, inst.starts.clone()).unwrap();
    let run = |algorithm| plan::central::plan(&p, &one_run(algorithm), &mut plan::quiet).unwrap();
    let (sqp, spg) = (run(plan::Algorithm::Sqp), run(plan::Algorithm::Spg));
    assert!(sqp.satisfied() && spg.satisfied());
    assert!(
        spg.robustness >= sqp.robustness - 0.02,
        "SPG {} against SQP {}",
        spg.robustness,
        sqp.robustness
    );
    // Projections are counted, QPs are not: SPG solved 3 per agent and iteration (and one
    // more trial when it stopped at a first-order point).
    let n = spg.projections.total();
    assert!(
        (3 * 4 * spg.iterations..=3 * 4 * (spg.iterations + 1)).contains(&n),
        "{n}"
    );
    assert_eq!(sqp.projections.total(), 0);
}

#[test]
fn restarts_rescue_instances_the_plain_algorithm_misses() {
    // reach_avoid_until, seeds 10 and 18: Algorithm 1 alone with the paper's alpha = 1e-3
    // stalls just below 0 (-0.0013 and -0.0003 when this was written); continuation and
    // restarts go on until satisfied.
    let mut missed = 0;
    for seed in [10, 18] {
        on_instance("reach_avoid_until", seed, |inst, p, sched| {
            let plain = Settings {
                alpha: 1e-3,
                restarts: 0,
                k_steps: 0,
                improve: 0,
                seed,
                ..Settings::default()
            };
            let a = plan::fbdl::plan(p, &plain, sched, &mut plan::quiet).unwrap();
            let multi = Settings {
                alpha: 1e-3,
                seed,
                improve: 0,
                ..Settings::default()
            };
            let b = plan::fbdl::plan(p, &multi, sched, &mut plan::quiet).unwrap();
            if a.robustness <= 0.0 {
                missed += 1;
                assert!(b.robustness > 0.0, "seed {seed}: {}", b.robustness);
                assert!(b.iterations > a.iterations);
                // The first run is Algorithm 1 itself: the same iterates.
                assert_starts_with(&b, &a);
                super::plan::assert_flyable(&inst.mission, p, &b);
            } else {
                // Nothing runs after a satisfied plan: the same plan.
                assert_eq!(a.robustness.to_bits(), b.robustness.to_bits());
            }
        });
    }
    assert!(
        missed > 0,
        "Algorithm 1 alone satisfied both: pick other instances"
    );
}

#[test]
fn improvement_restarts_follow_a_satisfying_run_and_keep_the_best_plan() {
    // reach_avoid_until, seed 20: the first run satisfies the mission with 0.095 (when this
    // was written); the improvement restarts find 0.188.
    on_instance("reach_avoid_until", 20, |inst, p, sched| {
        let with = |improve| Settings {
            seed: 20,
            improve,
            ..Settings::default()
        };
        let a = plan::fbdl::plan(p, &with(0), sched, &mut plan::quiet).unwrap();
        let b = plan::fbdl::plan(p, &with(4), sched, &mut plan::quiet).unwrap();
        assert!(a.robustness > 0.0, "{}", a.robustness);
        assert!(
            b.robustness > a.robustness + 0.01,
            "{} vs {}",
            b.robustness,
            a.robustness
        );
        // The first run is the same; the restarts come after it, and the best is kept.
        assert_starts_with(&b, &a);
        assert!(b.best_iter >= a.history.len());
        assert_eq!(b.history[b.best_iter].robustness, b.robustness);
        super::plan::assert_flyable(&inst.mission, p, &b);
    });
}

#[test]
fn the_centralized_solver_improves_a_satisfying_plan_too() {
    // reach_avoid D = 2, seed 5: SPG from hover satisfies the mission with 0.149 (when this
    // was written); its improvement restarts, from FBDL's restart points, find 0.195.
    let study = &bench::suite("reach_avoid:2").unwrap()[0];
    let inst = bench::instance(study, 5).unwrap();
    let p = Problem::new(&inst.mission, &inst.tape, inst.starts.clone()).unwrap();
    let with = |improve| plan::SqpSettings {
        improve,
        seed: 5,
        finish: 0,
        ..Default::default()
    };
    let a = plan::central::plan(&p, &with(0), &mut plan::quiet).unwrap();
    let b = plan::central::plan(&p, &with(4), &mut plan::quiet).unwrap();
    assert!(a.satisfied(), "{}", a.robustness);
    assert!(
        b.robustness > a.robustness + 0.01,
        "{} vs {}",
        b.robustness,
        a.robustness
    );
    assert_eq!(a.phases.len(), 1);
    assert_eq!(b.phases.len(), 5);
    assert!(b.phases.iter().all(|ph| ph.solver == "centralized"));
    assert_starts_with(&b, &a);
    assert_eq!(b.history[b.best_iter].robustness, b.robustness);
    super::plan::assert_flyable(&inst.mission, &p, &b);
}

#[test]
fn sqp_is_the_last_attempt_when_every_spg_run_ends_unsatisfied() {
    // reach_avoid_until, seed 95: SPG from hover and from all 20 restart points ends
    // unsatisfied (from hover exactly 0, the others between -0.0032 and -7e-16 when this was
    // written); SQP from hover finds 0.0034. (Seed 10 did this until the smooth robustness's
    // own `exp`, 2026-12-22: a tie at -4e-16 that the new bits break.)
    on_instance("reach_avoid_until", 95, |inst, p, _| {
        let s = plan::SqpSettings {
            seed: 95,
            finish: 0,
            ..Default::default()
        };
        let b = plan::central::plan(p, &s, &mut plan::quiet).unwrap();
        let runs = plan::DEFAULT_RESTARTS + 1;
        assert_eq!(b.phases.len(), runs + 1, "{:?}", b.phases);
        assert!(b.phases[..runs].iter().all(|ph| ph.robustness <= 0.0));
        assert!(b.phases[runs].robustness > 0.0, "{:?}", b.phases[runs]);
        assert_eq!(b.robustness, b.phases[runs].robustness);
        assert!(b.phases.iter().all(|ph| ph.solver == "centralized"));
        super::plan::assert_flyable(&inst.mission, p, &b);
        // Without restarts there is no last attempt either.
        let plain = plan::central::plan(
            p,
            &plan::SqpSettings {
                restarts: 0,
                ..s.clone()
            },
            &mut plan::quiet,
        )
        .unwrap();
        assert_eq!(plain.phases.len(), 1);
        assert!(plain.robustness <= 0.0);
    });
}

#[test]
fn the_finishing_phase_raises_the_exact_robustness_and_keeps_the_plan_flyable() {
    // reach_avoid_until, seed 13: FBDL (with its restarts) ends at 0.033 when this was
    // written; the per-agent finishing phase raises it to 0.070.
    on_instance("reach_avoid_until", 13, |inst, p, sched| {
        let s = Settings {
            seed: 13,
            ..Settings::default()
        };
        let method = |finish| plan::Method::Fbdl {
            settings: Settings {
                finish,
                ..s.clone()
            },
            schedule: sched.clone(),
            polish: plan::Polish::Never,
            sqp: Default::default(),
        };
        let a = plan::solve(p, &method(0), &mut plan::quiet).unwrap();
        let b = plan::solve(p, &method(plan::DEFAULT_FINISH), &mut plan::quiet).unwrap();
        assert!(
            b.robustness > a.robustness + 0.01,
            "{} vs {}",
            b.robustness,
            a.robustness
        );
        // FBDL's part is the same; the phase follows it, one history entry per sweep, and
        // never lowers the robustness from sweep to sweep.
        assert_starts_with(&b, &a);
        assert_eq!(b.phases.len(), 2);
        let fields =
            |ph: &plan::Phase| (ph.solver, ph.iterations, ph.stop, ph.robustness.to_bits());
        assert_eq!(fields(&b.phases[0]), fields(&a.phases[0]));
        assert_eq!(b.phases[1].solver, plan::finish::PHASE);
        assert_eq!(b.phases[1].robustness, b.robustness);
        assert!(b.phases[1].iterations >= 1);
        assert_eq!(b.iterations, a.iterations + b.phases[1].iterations);
        assert_eq!(b.history.len(), b.iterations + 1);
        let tail = &b.history[a.history.len() - 1..];
        for w in tail.windows(2) {
            assert!(w[1].robustness >= w[0].robustness, "{w:?}");
        }
        assert!(!b.polished());
        super::plan::assert_flyable(&inst.mission, p, &b);
    });
}

/// Every millisecond of every agent's trajectory is inside the workspace (to 1e-9 m).
fn assert_inside_between_samples(m: &stlc::sema::Mission, p: &Problem, plan: &plan::Plan) {
    let Some((lo, hi)) = m.planner.workspace else {
        return;
    };
    let per = (m.planner.tau / 1e-3).round() as usize;
    for (i, w) in plan.waypoints.iter().enumerate() {
        for l in 0..3 {
            let col: Vec<f64> = w.iter().map(|q| q[l]).collect();
            p.map.sample_fine(&col, per, |t, x, _, _| {
                assert!(
                    x >= lo[l] - 1e-9 && x <= hi[l] + 1e-9,
                    "agent {i} axis {l}: {x} at t = {t}"
                );
            });
        }
    }
}

#[test]
fn the_finishing_phase_tightens_the_workspace_only_where_a_step_leaves_it() {
    let phase = |study: &str, seed: u64, s: Settings| {
        on_instance(study, seed, |inst, p, sched| {
            let first = plan::fbdl::plan(p, &s, sched, &mut plan::quiet).unwrap();
            let mut y = p.flat(&first.waypoints);
            let mut go = |_: f64, _: f64| std::ops::ControlFlow::Continue(());
            let each: Vec<Vec<usize>> = (0..p.agents()).map(|a| vec![a]).collect();
            let done = plan::finish::finish(p, &mut y, &each, 30, 50.0, 1, None, &mut go).unwrap();
            let mut finished = first.clone();
            finished.waypoints = p.waypoints_of(&y);
            assert_inside_between_samples(&inst.mission, p, &finished);
            let r = stlc::ir::Evaluator::new(p.tape).exact(&p.signals(&y));
            (done.tightened, r)
        })
    };
    // reach_avoid D = 2, seed 4 (the export test's plan): a step puts samples on a face and
    // the trajectory bulges out between them, so that set goes over to the tightened rows.
    let s = Settings {
        seed: 4,
        max_iter: 300,
        finish: 0,
        ..Settings::default()
    };
    let (tightened, _) = phase("reach_avoid:2", 4, s);
    assert!(tightened >= 1, "{tightened}");
    // reach_avoid_until, seed 12: no step leaves the workspace, so the plain rows stay and
    // the phase ends at 0.168110 (with the rows always tightened it stopped at 0.168105,
    // below the reference's 0.1681067).
    let s = Settings {
        seed: 12,
        finish: 0,
        ..Settings::default()
    };
    let (tightened, r) = phase("reach_avoid_until", 12, s);
    assert_eq!(tightened, 0);
    assert!(r > 0.168107, "{r}");
}

#[test]
fn the_finishing_phase_moves_only_the_agents_of_its_sets() {
    // One set with agent 0 only: agent 1's waypoints are untouched, agent 0's lowest term
    // rises (reach_avoid:2, seed 3, from FBDL's first satisfying run).
    on_instance("reach_avoid:2", 3, |_, p, sched| {
        let s = Settings {
            seed: 3,
            improve: 0,
            finish: 0,
            ..Settings::default()
        };
        let first = plan::fbdl::plan(p, &s, sched, &mut plan::quiet).unwrap();
        let mut y = p.flat(&first.waypoints);
        let before = y.clone();
        let mut go = |_: f64, _: f64| std::ops::ControlFlow::Continue(());
        let done = plan::finish::finish(p, &mut y, &[vec![0]], 30, 50.0, 1, None, &mut go).unwrap();
        let per = y.len() / 2;
        assert_eq!(y[per..], before[per..]);
        assert!(done.steps >= 1 && done.kept <= done.steps, "{done:?}");
        let exact = |y: &[f64]| stlc::ir::Evaluator::new(p.tape).exact(&p.signals(y));
        assert!(exact(&y) >= exact(&before));
        for w in done.history.windows(2) {
            assert!(w[1].0 >= w[0].0, "{:?}", done.history);
        }
        // No sweeps, no change.
        let mut z = before.clone();
        let none = plan::finish::finish(p, &mut z, &[vec![0]], 0, 50.0, 1, None, &mut go).unwrap();
        assert_eq!((none.sweeps, z == before), (0, true));
    });
}

#[test]
fn the_centralized_solver_restarts_while_unsatisfied() {
    // reach_avoid_until, seed 4: from hover the centralized solver ends unsatisfied (when
    // this was written); its multi-start satisfies it (0.23) from FBDL's restart points.
    on_instance("reach_avoid_until", 4, |inst, p, _| {
        let sqp = |restarts| plan::SqpSettings {
            algorithm: plan::Algorithm::Sqp,
            max_iter: plan::central::DEFAULT_MAX_ITER,
            restarts,
            improve: 0,
            seed: 4,
            finish: 0,
            ..Default::default()
        };
        let a = plan::central::plan(p, &sqp(0), &mut plan::quiet).unwrap();
        let b = plan::central::plan(p, &sqp(10), &mut plan::quiet).unwrap();
        assert!(
            a.robustness <= 0.0,
            "pick another instance: {}",
            a.robustness
        );
        assert!(b.robustness > 0.0, "{}", b.robustness);
        assert!(b.phases.len() >= 2 && b.phases.iter().all(|ph| ph.solver == "centralized"));
        assert!(!b.polished());
        assert_starts_with(&b, &a);
        super::plan::assert_flyable(&inst.mission, p, &b);
    });
}

#[test]
fn until_instances_put_the_uav_nearer_to_g_second() {
    let study = &bench::suite("reach_avoid_until").unwrap()[0];
    let mut swapped = 0;
    for seed in 1..=20 {
        let inst = bench::instance(study, seed).unwrap();
        let g = inst
            .mission
            .regions
            .iter()
            .find(|r| r.name.as_deref() == Some("G"))
            .unwrap();
        // Outside G, so the signed robustness is minus a distance (inf-norm-like for boxes);
        // compare Euclidean distances to the box.
        let dist = |p: &nalgebra::Vector3<f64>| {
            let (lo, hi) = g.shape.bounding_box();
            nalgebra::Vector3::from_fn(|l, _| (lo[l] - p[l]).max(0.0).max(p[l] - hi[l])).norm()
        };
        assert!(
            dist(&inst.starts[1]) <= dist(&inst.starts[0]),
            "seed {seed}"
        );
        let plain = stlc::plan::starts::resolve(&inst.mission, seed).unwrap();
        if plain[0] != inst.starts[0] {
            assert_eq!((plain[0], plain[1]), (inst.starts[1], inst.starts[0]));
            swapped += 1;
        }
    }
    assert!(swapped > 0 && swapped < 20, "{swapped}");
}

#[test]
fn suites_and_the_summary_table() {
    let names = |s: &str| {
        bench::suite(s)
            .unwrap()
            .iter()
            .map(|x| (x.name, x.agents, x.runs))
            .collect::<Vec<_>>()
    };
    assert_eq!(
        names("reach_avoid"),
        [
            ("reach_avoid", Some(2), 20),
            ("reach_avoid", Some(4), 20),
            ("reach_avoid", Some(8), 20)
        ]
    );
    assert_eq!(names("paper").len(), 5);
    assert_eq!(
        names("scale"),
        [
            ("swarm", Some(16), 1),
            ("swarm", Some(64), 1),
            ("swarm", Some(256), 1),
            ("swarm", Some(1024), 1)
        ]
    );
    assert_eq!(names("scale:1024"), [("swarm", Some(1024), 1)]);
    assert_eq!(
        names("crowded"),
        [
            ("reach_avoid", Some(16), 3),
            ("reach_avoid", Some(32), 3),
            ("reach_avoid", Some(64), 3)
        ]
    );
    assert_eq!(names("crowded:64"), [("reach_avoid", Some(64), 3)]);
    let err = |s: &str| bench::suite(s).unwrap_err();
    assert!(err("surveillance:4").contains("has a fixed fleet"));
    assert!(err("nope").contains("unknown suite `nope`"));
    assert!(err("reach_avoid:0").contains("from 1 to 4096"));
    assert!(err("reach_avoid:5000").contains("from 1 to 4096"));
    assert!(err("scale:two").contains("from 1 to 4096"));

    assert_eq!(bench::mean_std(&[]), None);
    let (m, s) = bench::mean_std(&[1.0, 2.0, 3.0, 4.0]).unwrap();
    assert!((m - 2.5).abs() < 1e-15 && (s - (5.0f64 / 3.0).sqrt()).abs() < 1e-12);

    let run = |solver: Solver, seed, rob: f64, t_sat: Option<f64>| bench::Run {
        study: "reach_avoid".into(),
        spec: "specs/reach_avoid.stl".into(),
        agents: 2,
        solver: solver.name().into(),
        seed,
        starts: vec![[0.0; 3]; 2],
        satisfied: rob > 0.0,
        robustness: rob,
        smooth_robustness: rob,
        t_sat_s: t_sat,
        t_term_s: 1.0 + seed as f64,
        iterations: 100,
        subproblems_s: 0.25 * (1.0 + seed as f64),
        evaluation_s: 0.5 * (1.0 + seed as f64),
        finishing_s: 0.1 * (1.0 + seed as f64),
        stop: "Stalled".into(),
        replay: String::new(),
    };
    let runs = [
        run(Solver::Fbdl, 1, 0.2, Some(0.1)),
        run(Solver::Centralized, 1, 0.3, Some(0.2)),
        run(Solver::Fbdl, 2, -0.1, None),
        run(Solver::Centralized, 2, 0.1, Some(0.4)),
    ];
    let rows = bench::summarize(&runs);
    assert_eq!(rows.len(), 2);
    assert_eq!(
        (rows[0].solver.as_str(), rows[0].runs, rows[0].satisfied),
        ("fbdl", 2, 1)
    );
    assert_eq!(rows[0].t_sat, Some((0.1, 0.0)));
    assert!((rows[0].robustness.0 - 0.05).abs() < 1e-15);
    assert_eq!(rows[0].t_term.0, 2.5);
    // 5 s over 200 iterations; a quarter in the subproblems, half in the tape, a tenth in the
    // finishing phase.
    assert!((rows[0].ms_per_iteration - 25.0).abs() < 1e-12);
    assert!((rows[0].shares.0 - 0.25).abs() < 1e-12 && (rows[0].shares.1 - 0.5).abs() < 1e-12);
    assert!((rows[0].shares.2 - 0.1).abs() < 1e-12);
    let t = bench::table(&rows);
    let lines: Vec<&str> = t.lines().collect();
    assert_eq!(lines.len(), 4, "{t}");
    assert!(lines[0].starts_with("| study | D | solver | T_sat (s) | paper |"));
    assert!(
        lines[2].contains("| reach_avoid | 2 | fbdl | 0.100 ± 0.000 (of 1) | 0.084 (1.19×) |"),
        "{}",
        lines[2]
    );
    assert!(
        lines[2].ends_with("| 25.000 (25%, 50%, 10%) | 1/2 |"),
        "{}",
        lines[2]
    );
    assert!(lines[3].contains("| 0.209 (0.96×) |"), "{}", lines[3]);
}

#[test]
fn bench_cli_runs_both_solvers_on_the_same_starts_and_replays() {
    let d = tmpdir("bench");
    // One run of reach_avoid D = 2 from seed 3, with `extra` options, written to `out`.
    let bench = |extra: &[&str], out: &std::path::Path| {
        let mut args = vec!["bench", "reach_avoid:2", "--runs", "1", "--seed", "3"];
        args.extend(extra);
        args.extend(["--out", out.to_str().unwrap()]);
        stlc_cli(&args)
    };
    let out = d.join("results.json");
    let o = bench(&[], &out);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{stdout}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(stdout.contains("wall clock of the whole solve"), "{stdout}");
    assert!(stdout.contains("| reach_avoid | 2 | fbdl |"), "{stdout}");
    assert!(
        stdout.contains("| reach_avoid | 2 | centralized |"),
        "{stdout}"
    );
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let runs = doc["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 2);
    assert_eq!(runs[0]["starts"], runs[1]["starts"]);
    assert_eq!(runs[0]["seed"], 3);
    assert_eq!(runs[0]["solver"], "fbdl");
    assert_eq!(runs[1]["solver"], "centralized");

    // The run's starts replayed through `stlc plan --starts` give the same plan.
    for r in runs {
        let sfile = d.join("starts.json");
        std::fs::write(
            &sfile,
            serde_json::json!({"starts": r["starts"]}).to_string(),
        )
        .unwrap();
        let plan = d.join("plan.json");
        let o = stlc_cli(&[
            "plan",
            "specs/reach_avoid.stl",
            "--agents",
            "2",
            "--seed",
            "3",
            "--starts",
            sfile.to_str().unwrap(),
            "--solver",
            r["solver"].as_str().unwrap(),
            "--polish",
            "never",
            "--out",
            plan.to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(0));
        let p: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&plan).unwrap()).unwrap();
        assert_eq!(p["solver"], r["solver"]);
        assert_eq!(
            p["robustness"].as_f64().unwrap().to_bits(),
            r["robustness"].as_f64().unwrap().to_bits(),
            "{}",
            r["solver"]
        );
        assert_eq!(p["iterations"], r["iterations"]);
    }

    let o = stlc_cli(&["bench", "reach_avoid:two"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&o.stderr)
            .contains("`reach_avoid:two`: the fleet size must be a whole number")
    );
    let o = stlc_cli(&["bench", "--runs", "0"]);
    assert_eq!(o.status.code(), Some(2));

    // `--improve 0`: the first satisfying run alone (fewer iterations), and the replay says
    // so (the default is not spelled out).
    let out0 = d.join("improve0.json");
    let o = bench(&["--solver", "fbdl", "--improve", "0"], &out0);
    assert_eq!(o.status.code(), Some(0));
    let doc0: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out0).unwrap()).unwrap();
    let (none, four) = (&doc0["runs"][0], &runs[0]);
    assert!(
        none["replay"].as_str().unwrap().ends_with("--improve 0"),
        "{}",
        none["replay"]
    );
    assert!(!four["replay"].as_str().unwrap().contains("--improve"));
    assert!(four["iterations"].as_u64() > none["iterations"].as_u64());
    // `--finish 0`: the same FBDL runs without the finishing phase, which never lowers the
    // robustness; the replay says so.
    let out_f = d.join("finish0.json");
    let o = bench(&["--solver", "fbdl", "--finish", "0"], &out_f);
    assert_eq!(o.status.code(), Some(0));
    let doc_f: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out_f).unwrap()).unwrap();
    let unfinished = &doc_f["runs"][0];
    assert!(
        unfinished["replay"]
            .as_str()
            .unwrap()
            .ends_with("--finish 0"),
        "{}",
        unfinished["replay"]
    );
    assert!(!four["replay"].as_str().unwrap().contains("--finish"));
    assert!(four["robustness"].as_f64() >= unfinished["robustness"].as_f64());
    assert!(four["iterations"].as_u64() > unfinished["iterations"].as_u64());
}

#[test]
fn polish_continues_fbdl_and_never_loses_robustness() {
    on_instance("reach_avoid:2", 3, |inst, p, sched| {
        let s = Settings {
            seed: 3,
            ..Settings::default()
        };
        let first = plan::fbdl::plan(p, &s, sched, &mut plan::quiet).unwrap();
        let polished = plan::central::polish(
            p,
            first.clone(),
            &plan::central::SqpSettings::default(),
            &mut plan::quiet,
        )
        .unwrap();
        assert!(polished.robustness >= first.robustness);
        assert!(polished.iterations > first.iterations);
        assert_eq!(polished.t_sat, first.t_sat);
        assert!(polished.t_term > first.t_term);
        let iters: Vec<usize> = polished.history.iter().map(|h| h.iter).collect();
        assert_eq!(iters, (0..=polished.iterations).collect::<Vec<_>>());
        super::plan::assert_flyable(&inst.mission, p, &polished);
        let mut ev = stlc::ir::Evaluator::new(&inst.tape);
        assert_eq!(ev.exact(&polished.signals), polished.robustness);
    });
}

#[test]
fn an_unsatisfied_fbdl_plan_gets_a_last_polish_by_default() {
    let d = tmpdir("rescue");
    let spec = d.join("far.stl");
    // The goal is 10 m away and the horizon 2 s at 0.75 m/s: nothing satisfies it.
    std::fs::write(
        &spec,
        "region G = box([10,10,1],[11,11,2]); agent a { start = [0, 0, 1]; }\nmission eventually[0,2] (a in G);\n",
    )
    .unwrap();
    let out = d.join("plan.json");
    let run = |extra: &[&str]| {
        let mut args = vec![
            "plan",
            spec.to_str().unwrap(),
            "--max-iter",
            "50",
            "--restarts",
            "1",
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let o = stlc_cli(&args);
        let doc: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
        (
            o.status.code(),
            String::from_utf8_lossy(&o.stdout).into_owned(),
            doc,
        )
    };
    let (code, stdout, doc) = run(&[]);
    assert_eq!(code, Some(3), "{stdout}");
    assert!(stdout.contains("fbdl + centralized polish"), "{stdout}");
    assert_eq!(doc["polish"], true);
    assert_eq!(doc["satisfied"], false);
    let (code, stdout, doc) = run(&["--polish", "never"]);
    assert_eq!(code, Some(3));
    assert!(!stdout.contains("polish"), "{stdout}");
    assert_eq!(doc["polish"], false);
    // `--polish` alone is `always`.
    let (code, _, doc) = run(&["--polish"]);
    assert_eq!(code, Some(3));
    assert_eq!(doc["polish"], true);
}

#[test]
fn the_finishing_phase_is_the_same_when_it_solves_ahead_on_two_threads() {
    // swarm D = 8 from a short FBDL run: the same waypoints and the same record of the phase
    // with two threads, where a share of the steps (8 of 21 when written) took the answer
    // solved beside the step before theirs.
    on_instance("scale:8", 1, |_, p, sched| {
        let s = Settings {
            seed: 1,
            max_iter: 200,
            finish: 0,
            improve: 0,
            ..Settings::default()
        };
        let first = plan::fbdl::plan(p, &s, sched, &mut plan::quiet).unwrap();
        let each: Vec<Vec<usize>> = (0..p.agents()).map(|a| vec![a]).collect();
        let run = |threads: usize| {
            let mut y = p.flat(&first.waypoints);
            let mut go = |_: f64, _: f64| std::ops::ControlFlow::Continue(());
            let done = plan::finish::finish(p, &mut y, &each, 30, 50.0, threads, None, &mut go);
            (y, done.unwrap())
        };
        let (y1, one) = run(1);
        let (y2, two) = run(2);
        let bits = |y: &[f64]| y.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&y1), bits(&y2));
        assert_eq!(one.ahead, 0);
        assert!(one.steps >= 8, "{one:?}");
        assert!(
            2 * two.ahead >= one.steps / 2,
            "{} of {}",
            two.ahead,
            one.steps
        );
        let plain = plan::finish::Finished { ahead: 0, ..two };
        assert_eq!(one, plain);
    });
}
