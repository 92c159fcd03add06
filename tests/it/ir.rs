//! The tape: exact robustness against hand-computed values and against a direct
//! implementation of the contract's semantics, smoothing bounds, and adjoint gradients.

use proptest::prelude::*;
use stlc::ir::eval::signals_from_positions;
use stlc::ir::{Evaluator, Signals, Smoothing};
use stlc::sema::{
    AgentId, Axis, Cmp, Formula, FormulaKind as F, Mission, Signal, Term, TermKind as T,
};

/// Compiles `mission` after a prelude of two agents `a`, `b` and regions `G` (box), `H` (ball).
fn compile(mission: &str, dt: &str) -> Mission {
    let src = format!(
        "planner {{ tau = 1s; dt = {dt}; }}\nregion G = box([0, 0, 0], [2, 2, 2]);\nregion H = ball([0, 0, 0], 2);\n\
         agent a {{ start = [0, 0, 0]; }}\nagent b {{ start = [1, 1, 1]; }}\nmission {mission};\n"
    );
    let out = stlc::compile(&src, &Default::default());
    out.mission
        .unwrap_or_else(|| panic!("{mission}: {:?}", out.diagnostics))
}

/// Signals from per-component sample lists (the last value repeats to fill the horizon).
fn signals(m: &Mission, comps: &[(usize, Signal, Axis, &[f64])]) -> Signals {
    let mut s = Signals::zeros(m.agents.len(), m.samples);
    for (agent, sig, ax, vals) in comps {
        let c = s.component_mut(AgentId(*agent), *sig, *ax);
        for (k, x) in c.iter_mut().enumerate() {
            *x = vals[k.min(vals.len() - 1)];
        }
    }
    s
}

const XS: &[f64] = &[0.0, 1.0, 2.0, 3.0, 2.0, 1.0, 0.0];

fn exact(mission: &str, comps: &[(usize, Signal, Axis, &[f64])]) -> f64 {
    let m = compile(mission, "0.5s");
    let tape = stlc::ir::lower(&m, Smoothing::Lse).unwrap();
    let s = signals(&m, comps);
    Evaluator::new(&tape).exact(&s)
}

fn close(a: f64, b: f64) -> bool {
    a == b || (a - b).abs() < 1e-12
}

#[test]
fn exact_robustness_by_hand() {
    use Axis::*;
    use Signal::*;
    let ax: &[(usize, Signal, Axis, &[f64])] =
        &[(0, Pos, X, XS), (0, Pos, Y, &[1.0]), (0, Pos, Z, &[1.0])];
    let with_b: &[(usize, Signal, Axis, &[f64])] = &[
        (0, Pos, X, XS),
        (0, Pos, Y, &[1.0]),
        (0, Pos, Z, &[1.0]),
        (1, Pos, X, &[0.5]),
        (1, Pos, Y, &[-1.0]),
        (1, Pos, Z, &[3.0]),
        (0, Vel, X, &[-0.25]),
        (0, Acc, Z, &[0.75]),
    ];
    // x = 0, 1, 2, 3, 2, 1, 0 at t = 0, 0.5, .. 3 s; y = z = 1.
    let cases: &[(&str, f64)] = &[
        ("a.x >= 1", -1.0),
        ("a.x <= 1", 1.0),
        ("a.x > 1", -1.0),
        ("!(a.x >= 1)", 1.0),
        ("a.x >= 1 && a.y >= 0.5", -1.0),
        ("a.x >= 1 || a.y >= 0.5", 0.5),
        ("a.x >= 1 -> a.y >= 0.5", 1.0),
        ("a.x >= 1 <-> a.y >= 0.5", -0.5),
        ("true", f64::INFINITY),
        ("false", f64::NEG_INFINITY),
        ("true && a.x >= 1", -1.0),
        ("false || a.x >= 1", -1.0),
        // Windows: [0, 1] s is samples 0..=2.
        ("G[0, 1] a.x >= 1", -1.0),
        ("F[0.5, 1.5] a.x >= 1", 2.0),
        ("F[0, 3] a.x >= 1", 2.0),
        ("G[1, 1] a.x >= 1", 1.0),
        ("G[0, 1] F[0, 1] a.x >= 1", 1.0),
        ("F[0, 1] G[0, 1] a.x >= 1", 1.0),
        ("!G[0, 1] a.x >= 1", 1.0),
        // Until with a > 0: l = x + 0.5 > 0 throughout, r = x - 2.5 best at t = 1.5 s.
        ("a.x >= -0.5 U[1, 2] a.x >= 2.5", 0.5),
        // The left operand must hold up to and including t': l = 2.5 - x is -0.5 at 1.5 s.
        ("a.x <= 2.5 U[1, 2] a.x >= 2.5", -0.5),
        ("!(a.x >= -0.5 U[1, 2] a.x >= 2.5)", -0.5),
        ("a.x >= 1 U[0, 1] a.x >= 0", -1.0),
        ("true U[0.5, 1.5] a.x >= 1", 2.0),
        ("a.x >= -1 U[0, 1] true", 1.0),
        // Regions at t = 0, a = (0, 1, 1).
        ("a in G", 0.0),
        ("a in box([-1, 0, 0], [2, 2, 2])", 1.0),
        ("!(a in G)", 0.0),
        ("a in H", 2.0 - 2f64.sqrt()),
        ("!(a in H)", 2f64.sqrt() - 2.0),
        ("F[0, 3] a in box([2.5, 0, 0], [4, 2, 2])", 0.5),
    ];
    for (f, want) in cases {
        let got = exact(f, ax);
        assert!(close(got, *want), "{f}: got {got}, want {want}");
    }
    // Terms, with b = (0.5, -1, 3), a.vel.x = -0.25, a.acc.z = 0.75.
    let cases: &[(&str, f64)] = &[
        ("dist(a, b) >= 0", (0.25f64 + 4.0 + 4.0).sqrt()),
        ("dist_inf(a, b) <= 3", 1.0),
        ("norm(a.pos - b.pos) >= 0", (0.25f64 + 4.0 + 4.0).sqrt()),
        ("norm_inf(a.pos) >= 0", 1.0),
        ("abs(a.vel.x) <= 1", 0.75),
        ("a.acc.z >= 0.5", 0.25),
        ("min(a.x, b.x, b.y) >= 0", -1.0),
        ("max(a.x, b.x, b.y) >= 0", 0.5),
        ("2 * a.y - b.z / 2 + 1 >= 0", 1.5),
        ("(a.pos - b.pos).z <= 0", 2.0),
        ("-a.y >= -3", 2.0),
    ];
    for (f, want) in cases {
        let got = exact(f, with_b);
        assert!(close(got, *want), "{f}: got {got}, want {want}");
    }
}

// ---------------------------------------------------------------- the contract, directly

