//! The real `stlc` binary: exit codes, streams, stdin, help.

use std::io::Write;
use std::process::{Command, Output, Stdio};

fn stlc(args: &[&str], stdin: Option<&str>) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_stlc"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .env("NO_COLOR", "1")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut input = child.stdin.take().unwrap();
    input.write_all(stdin.unwrap_or("").as_bytes()).unwrap();
    drop(input);
    child.wait_with_output().unwrap()
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

#[test]
fn check_good_file_exits_0_with_summary() {
    let out = stlc(&["check", "specs/reach_avoid.stl"], None);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let stdout = text(&out.stdout);
    assert!(
        stdout.starts_with("ok: specs/reach_avoid.stl\n"),
        "{stdout}"
    );
    assert!(stdout.contains("horizon    8 s"), "{stdout}");
    assert!(out.stderr.is_empty());
}

#[test]
fn check_bad_file_exits_1_with_every_diagnostic() {
    let out = stlc(&["check", "tests/fixtures/bad/syntax_several.stl"], None);
    assert_eq!(out.status.code(), Some(1));
    let stderr = text(&out.stderr);
    assert_eq!(stderr.matches("  × ").count(), 3, "{stderr}");
    assert!(
        stderr.ends_with("tests/fixtures/bad/syntax_several.stl: 3 errors\n"),
        "{stderr}"
    );
    assert!(out.stdout.is_empty());
}

#[test]
fn missing_file_exits_2_naming_the_path() {
    let out = stlc(&["check", "no/such/mission.stl"], None);
    assert_eq!(out.status.code(), Some(2));
    assert_eq!(
        text(&out.stderr),
        "error: cannot read `no/such/mission.stl`: no such file\n"
    );
}

#[test]
fn dash_reads_standard_input() {
    let src = "agent a { start = [0, 0, 1]; }\nmission eventually[0, 2] a.z >= 1.5;\n";
    let out = stlc(&["check", "-"], Some(src));
    assert_eq!(out.status.code(), Some(0));
    assert!(text(&out.stdout).starts_with("ok: <stdin>\n"));
    let out = stlc(&["check", "-"], Some("mission a.z >= 1"));
    assert_eq!(out.status.code(), Some(1));
    assert!(text(&out.stderr).contains("<stdin>"));
}

#[test]
fn agents_override() {
    let out = stlc(&["check", "specs/reach_avoid.stl", "--agents", "8"], None);
    assert_eq!(out.status.code(), Some(0));
    assert!(text(&out.stdout).contains("agents     8\n"));
    let out = stlc(&["check", "specs/surveillance.stl", "--agents", "8"], None);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        text(&out.stderr).contains("needs a fleet"),
        "{}",
        text(&out.stderr)
    );
    let out = stlc(&["check", "specs/reach_avoid.stl", "--agents", "0"], None);
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn warnings_pass_unless_denied() {
    let path = "tests/fixtures/bad/interval_off_grid.stl";
    let out = stlc(&["check", path], None);
    assert_eq!(out.status.code(), Some(0));
    assert!(text(&out.stderr).contains("stlc::interval-off-grid"));
    let out = stlc(&["check", path, "--deny-warnings"], None);
    assert_eq!(out.status.code(), Some(1));
}

#[test]
fn usage_errors_exit_2() {
    assert_eq!(stlc(&[], None).status.code(), Some(2));
    assert_eq!(stlc(&["check"], None).status.code(), Some(2));
    assert_eq!(stlc(&["frobnicate"], None).status.code(), Some(2));
}

#[test]
fn not_utf8_is_rejected() {
    let dir = std::env::temp_dir().join(format!("stlc-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("bin.stl");
    std::fs::write(&p, b"mission \xff;").unwrap();
    let out = stlc(&["check", p.to_str().unwrap()], None);
    assert_eq!(out.status.code(), Some(1));
    assert!(text(&out.stderr).contains("not valid UTF-8"));
}

#[test]
fn help_texts() {
    let out = stlc(&["--help"], None);
    assert_eq!(out.status.code(), Some(0));
    snap!("cli_help", text(&out.stdout));
    let out = stlc(&["check", "--help"], None);
    snap!("cli_check_help", text(&out.stdout));
}

#[test]
fn closed_stdout_is_not_a_crash() {
    use std::io::Read;
    let mut child = Command::new(env!("CARGO_BIN_EXE_stlc"))
        .args(["dump-ir", "specs/reach_avoid.stl", "--agents", "32"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut first = [0u8; 16];
    child
        .stdout
        .as_mut()
        .unwrap()
        .read_exact(&mut first)
        .unwrap();
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let stderr = text(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(out.status.code(), Some(0));
}
