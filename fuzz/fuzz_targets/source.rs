//! (a) Source text through parse, check, lowering and every printer: nothing may panic, and
//! a mission that checks must lower (the rule "if `stlc check` accepts it, every command
//! does").
#![no_main]

use libfuzzer_sys::fuzz_target;
use stlc::diag::{RenderStyle, render};

fuzz_target!(|data: &[u8]| {
    let Ok(src) = std::str::from_utf8(data) else {
        return;
    };
    let out = stlc::compile(src, &Default::default());
    let _ = render(&out.diagnostics, "fuzz.stl", src, RenderStyle::plain());
    if let Some(m) = out.mission {
        let _ = stlc::sema::print::summary(&m);
        let _ = stlc::sema::print::formula(&m, &m.formula);
        for s in [stlc::ir::Smoothing::Lse, stlc::ir::Smoothing::Under] {
            let tape = stlc::ir::lower(&m, s).expect("a checked mission lowers");
            let _ = stlc::ir::print::dump(&tape, src, 50.0);
        }
    }
});
