//! Random input never panics the front end.

use proptest::prelude::*;

/// Every reserved word and [`EXTRA_TOKENS`].
fn tokens() -> Vec<&'static str> {
    stlc::syntax::RESERVED
        .iter()
        .chain(EXTRA_TOKENS)
        .copied()
        .collect()
}

/// Tokens beyond the reserved words (`stlc::syntax::RESERVED`).
const EXTRA_TOKENS: &[&str] = &[
    "except",
    "G",
    "F",
    "U",
    "a",
    "uav",
    "R",
    "start",
    "vel",
    "acc",
    "tau",
    "dt",
    "workspace",
    "pos",
    "x",
    "norm",
    "dist",
    "min",
    "inf",
    "0",
    "1",
    "2.5",
    ".5",
    "1e-3",
    "500ms",
    "2s",
    "1e400",
    "(",
    ")",
    "[",
    "]",
    "{",
    "}",
    ",",
    ";",
    ":",
    ".",
    "=",
    "==",
    "!=",
    "<",
    "<=",
    ">",
    ">=",
    "+",
    "-",
    "*",
    "/",
    "!",
    "&&",
    "||",
    "->",
    "<->",
    "//",
    "/*",
    "*/",
    "\n",
];

fn compile(src: &str) {
    let out = stlc::compile(src, &Default::default());
    // Rendering must not panic either, whatever the spans.
    let _ = stlc::diag::render(
        &out.diagnostics,
        "x.stl",
        src,
        stlc::diag::RenderStyle::plain(),
    );
    if out.mission.is_none() {
        assert!(
            stlc::diag::has_errors(&out.diagnostics),
            "rejected without an error: {src:?}"
        );
    }
}

proptest! {
    // 512 cases by default; PROPTEST_CASES=N for a longer run.
    #![proptest_config(ProptestConfig::with_cases(
        std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(512),
    ))]

    #[test]
    fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..200)) {
        compile(&String::from_utf8_lossy(&bytes));
    }

    #[test]
    fn random_tokens_never_panic(toks in proptest::collection::vec(proptest::sample::select(tokens()), 0..60)) {
        compile(&toks.join(" "));
    }

    #[test]
    fn tokens_after_a_valid_prelude_never_panic(toks in proptest::collection::vec(proptest::sample::select(tokens()), 0..40)) {
        let src = format!("region R = box([0,0,0],[1,1,1]);\nfleet uav[2] {{ start in R; }}\nagent a {{ start = [0,0,0]; }}\nlet m(d, Q) = F[0,1] (d in Q);\nmission {};\n", toks.join(" "));
        compile(&src);
    }
}

#[test]
fn deep_and_long_inputs_do_not_overflow() {
    // Right-associative chains nest as deep as they are long: up to the documented limit they
    // compile and lower on an ordinary 8 MiB stack (a main thread's)...
    let chain = |n: usize| {
        let c = vec!["a.x >= 0"; n].join(" -> ");
        format!("agent a {{ start = [0, 0, 0]; }}\nmission {c};\n")
    };
    let src = chain(stlc::syntax::MAX_DEPTH - 10);
    let lowered = std::thread::Builder::new()
        .stack_size(8 << 20)
        .spawn(move || {
            let m = stlc::compile(&src, &Default::default()).mission.unwrap();
            stlc::ir::lower(&m, stlc::ir::Smoothing::Lse).is_ok()
        })
        .unwrap()
        .join()
        .unwrap();
    assert!(lowered);
    // ... and past it they are refused at the chain, before any deep tree is built.
    let src = chain(2 * stlc::syntax::MAX_DEPTH);
    let out = stlc::compile(&src, &Default::default());
    assert!(out.mission.is_none());
    assert_eq!(out.diagnostics[0].code, stlc::diag::Code::NestingTooDeep);
    assert_eq!(out.diagnostics[0].primary.as_ref().unwrap().span.start, 39);
    // Brackets deeper than the limit are refused with a diagnostic, not a crash.
    let deep = format!(
        "agent a {{ start = [0, 0, 0]; }}\nmission {}a.x >= 0{};\n",
        "(".repeat(100_000),
        ")".repeat(100_000)
    );
    let out = stlc::compile(&deep, &Default::default());
    assert_eq!(out.diagnostics[0].code, stlc::diag::Code::NestingTooDeep);
}
