//! The active-set projection against clarabel, the reference: on every polytope of every
//! bundled spec (each agent and axis of the default fleet, starts from seed 1) and on
//! reach_avoid under other limits, for random points of three kinds (FBDL-like steps from the
//! last answer, far points, points a hair outside the last answer), warm-started as FBDL
//! calls it. Each answer must be feasible to 1e-12 before the pull-back (and exactly after
//! it), satisfy the KKT conditions, be at least as good as clarabel's answer, and have its
//! objective to 1e-9 relative (relative to 1 m², the waypoints' scale, below an objective of
//! 1 m², where clarabel's own absolute accuracy is the limit).
//!
//! `cargo test` runs 100 points per polytope; `.ci/run` runs the 10,000-point test in release
//! (`cargo test --test it projections_match_clarabel_on_10000_points -- --ignored`; clarabel,
//! which dominates, is optimised in the test profile too).

use clarabel::algebra::CscMatrix;
use clarabel::solver::DefaultSolver;
use clarabel::solver::IPSolver;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use stlc::plan::active_set::ActiveSet;
use stlc::plan::qp::{Limits, QpKind, Rows, clarabel_settings, lifted};
use stlc::plan::{self, Problem};

/// Clarabel's banded form of a polytope: `P`, `A`, the cones, `b`.
type Reference = (
    CscMatrix<f64>,
    CscMatrix<f64>,
    Vec<clarabel::solver::SupportedConeT<f64>>,
    Vec<f64>,
);

/// Other limits for a spec's own.
type Variant = Box<dyn Fn(Limits) -> Limits>;

/// Every polytope checked: a name, the rows and the workspace bounds of the axis.
fn polytopes() -> Vec<(String, Rows, (f64, f64), Reference)> {
    let mut out = Vec::new();
    for spec in ["reach_avoid", "reach_avoid_until", "surveillance"] {
        let path = format!("{}/specs/{spec}.stl", env!("CARGO_MANIFEST_DIR"));
        let src = std::fs::read_to_string(&path).unwrap();
        let m = stlc::compile(&src, &Default::default()).mission.unwrap();
        let tape = stlc::ir::lower(&m, stlc::ir::Smoothing::Lse).unwrap();
        let starts = plan::starts::resolve(&m, 1).unwrap();
        let p = Problem::new(&m, &tape, starts).unwrap();
        let mut variants: Vec<(String, Variant)> = vec![("".into(), Box::new(|l| l))];
        if spec == "reach_avoid" {
            variants.push((
                " slow".into(),
                Box::new(|l| Limits {
                    vel: (-0.3, 0.3),
                    acc: (-0.4, 0.4),
                    ..l
                }),
            ));
            variants.push((
                " agile".into(),
                Box::new(|l| Limits {
                    vel: (-2.0, 2.5),
                    acc: (-3.0, 2.0),
                    ..l
                }),
            ));
            variants.push((
                " no workspace".into(),
                Box::new(|l| Limits {
                    workspace: None,
                    ..l
                }),
            ));
        }
        for (label, f) in &variants {
            for a in 0..p.agents() {
                for l in 0..3 {
                    let lim = f(p.limits[a][l]);
                    let rows = Rows::new(&p.map, p.starts[a][l], &lim).unwrap();
                    let ws = lim
                        .workspace
                        .unwrap_or((p.starts[a][l] - 3.0, p.starts[a][l] + 3.0));
                    out.push((
                        format!("{spec}{label} {} axis {l}", p.names[a]),
                        rows,
                        ws,
                        lifted(&p.map, p.starts[a][l], &lim, true),
                    ));
                }
            }
        }
    }
    out
}

/// What the comparison found over all points.
#[derive(Default, Debug)]
struct Worst {
    points: usize,
    objective_rel: f64,
    objective_abs: f64,
    violation: f64,
    stationarity: f64,
    inside: usize,
}

/// Checks every polytope (in parallel: each has its own random stream).
fn check(points: usize) -> Worst {
    use rayon::prelude::*;
    polytopes()
        .into_par_iter()
        .enumerate()
        .map(|(i, poly)| check_one(points, i as u64, poly))
        .reduce(Worst::default, |a, b| Worst {
            points: a.points + b.points,
            objective_rel: a.objective_rel.max(b.objective_rel),
            objective_abs: a.objective_abs.max(b.objective_abs),
            violation: a.violation.max(b.violation),
            stationarity: a.stationarity.max(b.stationarity),
            inside: a.inside + b.inside,
        })
}

