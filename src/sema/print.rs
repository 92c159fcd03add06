//! Readable text for checked missions: the `stlc check` summary and the checked formula.

use super::mission::*;
use std::fmt::Write;

/// Names longer than this do not widen the name column of a summary (they overflow it).
pub const MAX_ALIGN: usize = 40;

/// A number at fixed precision (6 decimals, trailing zeros dropped): stable in snapshots.
/// Magnitudes from 1e15 up and below 1e-6 are written with an exponent (`1e300`, `2.5e-9`).
pub fn num(v: f64) -> String {
    if v.is_infinite() {
        return if v > 0.0 { "inf".into() } else { "-inf".into() };
    }
    if v.abs() >= 1e15 || (v != 0.0 && v.abs() < 1e-6) {
        // Huge and tiny numbers in exponent form (`1e300`, `1e-9`), not as 300 digits or `0`.
        return format!("{v:e}");
    }
    let s = format!("{v:.6}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".into() } else { s.to_string() }
}

/// `[x, y, z]` at fixed precision.
pub fn vec3(v: &nalgebra::Vector3<f64>) -> String {
    format!("[{}, {}, {}]", num(v[0]), num(v[1]), num(v[2]))
}

/// A region's shape, e.g. `box [0, 0, 0] .. [1, 1, 1]`.
pub fn shape(s: &Shape) -> String {
    match s {
        Shape::Box { lo, hi } => format!("box {} .. {}", vec3(lo), vec3(hi)),
        Shape::Ball { center, radius } => format!("ball {} r {}", vec3(center), num(*radius)),
    }
}

/// A region's name in a list of regions, or its shape for an inline one.
pub fn region_name_of(regions: &[Region], r: RegionId) -> String {
    match &regions[r.0].name {
        Some(n) => n.clone(),
        None => shape(&regions[r.0].shape),
    }
}

/// A region by name, or its shape if it was written inline.
pub fn region_name(m: &Mission, r: RegionId) -> String {
    region_name_of(&m.regions, r)
}

/// Where an agent starts.
pub fn start(m: &Mission, s: &Start) -> String {
    match s {
        Start::Fixed(p) => format!("start {}", vec3(p)),
        Start::Random { region, except } => {
            let mut out = format!("start in {}", region_name(m, *region));
            if !except.is_empty() {
                let ex: Vec<String> = except.iter().map(|&e| region_name(m, e)).collect();
                write!(out, " except {}", ex.join(", ")).unwrap();
            }
            out
        }
    }
}

/// The summary `stlc check` prints for a good file.
pub fn summary(m: &Mission) -> String {
    let mut o = String::new();
    let width = m
        .agents
        .iter()
        .map(|a| a.name.len())
        .chain(
            m.regions
                .iter()
                .filter_map(|r| r.name.as_ref().map(String::len)),
        )
        .filter(|n| *n <= MAX_ALIGN)
        .max()
        .unwrap_or(0);
    let bounds = |b: &Bounds| format!("[{}, {}]", num(b.lo), num(b.hi));
    writeln!(o, "agents     {}", m.agents.len()).unwrap();
    for a in &m.agents {
        writeln!(
            o,
            "  {:width$}  {}  vel {}  acc {}",
            a.name,
            start(m, &a.start),
            bounds(&a.vel),
            bounds(&a.acc)
        )
        .unwrap();
    }
    let named: Vec<&Region> = m.regions.iter().filter(|r| r.name.is_some()).collect();
    writeln!(o, "regions    {}", named.len()).unwrap();
    for r in named {
        writeln!(
            o,
            "  {:width$}  {}",
            r.name.as_deref().unwrap_or(""),
            shape(&r.shape)
        )
        .unwrap();
    }
    let p = &m.planner;
    match &p.workspace {
        Some((lo, hi)) => writeln!(o, "workspace  box {} .. {}", vec3(lo), vec3(hi)).unwrap(),
        None => writeln!(o, "workspace  unbounded").unwrap(),
    }
    writeln!(o, "horizon    {} s", num(m.horizon)).unwrap();
    writeln!(o, "segments   {} (tau = {} s)", m.segments, num(p.tau)).unwrap();
    writeln!(
        o,
        "samples    {} per signal (dt = {} s, t = 0 .. {} s)",
        m.samples,
        num(p.dt),
        num(m.segments as f64 * p.tau)
    )
    .unwrap();
    writeln!(o, "formula    {} nodes", m.formula.size()).unwrap();
    o
}

/// The checked formula on one line, every compound operand in parentheses.
pub fn formula(m: &Mission, f: &Formula) -> String {
    let mut o = String::new();
    write_formula(m, f, true, &mut o);
    o
}

fn is_atom(f: &Formula) -> bool {
    matches!(
        f.kind,
        FormulaKind::True | FormulaKind::False | FormulaKind::Pred { .. } | FormulaKind::In { .. }
    )
}