fn term(t: &Term, s: &Signals, k: usize) -> f64 {
    match &t.kind {
        T::Const(c) => *c,
        T::Signal {
            agent,
            signal,
            axis,
        } => s.component(*agent, *signal, *axis)[k],
        T::Add(a, b) => term(a, s, k) + term(b, s, k),
        T::Sub(a, b) => term(a, s, k) - term(b, s, k),
        T::Scale(c, a) => c * term(a, s, k),
        T::Neg(a) => -term(a, s, k),
        T::Abs(a) => term(a, s, k).abs(),
        T::Min(xs) => xs
            .iter()
            .map(|x| term(x, s, k))
            .fold(f64::INFINITY, f64::min),
        T::Max(xs) => xs
            .iter()
            .map(|x| term(x, s, k))
            .fold(f64::NEG_INFINITY, f64::max),
        T::Norm(v) => v.iter().map(|x| term(x, s, k).powi(2)).sum::<f64>().sqrt(),
        T::NormInf(v) => v.iter().map(|x| term(x, s, k).abs()).fold(0.0, f64::max),
    }
}

/// `t + [a, b]` in samples, straight from LANGUAGE.md.
fn window(m: &Mission, k: usize, a: f64, b: f64) -> Vec<usize> {
    let dt = m.planner.dt;
    let t = k as f64 * dt;
    (0..m.samples)
        .filter(|&j| t + a <= j as f64 * dt + 1e-9 && j as f64 * dt <= t + b + 1e-9)
        .collect()
}

fn rho(m: &Mission, f: &Formula, s: &Signals, k: usize) -> f64 {
    match &f.kind {
        F::True => f64::INFINITY,
        F::False => f64::NEG_INFINITY,
        F::Pred { lhs, op, rhs } => {
            let (l, r) = (term(lhs, s, k), term(rhs, s, k));
            if *op == Cmp::Ge { l - r } else { r - l }
        }
        F::In { agent, region } => {
            let p = nalgebra::Vector3::from_fn(|i, _| {
                s.component(*agent, Signal::Pos, Axis::ALL[i])[k]
            });
            m.regions[*region].shape.robustness(&p)
        }
        F::Not(a) => -rho(m, a, s, k),
        F::And(xs) => xs
            .iter()
            .map(|x| rho(m, x, s, k))
            .fold(f64::INFINITY, f64::min),
        F::Or(xs) => xs
            .iter()
            .map(|x| rho(m, x, s, k))
            .fold(f64::NEG_INFINITY, f64::max),
        F::Implies(a, b) => (-rho(m, a, s, k)).max(rho(m, b, s, k)),
        F::Iff(a, b) => {
            let (x, y) = (rho(m, a, s, k), rho(m, b, s, k));
            (-x).max(y).min((-y).max(x))
        }
        F::Always { lo, hi, body } => window(m, k, *lo, *hi)
            .into_iter()
            .map(|j| rho(m, body, s, j))
            .fold(f64::INFINITY, f64::min),
        F::Eventually { lo, hi, body } => window(m, k, *lo, *hi)
            .into_iter()
            .map(|j| rho(m, body, s, j))
            .fold(f64::NEG_INFINITY, f64::max),
        F::Until { lo, hi, lhs, rhs } => window(m, k, *lo, *hi)
            .into_iter()
            .map(|j| {
                (k..=j)
                    .map(|i| rho(m, lhs, s, i))
                    .fold(rho(m, rhs, s, j), f64::min)
            })
            .fold(f64::NEG_INFINITY, f64::max),
    }
}

// ---------------------------------------------------------------- random formulas

fn atom() -> impl Strategy<Value = String> {
    let c = (-20i32..20).prop_map(|i| i as f64 / 10.0);
    prop_oneof![
        c.clone().prop_map(|c| format!("a.x >= {c}")),
        c.clone().prop_map(|c| format!("b.y <= {c}")),
        Just("a in G".to_string()),
        Just("b in H".to_string()),
        Just("a in box([-1, -1, -1], [0.5, 1, 0.5])".to_string()),
        c.clone().prop_map(|c| format!("dist(a, b) >= {}", c.abs())),
        c.clone()
            .prop_map(|c| format!("dist_inf(a, b) <= {}", c.abs())),
        c.clone()
            .prop_map(|c| format!("abs(a.vel.x) <= {}", c.abs())),
        c.clone().prop_map(|c| format!("min(a.x, b.z) >= {c}")),
        c.clone().prop_map(|c| format!("max(a.z, b.x) <= {c}")),
        c.clone()
            .prop_map(|c| format!("a.acc.z - 2 * b.vel.y >= {c}")),
        c.prop_map(|c| format!("norm_inf(a.pos - b.pos) >= {}", c.abs())),
    ]
}

fn interval() -> impl Strategy<Value = (u32, u32)> {
    (0u32..4, 0u32..4).prop_map(|(a, w)| (a, a + w))
}

fn formula() -> impl Strategy<Value = String> {
    atom().prop_recursive(3, 16, 2, |inner| {
        let iv = |(a, b): (u32, u32)| format!("[{}, {}]", a as f64 / 10.0, b as f64 / 10.0);
        prop_oneof![
            inner.clone().prop_map(|a| format!("!({a})")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("({a}) && ({b})")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("({a}) || ({b})")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("({a}) -> ({b})")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("({a}) <-> ({b})")),
            (interval(), inner.clone()).prop_map(move |(i, a)| format!("G{} ({a})", iv(i))),
            (interval(), inner.clone()).prop_map(move |(i, a)| format!("F{} ({a})", iv(i))),
            (interval(), inner.clone(), inner)
                .prop_map(move |(i, a, b)| format!("({a}) U{} ({b})", iv(i))),
        ]
    })
}

fn random_signals(m: &Mission, seed: u64, scale: f64) -> Signals {
    // A small deterministic generator: the property's input is the seed.
    let mut x = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    let mut s = Signals::zeros(m.agents.len(), m.samples);
    for v in s.data.iter_mut() {
        x = x
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        *v = scale * (((x >> 11) as f64 / (1u64 << 53) as f64) * 4.0 - 2.0);
    }
    s
}

const DT: &str = "0.1s";

