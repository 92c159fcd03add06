//! Inputs that used to crash, abort or mislead (issue 10): each is now a located diagnostic
//! and a documented exit code, never a panic (exit 101) or an abort (SIGABRT).

use super::common::{stlc_cli, tmpdir};
use std::path::{Path, PathBuf};

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn run(args: &[&str]) -> (Option<i32>, String, String) {
    let o = stlc_cli(args);
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// Runs `stlc` and asserts it ended with `code` (not by a signal, not by a panic).
fn expect(args: &[&str], code: i32) -> (String, String) {
    let (c, out, err) = run(args);
    assert_eq!(c, Some(code), "{args:?}\nstdout: {out}\nstderr: {err}");
    assert!(!err.contains("panicked"), "{args:?}: {err}");
    (out, err)
}

#[test]
fn a_name_of_70000_characters_is_printed() {
    let dir = tmpdir("hard-longname");
    let n = "g".repeat(70_000);
    let f = write(
        &dir,
        "long.stl",
        &format!(
            "region {n} = box([0, 0, 0], [1, 1, 1]);\nagent a {{ start = [0.5, 0.5, 0.5]; }}\nmission eventually[0, 1] (a in {n});\n"
        ),
    );
    let f = f.to_str().unwrap();
    let (out, _) = expect(&["check", f], 0);
    // The short name is not padded to the long one's width.
    assert!(
        out.contains("\n  a  start [0.5, 0.5, 0.5]"),
        "{}",
        &out[..200]
    );
    assert!(out.contains(&n));
    expect(&["dump-ir", f], 0);
    let plan = dir.join("p.json");
    let (c, _, err) = run(&[
        "plan",
        f,
        "--max-iter",
        "5",
        "--out",
        plan.to_str().unwrap(),
    ]);
    assert!(matches!(c, Some(0 | 3)), "{err}");
}

#[test]
fn a_diagnostic_on_a_very_wide_line_names_its_place() {
    let dir = tmpdir("hard-wide");
    let pad = " ".repeat(70_000);
    let f = write(
        &dir,
        "wide.stl",
        &format!(
            "region goal = box([1, 1, 0], [2, 2, 1]);\nagent a {{ start = [0, 0, 0]; }}\nmission {pad}eventually[0, 1] (a in gaol);\n"
        ),
    );
    for cmd in ["check", "dump-ir"] {
        let (_, err) = expect(&[cmd, f.to_str().unwrap()], 1);
        assert!(err.contains("stlc::unknown-name"), "{err}");
        assert!(
            err.contains("wide.stl:3:70032: no region has this name"),
            "{err}"
        );
        assert!(err.contains("line 3 is 70037 characters long"), "{err}");
        assert!(err.contains("did you mean `goal`?"), "{err}");
    }
}

#[test]
fn horizons_and_sample_counts_beyond_the_limits_are_rejected_by_check() {
    let dir = tmpdir("hard-huge");
    let cases = [
        ("always[0, 1e300] (a in G)", "", "1e300 segments"),
        (
            "always[0, 1] (a in G)",
            "planner { dt = 1e-9s; tau = 1e-9s; }",
            "segments of 1e-9 s",
        ),
        ("always[0, 1e5] (a in G)", "", "2000001 samples per signal"),
        (
            "always[0, 2000] (a in G)",
            "planner { dt = 0.1s; tau = 1s; }",
            "2001 waypoints",
        ),
    ];
    for (i, (formula, planner, says)) in cases.iter().enumerate() {
        let f = write(
            &dir,
            &format!("h{i}.stl"),
            &format!(
                "region G = box([0, 0, 0], [1, 1, 1]);\nagent a {{ start = [0.5, 0.5, 0.5]; }}\n{planner}\nmission {formula};\n"
            ),
        );
        let f = f.to_str().unwrap();
        let (_, err) = expect(&["check", f], 1);
        assert!(
            err.contains("stlc::mission-too-large") && err.contains(says),
            "{err}"
        );
        // Every other command rejects it the same way, before any allocation.
        for args in [vec!["dump-ir", f], vec!["plan", f]] {
            let (_, err) = expect(&args, 1);
            assert!(err.contains("stlc::mission-too-large"), "{err}");
        }
    }
    // Huge segments on few samples: accepted, and the planner does not try to look at every
    // millisecond of them.
    let f = write(
        &dir,
        "longseg.stl",
        "region G = box([0, 0, 0], [1, 1, 1]);\nagent a { start = [0.5, 0.5, 0.5]; }\nplanner { dt = 1e12s; tau = 1e12s; }\nmission always[0, 1e13] (a in G);\n",
    );
    let (c, _, err) = run(&["plan", f.to_str().unwrap(), "--max-iter", "5"]);
    assert!(matches!(c, Some(0 | 3)), "{err}");
}

#[test]
fn a_tape_beyond_its_limit_is_rejected_by_check_at_the_mission() {
    let dir = tmpdir("hard-tape");
    let f = write(
        &dir,
        "tape.stl",
        "region G = box([-100, -100, 0], [100, 100, 100]);\nfleet u[40] { start in G; }\nplanner { tau = 32s; dt = 1ms; }\nmission forall d in u: always[0, 990] (d in G);\n",
    );
    let f = f.to_str().unwrap();
    let (_, err) = expect(&["check", f], 1);
    assert!(
        err.contains("stlc::formula-too-large") && err.contains("tape.stl:4:9"),
        "{err}"
    );
    expect(&["eval", f, "-"], 1);
}

#[test]
fn non_finite_constants_are_errors_at_the_expression() {
    let dir = tmpdir("hard-nonfinite");
    for (i, (term, at)) in [
        ("a.x <= p", "2:11"),
        ("a.x <= 1e308 * 10 - 1e308 * 10", "2:30"),
        ("a.x / 1e-320 <= 1", "2:23"),
        ("a.x * 1e308 * 1e308 <= 1", "2:23"),
        ("a.x + 1e308 + 1e308 <= 1", "2:22"),
    ]
    .iter()
    .enumerate()
    {
        let param = if term.contains('p') && !term.contains("1e") {
            "param p = 1e308 * 10;\n"
        } else {
            ""
        };
        let f = write(
            &dir,
            &format!("n{i}.stl"),
            &format!(
                "agent a {{ start = [0.5, 0.5, 0.5]; }}\n{param}mission always[0, 1] ({term});\n"
            ),
        );
        let f = f.to_str().unwrap();
        let (_, err) = expect(&["check", f], 1);
        assert!(
            err.contains("stlc::non-finite") && err.contains(&format!("n{i}.stl:{at}")),
            "{term}: {err}"
        );
        expect(&["plan", f], 1);
    }
}

#[test]
fn an_always_true_mission_plans_and_its_plan_reads_back() {
    let dir = tmpdir("hard-true");
    let f = write(
        &dir,
        "true.stl",
        "agent a { start = [0.5, 0.5, 0.5]; }\nmission true;\n",
    );
    let f = f.to_str().unwrap();
    let (plan, svg) = (dir.join("p.json"), dir.join("p.svg"));
    let (out, _) = expect(
        &[
            "plan",
            f,
            "--out",
            plan.to_str().unwrap(),
            "--plot",
            svg.to_str().unwrap(),
        ],
        0,
    );
    assert!(out.contains("robustness         inf"), "{out}");
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&plan).unwrap()).unwrap();
    assert_eq!(doc["robustness"], "inf");
    assert_eq!(doc["history"][0]["robustness"], "inf");
    let (out, _) = expect(&["eval", f, plan.to_str().unwrap(), "--json"], 0);
    assert!(out.contains("\"satisfied\": true"), "{out}");
    let html = dir.join("p.html");
    expect(
        &[
            "view",
            plan.to_str().unwrap(),
            "--out",
            html.to_str().unwrap(),
        ],
        0,
    );
    // A robustness text that is not inf is a located error, not a crash.
    let bad = write(
        &dir,
        "bad.json",
        &std::fs::read_to_string(&plan).unwrap().replacen(
            "\"robustness\":\"inf\"",
            "\"robustness\":\"lots\"",
            1,
        ),
    );
    let (_, err) = expect(
        &["plot", bad.to_str().unwrap(), "--spec", f, "--out", "-"],
        1,
    );
    assert!(
        err.contains("expected a number, \"inf\" or \"-inf\""),
        "{err}"
    );
}

