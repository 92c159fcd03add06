//! The `stlc dump-ir` listing; the IR snapshots come from the same function.

use super::tape::*;
use crate::sema::print::num;
use std::fmt::Write;

fn list(xs: &[SlotId]) -> String {
    xs.iter()
        .map(|s| s.to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

fn soft(s: &Soft) -> &'static str {
    match s {
        Soft::Lse => "",
        Soft::Mean => "~mean",
    }
}

/// One operation as text, e.g. `min %3, %4` or `affine 1 - %2`.
pub fn op(tape: &Tape, op: &Op) -> String {
    match op {
        Op::Load {
            agent,
            signal,
            axis,
        } => format!(
            "load {}.{}.{}",
            tape.agent_names[agent.0],
            signal.name(),
            axis.name()
        ),
        Op::Const(c) => format!("const {}", num(*c)),
        Op::Affine { c, terms } => {
            let mut s = String::from("affine ");
            for (i, (x, w)) in terms.iter().enumerate() {
                let (sign, mag) = if *w < 0.0 { ("-", -w) } else { ("+", *w) };
                match (i, sign) {
                    (0, "-") => s.push('-'),
                    (0, _) => {}
                    _ => write!(s, " {sign} ").unwrap(),
                }
                if mag != 1.0 {
                    write!(s, "{}*", num(mag)).unwrap();
                }
                write!(s, "{x}").unwrap();
            }
            if *c != 0.0 || terms.is_empty() {
                let (sign, mag) = if *c < 0.0 { ("-", -c) } else { ("+", *c) };
                write!(s, " {sign} {}", num(mag)).unwrap();
            }
            s
        }
        Op::Norm(v) => format!("norm {}", list(v)),
        Op::Min(xs, s) => format!("min{} {}", soft(s), list(xs)),
        Op::Max(xs, s) => format!("max{} {}", soft(s), list(xs)),
        Op::WinMin { x, a, b, soft: s } => format!("winmin{} {x} [+{a}, +{b}]", soft(s)),
        Op::WinMax { x, a, b, soft: s } => format!("winmax{} {x} [+{a}, +{b}]", soft(s)),
        Op::Until {
            l,
            r,
            a,
            b,
            soft: s,
        } => format!("until{} {l}, {r} [+{a}, +{b}]", soft(s)),
        Op::Release {
            l,
            r,
            a,
            b,
            soft: s,
        } => format!("release{} {l}, {r} [+{a}, +{b}]", soft(s)),
    }
}

fn source_text(src: &str, span: crate::span::Span) -> String {
    let text: String = span
        .text(src)
        .split_whitespace()
        .collect::<Vec<_>>()
        .join(" ");
    if text.chars().count() > 48 {
        let cut: String = text.chars().take(47).collect();
        format!("{cut}…")
    } else {
        text
    }
}

/// The listing: a header, then one instruction per line with its slot, operation, sample
/// range `@[lo, hi)` and the source text it came from. Window offsets are in samples.
pub fn dump(tape: &Tape, src: &str, k: f64) -> String {
    let mut o = String::new();
    let (down, up) = tape.error_bound(k);
    let smoothing = match tape.smoothing {
        Smoothing::Lse => "lse",
        Smoothing::Under => "under (LSE min, Boltzmann max)",
    };
    let transient = tape.transient();
    let recomputed = transient.iter().filter(|t| **t).count();
    writeln!(
        o,
        "; {} instructions, {} values, {} samples at dt = {} s, {} agents",
        tape.instrs.len(),
        tape.value_count(),
        tape.samples,
        num(tape.dt),
        tape.agents
    )
    .unwrap();
    if recomputed > 0 {
        writeln!(
            o,
            "; {recomputed} instructions marked `:` are not stored: their one reader recomputes them"
        )
        .unwrap();
    }
    writeln!(
        o,
        "; robustness = {} at sample 0; smoothing {smoothing}, k = {}: smooth in [exact - {}, exact + {}]",
        tape.root,
        num(k),
        num(down),
        num(up)
    )
    .unwrap();
    let ops: Vec<String> = tape.instrs.iter().map(|i| op(tape, &i.op)).collect();
    let width = ops
        .iter()
        .map(|s| s.chars().count())
        .max()
        .unwrap_or(0)
        .min(56);
    let id_width = format!("%{}", tape.instrs.len().saturating_sub(1)).len();
    for (i, (ins, text)) in tape.instrs.iter().zip(&ops).enumerate() {
        let id = format!("%{i}");
        let range = format!("@[{}, {})", ins.lo, ins.hi);
        let mark = if transient[i] { ':' } else { '=' };
        writeln!(
            o,
            "{id:>id_width$} {mark} {text:<width$}  {range:<12} ; {}",
            source_text(src, ins.span)
        )
        .unwrap();
    }
    o
}