proptest! {
    #![proptest_config(ProptestConfig::with_cases(
        std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(200),
    ))]

    /// The tape's exact robustness is the contract's, on random formulas and trajectories.
    #[test]
    fn exact_matches_the_contract(f in formula(), seed in any::<u64>()) {
        let m = compile(&f, DT);
        let s = random_signals(&m, seed, 1.0);
        let tape = stlc::ir::lower(&m, Smoothing::Lse).unwrap();
        let got = Evaluator::new(&tape).exact(&s);
        let want = rho(&m, &m.formula, &s, 0);
        prop_assert!(close(got, want) || (got - want).abs() <= 1e-9 * want.abs().max(1.0), "{f}: tape {got}, contract {want}");
    }

    /// Smooth robustness lies within the reported bound of the exact one, for both smoothings;
    /// the under-approximating one never exceeds the exact.
    #[test]
    fn smooth_within_delta(f in formula(), seed in any::<u64>(), k in prop_oneof![Just(1.0), Just(10.0), Just(50.0), Just(500.0)]) {
        let m = compile(&f, DT);
        let s = random_signals(&m, seed, 1.0);
        for smoothing in [Smoothing::Lse, Smoothing::Under] {
            let tape = stlc::ir::lower(&m, smoothing).unwrap();
            let mut ev = Evaluator::new(&tape);
            let exact = ev.exact(&s);
            let smooth = ev.smooth(&s, k);
            let (down, up) = tape.error_bound(k);
            let tol = 1e-9 * exact.abs().max(1.0);
            prop_assert!(smooth >= exact - down - tol && smooth <= exact + up + tol,
                "{f} ({smoothing:?}, k = {k}): exact {exact}, smooth {smooth}, bound [-{down}, +{up}]");
            if smoothing == Smoothing::Under {
                prop_assert!(smooth <= exact + tol, "{f}: under-approximation {smooth} > exact {exact}");
            }
        }
    }

    /// The adjoint gradient equals central finite differences (relative 1e-6), for every
    /// operator, both smoothings.
    #[test]
    fn gradient_matches_finite_differences(f in formula(), seed in any::<u64>(), k in prop_oneof![Just(2.0), Just(10.0)]) {
        let m = compile(&f, "0.2s");
        let s = random_signals(&m, seed, 1.0);
        for smoothing in [Smoothing::Lse, Smoothing::Under] {
            let tape = stlc::ir::lower(&m, smoothing).unwrap();
            let mut ev = Evaluator::new(&tape);
            let mut g = Signals::zeros(s.agents, s.samples);
            let v = ev.gradient(&s, k, &mut g);
            prop_assume!(v.is_finite());
            let h = 1e-5;
            let mut p = s.clone();
            for i in 0..s.data.len() {
                let x = s.data[i];
                p.data[i] = x + h;
                let up = ev.smooth(&p, k);
                p.data[i] = x - h;
                let dn = ev.smooth(&p, k);
                p.data[i] = x;
                let fd = (up - dn) / (2.0 * h);
                prop_assert!((g.data[i] - fd).abs() <= 1e-6 * fd.abs().max(1.0),
                    "{f} ({smoothing:?}, k = {k}): d/d[{i}] adjoint {}, finite difference {fd}", g.data[i]);
            }
        }
    }

    /// Incremental passes (only what reads an agent whose signals changed; the adjoint only
    /// for the agents wanted) are bit-identical to whole passes, whatever the order of exact,
    /// smooth and gradient passes and of the agents moved.
    #[test]
    fn incremental_passes_equal_whole_passes(f in formula(), seed in any::<u64>(), moves in proptest::collection::vec((0u8..4, 0u8..4, 0u8..4), 1..8)) {
        let m = compile(&f, DT);
        for smoothing in [Smoothing::Lse, Smoothing::Under] {
            let tape = stlc::ir::lower(&m, smoothing).unwrap();
            let mut inc = Evaluator::incremental(&tape);
            let mut s = random_signals(&m, seed, 1.0);
            let (mut g, mut gw) = (Signals::zeros(s.agents, s.samples), Signals::zeros(s.agents, s.samples));
            for (i, &(moved, want, pass)) in moves.iter().enumerate() {
                // moved: bit 0 agent a, bit 1 agent b; new values from another seed.
                let fresh = random_signals(&m, seed ^ (i as u64 + 1), 1.0);
                let per = s.data.len() / s.agents;
                for a in 0..2 {
                    if moved & (1 << a) != 0 {
                        s.data[a * per..(a + 1) * per].copy_from_slice(&fresh.data[a * per..(a + 1) * per]);
                    }
                }
                let mut whole = Evaluator::new(&tape);
                let k = if i % 3 == 2 { 10.0 } else { 50.0 };
                match pass {
                    0 => prop_assert_eq!(inc.exact(&s).to_bits(), whole.exact(&s).to_bits()),
                    1 => prop_assert_eq!(inc.smooth(&s, k).to_bits(), whole.smooth(&s, k).to_bits()),
                    _ => {
                        let w = [want & 1 != 0, want & 2 != 0];
                        let vi = if pass == 2 {
                            inc.gradient_for(&s, k, &mut gw, &w)
                        } else {
                            // The planner's pass: exact first, then the culled smooth pass.
                            let (e, v) = inc.exact_and_gradient(&s, k, &mut gw, &w);
                            prop_assert_eq!(e.to_bits(), Evaluator::new(&tape).exact(&s).to_bits());
                            v
                        };
                        let vw = whole.gradient(&s, k, &mut g);
                        prop_assert_eq!(vi.to_bits(), vw.to_bits());
                        for (a, &wa) in w.iter().enumerate() {
                            let (x, y) = (&gw.data[a * per..(a + 1) * per], &g.data[a * per..(a + 1) * per]);
                            if wa {
                                prop_assert!(x.iter().zip(y).all(|(x, y)| x.to_bits() == y.to_bits()), "{f}: agent {a}");
                            } else {
                                prop_assert!(x.iter().all(|x| *x == 0.0));
                            }
                        }
                    }
                }
            }
        }
    }

    /// The evaluator that recomputes transient instructions inside their readers (box faces,
    /// ∞-norm components, a predicate's difference under a window) computes every value and
    /// gradient of the one that stores them all, bit for bit.
    #[test]
    fn transient_instructions_change_no_bit(f in formula(), seed in any::<u64>(), k in prop_oneof![Just(10.0), Just(50.0)]) {
        let m = compile(&f, DT);
        let s = random_signals(&m, seed, 1.0);
        for smoothing in [Smoothing::Lse, Smoothing::Under] {
            let tape = stlc::ir::lower(&m, smoothing).unwrap();
            let (mut ev, mut all) = (Evaluator::new(&tape), Evaluator::storing_all(&tape));
            let slots = (0..tape.instrs().len() as u32).map(stlc::ir::SlotId);
            prop_assert_eq!(ev.exact(&s).to_bits(), all.exact(&s).to_bits());
            for (x, y) in slots.clone().map(|s| (ev.values(s), all.values(s))) {
                prop_assert!(x.iter().zip(&y).all(|(x, y)| x.to_bits() == y.to_bits()), "{f}");
            }
            let (mut g, mut ga) = (Signals::zeros(s.agents, s.samples), Signals::zeros(s.agents, s.samples));
            prop_assert_eq!(ev.gradient(&s, k, &mut g).to_bits(), all.gradient(&s, k, &mut ga).to_bits());
            prop_assert!(g.data.iter().zip(&ga.data).all(|(x, y)| x.to_bits() == y.to_bits()), "{f}: gradient");
            for (x, y) in slots.map(|s| (ev.values(s), all.values(s))) {
                prop_assert!(x.iter().zip(&y).all(|(x, y)| x.to_bits() == y.to_bits()), "{f}: smooth");
            }
        }
    }

    /// Large k and large coordinates give finite values and gradients.
    #[test]
    fn no_overflow_for_large_k_and_coordinates(f in formula(), seed in any::<u64>(), k in prop_oneof![Just(1e3), Just(1e4)], scale in prop_oneof![Just(1.0), Just(1e2), Just(1e4)]) {
        let m = compile(&f, DT);
        let s = random_signals(&m, seed, scale);
        for smoothing in [Smoothing::Lse, Smoothing::Under] {
            let tape = stlc::ir::lower(&m, smoothing).unwrap();
            let mut ev = Evaluator::new(&tape);
            let mut g = Signals::zeros(s.agents, s.samples);
            let v = ev.gradient(&s, k, &mut g);
            prop_assert!(!v.is_nan(), "{f}: smooth robustness is NaN");
            prop_assert!(g.data.iter().all(|x| x.is_finite()), "{f}: gradient not finite");
            let e = ev.exact(&s);
            prop_assert!(!e.is_nan());
        }
    }
}

