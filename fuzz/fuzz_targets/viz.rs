//! (d) plan.json text through `stlc plot` (SVG) and `stlc view` (HTML page): any plan the
//! reader accepts is drawn or refused with an error, never a panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::sync::OnceLock;
use stlc::sema::Mission;

fn mission() -> &'static Mission {
    static M: OnceLock<Mission> = OnceLock::new();
    M.get_or_init(|| {
        let src = include_str!("../../specs/reach_avoid.stl");
        stlc::compile(src, &stlc::sema::Options { agents: Some(2) })
            .mission
            .expect("the bundled spec checks")
    })
}

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(doc) = stlc::viz::PlanDoc::parse(text) {
        let _ = stlc::viz::svg::plot(&doc, mission());
        let _ = stlc::viz::view::page(&doc, mission());
    }
});