#[test]
fn eval_reads_the_fleet_size_from_the_plan() {
    let dir = tmpdir("hard-evalsize");
    let plan = dir.join("p2.json");
    let p = plan.to_str().unwrap();
    expect(
        &[
            "plan",
            "specs/reach_avoid.stl",
            "--agents",
            "2",
            "--seed",
            "4",
            "--max-iter",
            "300",
            "--out",
            p,
        ],
        0,
    );
    let (out, _) = expect(&["eval", "specs/reach_avoid.stl", p], 0);
    let (same, _) = expect(&["eval", "specs/reach_avoid.stl", p, "--agents", "2"], 0);
    assert_eq!(out, same);
    let (_, err) = expect(&["eval", "specs/reach_avoid.stl", p, "--agents", "3"], 2);
    assert!(
        err.contains("`--agents 3`") && err.contains("the trajectory has 2"),
        "{err}"
    );
}

#[test]
fn output_folders_are_checked_before_any_work() {
    for args in [
        vec![
            "plan",
            "specs/reach_avoid.stl",
            "--out",
            "no/such/dir/p.json",
        ],
        vec![
            "plan",
            "specs/reach_avoid.stl",
            "--plot",
            "no/such/dir/p.svg",
        ],
        vec![
            "bench",
            "reach_avoid:2",
            "--runs",
            "1",
            "--out",
            "no/such/dir/r.json",
        ],
    ] {
        let (out, err) = expect(&args, 2);
        assert!(
            err.contains("the folder `no/such/dir` does not exist"),
            "{args:?}: {err}"
        );
        assert!(out.is_empty(), "{args:?} did the work first: {out}");
    }
    let (_, err) = expect(
        &["plot", "no-such-plan.json", "--out", "no/such/dir/p.svg"],
        2,
    );
    assert!(err.contains("does not exist"), "{err}");
}

