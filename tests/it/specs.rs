//! The bundled missions: each checks cleanly, and its `check` summary is snapshotted.

use crate::common::stl_files;

/// Further summaries: (snapshot, spec, --agents).
pub const EXTRA: &[(&str, &str, usize)] = &[
    ("spec_reach_avoid_agents_2", "reach_avoid", 2),
    ("spec_reach_avoid_agents_8", "reach_avoid", 8),
];

fn summary(path: &std::path::Path, agents: Option<usize>) -> String {
    let src = std::fs::read_to_string(path).unwrap();
    let out = stlc::compile(&src, &stlc::sema::Options { agents });
    assert!(
        out.diagnostics.is_empty(),
        "{}: {:?}",
        path.display(),
        out.diagnostics
    );
    stlc::sema::print::summary(&out.mission.unwrap())
}

#[test]
fn specs_check_cleanly() {
    for (stem, path) in stl_files("specs") {
        snap!(format!("spec_{stem}"), summary(&path, None));
    }
    for (name, spec, n) in EXTRA {
        snap!(
            *name,
            summary(&crate::common::root(&format!("specs/{spec}.stl")), Some(*n))
        );
    }
}

#[test]
fn paper_missions_have_the_papers_horizons() {
    // FBDL §VI: 8 s (eq. 4), 6 s (eq. 5), 18 s (eq. 6); N = hrz / tau segments at tau = 1 s.
    for (stem, hrz, agents, pairs) in [
        ("reach_avoid", 8.0, 4, 6),
        ("reach_avoid_until", 6.0, 2, 1),
        ("surveillance", 18.0, 3, 3),
    ] {
        let src =
            std::fs::read_to_string(crate::common::root(&format!("specs/{stem}.stl"))).unwrap();
        let m = stlc::compile(&src, &Default::default()).mission.unwrap();
        assert_eq!(m.horizon, hrz, "{stem}");
        assert_eq!(m.segments, hrz as usize, "{stem}");
        assert_eq!(m.samples, hrz as usize * 20 + 1, "{stem}");
        assert_eq!(m.agents.len(), agents, "{stem}");
        // One separation predicate per unordered pair.
        let text = stlc::sema::print::formula(&m, &m.formula);
        assert_eq!(text.matches(">= 0.2").count(), pairs, "{stem}: {text}");
    }
}

#[test]
fn agents_override_resizes_the_fleet() {
    let path = crate::common::root("specs/reach_avoid.stl");
    let src = std::fs::read_to_string(path).unwrap();
    for d in [1usize, 2, 8, 32] {
        let m = stlc::compile(&src, &stlc::sema::Options { agents: Some(d) })
            .mission
            .unwrap();
        assert_eq!(m.agents.len(), d);
        let text = stlc::sema::print::formula(&m, &m.formula);
        // 2 conjuncts per agent (avoid U, reach G) and one per pair.
        assert_eq!(text.matches("in U").count(), d);
        assert_eq!(
            text.matches("dist").count() + text.matches("norm_inf").count(),
            d * (d - 1) / 2
        );
    }
}
