//! Phase 1: text to [`ast::File`]. Owns the pest grammar (`grammar/stl.pest`) and syntax errors.

pub mod ast;
mod parser;

pub use parser::{MAX_DEPTH, MAX_NESTING, Parsed, RESERVED, parse};
