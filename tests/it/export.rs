//! `stlc export` and `stlc plan --export`: the exported polynomials, read back from the files'
//! text, reproduce the plan; setpoints stay within the limits; NED is ENU remapped; refusals
//! and errors; outputs through symlinks and to devices.

use super::common::{root, stlc_cli, tmpdir};
use serde_json::Value;
use std::path::{Path, PathBuf};

/// Plans reach_avoid for 2 UAVs (seed 4, satisfied) into `dir/plan.json`.
fn plan(dir: &Path) -> (PathBuf, Value) {
    let out = dir.join("plan.json");
    let o = stlc_cli(&[
        "plan",
        "specs/reach_avoid.stl",
        "--agents",
        "2",
        "--seed",
        "4",
        "--max-iter",
        "300",
        "--threads",
        "1",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_ok(&o);
    let doc = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    (out, doc)
}

/// Asserts a command exited 0, showing its stderr if not.
fn assert_ok(o: &std::process::Output) {
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

fn export(plan: &Path, args: &[&str]) -> std::process::Output {
    let mut all = vec!["export", plan.to_str().unwrap()];
    all.extend_from_slice(args);
    stlc_cli(&all)
}

/// The rows of a CSV file after its header, as numbers.
fn csv(path: &Path) -> (String, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path:?}: {e}"));
    let mut lines = text.lines();
    let header = lines.next().unwrap().to_string();
    let rows = lines
        .map(|l| {
            l.split(',')
                .map(|x| x.parse::<f64>().unwrap_or_else(|e| panic!("{x:?}: {e}")))
                .collect()
        })
        .collect();
    (header, rows)
}

fn points(v: &Value) -> Vec<[f64; 3]> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|p| {
            let a = p.as_array().unwrap();
            [0, 1, 2].map(|i| a[i].as_f64().unwrap())
        })
        .collect()
}

/// `(p, v, a)` of ascending-power coefficients `c` at `t`, evaluated naively (not the
/// library's Horner code).
fn eval(c: &[f64], t: f64) -> (f64, f64, f64) {
    let mut out = (0.0, 0.0, 0.0);
    for (i, ci) in c.iter().enumerate() {
        let i = i as i32;
        out.0 += ci * t.powi(i);
        if i >= 1 {
            out.1 += ci * i as f64 * t.powi(i - 1);
        }
        if i >= 2 {
            out.2 += ci * (i * (i - 1)) as f64 * t.powi(i - 2);
        }
    }
    out
}

/// Evaluates Crazyswarm rows (duration + 4 × 8 coefficients) at time `t`: `(p, v, a)` of x, y, z.
fn eval_rows(rows: &[Vec<f64>], t: f64) -> [(f64, f64, f64); 3] {
    let mut start = 0.0;
    for (j, r) in rows.iter().enumerate() {
        if t <= start + r[0] + 1e-12 || j + 1 == rows.len() {
            let tl = t - start;
            return [0, 1, 2].map(|ax| eval(&r[1 + 8 * ax..9 + 8 * ax], tl));
        }
        start += r[0];
    }
    unreachable!()
}

