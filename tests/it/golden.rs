//! Plans that must never change by accident: refactoring the planner keeps every number.
//!
//! `tests/fixtures/golden_plans.tsv` holds, for each command line, the exact robustness and
//! smooth robustness (as f64 bits), the iteration counts and a hash of every waypoint's bits,
//! as `stlc plan` produced them when the table was recorded. Each line is planned again and
//! compared bit for bit. A change that is *meant* to change plans rewrites the table with
//! `STLC_BLESS=1 cargo test golden` and says why in its commit.

use super::common::{root, stlc_cli, tmpdir};
use serde_json::Value;

/// FNV-1a over the bits of every waypoint coordinate, agent by agent.
fn waypoint_hash(doc: &Value) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for a in doc["agents"].as_array().unwrap() {
        for w in a["waypoints"].as_array().unwrap() {
            for x in w.as_array().unwrap() {
                for b in x.as_f64().unwrap().to_bits().to_le_bytes() {
                    h ^= u64::from(b);
                    h = h.wrapping_mul(0x0000_0100_0000_01b3);
                }
            }
        }
    }
    h
}

fn bits(v: &Value) -> String {
    format!("{:016x}", v.as_f64().unwrap().to_bits())
}

/// One planned line of the table, as written in the file.
fn record(args: &str, out: &std::path::Path) -> String {
    let mut argv: Vec<&str> = vec!["plan"];
    argv.extend(args.split_whitespace());
    let out_s = out.to_str().unwrap();
    argv.extend(["--out", out_s, "--no-progress"]);
    let o = stlc_cli(&argv);
    let code = o.status.code();
    assert!(
        matches!(code, Some(0 | 3)),
        "stlc {args}: {code:?}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let doc: Value = serde_json::from_str(&std::fs::read_to_string(out).unwrap()).unwrap();
    format!(
        "{args}\t{}\t{}\t{}\t{}\t{:016x}",
        bits(&doc["robustness"]),
        bits(&doc["smooth_robustness"]),
        doc["iterations"],
        doc["best_iteration"],
        waypoint_hash(&doc)
    )
}

#[test]
fn golden_plans_are_bit_identical() {
    let path = root("tests/fixtures/golden_plans.tsv");
    let text = std::fs::read_to_string(&path).unwrap();
    let lines: Vec<&str> = text
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .collect();
    assert!(lines.len() >= 12, "the table has {} plans", lines.len());
    let dir = tmpdir("golden");
    let bless = std::env::var_os("STLC_BLESS").is_some();
    let mut now = Vec::new();
    let mut wrong = Vec::new();
    for (i, line) in lines.iter().enumerate() {
        let args = line.split('\t').next().unwrap();
        let got = record(args, &dir.join(format!("p{i}.json")));
        if got != *line {
            wrong.push(format!("  was {line}\n  now {got}"));
        }
        now.push(got);
    }
    if bless {
        let head: String = text
            .lines()
            .filter(|l| l.starts_with('#'))
            .map(|l| format!("{l}\n"))
            .collect();
        std::fs::write(&path, head + &now.join("\n") + "\n").unwrap();
        return;
    }
    assert!(wrong.is_empty(), "plans changed:\n{}", wrong.join("\n"));
}