fn write_formula(m: &Mission, f: &Formula, top: bool, o: &mut String) {
    use FormulaKind::*;
    let paren = !top && !is_atom(f) && !matches!(f.kind, Not(_));
    if paren {
        o.push('(');
    }
    let iv = |lo: f64, hi: f64| format!("[{}, {}]", num(lo), num(hi));
    match &f.kind {
        True => o.push_str("true"),
        False => o.push_str("false"),
        Pred { lhs, op, rhs } => {
            let op = if *op == Cmp::Ge { ">=" } else { "<=" };
            write!(o, "{} {op} {}", term(m, lhs), term(m, rhs)).unwrap();
        }
        In { agent, region } => write!(
            o,
            "{} in {}",
            m.agents[*agent].name,
            region_name(m, *region)
        )
        .unwrap(),
        Not(a) => {
            o.push('!');
            let wrap = is_atom(a);
            if wrap {
                o.push('(');
            }
            write_formula(m, a, wrap, o);
            if wrap {
                o.push(')');
            }
        }
        And(xs) | Or(xs) => {
            let sep = if matches!(f.kind, And(_)) {
                " && "
            } else {
                " || "
            };
            for (i, x) in xs.iter().enumerate() {
                if i > 0 {
                    o.push_str(sep);
                }
                write_formula(m, x, false, o);
            }
        }
        Implies(a, b) | Iff(a, b) => {
            write_formula(m, a, false, o);
            o.push_str(if matches!(f.kind, Implies(..)) {
                " -> "
            } else {
                " <-> "
            });
            write_formula(m, b, false, o);
        }
        Always { lo, hi, body } | Eventually { lo, hi, body } => {
            o.push_str(if matches!(f.kind, Always { .. }) {
                "G"
            } else {
                "F"
            });
            o.push_str(&iv(*lo, *hi));
            o.push(' ');
            let wrap = is_atom(body);
            if wrap {
                o.push('(');
            }
            write_formula(m, body, wrap, o);
            if wrap {
                o.push(')');
            }
        }
        Until { lo, hi, lhs, rhs } => {
            write_formula(m, lhs, false, o);
            write!(o, " U{} ", iv(*lo, *hi)).unwrap();
            write_formula(m, rhs, false, o);
        }
    }
    if paren {
        o.push(')');
    }
}

/// A term, vectors shown as vectors where the three components have the same shape.
pub fn term(m: &Mission, t: &Term) -> String {
    use TermKind::*;
    let sub = |x: &Term| {
        let s = term(m, x);
        if matches!(x.kind, Add(..) | Sub(..)) {
            format!("({s})")
        } else {
            s
        }
    };
    match &t.kind {
        Const(c) => num(*c),
        Signal {
            agent,
            signal,
            axis,
        } => {
            let a = &m.agents[*agent].name;
            format!("{a}.{}.{}", signal.name(), axis.name())
        }
        Add(a, b) => format!("{} + {}", term(m, a), sub(b)),
        Sub(a, b) => format!("{} - {}", term(m, a), sub(b)),
        Scale(c, a) => format!("{} * {}", num(*c), sub(a)),
        Neg(a) => format!("-{}", sub(a)),
        Abs(a) => format!("abs({})", term(m, a)),
        Min(xs) | Max(xs) => {
            let name = if matches!(t.kind, Min(_)) {
                "min"
            } else {
                "max"
            };
            let args: Vec<String> = xs.iter().map(|x| term(m, x)).collect();
            format!("{name}({})", args.join(", "))
        }
        Norm(v) | NormInf(v) => {
            let name = if matches!(t.kind, Norm(_)) {
                "norm"
            } else {
                "norm_inf"
            };
            format!("{name}({})", vector(m, v))
        }
    }
}

/// Three components as one vector expression when they differ only in the axis.
fn vector(m: &Mission, v: &[Term; 3]) -> String {
    lift(m, [&v[0], &v[1], &v[2]]).unwrap_or_else(|| {
        format!(
            "[{}, {}, {}]",
            term(m, &v[0]),
            term(m, &v[1]),
            term(m, &v[2])
        )
    })
}

fn lift(m: &Mission, v: [&Term; 3]) -> Option<String> {
    use TermKind::*;
    match (&v[0].kind, &v[1].kind, &v[2].kind) {
        (
            Signal {
                agent: a,
                signal: s,
                axis: Axis::X,
            },
            Signal {
                agent: b,
                signal: s2,
                axis: Axis::Y,
            },
            Signal {
                agent: c,
                signal: s3,
                axis: Axis::Z,
            },
        ) if a == b && b == c && s == s2 && s2 == s3 => {
            Some(format!("{}.{}", m.agents[*a].name, s.name()))
        }
        (Const(x), Const(y), Const(z)) => Some(format!("[{}, {}, {}]", num(*x), num(*y), num(*z))),
        (Add(a0, b0), Add(a1, b1), Add(a2, b2)) => Some(format!(
            "{} + {}",
            lift(m, [a0, a1, a2])?,
            lift(m, [b0, b1, b2])?
        )),
        (Sub(a0, b0), Sub(a1, b1), Sub(a2, b2)) => Some(format!(
            "{} - {}",
            lift(m, [a0, a1, a2])?,
            lift(m, [b0, b1, b2])?
        )),
        (Neg(a0), Neg(a1), Neg(a2)) => Some(format!("-{}", lift(m, [a0, a1, a2])?)),
        (Scale(c0, a0), Scale(c1, a1), Scale(c2, a2)) if c0 == c1 && c1 == c2 => {
            Some(format!("{} * {}", num(*c0), lift(m, [a0, a1, a2])?))
        }
        _ => None,
    }
}