#[test]
fn crazyswarm_files_reproduce_the_plan() {
    let dir = tmpdir("export-cs");
    let (path, doc) = plan(&dir);
    let cs = dir.join("cs");
    let o = export(
        &path,
        &["--format", "crazyswarm", "--out", cs.to_str().unwrap()],
    );
    assert_ok(&o);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("wrote 2 files"), "{err}");
    let dt = doc["dt"].as_f64().unwrap();
    let tau = doc["tau"].as_f64().unwrap();
    let mut want_header = String::from("Duration");
    for axis in ["x", "y", "z", "yaw"] {
        for i in 0..8 {
            want_header += &format!(",{axis}^{i}");
        }
    }
    for agent in doc["agents"].as_array().unwrap() {
        let name = agent["name"].as_str().unwrap();
        let file = cs.join(format!("{}.csv", name.replace('[', "_").replace(']', "")));
        let (header, rows) = csv(&file);
        assert_eq!(header, want_header);
        let segments = agent["waypoints"].as_array().unwrap().len() - 1;
        assert_eq!(rows.len(), segments);
        for r in &rows {
            assert_eq!(r.len(), 33);
            assert_eq!(r[0], tau);
            // Quintics: ^6, ^7 are zero; yaw is zero.
            for ax in 0..3 {
                assert_eq!((r[7 + 8 * ax], r[8 + 8 * ax]), (0.0, 0.0));
            }
            assert!(r[25..].iter().all(|c| *c == 0.0));
        }
        let (p, v, a) = (
            points(&agent["p"]),
            points(&agent["v"]),
            points(&agent["a"]),
        );
        let mut worst: f64 = 0.0;
        for k in 0..p.len() {
            let e = eval_rows(&rows, k as f64 * dt);
            for ax in 0..3 {
                worst = worst
                    .max((e[ax].0 - p[k][ax]).abs())
                    .max((e[ax].1 - v[k][ax]).abs())
                    .max((e[ax].2 - a[k][ax]).abs());
            }
        }
        assert!(worst < 1e-9, "{name}: {worst:e}");
        // Position, velocity and acceleration are continuous across pieces.
        for j in 0..rows.len() - 1 {
            for ax in 0..3 {
                let end = eval(&rows[j][1 + 8 * ax..9 + 8 * ax], rows[j][0]);
                let next = eval(&rows[j + 1][1 + 8 * ax..9 + 8 * ax], 0.0);
                assert!(
                    (end.0 - next.0).abs() < 1e-9
                        && (end.1 - next.1).abs() < 1e-9
                        && (end.2 - next.2).abs() < 1e-9,
                    "{name} piece {j} axis {ax}: {end:?} vs {next:?}"
                );
            }
        }
    }
}

#[test]
fn setpoints_stay_within_limits_and_ned_is_enu_remapped() {
    let dir = tmpdir("export-sp");
    let (path, doc) = plan(&dir);
    let (enu, ned) = (dir.join("enu"), dir.join("ned"));
    let o = export(
        &path,
        &[
            "--format",
            "setpoints",
            "--rate",
            "100",
            "--out",
            enu.to_str().unwrap(),
        ],
    );
    assert_ok(&o);
    let o = export(
        &path,
        &[
            "--format",
            "setpoints",
            "--frame",
            "ned",
            "--out",
            ned.to_str().unwrap(),
        ],
    );
    assert_ok(&o);
    let src = std::fs::read_to_string(root("specs/reach_avoid.stl")).unwrap();
    let m = stlc::compile(&src, &stlc::sema::Options { agents: Some(2) })
        .mission
        .unwrap();
    let horizon = m.segments as f64 * m.planner.tau;
    for (i, agent) in doc["agents"].as_array().unwrap().iter().enumerate() {
        let stem = format!("uav_{}", i + 1);
        let (header, rows) = csv(&enu.join(format!("{stem}.csv")));
        assert_eq!(header, "t,x,y,z,vx,vy,vz,ax,ay,az,yaw");
        assert_eq!(rows.len(), (horizon * 100.0).round() as usize + 1);
        let (vel, acc) = (m.agents[i].vel, m.agents[i].acc);
        for (n, r) in rows.iter().enumerate() {
            assert_eq!(r.len(), 11);
            assert!((r[0] - n as f64 / 100.0).abs() < 1e-12);
            for ax in 0..3 {
                assert!(
                    r[4 + ax] >= vel.lo - 1e-9 && r[4 + ax] <= vel.hi + 1e-9,
                    "{r:?}"
                );
                assert!(
                    r[7 + ax] >= acc.lo - 1e-9 && r[7 + ax] <= acc.hi + 1e-9,
                    "{r:?}"
                );
            }
            if let Some(ws) = m.planner.workspace {
                for ax in 0..3 {
                    assert!(r[1 + ax] >= ws.0[ax] - 1e-9 && r[1 + ax] <= ws.1[ax] + 1e-9);
                }
            }
        }
        // Every fifth setpoint (0.05 s) is a sample of plan.json.
        let p = points(&agent["p"]);
        let v = points(&agent["v"]);
        for (k, (pk, vk)) in p.iter().zip(&v).enumerate() {
            let r = &rows[5 * k];
            for ax in 0..3 {
                assert!((r[1 + ax] - pk[ax]).abs() < 1e-9 && (r[4 + ax] - vk[ax]).abs() < 1e-9);
            }
        }
        // NED: (x, y, z) = (y, x, -z) of ENU for p, v, a; yaw pi/2 (east, from north).
        let (_, nrows) = csv(&ned.join(format!("{stem}.csv")));
        assert_eq!(nrows.len(), rows.len());
        for (e, n) in rows.iter().zip(&nrows) {
            assert_eq!(n[0], e[0]);
            for base in [1, 4, 7] {
                assert_eq!(n[base], e[base + 1]);
                assert_eq!(n[base + 1], e[base]);
                assert_eq!(n[base + 2], -e[base + 2]);
            }
            assert_eq!(e[10], 0.0);
            assert_eq!(n[10], std::f64::consts::FRAC_PI_2);
        }
    }
}

