//! plan.json has one owner, `stlc::traj::PlanFile`: what `stlc plan` writes reads back into
//! it and writes out again byte for byte, and docs/cli.md's schema names exactly its keys.

use super::common::{root, stlc_cli, tmpdir};
use std::collections::BTreeSet;
use stlc::traj::{PlanFile, StartsFile};

fn planned(dir: &std::path::Path, args: &[&str]) -> String {
    let out = dir.join("p.json");
    let mut argv = vec!["plan", "--no-progress", "--out", out.to_str().unwrap()];
    argv.extend(args);
    let o = stlc_cli(&argv);
    assert!(
        matches!(o.status.code(), Some(0 | 3)),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    std::fs::read_to_string(out).unwrap()
}

#[test]
fn plan_json_round_trips_through_the_library_type() {
    let dir = tmpdir("planfile");
    for args in [
        &[
            "specs/reach_avoid.stl",
            "--agents",
            "2",
            "--polish",
            "always",
            "--max-iter",
            "50",
        ][..],
        &[
            "specs/reach_avoid_until.stl",
            "--solver",
            "centralized",
            "--max-iter",
            "20",
        ][..],
    ] {
        let text = planned(&dir, args);
        let file = PlanFile::parse(&text).unwrap();
        assert_eq!(
            serde_json::to_string(&file).unwrap() + "\n",
            text,
            "{args:?}"
        );
        // The solver's phases, then the finishing phase, then the polish when always.
        let solvers: Vec<&str> = file.phases.iter().map(|ph| ph.solver.as_str()).collect();
        let first = if args.contains(&"centralized") {
            "centralized"
        } else {
            "fbdl"
        };
        assert_eq!(solvers[0], first, "{args:?}");
        let finish = solvers.iter().position(|s| *s == "finish");
        assert!(
            solvers[..finish.unwrap_or(solvers.len())]
                .iter()
                .all(|s| *s == first)
        );
        assert_eq!(
            solvers.last() == Some(&"centralized") && first == "fbdl",
            args.contains(&"always"),
            "{solvers:?}"
        );
        assert_eq!(file.polish, Some(args.contains(&"always")));
        assert_eq!(file.history.len(), file.iterations.unwrap() + 1);
    }
    // `mission true;`: infinite robustness is written as "inf" and read back.
    let spec = dir.join("t.stl");
    std::fs::write(&spec, "agent a { start = [0, 0, 1]; }\nmission true;\n").unwrap();
    let text = planned(&dir, &[spec.to_str().unwrap()]);
    let file = PlanFile::parse(&text).unwrap();
    assert_eq!(file.robustness, Some(f64::INFINITY));
    assert_eq!(serde_json::to_string(&file).unwrap() + "\n", text);
}

#[test]
fn starts_file_is_typed() {
    let s: StartsFile = serde_json::from_str(r#"{"starts": [[0, 0, 1], [1, 1, 1]]}"#).unwrap();
    assert_eq!(s.starts, vec![[0.0, 0.0, 1.0], [1.0, 1.0, 1.0]]);
    for bad in [
        r#"{"starts": [[0, 0]]}"#,
        r#"{"start": []}"#,
        r#"{"starts": [[0, 0, "x"]]}"#,
    ] {
        assert!(serde_json::from_str::<StartsFile>(bad).is_err(), "{bad}");
    }
}

/// The keys of every object in a JSON value (recursively), skipping the numbers' arrays.
fn keys(v: &serde_json::Value, out: &mut BTreeSet<String>) {
    match v {
        serde_json::Value::Object(m) => {
            for (k, x) in m {
                // `qp_failures` maps solver statuses, not field names.
                if k != "qp_failures" {
                    keys(x, out);
                }
                out.insert(k.clone());
            }
        }
        serde_json::Value::Array(xs) => xs.iter().take(1).for_each(|x| keys(x, out)),
        _ => {}
    }
}

#[test]
fn the_documented_schema_is_the_library_type() {
    let docs = std::fs::read_to_string(root("docs/cli.md")).unwrap();
    let section = &docs[docs.find("### plan.json").unwrap()..];
    let block = &section[section.find("```json").unwrap() + 7..];
    let block = &block[..block.find("```").unwrap()];
    let mut documented = BTreeSet::new();
    for part in block.split('"').collect::<Vec<_>>().windows(2) {
        if part[1].trim_start().starts_with(':') && !part[0].contains(' ') {
            documented.insert(part[0].to_string());
        }
    }
    documented.remove("MaxIterations");
    let dir = tmpdir("planfile-schema");
    let text = planned(
        &dir,
        &["specs/reach_avoid.stl", "--agents", "2", "--max-iter", "30"],
    );
    let mut written = BTreeSet::new();
    keys(&serde_json::from_str(&text).unwrap(), &mut written);
    assert_eq!(documented, written);
}