/// `specs/reach_avoid.stl` with `agents` UAVs, checked and lowered (LSE).
fn reach_avoid(agents: usize) -> (Mission, stlc::ir::Tape) {
    bundled("reach_avoid", agents)
}

/// `specs/NAME.stl` with `agents` UAVs, checked and lowered (LSE).
fn bundled(name: &str, agents: usize) -> (Mission, stlc::ir::Tape) {
    let src = std::fs::read_to_string(crate::common::root(&format!("specs/{name}.stl"))).unwrap();
    let m = stlc::compile(
        &src,
        &stlc::sema::Options {
            agents: Some(agents),
        },
    )
    .mission
    .unwrap();
    let tape = stlc::ir::lower(&m, Smoothing::Lse).unwrap();
    (m, tape)
}

/// The restricted gradient `got` equals the whole pass's `whole` bit for bit for every agent
/// flagged in `want`, and (with `others_zero`) is 0 for the others.
fn assert_wanted_gradients(want: &[bool], got: &Signals, whole: &Signals, others_zero: bool) {
    let per = got.data.len() / got.agents;
    for (a, &wa) in want.iter().enumerate() {
        let (x, y) = (
            &got.data[a * per..(a + 1) * per],
            &whole.data[a * per..(a + 1) * per],
        );
        if wa {
            assert!(
                x.iter().zip(y).all(|(x, y)| x.to_bits() == y.to_bits()),
                "agent {a}"
            );
        } else if others_zero {
            assert!(x.iter().all(|x| *x == 0.0), "agent {a}");
        }
    }
}

#[test]
fn transient_instructions_on_a_fleet() {
    // reach_avoid with 8 agents: box faces and the pairs' ∞-norm components are not stored
    // (the tape holds far fewer values), and the planner's passes give the same bits.
    let (m, tape) = reach_avoid(8);
    let transient = tape.transient();
    let stored: usize = tape.instrs().iter().map(|i| i.len()).sum();
    assert!(
        transient.iter().filter(|t| **t).count() >= 100,
        "{} transient",
        transient.len()
    );
    assert!(
        tape.value_count() * 4 < stored,
        "{} of {stored} values stored",
        tape.value_count()
    );
    let s = random_signals(&m, 7, 1.0);
    let (mut ev, mut all) = (Evaluator::incremental(&tape), Evaluator::storing_all(&tape));
    let (mut g, mut ga) = (s.clone(), s.clone());
    let want = vec![true; 8];
    let (e, v) = ev.exact_and_gradient(&s, 50.0, &mut g, &want);
    assert_eq!(e.to_bits(), all.exact(&s).to_bits());
    assert_eq!(v.to_bits(), all.gradient(&s, 50.0, &mut ga).to_bits());
    assert_wanted_gradients(&want, &g, &ga, true);
}

#[test]
fn told_who_moved_the_planner_pass_compares_no_one_else_and_computes_the_same() {
    // One agent moves per step (as in a fully coupled fleet), the planner's pass told which;
    // at step 3 another pass runs in between and every agent changes, while the pass is told
    // that no one moved: that hint must be ignored (the pass compares everyone again).
    let (m, tape) = reach_avoid(8);
    for parallel in [false, true] {
        let mut inc = Evaluator::incremental(&tape);
        inc.set_parallel(parallel);
        let mut s = random_signals(&m, 3, 1.0);
        let per = s.data.len() / s.agents;
        let (mut g, mut gw) = (s.clone(), s.clone());
        for step in 0..10 {
            let mut moved = vec![false; 8];
            if step == 3 {
                s = random_signals(&m, 77, 1.0);
                inc.exact(&s);
            } else {
                let a = (step * 3) % 8;
                moved[a] = true;
                let fresh = random_signals(&m, 200 + step as u64, 1.0);
                s.data[a * per..(a + 1) * per].copy_from_slice(&fresh.data[a * per..(a + 1) * per]);
            }
            let want: Vec<bool> = (0..8).map(|a| a == (step * 3 + 3) % 8).collect();
            let (e, v) = inc.exact_and_gradient_moved(&s, 50.0, &mut gw, &want, Some(&moved));
            let mut whole = Evaluator::new(&tape);
            assert_eq!(
                v.to_bits(),
                whole.gradient(&s, 50.0, &mut g).to_bits(),
                "step {step}"
            );
            assert_eq!(e.to_bits(), whole.exact(&s).to_bits(), "step {step}");
            assert_wanted_gradients(&want, &gw, &g, true);
        }
    }
}

