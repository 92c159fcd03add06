//! `stlc eval` and trajectory files.

use crate::common::root;
use std::process::Command;
use stlc::diag::Code;

/// A trajectory file text: each agent hovers at `p` for `n` samples at `dt`.
fn hover(agents: &[(&str, [f64; 3])], n: usize, dt: f64, with_va: bool) -> String {
    let pts = |p: [f64; 3]| vec![format!("[{}, {}, {}]", p[0], p[1], p[2]); n].join(", ");
    let zeros = vec!["[0, 0, 0]"; n].join(", ");
    let items: Vec<String> = agents
        .iter()
        .map(|(name, p)| {
            if with_va {
                format!(
                    "{{\"name\": \"{name}\", \"p\": [{}], \"v\": [{zeros}], \"a\": [{zeros}]}}",
                    pts(*p)
                )
            } else {
                format!("{{\"name\": \"{name}\", \"p\": [{}]}}", pts(*p))
            }
        })
        .collect();
    format!("{{\"dt\": {dt}, \"agents\": [{}]}}", items.join(", "))
}

fn mission(src: &str) -> (stlc::sema::Mission, stlc::ir::Tape) {
    let m = stlc::compile(src, &Default::default()).mission.unwrap();
    let t = stlc::ir::lower(&m, stlc::ir::Smoothing::Lse).unwrap();
    (m, t)
}

const SPEC: &str = "region G = box([0, 0, 0], [1, 1, 1]);\nagent a { start = [0.5, 0.5, 0.5]; }\nagent b { start = [3, 3, 3]; }\nmission G[0, 1] (a in G) && G[0, 1] a.vel.x <= 1;\n";

fn codes(json: &str) -> Vec<Code> {
    let (m, t) = mission(SPEC);
    match stlc::traj::parse(json, &m, &t) {
        Ok(_) => vec![],
        Err(es) => es.into_iter().map(|e| e.code).collect(),
    }
}

#[test]
fn trajectory_problems_have_codes() {
    let good = hover(
        &[("a", [0.5, 0.5, 0.5]), ("b", [3.0, 3.0, 3.0])],
        21,
        0.05,
        true,
    );
    assert_eq!(codes(&good), vec![]);
    let cases: Vec<(String, Code)> = vec![
        (
            hover(&[("a", [0.5; 3]), ("b", [3.0; 3])], 20, 0.05, true),
            Code::TrajShort,
        ),
        (
            hover(&[("a", [0.5; 3]), ("b", [3.0; 3])], 21, 0.1, true),
            Code::TrajDt,
        ),
        (
            hover(&[("a", [0.5; 3]), ("c", [3.0; 3])], 21, 0.05, true),
            Code::TrajAgent,
        ),
        (hover(&[("a", [0.5; 3])], 21, 0.05, true), Code::TrajAgent),
        (
            hover(
                &[("a", [0.5; 3]), ("a", [0.5; 3]), ("b", [3.0; 3])],
                21,
                0.05,
                true,
            ),
            Code::TrajAgent,
        ),
        (
            hover(&[("a", [0.5; 3]), ("b", [3.0; 3])], 21, 0.05, false),
            Code::TrajMissingSignal,
        ),
        (
            good.replacen("[0.5, 0.5, 0.5]", "[0.5, 0.5]", 1),
            Code::TrajRagged,
        ),
        (good.replacen("[0.5, 0.5, 0.5], ", "", 1), Code::TrajRagged),
        (good.replacen("0.5", "NaN", 1), Code::TrajNonFinite),
        (good.replacen("0.5", "1e999", 1), Code::TrajNonFinite),
        (good.replacen("0.5", "\"x\"", 1), Code::TrajFormat),
        (good[..good.len() - 3].to_string(), Code::TrajFormat),
        ("[1, 2]".to_string(), Code::TrajFormat),
    ];
    for (json, want) in cases {
        let got = codes(&json);
        assert!(
            got.contains(&want),
            "want {want:?}, got {got:?} for {}",
            &json[..json.len().min(120)]
        );
    }
}

