//! (c) The readers of trajectory files and plan.json, and export from a plan read: any text
//! is a value or a coded error, never a panic; what is accepted evaluates to a number.
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::sync::OnceLock;
use stlc::ir::{Evaluator, Smoothing, Tape};
use stlc::sema::Mission;

fn mission() -> &'static (Mission, Tape) {
    static M: OnceLock<(Mission, Tape)> = OnceLock::new();
    M.get_or_init(|| {
        let src = include_str!("../../specs/reach_avoid.stl");
        let m = stlc::compile(src, &stlc::sema::Options { agents: Some(2) })
            .mission
            .expect("the bundled spec checks");
        let t = stlc::ir::lower(&m, Smoothing::Lse).expect("and lowers");
        (m, t)
    })
}

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let (m, tape) = mission();
    if let Ok(sig) = stlc::traj::parse(text, m, tape) {
        let mut ev = Evaluator::new(tape);
        let exact = ev.exact(&sig);
        assert!(!exact.is_nan(), "accepted trajectory gives NaN");
        let smooth = ev.smooth(&sig, 50.0);
        assert!(
            smooth.is_finite(),
            "accepted trajectory gives smooth {smooth}"
        );
    }
    if let Ok(doc) = stlc::viz::PlanDoc::parse(text) {
        let _ = stlc::export::refusal(&doc);
        if let Ok(fleet) = stlc::export::Fleet::from_plan(&doc) {
            let _ = stlc::export::pieces_json(&fleet);
            for v in &fleet.vehicles {
                let _ = stlc::export::crazyswarm_csv(&v.pieces);
                let _ = stlc::export::setpoints_csv(&v.pieces, 10.0, stlc::export::Frame::Ned);
            }
        }
    }
});