#[test]
fn json_pieces_and_plan_export_agree() {
    let dir = tmpdir("export-json");
    let (path, _) = plan(&dir);
    let file = dir.join("pieces.json");
    let o = export(
        &path,
        &["--format", "json", "--out", file.to_str().unwrap()],
    );
    assert_ok(&o);
    let j: Value = serde_json::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
    // The same pieces from `stlc plan --export` right after planning.
    let cs = dir.join("from-plan");
    let o = stlc_cli(&[
        "plan",
        "specs/reach_avoid.stl",
        "--agents",
        "2",
        "--seed",
        "4",
        "--max-iter",
        "300",
        "--threads",
        "1",
        "--export",
        &format!("crazyswarm:{}", cs.display()),
    ]);
    assert_ok(&o);
    assert!(String::from_utf8_lossy(&o.stdout).contains("wrote 2 files to"));
    let agents = j["agents"].as_array().unwrap();
    assert_eq!(agents.len(), 2);
    for a in agents {
        let name = a["name"].as_str().unwrap();
        let (_, rows) = csv(&cs.join(format!("{}.csv", name.replace('[', "_").replace(']', ""))));
        let pieces = a["pieces"].as_array().unwrap();
        assert_eq!(pieces.len(), rows.len());
        for (p, r) in pieces.iter().zip(&rows) {
            assert_eq!(p["duration"].as_f64().unwrap(), r[0]);
            for (ax, key) in ["x", "y", "z"].iter().enumerate() {
                let c: Vec<f64> = p[key]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|x| x.as_f64().unwrap())
                    .collect();
                assert_eq!(c, r[1 + 8 * ax..7 + 8 * ax].to_vec(), "{name} {key}");
            }
        }
    }
    // `-` writes the JSON to standard output.
    let o = export(&path, &["--format", "json", "--out", "-"]);
    assert_eq!(o.status.code(), Some(0));
    assert_eq!(
        serde_json::from_slice::<Value>(&o.stdout).unwrap(),
        j,
        "stdout and file differ"
    );
}

