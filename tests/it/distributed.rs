//! Distributed FBDL in memory: one thread per agent over [`plan::peer::loopback`] links puts
//! together the in-process plan bit for bit, and messages follow the coupling.

use std::ops::ControlFlow;
use std::time::Duration;
use stlc::ir::Smoothing;
use stlc::plan::peer::{self, Kind, Message, PeerOptions, Report};
use stlc::plan::{self, Problem, Schedule, Settings, StopReason};

fn compile(src: &str, agents: Option<usize>) -> (stlc::sema::Mission, stlc::ir::Tape) {
    let m = stlc::compile(src, &stlc::sema::Options { agents })
        .mission
        .expect("compiles");
    let t = stlc::ir::lower(&m, Smoothing::Lse).unwrap();
    (m, t)
}

fn spec(name: &str, agents: Option<usize>) -> (stlc::sema::Mission, stlc::ir::Tape) {
    let src = std::fs::read_to_string(crate::common::root(&format!("specs/{name}.stl"))).unwrap();
    compile(&src, agents)
}

/// Three agents, each with its own goal, and a separation between the two named in `pair`.
fn three_agents(pair: &str) -> (stlc::sema::Mission, stlc::ir::Tape) {
    let src = format!(
        "region G = box([1.5, 1.5, 0.5], [2, 2, 1]);
         planner {{ tau = 1s; dt = 50ms; vel = [-0.75, 0.75]; acc = [-1, 1]; }}
         agent a {{ start = [0, 0, 1]; }}
         agent b {{ start = [0, 1, 1]; }}
         agent c {{ start = [1, 0, 1]; }}
         mission (eventually[0, 6] (a in G)) && (eventually[0, 6] (b in G))
             && (eventually[0, 6] (c in G)) && always[0, 6] dist_inf({pair}) >= 0.2;"
    );
    compile(&src, None)
}

fn opts() -> PeerOptions {
    PeerOptions {
        mission: 42,
        peer_timeout: Duration::from_secs(20),
    }
}

/// Every agent of `p` in its own thread over loopback links; their reports.
fn run_threads(p: &Problem, s: &Settings, sched: &Schedule) -> Vec<Report> {
    run_over(p, s, sched, peer::loopback(&p.tape.coupling(), p.agents()))
}

