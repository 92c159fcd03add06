//! The layering rule of docs/architecture.md, enforced: each library module uses only the
//! modules below it, and the library does no I/O (only `src/cli/` and `src/main.rs` do).

use super::common::root;
use std::collections::BTreeSet;

/// Which library modules each may use (`span` and `diag` are shared by all). `lib.rs` (the
/// `compile` front door) and the binary's `cli` may use everything.
const ALLOWED: &[(&str, &[&str])] = &[
    ("span", &[]),
    ("diag", &["span"]),
    ("syntax", &["span", "diag"]),
    ("sema", &["span", "diag", "syntax"]),
    ("ir", &["span", "diag", "sema"]),
    ("traj", &["span", "diag", "sema", "ir"]),
    ("plan", &["span", "diag", "sema", "ir", "traj"]),
    (
        "bench",
        &["span", "diag", "sema", "ir", "traj", "plan", "compile"],
    ),
    ("viz", &["span", "diag", "sema", "traj"]),
    ("export", &["span", "diag", "sema", "ir", "traj"]),
];

/// I/O the library must not do (it returns values and errors; the CLI prints and writes).
const IO: &[&str] = &[
    "std::fs",
    "std::io::stdout",
    "std::io::stderr",
    "std::io::stdin",
    "std::process",
    "std::net",
    "std::env",
    "println!",
    "eprintln!",
    "print!(",
    "eprint!(",
    "File::open",
    "File::create",
];

fn files(dir: &std::path::Path, out: &mut Vec<std::path::PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// What `text` (file `rel` of `module`, which may use `allowed`) does against the rule.
fn violations(rel: &str, module: &str, allowed: &[&str], text: &str) -> Vec<String> {
    let mut out = Vec::new();
    // Unit tests (at the end of a file, by convention) may read fixtures.
    let body = text.split("#[cfg(test)]").next().unwrap();
    for (i, line) in body.lines().enumerate() {
        let code = line.split("//").next().unwrap();
        for used in code.split("crate::").skip(1) {
            let name: String = used
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                .collect();
            if name != module && !allowed.contains(&name.as_str()) {
                out.push(format!("{rel}:{}: `{module}` uses `crate::{name}`", i + 1));
            }
        }
        for io in IO {
            if code.contains(io) {
                out.push(format!("{rel}:{}: I/O in the library: `{io}`", i + 1));
            }
        }
    }
    out
}

#[test]
fn library_modules_use_only_the_layers_below_and_do_no_io() {
    let src = root("src");
    let mut all = Vec::new();
    files(&src, &mut all);
    let mut seen = BTreeSet::new();
    let mut broken = Vec::new();
    for path in &all {
        let rel = path
            .strip_prefix(&src)
            .unwrap()
            .to_string_lossy()
            .replace('\\', "/");
        let module = rel
            .split('/')
            .next()
            .unwrap()
            .trim_end_matches(".rs")
            .to_string();
        if matches!(module.as_str(), "cli" | "main" | "lib") {
            continue;
        }
        let Some((_, allowed)) = ALLOWED.iter().find(|(m, _)| *m == module) else {
            broken.push(format!(
                "{rel}: module `{module}` is not in the layering table"
            ));
            continue;
        };
        seen.insert(module.clone());
        let text = std::fs::read_to_string(path).unwrap();
        broken.extend(violations(&rel, &module, allowed, &text));
    }
    assert!(broken.is_empty(), "layering broken:\n{}", broken.join("\n"));
    // The table names no module that no longer exists.
    for (m, _) in ALLOWED {
        assert!(seen.contains(*m), "`{m}` is in the table but not in src/");
    }
}

#[test]
fn the_layering_check_catches_a_violation() {
    let sema = ALLOWED.iter().find(|(m, _)| *m == "sema").unwrap().1;
    let bad = "use crate::syntax::ast;\nuse crate::plan::Plan;\nfn f() { println!(\"x\"); }\n\
               // crate::bench in a comment is fine\n#[cfg(test)]\nfn t() { std::fs::read(\"x\"); }\n";
    let found = violations("sema/x.rs", "sema", sema, bad);
    assert_eq!(
        found,
        [
            "sema/x.rs:2: `sema` uses `crate::plan`",
            "sema/x.rs:3: I/O in the library: `println!`"
        ]
    );
}