#[test]
fn a_fifo_is_written_into_not_replaced() {
    let dir = tmpdir("hard-fifo");
    let plan = dir.join("p.json");
    run(&[
        "plan",
        "specs/reach_avoid.stl",
        "--agents",
        "2",
        "--max-iter",
        "20",
        "--polish",
        "never",
        "--out",
        plan.to_str().unwrap(),
    ]);
    let fifo = dir.join("pipe");
    let _ = std::fs::remove_file(&fifo);
    let made = std::process::Command::new("mkfifo").arg(&fifo).status();
    if !made.is_ok_and(|s| s.success()) {
        eprintln!("skipped: no mkfifo");
        return;
    }
    let reader = {
        let fifo = fifo.clone();
        std::thread::spawn(move || std::fs::read_to_string(&fifo).unwrap())
    };
    expect(
        &[
            "plot",
            plan.to_str().unwrap(),
            "--out",
            fifo.to_str().unwrap(),
        ],
        0,
    );
    let svg = reader.join().unwrap();
    assert!(svg.starts_with("<svg"), "{}", &svg[..svg.len().min(100)]);
    use std::os::unix::fs::FileTypeExt;
    assert!(std::fs::metadata(&fifo).unwrap().file_type().is_fifo());
}

#[test]
fn deep_nesting_is_refused_at_the_limit_by_every_command() {
    let dir = tmpdir("hard-deep");
    let hdr = "region G = box([0, 0, 0], [1, 1, 1]);\nagent a { start = [0.5, 0.5, 0.5]; }\n";
    let lets: String = (1..=3000)
        .map(|i| format!("let f{i}(d) = always[0, 0.05] f{}(d);\n", i - 1))
        .collect();
    let cases = [
        (
            "always",
            format!("mission {}(a in G);\n", "always[0, 0.05] ".repeat(10_000)),
        ),
        (
            "plus",
            format!(
                "mission always[0, 1] (a.x{} >= 0);\n",
                " + 1".repeat(150_000)
            ),
        ),
        ("not", format!("mission {}(a in G);\n", "!".repeat(50_000))),
        (
            "neg",
            format!("mission always[0, 1] ({}a.x >= 0);\n", "-".repeat(50_000)),
        ),
        (
            "implies",
            format!("mission {}(a in G);\n", "(a in G) -> ".repeat(10_000)),
        ),
        (
            "macros",
            format!("let f0(d) = (d in G);\n{lets}mission f3000(a);\n"),
        ),
    ];
    for (name, body) in &cases {
        let f = write(&dir, &format!("{name}.stl"), &format!("{hdr}{body}"));
        let f = f.to_str().unwrap();
        for args in [
            vec!["check", f],
            vec!["dump-ir", f],
            vec!["eval", f, "-"],
            vec!["plan", f],
        ] {
            let (_, err) = expect(&args, 1);
            assert!(
                err.contains("stlc::nesting-too-deep")
                    && err.contains("nested more than 1000 deep"),
                "{name} {args:?}: {}",
                &err[..err.len().min(400)]
            );
        }
    }
    // Just under the limit, every command works.
    let f = write(
        &dir,
        "ok.stl",
        &format!("{hdr}mission {}(a in G);\n", "always[0, 0.05] ".repeat(990)),
    );
    let f = f.to_str().unwrap();
    let plan = dir.join("ok.json");
    let p = plan.to_str().unwrap();
    expect(&["dump-ir", f], 0);
    let (c, _, err) = run(&["plan", f, "--max-iter", "2", "--out", p]);
    assert!(matches!(c, Some(0 | 3)), "{err}");
    let (c, _, err) = run(&["eval", f, p]);
    assert!(matches!(c, Some(0 | 3)), "{err}");
    expect(&["plot", p, "--spec", f, "--out", "/dev/null"], 0);
}

