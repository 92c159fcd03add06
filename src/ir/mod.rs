//! Phase 3: the checked mission lowered to a tape, and its evaluation.
//!
//! - [`lower`](lower::lower): `Mission` → [`Tape`], a flat list of signal-level instructions
//!   whose operands come first.
//! - [`Evaluator`]: exact robustness, smooth robustness (LSE, or the under-approximating
//!   Gilpin–Kurtz–Lin variant), and the adjoint gradient with respect to every sampled signal.
//! - [`print::dump`]: the `stlc dump-ir` listing.

// No `_ =>` arm over an enum in this module (tape operations above all): a new operator must
// not compile until every pass handles it.
#![deny(clippy::wildcard_enum_match_arm)]

pub mod eval;
pub mod lower;
pub mod model;
pub mod print;
pub mod signals;
pub mod soft;
pub mod tape;

pub use eval::Evaluator;
pub use lower::{LowerError, lower};
pub use signals::Signals;
pub use tape::{Coupling, Instr, Op, SlotId, Smoothing, Soft, Tape};

/// The default smoothing constant `k` (1/m): Fly-by-Logic's value for reach-avoid
/// (`cost_reach_avoid_Ndrones_varvel.m`, `AATC.h`). At k = 50 the smooth robustness of the
/// paper's reach-avoid mission is within about 0.1–0.18 of the exact one.
pub const DEFAULT_K: f64 = 50.0;

/// Whether an exact robustness `r` satisfies the mission: `r > 0` (the one place that says
/// so; `r = 0` is on the boundary and does not).
pub fn satisfies(r: f64) -> bool {
    r > 0.0
}