#[test]
fn json_errors_carry_positions() {
    let (m, t) = mission(SPEC);
    let errs = stlc::traj::parse("{\"dt\": 0.05,\n \"agents\": [NaN]}", &m, &t).unwrap_err();
    assert_eq!(errs[0].position, Some((2, 13)));
    assert_eq!(errs[0].code, Code::TrajNonFinite);
}

fn run(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_stlc"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .env("NO_COLOR", "1")
        .output()
        .unwrap()
}

fn tmp(name: &str, text: &str) -> String {
    let dir = std::env::temp_dir().join(format!("stlc-eval-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.to_string_lossy().into_owned()
}

#[test]
fn eval_cli_exit_codes_and_json() {
    let spec = tmp("m.stl", SPEC);
    // a hovers inside G (robustness 0.5 from the box, 1 from the velocity bound): satisfied.
    let inside = tmp(
        "in.json",
        &hover(&[("a", [0.5; 3]), ("b", [3.0; 3])], 21, 0.05, true),
    );
    let out = run(&["eval", &spec, &inside, "--json"]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["robustness"].as_f64(), Some(0.5));
    assert_eq!(v["satisfied"].as_bool(), Some(true));
    let (s, d) = (
        v["smooth_robustness"].as_f64().unwrap(),
        v["delta"].as_f64().unwrap(),
    );
    assert!((s - 0.5).abs() <= d, "{s} {d}");
    // Outside G: violated, exit 3, and the summary names the failing conjunct.
    let outside = tmp(
        "out.json",
        &hover(&[("a", [1.25, 0.5, 0.5]), ("b", [3.0; 3])], 21, 0.05, true),
    );
    let out = run(&["eval", &spec, &outside]);
    assert_eq!(out.status.code(), Some(3));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("robustness         -0.25  (violated)"),
        "{text}"
    );
    assert!(
        text.contains("lowest conjunct    G[0, 1] (a in G)  = -0.25 at t = 0 s"),
        "{text}"
    );
    // A bad trajectory: exit 1 with the code and the file name.
    let short = tmp(
        "short.json",
        &hover(&[("a", [0.5; 3]), ("b", [3.0; 3])], 5, 0.05, true),
    );
    let out = run(&["eval", &spec, &short]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("stlc::traj-short") && err.contains("short.json"),
        "{err}"
    );
    // A missing trajectory file: exit 2 naming it.
    let out = run(&["eval", &spec, "/no/such/traj.json"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("/no/such/traj.json"));
}

#[test]
fn eval_reports_when_the_worst_conjunct_is_attained() {
    // x rises from 0 by 0.05 m per sample: `G[0, 2] a.x <= 0.5` is worst at the end, t = 2 s.
    let spec = tmp(
        "t.stl",
        "agent a { start = [0, 0, 0]; }\nmission G[0, 2] a.x <= 0.5 && F[0, 2] a.x >= 0;\n",
    );
    let p: Vec<String> = (0..41)
        .map(|k| format!("[{}, 0, 0]", k as f64 * 0.05))
        .collect();
    let traj = tmp(
        "ramp.json",
        &format!(
            "{{\"dt\": 0.05, \"agents\": [{{\"name\": \"a\", \"p\": [{}]}}]}}",
            p.join(", ")
        ),
    );
    let out = run(&["eval", &spec, &traj]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("lowest conjunct    G[0, 2] (a.pos.x <= 0.5)  = -1.5 at t = 2 s"),
        "{text}"
    );
}

#[test]
fn dump_ir_cli() {
    let out = run(&["dump-ir", "specs/reach_avoid.stl", "--agents", "2"]);
    assert_eq!(out.status.code(), Some(0));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.starts_with("; 48 instructions"), "{text}");
    let out = run(&["dump-ir", "specs/reach_avoid.stl", "--smoothing", "under"]);
    assert!(String::from_utf8_lossy(&out.stdout).contains("max~mean"));
    let out = run(&["dump-ir", "specs/reach_avoid.stl", "--k", "-1"]);
    assert_eq!(out.status.code(), Some(2));
    let _ = root("specs");
}