/// Every agent of `p` in its own thread over `links`; their reports.
fn run_over(
    p: &Problem,
    s: &Settings,
    sched: &Schedule,
    links: Vec<peer::Loopback>,
) -> Vec<Report> {
    std::thread::scope(|scope| {
        let handles: Vec<_> = links
            .into_iter()
            .enumerate()
            .map(|(me, mut link)| {
                scope.spawn(move || {
                    peer::run(p, s, sched, me, &mut link, &opts(), &mut plan::quiet).unwrap()
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    })
}

fn same_plan(a: &plan::Plan, b: &plan::Plan, what: &str) {
    assert_eq!(a.robustness.to_bits(), b.robustness.to_bits(), "{what}");
    assert_eq!(
        a.smooth_robustness.to_bits(),
        b.smooth_robustness.to_bits(),
        "{what}"
    );
    assert_eq!(a.waypoints, b.waypoints, "{what}");
    assert_eq!(
        (a.iterations, a.best_iter, a.sat_iter, a.stop),
        (b.iterations, b.best_iter, b.sat_iter, b.stop),
        "{what}"
    );
    assert_eq!(a.history.len(), b.history.len(), "{what}");
    for (x, y) in a.history.iter().zip(&b.history) {
        assert_eq!(x.robustness.to_bits(), y.robustness.to_bits(), "{what}");
        assert_eq!(
            x.smooth_robustness.to_bits(),
            y.smooth_robustness.to_bits(),
            "{what}"
        );
    }
    assert_eq!(a.projections, b.projections, "{what}");
    assert_eq!(a.qp_failures, b.qp_failures, "{what}");
}

#[test]
fn agents_in_threads_make_the_in_process_plan_bit_for_bit() {
    for (name, agents, settings) in [
        ("reach_avoid", Some(2), Settings::default()),
        ("reach_avoid", Some(4), Settings::default()),
        ("reach_avoid_until", None, Settings::default()),
        (
            "surveillance",
            None,
            Settings {
                max_iter: 300,
                budget: 300,
                ..Settings::default()
            },
        ),
        ("swarm", Some(6), Settings::default()),
        // Continuation and restarts: every agent must restart at the same iterations.
        (
            "reach_avoid",
            Some(4),
            Settings {
                max_iter: 40,
                patience: 10,
                k_steps: 1,
                restarts: 2,
                budget: 400,
                ..Settings::default()
            },
        ),
    ] {
        let (m, t) = spec(name, agents);
        let starts = plan::starts::resolve(&m, 5).unwrap();
        let p = Problem::new(&m, &t, starts).unwrap();
        // One improvement restart (at 2k, then refined) is enough to follow them all.
        let s = Settings {
            k: m.planner.k.unwrap_or(stlc::ir::DEFAULT_K),
            improve: settings.improve.min(1),
            ..settings
        };
        for sched in [
            Schedule::default_for(&m),
            Schedule::split(p.agents(), p.agents(), 1),
        ] {
            let what = format!("{name} {agents:?} {:?} {:?}", s.k_steps, sched.groups);
            let local = plan::fbdl::plan(&p, &s, &sched, &mut plan::quiet).unwrap();
            let reports = run_threads(&p, &s, &sched);
            let joined = peer::assemble(&p, s.k, &reports).unwrap().0;
            same_plan(&joined, &local, &what);
            for r in &reports {
                assert!(r.complete(), "{what}");
                assert_eq!(
                    r.robustness.to_bits(),
                    local.robustness.to_bits(),
                    "{what}: every agent knows the final robustness"
                );
            }
        }
    }
}

#[test]
fn sub_fleets_that_share_no_term_exchange_no_waypoints() {
    let src = "
        region arena = box([-2, -2, 0], [2, 2, 2]);
        region G = box([1.5, 1.5, 0.5], [2, 2, 1]);
        region H = box([-2, -2, 0.5], [-1.5, -1.5, 1]);
        planner { tau = 1s; dt = 50ms; vel = [-0.75, 0.75]; acc = [-1, 1]; workspace = arena; }
        fleet red[3] { start in arena except G, H; }
        fleet blue[3] { start in arena except G, H; }
        mission (forall d in red: eventually[0, 8] (d in G))
            && (forall d in blue: eventually[0, 8] (d in H))
            && (forall pair (a, b) in red: always[0, 8] dist_inf(a, b) >= 0.2)
            && (forall pair (a, b) in blue: always[0, 8] dist_inf(a, b) >= 0.2);";
    let (m, t) = compile(src, None);
    let c = t.coupling();
    assert!(c.conjunction);
    let starts = plan::starts::resolve(&m, 1).unwrap();
    let p = Problem::new(&m, &t, starts).unwrap();
    let s = Settings::default();
    let sched = Schedule::default_for(&m);
    let reports = run_threads(&p, &s, &sched);
    let local = plan::fbdl::plan(&p, &s, &sched, &mut plan::quiet).unwrap();
    same_plan(
        &peer::assemble(&p, s.k, &reports).unwrap().0,
        &local,
        "sub-fleets",
    );
    for r in &reports {
        let fleet = |a: usize| a / 3;
        assert!(
            !r.traffic.heard.is_empty(),
            "{} heard its own fleet",
            r.name
        );
        for &from in r.traffic.heard.keys() {
            assert_eq!(
                fleet(from as usize),
                fleet(r.agent),
                "{} heard {from}",
                r.name
            );
        }
        assert_eq!(
            r.neighbours
                .iter()
                .map(|&b| fleet(b))
                .filter(|&f| f != fleet(r.agent))
                .count(),
            0
        );
        assert_eq!(r.traffic.uncoupled, 0);
    }
}

#[test]
fn a_mission_that_is_no_conjunction_couples_everyone_it_reads() {
    let src = "
        region G = box([1.5, 1.5, 0.5], [2, 2, 1]);
        planner { tau = 1s; dt = 50ms; vel = [-0.75, 0.75]; acc = [-1, 1]; }
        agent a { start = [0, 0, 1]; }
        agent b { start = [0, 1, 1]; }
        agent c { start = [1, 0, 1]; }
        mission eventually[0, 6] ((a in G) || (b in G) || (c in G));";
    let (m, t) = compile(src, None);
    let c = t.coupling();
    assert!(!c.conjunction);
    assert_eq!(c.neighbours[0].len(), 2);
    let p = Problem::new(&m, &t, plan::starts::resolve(&m, 1).unwrap()).unwrap();
    let s = Settings::default();
    let sched = Schedule::default_for(&m);
    let reports = run_threads(&p, &s, &sched);
    let local = plan::fbdl::plan(&p, &s, &sched, &mut plan::quiet).unwrap();
    same_plan(
        &peer::assemble(&p, s.k, &reports).unwrap().0,
        &local,
        "disjunction",
    );
}

#[test]
fn messages_round_trip_and_bad_bytes_are_refused() {
    let m = Message {
        kind: Kind::Terms,
        mission: 0xdead_beef,
        from: 3,
        seq: 77,
        ints: vec![1, 5],
        values: vec![0.25, -1.5, f64::INFINITY, 1e-300],
    };
    let b = m.encode();
    assert_eq!(Message::decode(&b).unwrap(), m);
    for cut in [0, 10, b.len() - 1] {
        assert!(Message::decode(&b[..cut]).is_err(), "cut at {cut}");
    }
    let mut longer = b.clone();
    longer.push(0);
    assert!(Message::decode(&longer).is_err());
    let mut bad_kind = b.clone();
    bad_kind[5] = 9;
    assert!(Message::decode(&bad_kind).unwrap_err().contains("kind"));
    let mut huge = b.clone();
    huge[32..36].copy_from_slice(&u32::MAX.to_le_bytes());
    assert!(Message::decode(&huge).is_err(), "a count beyond the bytes");
}

#[test]
fn junk_other_missions_and_uncoupled_senders_are_dropped_and_counted() {
    let (m, t) = three_agents("a, b");
    let p = Problem::new(&m, &t, plan::starts::resolve(&m, 1).unwrap()).unwrap();
    let s = Settings {
        max_iter: 30,
        budget: 30,
        ..Settings::default()
    };
    let sched = Schedule::default_for(&m);
    let local = plan::fbdl::plan(&p, &s, &sched, &mut plan::quiet).unwrap();
    let links = peer::loopback(&t.coupling(), 3);
    // Before anyone runs, agent c's inbox gets junk, another mission's waypoints and
    // waypoints from a (which c is not coupled with).
    let wp = |mission, from| Message {
        kind: Kind::Waypoints,
        mission,
        from,
        seq: 1,
        ints: vec![],
        values: vec![0.0; 3 * p.n1()],
    };
    links[0].inject(2, b"garbage".to_vec());
    links[0].inject(2, wp(7, 0).encode());
    links[0].inject(2, wp(42, 0).encode());
    links[0].inject(2, wp(42, 9).encode());
    let reports = run_over(&p, &s, &sched, links);
    let c = &reports[2];
    assert_eq!(
        (
            c.traffic.malformed,
            c.traffic.other_mission,
            c.traffic.uncoupled
        ),
        (2, 1, 1)
    );
    assert!(c.traffic.heard.is_empty(), "c is coupled with no one");
    same_plan(
        &peer::assemble(&p, s.k, &reports).unwrap().0,
        &local,
        "with junk",
    );
}

#[test]
fn a_silent_peer_ends_the_run_with_the_best_plan_so_far() {
    let (m, t) = spec("reach_avoid", Some(2));
    let p = Problem::new(&m, &t, plan::starts::resolve(&m, 5).unwrap()).unwrap();
    let s = Settings::default();
    let sched = Schedule::default_for(&m);
    let mut links = peer::loopback(&t.coupling(), 2);
    let _silent = links.pop();
    let mut link = links.pop().unwrap();
    let o = PeerOptions {
        peer_timeout: Duration::from_millis(300),
        ..opts()
    };
    let t0 = std::time::Instant::now();
    let r = peer::run(&p, &s, &sched, 0, &mut link, &o, &mut |_| {
        ControlFlow::Continue(())
    })
    .unwrap();
    assert!(t0.elapsed() < Duration::from_secs(3));
    assert_eq!(r.stop, StopReason::PeerLost.name());
    assert!(!r.complete());
    let lost = r.lost.unwrap();
    assert!(
        lost.contains(&p.names[1]) && lost.contains("peer timeout"),
        "{lost}"
    );
    assert_eq!(
        r.waypoints.len(),
        p.n1(),
        "the best iterate it knew: the hover point"
    );
}

#[test]
fn a_restricted_evaluator_told_its_foreign_terms_is_the_whole_evaluator() {
    let (m, t) = three_agents("a, c");
    let p = Problem::new(&m, &t, plan::starts::resolve(&m, 1).unwrap()).unwrap();
    let sig = p.signals(&p.hover());
    let k = 10.0;
    let mut full = stlc::ir::Evaluator::new(&t);
    let exact = full.exact(&sig);
    let terms = full.terms();
    let ex: Vec<f64> = terms.iter().map(|s| full.value(*s, 0)).collect();
    let mut g_full = stlc::ir::Signals::zeros(3, p.map.samples);
    let smooth = full.gradient(&sig, k, &mut g_full);
    let sm: Vec<f64> = terms.iter().map(|s| full.value(*s, 0)).collect();
    // Agent c knows a (they share the separation) and itself, not b.
    let mut r = stlc::ir::Evaluator::incremental(&t);
    r.restrict(&[true, false, true]);
    let foreign: Vec<usize> = (0..terms.len())
        .filter(|&j| !r.computes(terms[j]))
        .collect();
    assert_eq!(foreign, vec![1], "only b's goal term is foreign to c");
    r.set_term(1, ex[1], sm[1]);
    assert_eq!(r.exact(&sig).to_bits(), exact.to_bits());
    let mut g = stlc::ir::Signals::zeros(3, p.map.samples);
    let s2 = r.gradient_for(&sig, k, &mut g, &[false, false, true]);
    assert_eq!(s2.to_bits(), smooth.to_bits());
    let per = g.data.len() / 3;
    assert_eq!(
        g.data[2 * per..],
        g_full.data[2 * per..],
        "agent c's gradient"
    );
}

proptest::proptest! {
    #[test]
    fn any_bytes_decode_or_are_refused_never_a_panic(bytes in proptest::collection::vec(proptest::num::u8::ANY, 0..200)) {
        let _ = Message::decode(&bytes);
        // With a valid header in front, too.
        let mut b = b"STLC\x01\x02\0\0".to_vec();
        b.extend_from_slice(&bytes);
        let _ = Message::decode(&b);
    }

    #[test]
    fn messages_round_trip(from in 0u32..1000, seq in 0u64..u64::MAX, ints in proptest::collection::vec(0u32..u32::MAX, 0..10),
                           values in proptest::collection::vec(proptest::num::f64::ANY, 0..10)) {
        let m = Message { kind: Kind::Waypoints, mission: 9, from, seq, ints, values };
        let back = Message::decode(&m.encode()).unwrap();
        proptest::prop_assert_eq!(back.values.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                                  m.values.iter().map(|v| v.to_bits()).collect::<Vec<_>>());
        proptest::prop_assert_eq!((back.from, back.seq, back.ints), (m.from, m.seq, m.ints));
    }
}
