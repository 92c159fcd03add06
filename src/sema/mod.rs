//! Phase 2: [`ast::File`](crate::syntax::ast::File) to [`Mission`]: names, kinds, types,
//! params, macro and quantifier expansion, intervals, horizon.

mod check;
pub mod mission;
pub mod print;
pub mod roles;

pub use check::{MAX_FLEET, MAX_FORMULA_NODES, Options, check};
pub use mission::*;
