//! The bad-file corpus: every fixture in `tests/fixtures/bad` carries its expected codes in a
//! header (`// expect: stlc::CODE`, optional `// agents: N`); its rendered diagnostics are
//! snapshotted with its source.

use crate::common::stl_files;
use stlc::diag::{Code, RenderStyle, Severity, render};

struct Fixture {
    name: String,
    src: String,
    expect: Vec<String>,
    agents: Option<usize>,
}

fn fixtures() -> Vec<Fixture> {
    stl_files("tests/fixtures/bad")
        .into_iter()
        .map(|(name, path)| {
            let src = std::fs::read_to_string(&path).unwrap();
            let mut expect = Vec::new();
            let mut agents = None;
            for line in src.lines() {
                if let Some(c) = line.strip_prefix("// expect: ") {
                    expect.push(c.trim().to_string());
                } else if let Some(n) = line.strip_prefix("// agents: ") {
                    agents = Some(n.trim().parse().unwrap());
                }
            }
            assert!(!expect.is_empty(), "{name}: no `// expect:` header");
            Fixture {
                name,
                src,
                expect,
                agents,
            }
        })
        .collect()
}

#[test]
fn every_fixture_reports_its_codes() {
    for f in fixtures() {
        let out = stlc::compile(&f.src, &stlc::sema::Options { agents: f.agents });
        let got: Vec<&str> = out.diagnostics.iter().map(|d| d.code.as_str()).collect();
        for e in &f.expect {
            assert!(
                got.contains(&e.as_str()),
                "{}: expected {e}, got {got:?}",
                f.name
            );
        }
        let wants_error = f.expect.iter().any(|e| {
            Code::ALL
                .iter()
                .find(|c| c.as_str() == e)
                .is_some_and(|c| c.severity() == Severity::Error)
        });
        assert_eq!(
            out.mission.is_none(),
            wants_error,
            "{}: mission accepted = {}",
            f.name,
            out.mission.is_some()
        );
        let rendered = render(
            &out.diagnostics,
            &format!("{}.stl", f.name),
            &f.src,
            RenderStyle::plain(),
        );
        snap!(
            format!("diag_{}", f.name),
            format!("--- source\n{}--- diagnostics\n{}", f.src, rendered)
        );
    }
}

#[test]
fn every_code_has_a_fixture() {
    let all: Vec<String> = fixtures().into_iter().flat_map(|f| f.expect).collect();
    let missing: Vec<&str> = Code::ALL
        .iter()
        .map(|c| c.as_str())
        .filter(|c| !all.iter().any(|a| a == c))
        .collect();
    assert!(
        missing.is_empty(),
        "codes without a fixture in tests/fixtures/bad: {missing:?}"
    );
}

#[test]
fn diagnostics_are_sorted_and_all_reported() {
    // Three independent problems in one file: all three are reported, in source order.
    let src = "param a = 1;\nparam a = 2;\nagent x { start = [0, 0, 0]; }\nmission always[2, 1] (x in Nowhere) && x.pos >= 1;\n";
    let out = stlc::compile(src, &Default::default());
    let codes: Vec<&str> = out.diagnostics.iter().map(|d| d.code.as_str()).collect();
    assert_eq!(
        codes,
        [
            "stlc::duplicate-definition",
            "stlc::reversed-interval",
            "stlc::unknown-name",
            "stlc::type-mismatch"
        ]
    );
    let starts: Vec<usize> = out
        .diagnostics
        .iter()
        .map(|d| d.primary.as_ref().unwrap().span.start)
        .collect();
    assert!(starts.windows(2).all(|w| w[0] <= w[1]), "{starts:?}");
}

#[test]
fn syntax_errors_do_not_hide_later_items() {
    // The broken region is reported once; its uses are not reported again as unknown, and the
    // error in the mission after it is still found.
    let src = "region G = box([1, 1, 0], [2, 2, 1];\nagent a { start = [0, 0, 0]; }\nmission eventually[0, 1] (a in G) && a.pos >= 1;\n";
    let out = stlc::compile(src, &Default::default());
    let codes: Vec<&str> = out.diagnostics.iter().map(|d| d.code.as_str()).collect();
    assert_eq!(codes, ["stlc::syntax", "stlc::type-mismatch"]);
}

#[test]
fn did_you_mean_suggests_close_names_only() {
    let src = "region goal = box([1, 1, 0], [2, 2, 1]);\nagent a { start = [0, 0, 0]; }\nmission eventually[0, 1] (a in gaol) && eventually[0, 1] (a in zzz);\n";
    let out = stlc::compile(src, &Default::default());
    let helps: Vec<Option<&str>> = out.diagnostics.iter().map(|d| d.help.as_deref()).collect();
    assert_eq!(helps, [Some("did you mean `goal`?"), None]);
}

#[test]
fn errors_inside_macros_point_into_the_body_and_at_the_use() {
    let src = "agent a { start = [0, 0, 0]; }\nlet m(d) = d.pos >= 1;\nmission m(a);\n";
    let out = stlc::compile(src, &Default::default());
    assert_eq!(out.diagnostics.len(), 1);
    let d = &out.diagnostics[0];
    assert_eq!(d.code, Code::TypeMismatch);
    assert_eq!(d.primary.as_ref().unwrap().span.text(src), "d.pos");
    assert_eq!(d.secondary[0].span.text(src), "m(a)");
}

#[test]
fn every_code_is_documented() {
    let doc = std::fs::read_to_string(crate::common::root("docs/language.md")).unwrap();
    let missing: Vec<&str> = Code::ALL
        .iter()
        .map(|c| c.as_str())
        .filter(|c| !doc.contains(&format!("`{c}`")))
        .collect();
    assert!(
        missing.is_empty(),
        "codes missing from docs/language.md: {missing:?}"
    );
}
