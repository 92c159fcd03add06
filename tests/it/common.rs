//! Shared helpers: the snapshot macro (every snapshot lives in `snapshots/`) and file listing.

use std::path::{Path, PathBuf};

/// Asserts a snapshot stored as `snapshots/NAME.snap`.
macro_rules! snap {
    ($name:expr, $value:expr) => {
        insta::with_settings!({
            snapshot_path => concat!(env!("CARGO_MANIFEST_DIR"), "/snapshots"),
            prepend_module_to_snapshot => false,
            omit_expression => true,
        }, {
            insta::assert_snapshot!($name, $value);
        })
    };
}

/// A path below the package root.
pub fn root(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

/// Runs the `stlc` binary from the package root.
pub fn stlc_cli(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_stlc"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .env("NO_COLOR", "1")
        .output()
        .unwrap()
}

/// A fresh temporary folder for one test.
pub fn tmpdir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("stlc-test-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The `.stl` files of a folder, sorted by name, as (stem, path).
pub fn stl_files(rel: &str) -> Vec<(String, PathBuf)> {
    let mut out: Vec<(String, PathBuf)> = std::fs::read_dir(root(rel))
        .unwrap_or_else(|e| panic!("reading {rel}: {e}"))
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "stl"))
        .map(|p| (p.file_stem().unwrap().to_string_lossy().into_owned(), p))
        .collect();
    out.sort();
    out
}

/// The snapshot names each test module produces (for the unreferenced-snapshot check).
pub fn expected_snapshots() -> Vec<String> {
    let mut names = Vec::new();
    for (stem, _) in stl_files("specs") {
        names.push(format!("spec_{stem}"));
        names.push(format!("ir_{stem}"));
    }
    names.extend(crate::specs::EXTRA.iter().map(|(n, _, _)| n.to_string()));
    for (stem, _) in stl_files("tests/fixtures/bad") {
        names.push(format!("diag_{stem}"));
    }
    names.push("checked_forms".to_string());
    names.push("cli_help".to_string());
    names.push("cli_check_help".to_string());
    names.sort();
    names
}

#[test]
fn no_unreferenced_snapshots() {
    let mut on_disk: Vec<String> = std::fs::read_dir(root("snapshots"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".snap"))
        .map(|n| n.trim_end_matches(".snap").to_string())
        .collect();
    on_disk.sort();
    let expected = expected_snapshots();
    let stale: Vec<&String> = on_disk.iter().filter(|n| !expected.contains(n)).collect();
    assert!(
        stale.is_empty(),
        "snapshots no test produces (delete them): {stale:?}"
    );
}
