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
    // File codes (`traj-*`, `export-*`, `plan-*`) are about other inputs: see
    // `every_file_code_is_produced`.
    let missing: Vec<&str> = Code::ALL
        .iter()
        .filter(|c| !c.is_file())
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
    // Mission codes in docs/language.md, file codes in docs/cli.md.
    let language = std::fs::read_to_string(crate::common::root("docs/language.md")).unwrap();
    let cli = std::fs::read_to_string(crate::common::root("docs/cli.md")).unwrap();
    let missing: Vec<&str> = Code::ALL
        .iter()
        .filter(|c| {
            !if c.is_file() { &cli } else { &language }.contains(&format!("`{}`", c.as_str()))
        })
        .map(|c| c.as_str())
        .collect();
    assert!(
        missing.is_empty(),
        "codes missing from docs/language.md (mission) or docs/cli.md (files): {missing:?}"
    );
}

/// Every file code (`traj-*`, `export-*`, `plan-*`) is produced by the command line, rendered
/// like a compiler diagnostic (`stlc::CODE` then `× message`), with a non-zero exit.
#[test]
fn every_file_code_is_produced() {
    use crate::common::{stlc_cli, tmpdir};
    let d = tmpdir("file-codes");
    let w = |name: &str, text: &str| {
        let p = d.join(name);
        std::fs::write(&p, text).unwrap();
        p.to_str().unwrap().to_string()
    };
    let spec = w(
        "s.stl",
        "region arena = box([-2, -2, 0], [2, 2, 2]);\nplanner { workspace = arena; }\n\
         agent a { start = [0, 0, 1]; }\nmission always[0, 1] (a.vel.x <= 1);\n",
    );
    let twins = w(
        "twins.stl",
        "fleet uav[1] { start = [0, 0, 1]; }\nagent uav_1 { start = [1, 1, 1]; }\nmission true;\n",
    );
    let pts = |n: usize, p: &str| vec![p; n].join(",");
    let traj = |dt: &str, name: &str, p: &str, n: usize, v: bool| {
        let v = if v {
            format!(", \"v\": [{}]", pts(n, "[0,0,0]"))
        } else {
            String::new()
        };
        format!(
            "{{\"dt\": {dt}, \"agents\": [{{\"name\": \"{name}\", \"p\": [{}]{v}}}]}}",
            pts(n, p)
        )
    };
    // A real plan, and copies edited to be refused.
    let plan = d.join("plan.json");
    let plan = plan.to_str().unwrap();
    let o = stlc_cli(&[
        "plan",
        &spec,
        "--no-progress",
        "--out",
        plan,
        "--max-iter",
        "5",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(plan).unwrap();
    let unsat = w(
        "unsat.json",
        &text.replace("\"satisfied\":true", "\"satisfied\":false"),
    );
    let moved = {
        let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
        v["agents"][0]["p"][3][0] = serde_json::json!(0.5);
        w("moved.json", &v.to_string())
    };
    let twin_plan = d.join("twins.json");
    let twin_plan = twin_plan.to_str().unwrap();
    assert!(
        stlc_cli(&["plan", &twins, "--no-progress", "--out", twin_plan])
            .status
            .success()
    );
    let out_dir = d.join("out");
    let out_dir = out_dir.to_str().unwrap();
    let cases: Vec<(&str, Vec<String>)> = vec![
        (
            "traj-format",
            vec!["eval".into(), spec.clone(), w("f.json", "{")],
        ),
        (
            "traj-dt",
            vec![
                "eval".into(),
                spec.clone(),
                w("dt.json", &traj("0.1", "a", "[0,0,1]", 21, true)),
            ],
        ),
        (
            "traj-agent",
            vec![
                "eval".into(),
                spec.clone(),
                w("ag.json", &traj("0.05", "zz", "[0,0,1]", 21, true)),
            ],
        ),
        (
            "traj-ragged",
            vec![
                "eval".into(),
                spec.clone(),
                w("rg.json", &traj("0.05", "a", "[0,0]", 21, true)),
            ],
        ),
        (
            "traj-non-finite",
            vec![
                "eval".into(),
                spec.clone(),
                w("nf.json", &traj("0.05", "a", "[0,0,1e999]", 21, true)),
            ],
        ),
        (
            "traj-short",
            vec![
                "eval".into(),
                spec.clone(),
                w("sh.json", &traj("0.05", "a", "[0,0,1]", 3, true)),
            ],
        ),
        (
            "traj-missing-signal",
            vec![
                "eval".into(),
                spec.clone(),
                w("ms.json", &traj("0.05", "a", "[0,0,1]", 21, false)),
            ],
        ),
        (
            "export-no-waypoints",
            vec![
                "export".into(),
                w("nw.json", &traj("0.05", "a", "[0,0,1]", 21, true)),
                "--format".into(),
                "json".into(),
                "--out".into(),
                "-".into(),
            ],
        ),
        (
            "export-mismatch",
            vec![
                "export".into(),
                moved,
                "--format".into(),
                "json".into(),
                "--out".into(),
                "-".into(),
            ],
        ),
        (
            "export-refused",
            vec![
                "export".into(),
                unsat,
                "--format".into(),
                "json".into(),
                "--out".into(),
                "-".into(),
            ],
        ),
        (
            "export-rate",
            vec![
                "export".into(),
                plan.into(),
                "--format".into(),
                "setpoints".into(),
                "--rate".into(),
                "0".into(),
                "--out".into(),
                out_dir.into(),
            ],
        ),
        (
            "export-name",
            vec![
                "export".into(),
                twin_plan.into(),
                "--format".into(),
                "crazyswarm".into(),
                "--out".into(),
                out_dir.into(),
            ],
        ),
        (
            "plan-setting",
            vec!["plan".into(), spec.clone(), "--alpha".into(), "-1".into()],
        ),
        (
            "plan-start",
            vec![
                "plan".into(),
                spec.clone(),
                "--starts".into(),
                w("out.json", "{\"starts\": [[9, 9, 9]]}"),
            ],
        ),
        (
            "plan-starts",
            vec![
                "plan".into(),
                spec.clone(),
                "--starts".into(),
                w("two.json", "{\"starts\": [[0, 0, 1], [1, 1, 1]]}"),
            ],
        ),
        (
            "plan-file",
            vec![
                "plot".into(),
                w("bad.json", "{\"dt\": 0.05, \"agents\": []}"),
                "--spec".into(),
                spec.clone(),
                "--out".into(),
                "/dev/null".into(),
            ],
        ),
    ];
    let mut seen: Vec<&str> = Vec::new();
    for (code, args) in &cases {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = stlc_cli(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        // A bad request is a usage error (2); a bad file is rejected (1).
        let want = if matches!(*code, "plan-setting" | "plan-start" | "export-rate") {
            2
        } else {
            1
        };
        assert!(
            o.status.code() == Some(want)
                && err.contains(&format!("stlc::{code}\n"))
                && err.contains('×'),
            "{code}: {:?}\n{err}",
            o.status.code()
        );
        seen.push(code);
    }
    let file_codes: Vec<&str> = Code::ALL
        .iter()
        .filter(|c| c.is_file())
        .map(|c| c.as_str().trim_start_matches("stlc::"))
        .collect();
    assert_eq!(
        seen, file_codes,
        "every file code has a case, in table order"
    );
}