#[test]
fn a_pass_told_who_moved_leaves_their_copies_behind_and_the_next_compares_them() {
    // Told that agents 0, 1 and 2 moved when only 0 did (a superset, as a planner's group with
    // a zero step), the planner's pass copies none of their signals; agent 0 then goes back to
    // the signals it had before and a pass that is not told runs: it must count agent 0 as
    // moved (its copy is behind), not find it equal to the copy it kept of the old signals.
    let (m, tape) = reach_avoid(8);
    for parallel in [false, true] {
        let mut inc = Evaluator::incremental(&tape);
        inc.set_parallel(parallel);
        let s0 = random_signals(&m, 5, 1.0);
        let per = s0.data.len() / s0.agents;
        let (mut g, mut gw) = (s0.clone(), s0.clone());
        let want = vec![true; 8];
        inc.exact_and_gradient(&s0, 50.0, &mut gw, &want);
        let mut s1 = s0.clone();
        // (far out: agent 0's terms become the least)
        let fresh = random_signals(&m, 6, 20.0);
        s1.data[..per].copy_from_slice(&fresh.data[..per]);
        let told: Vec<bool> = (0..8).map(|a| a < 3).collect();
        let mut whole = Evaluator::new(&tape);
        let (e1, v1) = inc.exact_and_gradient_moved(&s1, 50.0, &mut gw, &want, Some(&told));
        assert_eq!(e1.to_bits(), whole.exact(&s1).to_bits());
        assert_eq!(v1.to_bits(), whole.gradient(&s1, 50.0, &mut g).to_bits());
        assert_wanted_gradients(&want, &gw, &g, true);
        let (e0, e1) = (whole.exact(&s0), whole.exact(&s1));
        assert_ne!(
            e0.to_bits(),
            e1.to_bits(),
            "the move changes the robustness"
        );
        // Back to the first signals, not told: every pass kind compares again.
        assert_eq!(inc.exact(&s0).to_bits(), e0.to_bits());
        let v0 = whole.gradient(&s0, 50.0, &mut g);
        assert_eq!(inc.gradient(&s0, 50.0, &mut gw).to_bits(), v0.to_bits());
        let (e, v) = inc.exact_and_gradient(&s0, 50.0, &mut gw, &want);
        assert_eq!((e.to_bits(), v.to_bits()), (e0.to_bits(), v0.to_bits()));
    }
}

#[test]
fn the_planner_pass_over_candidates_equals_whole_passes_as_uavs_close_in() {
    // swarm with 16 lanes flown straight ahead; one UAV per step drifts sideways a little
    // (UAV 4 towards UAV 9, then back, the others a hair), so that pairs a few lanes apart
    // come within the skipping plan's line and leave it again while the plan keeps its
    // candidates (no full scan): the planner's pass must equal whole passes all along.
    let (m, tape) = bundled("swarm", 16);
    let n = m.samples;
    let lanes = |shift: &[f64]| -> Vec<Vec<[f64; 3]>> {
        (0..16)
            .map(|a| {
                (0..n)
                    .map(|k| {
                        let t = k as f64 / (n - 1) as f64;
                        [a as f64 * 0.6 + shift[a] * t, 3.0 * t, 1.0]
                    })
                    .collect()
            })
            .collect()
    };
    for parallel in [false, true] {
        let mut inc = Evaluator::incremental(&tape);
        inc.set_parallel(parallel);
        let mut shift = vec![0.0; 16];
        let s = signals_from_positions(&lanes(&shift), n);
        let (mut g, mut gw) = (s.clone(), s.clone());
        let want = vec![true; 16];
        inc.exact_and_gradient(&s, 50.0, &mut gw, &want);
        let steps = 60;
        for step in 0..steps {
            let a = if step % 2 == 0 { 4 } else { (step * 5) % 16 };
            // (UAV 4 out to 2.4 m and back; the others ±5 mm)
            shift[a] = if a == 4 {
                2.4 * (1.0 - ((step as f64 / 30.0) - 1.0).abs())
            } else {
                0.005 * (step % 3) as f64 - 0.005
            };
            let s = signals_from_positions(&lanes(&shift), n);
            let moved: Vec<bool> = (0..16).map(|b| b == a).collect();
            let (e, v) = inc.exact_and_gradient_moved(&s, 50.0, &mut gw, &want, Some(&moved));
            let mut whole = Evaluator::new(&tape);
            assert_eq!(e.to_bits(), whole.exact(&s).to_bits(), "step {step}");
            let vw = whole.gradient(&s, 50.0, &mut g);
            assert_eq!(v.to_bits(), vw.to_bits(), "step {step}");
            assert_wanted_gradients(&want, &gw, &g, false);
        }
        assert!(inc.skipped() > 0, "the exact pass skips");
        assert!(inc.culled() > 0, "the smooth pass culls");
        let scans = inc.full_scans();
        assert!(scans < steps / 4, "{scans} full scans in {steps} steps");
    }
}

