//! (a) Source text through parse, check, lowering and every printer: nothing may panic, and
//! a mission that checks must lower (the rule "if `stlc check` accepts it, every command
//! does").
#![no_main]

use libfuzzer_sys::fuzz_target;
use stlc::diag::{RenderStyle, render};

/// The largest expanded formula lowered and dumped per input: larger ones take seconds each
/// (a fleet of 1,050 with every pair, 1.1 million nodes, took over a minute here through both
/// lowerings and dumps, a timeout of the CI pass); `stlc bench scale` lowers such fleets
/// (swarm at 1,024 UAVs, 525,000 terms) instead.
const LOWER_NODES: usize = 100_000;

fuzz_target!(|data: &[u8]| {
    let Ok(src) = std::str::from_utf8(data) else {
        return;
    };
    let out = stlc::compile(src, &Default::default());
    let _ = render(&out.diagnostics, "fuzz.stl", src, RenderStyle::plain());
    if let Some(m) = out.mission {
        let _ = stlc::sema::print::summary(&m);
        let _ = stlc::sema::print::formula(&m, &m.formula);
        if m.formula.size() > LOWER_NODES {
            return;
        }
        for s in [stlc::ir::Smoothing::Lse, stlc::ir::Smoothing::Under] {
            let tape = stlc::ir::lower(&m, s).expect("a checked mission lowers");
            let _ = stlc::ir::print::dump(&tape, src, 50.0);
        }
    }
});
