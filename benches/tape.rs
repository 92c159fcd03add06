//! Tape evaluation: `cargo bench --bench tape`. Results are in docs/performance.md.
//!
//! - exact forward, smooth forward and gradient on specs/reach_avoid.stl with 8 and 32 agents;
//! - growth with the window width: exact and smooth `eventually` (sliding window, O(n)) and
//!   until (O(n · window)), at a fixed number of outputs.

use divan::Bencher;
use stlc::ir::{Evaluator, Signals, Smoothing, Tape};

fn main() {
    divan::main();
}

fn reach_avoid(agents: usize) -> (Tape, Signals) {
    let src = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/specs/reach_avoid.stl"
    ))
    .unwrap();
    let m = stlc::compile(
        &src,
        &stlc::sema::Options {
            agents: Some(agents),
        },
    )
    .mission
    .unwrap();
    let tape = stlc::ir::lower(&m, Smoothing::Lse).unwrap();
    (tape, signals(m.agents.len(), m.samples))
}

fn signals(agents: usize, samples: usize) -> Signals {
    let mut s = Signals::zeros(agents, samples);
    let mut x: u64 = 0x9E3779B97F4A7C15;
    for v in s.data.iter_mut() {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        *v = (x >> 11) as f64 / (1u64 << 53) as f64 * 4.0 - 2.0;
    }
    s
}

const AGENTS: &[usize] = &[8, 32];

#[divan::bench(args = AGENTS)]
fn exact(b: Bencher, agents: usize) {
    let (tape, s) = reach_avoid(agents);
    let mut ev = Evaluator::new(&tape);
    b.bench_local(|| ev.exact(divan::black_box(&s)));
}

#[divan::bench(args = AGENTS)]
fn smooth(b: Bencher, agents: usize) {
    let (tape, s) = reach_avoid(agents);
    let mut ev = Evaluator::new(&tape);
    b.bench_local(|| ev.smooth(divan::black_box(&s), 50.0));
}

#[divan::bench(args = AGENTS)]
fn gradient(b: Bencher, agents: usize) {
    let (tape, s) = reach_avoid(agents);
    let mut ev = Evaluator::new(&tape);
    let mut g = Signals::zeros(s.agents, s.samples);
    b.bench_local(|| ev.gradient(divan::black_box(&s), 50.0, &mut g));
}

/// Window widths in samples (dt = 0.05 s): 1 s .. 32 s.
const WIDTHS: &[usize] = &[20, 80, 320, 640];

fn window_tape(formula: &str) -> (Tape, Signals) {
    let src = format!("agent a {{ start = [0, 0, 0]; }}\nmission {formula};\n");
    let m = stlc::compile(&src, &Default::default()).mission.unwrap();
    let tape = stlc::ir::lower(&m, Smoothing::Lse).unwrap();
    (tape, signals(1, m.samples))
}

/// 201 outputs of `eventually` over a window of `w` samples.
#[divan::bench(args = WIDTHS)]
fn eventually_exact(b: Bencher, w: usize) {
    let (tape, s) = window_tape(&format!("G[0, 10] F[0, {}] a.x >= 0", w as f64 * 0.05));
    let mut ev = Evaluator::new(&tape);
    b.bench_local(|| ev.exact(divan::black_box(&s)));
}

#[divan::bench(args = WIDTHS)]
fn eventually_gradient(b: Bencher, w: usize) {
    let (tape, s) = window_tape(&format!("G[0, 10] F[0, {}] a.x >= 0", w as f64 * 0.05));
    let mut ev = Evaluator::new(&tape);
    let mut g = Signals::zeros(s.agents, s.samples);
    b.bench_local(|| ev.gradient(divan::black_box(&s), 50.0, &mut g));
}

/// 201 outputs of until over a window of `w` samples.
#[divan::bench(args = WIDTHS)]
fn until_exact(b: Bencher, w: usize) {
    let (tape, s) = window_tape(&format!(
        "G[0, 10] (a.x >= -1 U[0, {}] a.y >= 0)",
        w as f64 * 0.05
    ));
    let mut ev = Evaluator::new(&tape);
    b.bench_local(|| ev.exact(divan::black_box(&s)));
}

#[divan::bench(args = WIDTHS)]
fn until_gradient(b: Bencher, w: usize) {
    let (tape, s) = window_tape(&format!(
        "G[0, 10] (a.x >= -1 U[0, {}] a.y >= 0)",
        w as f64 * 0.05
    ));
    let mut ev = Evaluator::new(&tape);
    let mut g = Signals::zeros(s.agents, s.samples);
    b.bench_local(|| ev.gradient(divan::black_box(&s), 50.0, &mut g));
}