fn check_one(
    points: usize,
    stream: u64,
    (name, rows, (lo, hi), (pm, am, cones, bl)): (String, Rows, (f64, f64), Reference),
) -> Worst {
    let mut worst = Worst::default();
    let mut rng = ChaCha8Rng::seed_from_u64(2026);
    rng.set_stream(stream);
    let mut settings = clarabel_settings(QpKind::Projection);
    settings.tol_gap_abs = 1e-11;
    settings.tol_gap_rel = 1e-11;
    settings.tol_feas = 1e-11;
    settings.tol_ktratio = 1e-8;
    settings.iterative_refinement_enable = true;
    settings.max_iter = 500;
    {
        let n = rows.dim();
        let mut proj = ActiveSet::new(rows.polytope());
        let mut reference =
            DefaultSolver::new(&pm, &vec![0.0; 2 * n], &am, &bl, &cones, settings.clone()).unwrap();
        // The last answer; the hover point is feasible.
        let mut last = rows.hover();
        let mut x = vec![0.0; n];
        let mut z = vec![0.0; n];
        for i in 0..points {
            match i % 3 {
                0 => {
                    let scale = 10f64.powf(rng.random_range(-4.0..1.0));
                    for (z, l) in z.iter_mut().zip(&last) {
                        *z = l + scale * rng.random_range(-1.0..1.0);
                    }
                }
                1 => {
                    let w = hi - lo;
                    for z in z.iter_mut() {
                        *z = rng.random_range(lo - w..hi + w);
                    }
                }
                _ => {
                    for (z, l) in z.iter_mut().zip(&last) {
                        *z = l + 1e-9 * rng.random_range(-1.0..1.0);
                    }
                }
            }
            let stats = proj
                .project(&z, &mut x)
                .unwrap_or_else(|e| panic!("{name}, point {i}: {e:?} at {z:?}"));
            worst.inside += stats.inside as usize;
            // Feasible before the guard, exactly after it.
            let v = rows.violation(&x);
            worst.violation = worst.violation.max(v);
            assert!(v <= 1e-12, "{name}, point {i}: violation {v:e}");
            let mut guarded = x.clone();
            rows.pull_back(&mut guarded);
            assert!(
                rows.violation(&guarded) <= 0.0,
                "{name}, point {i}: after the guard {:e} (before {v:e}) {x:?} {guarded:?}",
                rows.violation(&guarded)
            );
            // KKT: x − z + Σ λ c = 0 with λ ≥ 0 on the active sides.
            let poly = proj.polytope();
            let mut g: Vec<f64> = x.iter().zip(&z).map(|(x, z)| x - z).collect();
            for (row, upper, l) in proj.active() {
                assert!(l >= 0.0, "{name}, point {i}: multiplier {l}");
                let c = poly.normal(row, upper);
                for (g, c) in g.iter_mut().zip(c) {
                    *g += l * c;
                }
            }
            let scale = 1.0 + z.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let st = g.iter().fold(0.0f64, |m, v| m.max(v.abs())) / scale;
            worst.stationarity = worst.stationarity.max(st);
            assert!(st <= 1e-12, "{name}, point {i}: stationarity {st:e}");
            // Clarabel's objective, at its answer pulled back onto the polytope.
            let mut q: Vec<f64> = z.iter().map(|v| -v).collect();
            q.resize(2 * n, 0.0);
            reference.update_q(&q).unwrap();
            reference.solve();
            let sol = &reference.solution;
            assert!(
                matches!(
                    sol.status,
                    clarabel::solver::SolverStatus::Solved
                        | clarabel::solver::SolverStatus::AlmostSolved
                ),
                "{name}, point {i}: clarabel {:?}",
                sol.status
            );
            let mut xc = sol.x[..n].to_vec();
            rows.pull_back(&mut xc);
            let (fa, fc) = (Rows::objective(&x, &z), Rows::objective(&xc, &z));
            // The active-set answer is optimal, clarabel's pulled-back one only feasible: it
            // can never be better (beyond rounding).
            assert!(
                fa <= fc * (1.0 + 1e-12) + 1e-18,
                "{name}, point {i}: objective {fa} above clarabel's {fc}"
            );
            // 1e-9 relative to the objective, or to 1 m² (the waypoints' scale) below it,
            // where clarabel's own absolute accuracy (its 1e-11 gap, then the pull-back of
            // its answer) is the limit.
            let diff = (fa - fc).abs();
            if fc >= 1.0 {
                worst.objective_rel = worst.objective_rel.max(diff / fc);
            } else {
                worst.objective_abs = worst.objective_abs.max(diff);
            }
            assert!(
                diff <= 1e-9 * fc.max(1.0),
                "{name}, point {i}: objective {fa} vs clarabel's {fc} ({diff:e})"
            );
            last.copy_from_slice(&guarded);
            worst.points += 1;
        }
    }
    worst
}

#[test]
fn projections_match_clarabel() {
    let w = check(100);
    eprintln!("{w:?}");
    assert!(w.points >= 100 * 40);
    // Some of the points are inside and skip the solve; most are not.
    assert!(w.inside > 0 && w.inside < w.points / 2, "{w:?}");
}

#[test]
#[ignore = "10,000 points per polytope (7–10 minutes): run by .ci/run"]
fn projections_match_clarabel_on_10000_points() {
    let w = check(10_000);
    eprintln!("{w:?}");
    assert!(w.points >= 10_000 * 40);
}