#[test]
fn ctrl_c_during_plan_exits_130() {
    let child = std::process::Command::new(env!("CARGO_BIN_EXE_stlc"))
        .args([
            "plan",
            "specs/reach_avoid.stl",
            "--agents",
            "8",
            "--max-iter",
            "1000000",
            "--budget",
            "1000000",
            "--patience",
            "1000000",
        ])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Let it get into the planner (it would run for minutes), then interrupt it.
    std::thread::sleep(std::time::Duration::from_millis(1500));
    let killed = std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let out = child.wait_with_output().unwrap();
    assert_eq!(
        out.status.code(),
        Some(130),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn messages_say_what_is_wrong() {
    let dir = tmpdir("hard-messages");
    // A comment before a broken item: only the real error, not a false `unknown name T`.
    let f = write(
        &dir,
        "comment.stl",
        "// c\nparam T = 8 s;\nregion G = box([0, 0, 0], [1, 1, 1]);\nagent a { start = [0.5, 0.5, 0.5]; }\nmission eventually[0, T] (a in G);\n",
    );
    let (_, err) = expect(&["check", f.to_str().unwrap()], 1);
    assert!(
        err.contains("1 error") && !err.contains("unknown name"),
        "{err}"
    );
    let spec = std::fs::read_to_string(super::common::root("specs/reach_avoid.stl"))
        .unwrap()
        .replace("param T = 8s;", "param T = 8 s;");
    let f = write(&dir, "spaced.stl", &spec);
    let (_, err) = expect(&["check", f.to_str().unwrap()], 1);
    assert!(
        err.contains("1 error") && !err.contains("unknown name"),
        "{err}"
    );
    // Negative numbers reach the option's own check.
    let (_, err) = expect(&["check", "specs/reach_avoid.stl", "--agents", "-1"], 2);
    assert!(
        err.contains("whole number from 1 to 4096") && !err.contains("-- -1"),
        "{err}"
    );
    let (_, err) = expect(&["plan", "specs/reach_avoid.stl", "--k", "-1"], 2);
    assert!(
        err.contains("`--k` must be a positive number, found -1"),
        "{err}"
    );
    // --deny-warnings says why it rejects.
    let f = write(
        &dir,
        "warn.stl",
        "region G = box([0, 0, 0], [1, 1, 1]);\nagent a { start = [0.5, 0.5, 0.5]; }\nmission always[0, 0.33] (a in G);\n",
    );
    let (_, err) = expect(&["check", f.to_str().unwrap(), "--deny-warnings"], 1);
    assert!(
        err.contains("warnings are denied (--deny-warnings)"),
        "{err}"
    );
    // A mission without agents has nothing to plan.
    let f = write(&dir, "none.stl", "mission true;\n");
    let (_, err) = expect(&["plan", f.to_str().unwrap()], 2);
    assert!(err.contains("the mission has no agents"), "{err}");
    // Bench suites: what is wrong with the name.
    let (_, err) = expect(&["bench", "reach_avoid:0"], 2);
    assert!(err.contains("from 1 to 4096"), "{err}");
    let (_, err) = expect(&["bench", "surveillance:4"], 2);
    assert!(err.contains("fixed fleet"), "{err}");
}

#[test]
fn trajectory_and_plan_mismatches_are_named() {
    let dir = tmpdir("hard-traj");
    let t = write(&dir, "dt.json", r#"{"dt": "0.05", "agents": []}"#);
    let (_, err) = expect(&["eval", "specs/reach_avoid.stl", t.to_str().unwrap()], 1);
    assert!(
        err.contains("`dt` must be a number of seconds, found \"0.05\""),
        "{err}"
    );
    let t = write(
        &dir,
        "inf.json",
        r#"{"dt": 0.05, "agents": [{"name": "uav[1]", "p": [[-Infinity, 0, 0]]}]}"#,
    );
    let (_, err) = expect(&["eval", "specs/reach_avoid.stl", t.to_str().unwrap()], 1);
    assert!(err.contains("`-Infinity` is not a finite number"), "{err}");
    // A plan sampled at another dt is refused by plot and view, as by eval.
    let plan = dir.join("p.json");
    let (c, _, err) = run(&[
        "plan",
        "specs/reach_avoid.stl",
        "--agents",
        "2",
        "--max-iter",
        "5",
        "--out",
        plan.to_str().unwrap(),
    ]);
    assert!(matches!(c, Some(0 | 3)), "{err}");
    let other = std::fs::read_to_string(super::common::root("specs/reach_avoid.stl"))
        .unwrap()
        .replace("dt = 50ms;", "dt = 100ms;");
    let spec = write(&dir, "other.stl", &other);
    for cmd in ["plot", "view"] {
        let (_, err) = expect(
            &[
                cmd,
                plan.to_str().unwrap(),
                "--spec",
                spec.to_str().unwrap(),
                "--out",
                "-",
            ],
            1,
        );
        assert!(
            err.contains("sampled every 0.05 s but the mission every 0.1 s"),
            "{err}"
        );
    }
    // `workspace = G` with starts drawn from the arena except G: refused at the start.
    let ws = std::fs::read_to_string(super::common::root("specs/reach_avoid.stl"))
        .unwrap()
        .replace("workspace = arena;", "workspace = G;");
    let f = write(&dir, "ws.stl", &ws);
    let (_, err) = expect(&["check", f.to_str().unwrap()], 1);
    assert!(
        err.contains("stlc::start-outside-workspace") && err.contains("`except G` covers"),
        "{err}"
    );
    // --threads has a ceiling.
    let (_, err) = expect(&["plan", "specs/reach_avoid.stl", "--threads", "100000"], 2);
    assert!(err.contains("from 1 to 1024"), "{err}");
}

/// Runs `stlc` with a deadline: a hang is a failure, not a stuck test run.
fn run_within(args: &[&str], secs: u64) -> Option<i32> {
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_stlc"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let start = std::time::Instant::now();
    loop {
        if let Some(s) = child.try_wait().unwrap() {
            return s.code();
        }
        if start.elapsed().as_secs() >= secs {
            let _ = child.kill();
            panic!("{args:?} did not finish in {secs} s");
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}

/// Plans found by fuzzing (and their relatives) in `tests/fixtures/plans/`: each is drawn or
/// refused with exit 1, never a hang, a panic or an abort.
#[test]
fn fuzz_found_plans_are_drawn_or_refused() {
    let dir = super::common::root("tests/fixtures/plans");
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        let p = p.to_str().unwrap();
        for cmd in ["plot", "view"] {
            let code = run_within(
                &[
                    cmd,
                    p,
                    "--spec",
                    "specs/reach_avoid.stl",
                    "--out",
                    "/dev/null",
                ],
                60,
            );
            assert!(matches!(code, Some(0 | 1)), "{cmd} {p}: {code:?}");
        }
        n += 1;
    }
    assert!(n >= 2);
}

#[test]
fn diagnostics_point_at_the_fix() {
    let dir = tmpdir("hard-diags");
    let hdr =
        "region goal = box([0, 0, 0], [1, 1, 1]);\nparam T = 8;\nfleet uav[2] { start in goal; }\n";
    for (body, says, not) in [
        (
            "mission eventually[0, 1] (uav[1] in Gaol);",
            "did you mean `goal`?",
            "",
        ),
        (
            "mission always[0, Tmax] (uav[1] in goal);",
            "unknown name `Tmax`",
            "`max`",
        ),
        (
            "region until = box([0, 0, 0], [1, 1, 1]);\nmission true;",
            "`until` is a reserved word",
            "",
        ),
        (
            "mission eventually(0, 1) (uav[1] in goal);",
            "intervals are written in square brackets",
            "",
        ),
        (
            "mission forall d in uav always[0, 1] (d in goal);",
            "expected `:` after the quantifier's set",
            "",
        ),
        (
            "agent b { start = goal; }\nmission true;",
            "write `start in goal;`",
            "",
        ),
        // The missing `;` is at the end of the region's line, not inside its box.
        (
            "region U = box([0, 0, 0], [1, 1, 1])\nmission true;",
            "d.stl:4:37]",
            "arithmetic operator",
        ),
        (
            "mission uav[1] in uav[2];",
            "expected a region, found an agent",
            "stlc::syntax",
        ),
    ] {
        let f = write(&dir, "d.stl", &format!("{hdr}{body}\n"));
        let (_, err) = expect(&["check", f.to_str().unwrap()], 1);
        assert!(err.contains(says), "{body}: {err}");
        if !not.is_empty() {
            assert!(!err.contains(not), "{body}: {err}");
        }
    }
}

/// Sources found by fuzzing in `tests/fixtures/fuzz_sources/`: each is checked (exit 0) or
/// rejected with diagnostics (exit 1), never a panic.
#[test]
fn fuzz_found_sources_are_checked_or_rejected() {
    let dir = super::common::root("tests/fixtures/fuzz_sources");
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        let code = run_within(&["check", p.to_str().unwrap()], 60);
        assert!(matches!(code, Some(0 | 1)), "{}: {code:?}", p.display());
        n += 1;
    }
    assert!(n >= 1);
}