#[test]
fn unsatisfied_and_incomplete_plans_are_refused_unless_forced() {
    let dir = tmpdir("export-refuse");
    let (_, doc) = plan(&dir);
    for (key, value, says) in [
        (
            "satisfied",
            Value::Bool(false),
            "does not satisfy its mission",
        ),
        ("complete", Value::Bool(false), "incomplete"),
    ] {
        let mut d = doc.clone();
        d[key] = value;
        let bad = dir.join(format!("{key}.json"));
        std::fs::write(&bad, serde_json::to_string(&d).unwrap()).unwrap();
        let out = dir.join(format!("out-{key}"));
        let o = export(&bad, &["-f", "crazyswarm", "-o", out.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{err}");
        assert!(
            err.contains("stlc::export-refused") && err.contains(says),
            "{err}"
        );
        assert!(err.contains("--force"), "{err}");
        assert!(!out.exists(), "nothing is written for a refused plan");
        let o = export(
            &bad,
            &["-f", "crazyswarm", "-o", out.to_str().unwrap(), "--force"],
        );
        assert_ok(&o);
        assert!(out.join("uav_1.csv").exists());
    }
    // `plan --export` of an unsatisfied plan: exit 3, nothing exported, the reason said.
    let out = dir.join("unsat");
    let o = stlc_cli(&[
        "plan",
        "specs/reach_avoid.stl",
        "--agents",
        "2",
        "--max-iter",
        "1",
        "--restarts",
        "0",
        "--k-steps",
        "0",
        "--polish",
        "never",
        "--export",
        &format!("setpoints:{}", out.display()),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(3), "{err}");
    assert!(err.contains("stlc::export-refused"), "{err}");
    assert!(!out.exists());
}

#[test]
fn export_errors_are_located_and_coded() {
    let dir = tmpdir("export-errors");
    let (path, doc) = plan(&dir);
    let out = dir.join("o");
    let o_str = out.to_str().unwrap();
    // A trajectory file without waypoints.
    let mut d = doc.clone();
    for a in d["agents"].as_array_mut().unwrap() {
        a.as_object_mut().unwrap().remove("waypoints");
    }
    let no_wp = dir.join("nowp.json");
    std::fs::write(&no_wp, serde_json::to_string(&d).unwrap()).unwrap();
    let o = export(&no_wp, &["-f", "json", "-o", "-"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("stlc::export-no-waypoints") && err.contains("agents[0]"),
        "{err}"
    );
    // A sample edited by hand.
    let mut d = doc.clone();
    d["agents"][1]["p"][17][2] = Value::from(d["agents"][1]["p"][17][2].as_f64().unwrap() + 0.01);
    let edited = dir.join("edited.json");
    std::fs::write(&edited, serde_json::to_string(&d).unwrap()).unwrap();
    let o = export(&edited, &["-f", "crazyswarm", "-o", o_str]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("stlc::export-mismatch") && err.contains("agents[1].p[17]"),
        "{err}"
    );
    // Usage errors: exit 2 before anything is read.
    for (args, says) in [
        (
            vec!["-f", "crazyswarm", "-o", o_str, "--rate", "10"],
            "--rate and --frame apply",
        ),
        (
            vec!["-f", "setpoints", "-o", o_str, "--rate", "0"],
            "positive number of Hz",
        ),
        (
            vec!["-f", "setpoints", "-o", o_str, "--rate", "NaN"],
            "positive number of Hz",
        ),
        (
            vec!["-f", "setpoints", "-o", o_str, "--rate", "1e9"],
            "more than",
        ),
        (
            vec!["-f", "crazyswarm", "-o", path.to_str().unwrap()],
            "not a folder",
        ),
        (
            vec!["-f", "json", "-o", dir.to_str().unwrap()],
            "is a folder",
        ),
        (
            vec!["-f", "json", "-o", "no/such/dir/p.json"],
            "does not exist",
        ),
    ] {
        let o = export(&path, &args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
    }
    assert!(!out.exists());
    // `plan --export` with a bad target fails before planning.
    for (target, says) in [
        ("pdf:x", "unknown export format"),
        ("crazyswarm", "FORMAT:PATH"),
        ("json:no/such/dir/p.json", "does not exist"),
    ] {
        let o = stlc_cli(&["plan", "specs/reach_avoid.stl", "--export", target]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{target}: {err}");
        assert!(err.contains(says), "{target}: {err}");
        assert!(o.stdout.is_empty(), "{target}: planned anyway");
    }
}

#[test]
fn long_missions_warn_about_the_crazyflie_memory() {
    let dir = tmpdir("export-long");
    let spec = dir.join("long.stl");
    std::fs::write(
        &spec,
        "region goal = box([1, 1, 0], [2, 2, 1]);\n\
         agent a { start = [0, 0, 0.5]; }\n\
         mission eventually[0, 40] (a in goal);\n",
    )
    .unwrap();
    let cs = dir.join("cs");
    let o = stlc_cli(&[
        "plan",
        spec.to_str().unwrap(),
        "--max-iter",
        "50",
        "--export",
        &format!("crazyswarm:{}", cs.display()),
        "--force-export",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(matches!(o.status.code(), Some(0 | 3)), "{err}");
    assert!(
        err.contains("`a` has 40 pieces") && err.contains("holds 31"),
        "{err}"
    );
    let (_, rows) = csv(&cs.join("a.csv"));
    assert_eq!(rows.len(), 40);
}

/// What Crazyswarm's `uav_trajectory.loadcsv` does: `numpy.loadtxt(delimiter=",",
/// skiprows=1)` into 33 columns, then `numpy.polyval` on each axis. Runs with the Python
/// of `STLC_PYTHON` (else `python3`) when it has numpy; `.ci/run` provides one and sets
/// `STLC_REQUIRE_NUMPY=1`.
#[test]
fn numpy_reads_the_crazyswarm_files() {
    let python = std::env::var("STLC_PYTHON").unwrap_or_else(|_| "python3".into());
    let has_numpy = std::process::Command::new(&python)
        .args(["-c", "import numpy"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !has_numpy {
        assert!(
            std::env::var_os("STLC_REQUIRE_NUMPY").is_none(),
            "STLC_REQUIRE_NUMPY is set but `{python}` has no numpy"
        );
        eprintln!("skipped: `{python}` has no numpy (set STLC_PYTHON)");
        return;
    }
    let dir = tmpdir("export-numpy");
    let (path, _) = plan(&dir);
    let cs = dir.join("cs");
    let o = export(
        &path,
        &["--format", "crazyswarm", "--out", cs.to_str().unwrap()],
    );
    assert_eq!(o.status.code(), Some(0));
    let script = r#"
import json, sys, glob, os
import numpy as np
plan = json.load(open(sys.argv[1]))
dt = plan["dt"]
worst = 0.0
for agent in plan["agents"]:
    name = agent["name"].replace("[", "_").replace("]", "")
    data = np.loadtxt(os.path.join(sys.argv[2], name + ".csv"), delimiter=",", skiprows=1, ndmin=2)
    assert data.shape[1] == 33, data.shape
    starts = np.concatenate([[0.0], np.cumsum(data[:, 0])])
    for k, p in enumerate(agent["p"]):
        t = k * dt
        j = min(int(np.searchsorted(starts, t, side="right")) - 1, len(data) - 1)
        row = data[j]
        for ax in range(3):
            c = row[1 + 8 * ax: 9 + 8 * ax]
            worst = max(worst, abs(np.polyval(c[::-1], t - starts[j]) - p[ax]))
print(len(plan["agents"]), worst)
assert worst < 1e-9, worst
"#;
    let o = std::process::Command::new(&python)
        .args(["-c", script, path.to_str().unwrap(), cs.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(String::from_utf8_lossy(&o.stdout).starts_with("2 "));
}

#[test]
fn outputs_go_through_symlinks_and_into_devices() {
    let dir = tmpdir("export-links");
    let (path, _) = plan(&dir);
    // A symlink stays a symlink; its target gets the new content.
    let target = dir.join("target.json");
    std::fs::write(&target, "old").unwrap();
    let link = dir.join("link.json");
    let _ = std::fs::remove_file(&link);
    std::os::unix::fs::symlink("target.json", &link).unwrap();
    let o = export(&path, &["-f", "json", "-o", link.to_str().unwrap()]);
    assert_ok(&o);
    assert!(
        std::fs::symlink_metadata(&link)
            .unwrap()
            .file_type()
            .is_symlink()
    );
    assert!(
        std::fs::read_to_string(&target)
            .unwrap()
            .starts_with("{\"agents\"")
    );
    // An existing file keeps its permissions.
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&target, std::fs::Permissions::from_mode(0o640)).unwrap();
    let o = export(&path, &["-f", "json", "-o", target.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0));
    assert_eq!(
        std::fs::metadata(&target).unwrap().permissions().mode() & 0o777,
        0o640
    );
    // /dev/null is written to, not replaced.
    let o = export(&path, &["-f", "json", "-o", "/dev/null"]);
    assert_ok(&o);
    use std::os::unix::fs::FileTypeExt;
    assert!(
        std::fs::metadata("/dev/null")
            .unwrap()
            .file_type()
            .is_char_device()
    );
    // A full device is an I/O error (exit 2), and stays a device.
    if Path::new("/dev/full").exists() {
        let o = export(&path, &["-f", "json", "-o", "/dev/full"]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(err.contains("cannot write `/dev/full`"), "{err}");
        assert!(
            std::fs::metadata("/dev/full")
                .unwrap()
                .file_type()
                .is_char_device()
        );
    }
}
