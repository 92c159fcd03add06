//! The integration tests: one binary, one module per concern.

#[macro_use]
mod common;
mod bench;
mod checked;
mod cli;
mod diagnostics;
mod distributed;
mod eval;
mod export;
mod front;
mod golden;
mod hardening;
mod ir;
mod layering;
mod plan;
mod planfile;
mod processes;
mod projection;
mod properties;
mod specs;
mod viz;