#[test]
fn the_drifted_pass_equals_whole_passes_and_skips_by_the_terms_last_values() {
    // swarm with 16 lanes, the whole row swinging 1.5 m sideways and back as it flies (so
    // the UAVs' ranges overlap and the intervals keep the pairs of UAVs lanes apart, whose
    // values are far above the minimum: what the drift bounds skip); per step one UAV moves
    // a little (a few mm, the moves of a planner's step), and every fifth step UAV 4 bulges
    // 6 cm more towards UAV 5 mid-flight (back in its lane at the end, so its goal term
    // stays), until their pair is the minimum, then back. The pass told the drifts must
    // equal whole passes all along, and skip terms by drift; debug builds check every drift
    // bound of every plan against a whole pass (with the bound's margin taken as 0 this
    // fails: checked). On two threads too, and with the drift bounds and the culling plan's
    // candidates in halves on two threads (`set_parallel_terms`, from 2 terms here).
    let (m, tape) = bundled("swarm", 16);
    let n = m.samples;
    let lanes = |shift: &[f64], lift: &[f64]| -> Vec<Vec<[f64; 3]>> {
        (0..16)
            .map(|a| {
                (0..n)
                    .map(|k| {
                        let t = k as f64 / (n - 1) as f64;
                        let bulge = (std::f64::consts::PI * t).sin();
                        let swing = 1.5 * (2.0 * std::f64::consts::PI * t).sin();
                        let x = a as f64 * 0.6 + swing + shift[a] * bulge;
                        [x, 3.0 * t, 1.0 + lift[a] * bulge]
                    })
                    .collect()
            })
            .collect()
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    for (parallel, halves) in [(false, false), (true, false), (true, true)] {
        let mut inc = Evaluator::incremental(&tape);
        inc.set_parallel(parallel);
        if halves {
            inc.set_parallel_terms(2);
        }
        let (mut shift, mut lift) = (vec![0.0; 16], vec![0.0; 16]);
        let mut s = signals_from_positions(&lanes(&shift, &lift), n);
        let (mut g, mut gw) = (s.clone(), s.clone());
        let want = vec![true; 16];
        inc.exact_and_gradient(&s, 50.0, &mut gw, &want);
        let (steps, mut by_drift, mut skipping_steps) = (80, 0, 0);
        for step in 0..steps {
            let a = if step % 5 == 0 { 4 } else { (step * 7) % 16 };
            if a == 4 {
                shift[4] += if step < 40 { 0.06 } else { -0.06 };
            } else {
                lift[a] += 0.004 * ((step % 3) as f64 - 1.0);
            }
            let next = signals_from_positions(&lanes(&shift, &lift), n);
            let drift = next.drifts(&s);
            s = next;
            let moved: Vec<bool> = (0..16).map(|b| b == a).collect();
            let (e, v) = pool.install(|| {
                inc.exact_and_gradient_drifted(&s, 50.0, &mut gw, &want, &moved, &drift)
            });
            let mut whole = Evaluator::new(&tape);
            assert_eq!(e.to_bits(), whole.exact(&s).to_bits(), "step {step}");
            let vw = whole.gradient(&s, 50.0, &mut g);
            assert_eq!(v.to_bits(), vw.to_bits(), "step {step}");
            assert_wanted_gradients(&want, &gw, &g, false);
            by_drift += inc.drift_skipped();
            skipping_steps += usize::from(inc.drift_skipped() > 0);
        }
        assert!(
            skipping_steps > steps / 2,
            "{skipping_steps} of {steps} steps skip by drift"
        );
        assert!(by_drift > 0);
        // (at most one of each per step, and the culling plan of the first pass: more than
        // steps + 1 means both ran in halves)
        let plans = inc.parallel_plans();
        if halves {
            assert!(plans > steps + 1, "{plans}");
        } else {
            assert_eq!(plans, 0);
        }
    }
}

#[test]
#[should_panic(expected = "drifted more than told")]
fn a_drift_told_too_small_is_caught_in_debug_builds() {
    let (m, tape) = bundled("swarm", 4);
    let n = m.samples;
    let at = |dx: f64| -> Vec<Vec<[f64; 3]>> {
        (0..4)
            .map(|a| {
                (0..n)
                    .map(|k| [a as f64 * 0.6 + dx * k as f64, 0.0, 1.0])
                    .collect()
            })
            .collect()
    };
    let mut inc = Evaluator::incremental(&tape);
    let s = signals_from_positions(&at(0.0), n);
    let mut gw = s.clone();
    let want = vec![true; 4];
    inc.exact_and_gradient(&s, 50.0, &mut gw, &want);
    let s2 = signals_from_positions(&at(1e-3), n);
    let told = s2.drifts(&s).iter().map(|d| d / 2.0).collect::<Vec<_>>();
    inc.exact_and_gradient_drifted(&s2, 50.0, &mut gw, &want, &[true; 4], &told);
}

#[test]
fn incremental_passes_on_a_fleet_equal_whole_passes() {
    // reach_avoid with 8 agents and swarm with 32, moved in FBDL's halves, with the gradient
    // for the other half; the passes on one thread and (`set_parallel`) on two, the planner's
    // pass and the plain one. swarm is large enough for the bounds of the planner's pass to be
    // computed on two threads too.
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    for (name, (m, tape)) in [
        ("reach_avoid", reach_avoid(8)),
        ("swarm", bundled("swarm", 32)),
    ] {
        let d = m.agents.len();
        // The signal components the tape loads (position only, in both missions).
        let mut loaded: Vec<usize> = (tape.instrs().iter())
            .filter_map(|i| match i.op {
                stlc::ir::Op::Load { signal, axis, .. } => {
                    Some(signal as usize * 3 + axis as usize)
                }
                _ => None,
            })
            .collect();
        loaded.sort_unstable();
        loaded.dedup();
        assert!(loaded.len() < 9, "{name} loads every component");
        for (parallel, planner, leave) in [
            (false, false, false),
            (true, false, false),
            (false, true, false),
            (true, true, false),
            (false, true, true),
            (true, true, true),
        ] {
            let mut inc = Evaluator::incremental(&tape);
            inc.set_parallel(parallel);
            inc.leave_unwanted(leave);
            let mut s = random_signals(&m, 1, 1.0);
            let per = s.data.len() / s.agents;
            let (mut g, mut gw) = (s.clone(), s.clone());
            for step in 0..6 {
                let moved = if step % 2 == 0 { 0..d / 2 } else { d / 2..d };
                // (growing, so that the moved agents' signals leave their widened bounds)
                let fresh = random_signals(&m, 100 + step, 4f64.powi(step as i32));
                for a in moved.clone() {
                    s.data[a * per..(a + 1) * per]
                        .copy_from_slice(&fresh.data[a * per..(a + 1) * per]);
                }
                let want: Vec<bool> = (0..d).map(|a| !moved.contains(&a)).collect();
                let mut whole = Evaluator::new(&tape);
                // What the unwanted agents' parts hold before: kept with `leave`.
                gw.data.fill(7.0);
                let v = pool.install(|| {
                    if planner {
                        let (e, v) = inc.exact_and_gradient(&s, 50.0, &mut gw, &want);
                        assert_eq!(e.to_bits(), Evaluator::new(&tape).exact(&s).to_bits());
                        v
                    } else {
                        inc.gradient_for(&s, 50.0, &mut gw, &want)
                    }
                });
                assert_eq!(v.to_bits(), whole.gradient(&s, 50.0, &mut g).to_bits());
                assert_eq!(inc.exact(&s).to_bits(), whole.exact(&s).to_bits());
                if step % 3 == 2 {
                    // A pass that does not cull, on the buffer of passes that did: the groups
                    // they left behind are brought up to date.
                    let sm = inc.smooth(&s, 50.0);
                    assert_eq!(sm.to_bits(), whole.smooth(&s, 50.0).to_bits());
                }
                // With `leave`, a wanted agent's components that the tape does not load keep
                // what they held (their gradient is 0), the loaded ones are the whole pass's.
                let mut expect = g.clone();
                if leave {
                    let stride = per / 9;
                    for a in 0..d {
                        for c in (0..9).filter(|c| !loaded.contains(c)) {
                            expect.data[a * per + c * stride..a * per + (c + 1) * stride].fill(7.0);
                        }
                    }
                }
                assert_wanted_gradients(&want, &gw, &expect, !leave);
                let unwanted = (0..d).filter(|a| !want[*a]);
                let kept = |a: usize| gw.data[a * per..(a + 1) * per].iter().all(|x| *x == 7.0);
                assert!(unwanted.clone().all(|a| kept(a) == leave), "leave {leave}");
            }
            let (adjoints, forwards, bounds) = inc.parallel_passes();
            let case = format!("{name}, parallel {parallel}, planner {planner}, leave {leave}");
            assert_eq!(adjoints > 0, parallel, "{case}");
            assert_eq!(forwards > 0, parallel, "{case}");
            assert_eq!(bounds > 0, parallel && planner && name == "swarm", "{case}");
        }
    }
}

#[test]
fn an_incremental_evaluator_reads_its_shared_loads_from_the_signals() {
    // reach_avoid's positions are read by every pair term: shared loads, which the
    // incremental evaluator does not copy into its value buffers (value() says NaN there), with
    // the same robustness, gradient and terms as a whole evaluator.
    let (m, tape) = reach_avoid(4);
    let s = random_signals(&m, 3, 1.0);
    let (mut inc, mut whole) = (Evaluator::incremental(&tape), Evaluator::new(&tape));
    let (mut g, mut gw) = (s.clone(), s.clone());
    assert_eq!(
        inc.gradient(&s, 20.0, &mut g).to_bits(),
        whole.gradient(&s, 20.0, &mut gw).to_bits()
    );
    assert!(
        g.data
            .iter()
            .zip(&gw.data)
            .all(|(x, y)| x.to_bits() == y.to_bits())
    );
    assert_eq!(inc.exact(&s).to_bits(), whole.exact(&s).to_bits());
    let loads: Vec<stlc::ir::SlotId> = (tape.instrs().iter().enumerate())
        .filter(|(_, i)| matches!(i.op, stlc::ir::Op::Load { .. }))
        .map(|(j, _)| stlc::ir::SlotId(j as u32))
        .collect();
    assert!(!loads.is_empty());
    for &l in &loads {
        assert!(inc.value(l, 0).is_nan(), "load {l:?} stored");
        assert!(!whole.value(l, 0).is_nan());
    }
    for t in inc.terms() {
        assert_eq!(inc.value(t, 0).to_bits(), whole.value(t, 0).to_bits());
    }
    // Told to store them (the finishing phase, whose model reads every slot), it holds every
    // value a whole evaluator does, before and after an agent moves.
    inc.store_loads();
    let mut s = s;
    for step in 0..2 {
        assert_eq!(inc.exact(&s).to_bits(), whole.exact(&s).to_bits());
        for j in 0..tape.instrs().len() {
            let slot = stlc::ir::SlotId(j as u32);
            let (x, y) = (inc.values(slot), whole.values(slot));
            assert!(
                x.iter().zip(&y).all(|(x, y)| x.to_bits() == y.to_bits()),
                "slot {j}, step {step}"
            );
        }
        let per = s.data.len() / s.agents;
        s.data[per..2 * per].iter_mut().for_each(|x| *x += 0.05);
    }
}

#[test]
fn the_coupling_graph_follows_the_terms() {
    use stlc::sema::AgentId;
    let tape_of = |src: &str, agents| {
        let m = stlc::compile(src, &stlc::sema::Options { agents })
            .mission
            .unwrap();
        stlc::ir::lower(&m, Smoothing::Lse).unwrap()
    };
    // reach_avoid, D = 4: an avoid and a reach term per agent (the conjunction is flattened)
    // and 6 separation terms; everyone is coupled.
    let src = std::fs::read_to_string(crate::common::root("specs/reach_avoid.stl")).unwrap();
    let c = tape_of(&src, Some(4)).coupling();
    assert!(c.conjunction);
    assert_eq!(c.terms.len(), 14);
    assert_eq!(c.terms.iter().filter(|t| t.1.len() == 1).count(), 8);
    assert_eq!(c.terms.iter().filter(|t| t.1.len() == 2).count(), 6);
    assert_eq!(c.neighbours[0], vec![AgentId(1), AgentId(2), AgentId(3)]);
    // Two sub-fleets that share no term are not coupled.
    let two = "planner { tau = 1s; dt = 0.1s; }\nregion G = box([0, 0, 0], [1, 1, 1]);\n\
               fleet a[2] { start = [0, 0, 0]; }\nfleet b[2] { start = [2, 2, 2]; }\n\
               mission (forall pair (p, q) in a: G[0, 2] dist(p, q) >= 0.1)\n\
                && (forall pair (p, q) in b: G[0, 2] dist(p, q) >= 0.1)\n\
                && (forall d in a: F[0, 2] d in G);\n";
    let c = tape_of(two, None).coupling();
    assert!(c.conjunction);
    assert_eq!(c.neighbours[0], vec![AgentId(1)]);
    assert_eq!(c.neighbours[2], vec![AgentId(3)]);
    // Not a conjunction: one term, everyone it reads coupled.
    let c = tape_of(
        "planner { tau = 1s; dt = 0.1s; }\nagent a { start = [0, 0, 0]; }\n\
         agent b { start = [1, 1, 1]; }\nmission F[0, 1] (a.x >= 1 || b.x >= 2);\n",
        None,
    )
    .coupling();
    assert!(!c.conjunction);
    assert_eq!(c.terms.len(), 1);
    assert_eq!(c.neighbours, vec![vec![AgentId(1)], vec![AgentId(0)]]);
}

#[test]
fn culled_terms_change_no_bit() {
    // reach_avoid with 8 agents hovering 1.5-2.5 m apart (small noise on each): the far pairs'
    // separation terms and the far agents' avoid terms are culled (their weight in the smooth
    // minimum is exactly 0), and the pass is bit-identical to a whole one.
    let (m, tape) = reach_avoid(8);
    let centres = [
        [-1.8, -1.8, 1.0],
        [1.8, -1.8, 1.0],
        [-1.8, 1.8, 1.0],
        [1.8, 1.8, 0.6],
        [0.0, -1.9, 1.8],
        [0.0, 1.9, 1.8],
        [-1.9, 0.0, 1.8],
        [1.9, 0.0, 1.8],
    ];
    let mut inc = Evaluator::incremental(&tape);
    let (mut culled, mut skipped) = (0, 0);
    for step in 0..4u64 {
        let mut s = random_signals(&m, 10 + step, 0.05);
        let per = s.data.len() / s.agents;
        for (a, c) in centres.iter().enumerate() {
            for (axis, ca) in c.iter().enumerate() {
                let pos = &mut s.data[a * per + axis * m.samples..a * per + (axis + 1) * m.samples];
                pos.iter_mut().for_each(|x| *x += ca);
            }
        }
        let want: Vec<bool> = (0..8).map(|a| (a + step as usize) % 2 == 0).collect();
        let (mut g, mut gw) = (s.clone(), s.clone());
        let (e, v) = inc.exact_and_gradient(&s, 50.0, &mut gw, &want);
        culled = culled.max(inc.culled());
        skipped = skipped.max(inc.skipped());
        let mut whole = Evaluator::new(&tape);
        assert_eq!(e.to_bits(), whole.exact(&s).to_bits());
        assert_eq!(v.to_bits(), whole.gradient(&s, 50.0, &mut g).to_bits());
        assert_wanted_gradients(&want, &gw, &g, false);
        // A plain smooth pass afterwards sees every term again, and so does an exact one.
        assert_eq!(inc.smooth(&s, 50.0).to_bits(), v.to_bits());
        assert_eq!(inc.exact(&s).to_bits(), e.to_bits());
    }
    eprintln!("culled {culled}, skipped {skipped} of 44 terms");
    assert!(
        skipped >= 10,
        "{skipped} of 44 terms skipped by the exact pass"
    );
    assert!(culled >= 20, "{culled} of 44 terms culled");
}

#[test]
fn evaluations_reuse_buffers_and_are_deterministic() {
    let src = std::fs::read_to_string(crate::common::root("specs/reach_avoid.stl")).unwrap();
    let m = stlc::compile(&src, &stlc::sema::Options { agents: Some(4) })
        .mission
        .unwrap();
    let tape = stlc::ir::lower(&m, Smoothing::Lse).unwrap();
    let s = random_signals(&m, 7, 1.0);
    let mut ev = Evaluator::new(&tape);
    let mut g1 = Signals::zeros(s.agents, s.samples);
    let mut g2 = g1.clone();
    let v1 = ev.gradient(&s, 50.0, &mut g1);
    let _ = ev.exact(&random_signals(&m, 8, 1.0));
    let v2 = ev.gradient(&s, 50.0, &mut g2);
    assert_eq!(v1.to_bits(), v2.to_bits());
    assert_eq!(g1, g2);
}

#[test]
fn regrouping_does_not_change_smooth_robustness() {
    let m1 = compile("(a.x >= 0 && b.y >= 0) && (a in G && b.z <= 1)", DT);
    let m2 = compile("a.x >= 0 && (b.y >= 0 && (a in G && b.z <= 1))", DT);
    let s = random_signals(&m1, 3, 1.0);
    for smoothing in [Smoothing::Lse, Smoothing::Under] {
        let (t1, t2) = (
            stlc::ir::lower(&m1, smoothing).unwrap(),
            stlc::ir::lower(&m2, smoothing).unwrap(),
        );
        let v1 = Evaluator::new(&t1).smooth(&s, 20.0);
        let v2 = Evaluator::new(&t2).smooth(&s, 20.0);
        assert_eq!(v1.to_bits(), v2.to_bits(), "{smoothing:?}");
    }
}

#[test]
fn reach_avoid_delta_matches_the_notes() {
    // fbl-notes §1.1: k = 50, 161 samples: D = 2: [rho - 0.134, rho + 0.102]; D = 4: -0.154;
    // D = 8: -0.177.
    let src = std::fs::read_to_string(crate::common::root("specs/reach_avoid.stl")).unwrap();
    for (d, down) in [(2, 0.134), (4, 0.154), (8, 0.177)] {
        let m = stlc::compile(&src, &stlc::sema::Options { agents: Some(d) })
            .mission
            .unwrap();
        let tape = stlc::ir::lower(&m, Smoothing::Lse).unwrap();
        let (dn, up) = tape.error_bound(50.0);
        assert!(
            (dn - down).abs() < 5e-4 && (up - 0.102).abs() < 5e-4,
            "D = {d}: [{dn}, {up}]"
        );
    }
}

#[test]
fn dump_ir_of_every_spec() {
    for (stem, path) in crate::common::stl_files("specs") {
        let src = std::fs::read_to_string(&path).unwrap();
        let m = stlc::compile(&src, &Default::default()).mission.unwrap();
        let tape = stlc::ir::lower(&m, Smoothing::Lse).unwrap();
        snap!(
            format!("ir_{stem}"),
            stlc::ir::print::dump(&tape, &src, stlc::ir::DEFAULT_K)
        );
    }
}

#[test]
fn instructions_the_root_does_not_read_come_after_it() {
    // Found by the `eval` fuzz target: `false -> …` folds away, leaving instructions the root
    // does not read, one of which reads the root; the incremental layout put the root after
    // it (an out-of-range read).
    let src = "region R0 = box([-2, -2, 0], [0, -1, 1]);\n\
               planner { dt = 0.5s; tau = 1s; k = 50; }\n\
               fleet uav[2] { start = [[0, 0, 1], [1, 0, 1]]; }\n\
               mission ((false -> (forall q0 in agents: ((((uav[1] in R0)) U[0, 0] ((q0.z <= -3))) \
               && (uav[1] in R0)))) <-> (uav[1] in R0));\n";
    let m = stlc::compile(src, &Default::default()).mission.unwrap();
    let tape = stlc::ir::lower(&m, Smoothing::Lse).unwrap();
    let mut inc = Evaluator::incremental(&tape);
    let (mut g, mut gw) = (
        Signals::zeros(m.agents.len(), m.samples),
        Signals::zeros(m.agents.len(), m.samples),
    );
    for seed in 0..3 {
        let s = random_signals(&m, seed, 1.0);
        let (e, v) = inc.exact_and_gradient(&s, 50.0, &mut gw, &[true, true]);
        let mut whole = Evaluator::new(&tape);
        assert_eq!(e.to_bits(), whole.exact(&s).to_bits());
        assert_eq!(v.to_bits(), whole.gradient(&s, 50.0, &mut g).to_bits());
        assert!(
            g.data
                .iter()
                .zip(&gw.data)
                .all(|(x, y)| x.to_bits() == y.to_bits())
        );
    }
}

#[test]
fn a_pass_that_does_not_cull_brings_up_what_culled_passes_left_behind() {
    // Five UAVs of a swarm hovering at their goals, the fifth first passing close to the
    // first: their separation term is the minimum. Then the fifth stays at its goal, 2.4 m
    // off: the planner's pass culls that term (and never looks at it), leaving its old value,
    // the minimum, in the buffer. A plain smooth pass at the same signals (no agent moved
    // since) must not use that value: it is the whole pass's, bit for bit.
    let (m, tape) = bundled("swarm", 5);
    let place = |close: bool| {
        let mut s = Signals::zeros(m.agents.len(), m.samples);
        for a in 0..5 {
            let x = s.component_mut(AgentId(a), Signal::Pos, Axis::X);
            x.fill(0.6 * a as f64);
            if a == 4 && close {
                x[..40].fill(0.1);
            }
            s.component_mut(AgentId(a), Signal::Pos, Axis::Y).fill(3.0);
            s.component_mut(AgentId(a), Signal::Pos, Axis::Z).fill(1.0);
        }
        s
    };
    let (near, far) = (place(true), place(false));
    let mut whole = Evaluator::new(&tape);
    assert_ne!(
        whole.smooth(&near, 50.0).to_bits(),
        whole.smooth(&far, 50.0).to_bits()
    );
    let mut inc = Evaluator::incremental(&tape);
    let mut g = near.clone();
    let want = vec![true; 5];
    // (whole passes first, which cull nothing: every group is up to date at `near`)
    inc.exact(&near);
    inc.gradient(&near, 50.0, &mut g);
    inc.exact_and_gradient(&far, 50.0, &mut g, &want);
    assert!(inc.culled() > 0, "the far pair is culled");
    let got = inc.smooth(&far, 50.0);
    assert_eq!(got.to_bits(), whole.smooth(&far, 50.0).to_bits());
}
