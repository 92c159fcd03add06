//! stlc: Signal Temporal Logic missions for UAV fleets.
//!
//! The pipeline, one module per phase (see `docs/architecture.md`):
//!
//! ```text
//! source text ──syntax::parse──▶ ast::File ──sema::check──▶ sema::Mission ──▶ (tape, planner: next phases)
//! ```
//!
//! The library does no I/O: it takes text and returns data, and problems are
//! [`diag::Diagnostic`] values that the caller renders with [`diag::render`].
//!
//! ```
//! let src = "
//!     region goal = box([1, 1, 0], [2, 2, 1]);
//!     agent a { start = [0, 0, 0.5]; }
//!     mission eventually[0, 5s] (a in goal);
//! ";
//! let out = stlc::compile(src, &stlc::sema::Options::default());
//! let mission = out.mission.expect("no errors");
//! assert_eq!(mission.horizon, 5.0);
//! assert_eq!(mission.segments, 5);   // tau = 1 s by default
//! assert_eq!(mission.samples, 101);  // dt = 0.05 s by default
//! assert!(out.diagnostics.is_empty());
//! ```
#![forbid(unsafe_code)]

pub mod bench;
pub mod diag;
pub mod export;
pub mod ir;
pub mod plan;
pub mod sema;
pub mod span;
pub mod syntax;
pub mod traj;
pub mod viz;

/// The result of [`compile`].
#[derive(Debug)]
pub struct Compiled {
    /// The checked mission, when the file has no error (warnings allowed).
    pub mission: Option<sema::Mission>,
    /// Every diagnostic, sorted by location.
    pub diagnostics: Vec<diag::Diagnostic>,
}

/// Parses and checks a mission file.
///
/// A mission that is accepted can also be lowered: the tape's size is checked here, so that
/// every command accepts what `stlc check` accepts.
pub fn compile(src: &str, opts: &sema::Options) -> Compiled {
    // The syntax tree is dropped before lowering: on a large file it is a third of the peak.
    let (mut mission, mut diagnostics) = {
        let parsed = syntax::parse(src);
        let (mission, mut diagnostics) = sema::check(&parsed, opts);
        diagnostics.extend(parsed.diagnostics);
        (mission, diagnostics)
    };
    if let Some(m) = &mission {
        if let Err(e) = ir::lower(m, ir::Smoothing::Lse) {
            diagnostics.push(e.diagnostic(m));
            mission = None;
        }
    }
    diag::normalize(&mut diagnostics);
    Compiled {
        mission,
        diagnostics,
    }
}
