//! The checker: from [`ast::File`] to [`Mission`], collecting every problem on the way.

use super::mission::*;
use super::print;
use crate::diag::{Code, Diagnostic};
use crate::span::Span;
use crate::syntax::MAX_DEPTH;
use crate::syntax::ast::{self, ExprKind, FieldKind, FormulaKind as AF, Ident};
use nalgebra::Vector3;
use std::collections::{HashMap, HashSet};

// One file per pass of the checker, each an `impl Checker` block (this file: the types, the
// driver `check` and the shared helpers).
mod agent_refs;
mod agents;
mod formulas;
mod lookup;
mod macros;
mod params;
mod planner;
mod regions;
mod terms;

/// What the caller can change about a mission at check time.
#[derive(Clone, Debug, Default)]
pub struct Options {
    /// Overrides the size of the file's fleet (`--agents N`).
    pub agents: Option<usize>,
}

/// The largest fleet accepted.
pub const MAX_FLEET: usize = 4096;
/// The most values a range `a..b` of an index quantifier may have (and the largest bound).
pub const MAX_RANGE: usize = 1_000_000;
/// The largest expanded formula accepted (nodes).
pub const MAX_FORMULA_NODES: usize = 2_000_000;
/// The most spline segments (`horizon / tau`) a mission may have.
pub const MAX_SEGMENTS: usize = 100_000;
/// The most samples per signal (`horizon / dt + 1`) a mission may have.
pub const MAX_SAMPLES: usize = 1_000_000;
/// The largest waypoint-to-sample map (`samples × (segments + 1)` entries, each of the
/// planner's dense maps; 2^25 entries is 256 MiB per map).
pub const MAX_MAP_ENTRIES: usize = 1 << 25;

/// Built-in term functions and their arity (`None`: one or more).
const BUILTINS: &[(&str, Option<usize>)] = &[
    ("norm", Some(1)),
    ("norm_inf", Some(1)),
    ("abs", Some(1)),
    ("min", None),
    ("max", None),
    ("dist", Some(2)),
    ("dist_inf", Some(2)),
    ("count", Some(1)),
];
const AGENT_FIELDS: &[&str] = &["start", "vel", "acc"];
const SETTINGS: &[&str] = &[
    "tau",
    "dt",
    "vel",
    "acc",
    "workspace",
    "k",
    "seed",
    "start_separation",
];
const SIGNAL_FIELDS: &[&str] = &["pos", "vel", "acc", "x", "y", "z"];
const INFINITY_NAMES: &[&str] = &["inf", "infinity", "oo"];

/// What a top-level name stands for (indices into the checker's tables).
#[derive(Clone, Copy, Debug)]
enum Global {
    Param(usize),
    Region(RegionId),
    Agent(AgentId),
    Fleet(usize),
    Let(usize),
}

impl Global {
    fn kind(self) -> &'static str {
        match self {
            Global::Param(_) => "a param (a number)",
            Global::Region(_) => "a region",
            Global::Agent(_) => "an agent",
            Global::Fleet(_) => "a fleet",
            Global::Let(_) => "a formula",
        }
    }
}

/// What a local name (quantifier variable, macro parameter) is bound to.
#[derive(Clone, Copy, Debug)]
enum Binding {
    Agent(AgentId),
    Region(RegionId),
    Number(f64),
    /// Its value is unknown because of an earlier error, or because a macro body is being checked
    /// on its own: anything built from it is silently invalid.
    Poison,
}

/// The kinds a macro parameter can have.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum ParamKind {
    Agent,
    Region,
    Number,
}

impl ParamKind {
    fn article(self) -> &'static str {
        match self {
            ParamKind::Agent => "an agent",
            ParamKind::Region => "a region",
            ParamKind::Number => "a number",
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum ParamState {
    Todo,
    Busy,
    Done(Option<f64>),
}

struct ParamInfo<'a> {
    name: &'a Ident,
    value: &'a ast::Expr,
    state: ParamState,
}

struct LetInfo<'a> {
    name: &'a Ident,
    params: Vec<&'a Ident>,
    body: &'a ast::Formula,
    /// The inferred kind of each parameter and the span of its first use.
    kinds: Vec<Option<(ParamKind, Span)>>,
    /// Recursive, or its parameters are used inconsistently (reported once): never expanded.
    unusable: bool,
}

/// A value computed from a term.
#[derive(Clone, Debug)]
enum Val {
    Scalar(Term),
    Vector(Box<[Term; 3]>),
    /// Invalid; the reason has been reported (or is a poisoned binding).
    Error,
}

type Env = Vec<(String, Binding)>;

struct Checker<'a> {
    opts: &'a Options,
    diags: Vec<Diagnostic>,
    globals: HashMap<&'a str, (Global, Span)>,
    broken: HashSet<String>,
    params: Vec<ParamInfo<'a>>,
    lets: Vec<LetInfo<'a>>,
    regions: Vec<Region>,
    agents: Vec<Agent>,
    fleets: Vec<Fleet>,
    planner: Planner,
    /// Planner settings are valid, so interval grid checks make sense.
    planner_ok: bool,
    /// Macro calls being expanded, innermost last (for notes and recursion guards).
    calls: Vec<(usize, Span)>,
    /// Units are accepted on numbers (time positions, params).
    time_context: bool,
    nodes: usize,
    too_large: bool,
    /// How deep the formula or term being expanded is nested (macros expanded).
    depth: usize,
    /// Checking macro bodies on their own (parameters unknown).
    standalone: bool,
    /// Whether nesting too deep was reported.
    too_deep: bool,
    /// Named regions whose definition is invalid (already reported).
    bad_regions: Vec<RegionId>,
}

/// Checks a parsed file. Returns the mission when there is no error, and every diagnostic.
pub fn check(parsed: &crate::syntax::Parsed, opts: &Options) -> (Option<Mission>, Vec<Diagnostic>) {
    let mut c = Checker {
        opts,
        diags: Vec::new(),
        globals: HashMap::new(),
        broken: parsed
            .broken
            .iter()
            .filter_map(|(_, n)| n.clone())
            .collect(),
        params: Vec::new(),
        lets: Vec::new(),
        regions: Vec::new(),
        agents: Vec::new(),
        fleets: Vec::new(),
        planner: Planner::default(),
        planner_ok: true,
        calls: Vec::new(),
        time_context: false,
        nodes: 0,
        too_large: false,
        depth: 0,
        standalone: false,
        too_deep: false,
        bad_regions: Vec::new(),
    };
    let mission = c.run(&parsed.file, parsed);
    let errors = crate::diag::has_errors(&c.diags) || crate::diag::has_errors(&parsed.diagnostics);
    (if errors { None } else { mission }, c.diags)
}

fn suggest<'n>(name: &str, candidates: impl IntoIterator<Item = &'n str>) -> Option<&'n str> {
    let mut best: Option<(usize, &str)> = None;
    for cand in candidates {
        if cand == name {
            continue;
        }
        let close = if name.chars().count() <= 2 || cand.chars().count() <= 2 {
            // Any two short names are one edit apart; only a change of case counts.
            name.eq_ignore_ascii_case(cand)
        } else {
            // Case-insensitive (docs/language.md); a swap of two letters is one edit.
            let (n, c) = (name.to_lowercase(), cand.to_lowercase());
            let d = strsim::osa_distance(&n, &c);
            d <= (name.len().max(cand.len()) / 3).max(1) || strsim::jaro_winkler(&n, &c) >= 0.92
        };
        let d = strsim::osa_distance(&name.to_lowercase(), &cand.to_lowercase());
        if close && best.is_none_or(|(bd, b)| (d, cand) < (bd, b)) {
            best = Some((d, cand));
        }
    }
    best.map(|(_, c)| c)
}

fn is_int(x: f64) -> bool {
    (x - x.round()).abs() <= 1e-9 * x.abs().max(1.0)
}

fn term(kind: TermKind, span: Span) -> Term {
    Term { kind, span }
}

fn konst(t: &Term) -> Option<f64> {
    match t.kind {
        TermKind::Const(c) => Some(c),
        _ => None,
    }
}

fn fml(kind: FormulaKind, span: Span) -> Formula {
    Formula { kind, span }
}

impl<'a> Checker<'a> {
    fn push(&mut self, d: Diagnostic) {
        let d = match self.calls.last() {
            Some(&(li, call)) if !d.secondary.iter().any(|l| l.span == call) => {
                let name = &self.lets[li].name.name;
                d.also(call, format!("in this use of `{name}`"))
            }
            _ => d,
        };
        self.diags.push(d);
    }

    fn run(&mut self, file: &'a ast::File, parsed: &crate::syntax::Parsed) -> Option<Mission> {
        let mut planner_item = None;
        let mut missions: Vec<(&'a ast::Formula, Span)> = Vec::new();
        // Pass 1: names.
        for item in &file.items {
            match &item.kind {
                ast::ItemKind::Param { name, value } => {
                    let id = self.params.len();
                    self.params.push(ParamInfo {
                        name,
                        value,
                        state: ParamState::Todo,
                    });
                    self.define(name, Global::Param(id));
                }
                ast::ItemKind::Region { name, .. } => {
                    // Filled in pass 2; the index is reserved now so that order is file order.
                    let id = self.regions.len();
                    self.regions.push(Region {
                        name: Some(name.name.clone()),
                        shape: Shape::Box {
                            lo: Vector3::zeros(),
                            hi: Vector3::zeros(),
                        },
                        span: item.span,
                    });
                    self.define(name, Global::Region(RegionId(id)));
                }
                ast::ItemKind::Agent { name, .. } => {
                    self.define(name, Global::Agent(AgentId(usize::MAX)))
                }
                ast::ItemKind::Fleet { name, .. } => self.define(name, Global::Fleet(usize::MAX)),
                ast::ItemKind::Let { name, params, body } => {
                    let id = self.lets.len();
                    let params: Vec<&Ident> = params.iter().flatten().collect();
                    self.lets.push(LetInfo {
                        name,
                        kinds: vec![None; params.len()],
                        params,
                        body,
                        unusable: false,
                    });
                    self.define(name, Global::Let(id));
                }
                ast::ItemKind::Planner { fields, keyword } => {
                    if let Some((_, first)) = planner_item {
                        self.push(
                            Diagnostic::new(
                                Code::DuplicatePlanner,
                                *keyword,
                                "more than one `planner` block",
                            )
                            .label("second block")
                            .also(first, "first block")
                            .help("merge the settings into one block"),
                        );
                    } else {
                        planner_item = Some((fields, *keyword));
                    }
                }
                ast::ItemKind::Mission { body, keyword } => missions.push((body, *keyword)),
            }
        }
        // Pass 2: values, in dependency-free order.
        for i in 0..self.params.len() {
            self.param_value(i, None);
        }
        let mut region_id = 0;
        for item in &file.items {
            if let ast::ItemKind::Region { shape, .. } = &item.kind {
                match self.shape(shape, &Vec::new()) {
                    Some(s) => self.regions[region_id].shape = s,
                    None => self.bad_regions.push(RegionId(region_id)),
                }
                region_id += 1;
            }
        }
        if let Some((fields, _)) = planner_item {
            self.planner(fields);
        }
        self.vehicles(file);
        self.macros();

        match missions.as_slice() {
            [] => {
                if !parsed.broken.iter().any(|(k, _)| k == "mission") {
                    self.push(
                        Diagnostic::unplaced(Code::NoMission, "the file has no `mission`")
                            .help("add the objective: `mission FORMULA;`"),
                    );
                }
                None
            }
            [(body, _), rest @ ..] => {
                for (_, kw) in rest {
                    self.push(
                        Diagnostic::new(Code::DuplicateMission, *kw, "more than one `mission`")
                            .label("second mission")
                            .also(missions[0].1, "first mission")
                            .help("a file has exactly one objective; join them with `&&`"),
                    );
                }
                let formula = self.formula(body, &mut Vec::new());
                let horizon = formula.horizon();
                let p = &self.planner;
                // In f64 first: a horizon of 1e300 s must not wrap a usize.
                let segments = ((horizon / p.tau) - 1e-9).ceil().max(1.0);
                let per_segment = (p.tau / p.dt).round().max(1.0);
                let samples = segments * per_segment + 1.0;
                // `within` is false for NaN too.
                let within = |x: f64, limit: usize| x <= limit as f64;
                let too_large = if !within(segments, MAX_SEGMENTS) {
                    Some(format!(
                        "{} segments of {} s, more than the limit of {MAX_SEGMENTS}",
                        print::num(segments),
                        print::num(p.tau)
                    ))
                } else if !within(samples, MAX_SAMPLES) {
                    Some(format!(
                        "{} samples per signal (one every {} s), more than the limit of {MAX_SAMPLES}",
                        print::num(samples),
                        print::num(p.dt)
                    ))
                } else if !within(samples * (segments + 1.0), MAX_MAP_ENTRIES) {
                    Some(format!(
                        "a trajectory model of {} samples × {} waypoints, more than the limit of {MAX_MAP_ENTRIES} entries",
                        print::num(samples),
                        print::num(segments + 1.0)
                    ))
                } else {
                    None
                };
                if let Some(why) = too_large {
                    self.push(
                        Diagnostic::new(
                            Code::MissionTooLarge,
                            body.span,
                            format!(
                                "the mission's horizon of {} s needs {why}",
                                print::num(horizon)
                            ),
                        )
                        .label("this mission's horizon")
                        .help(
                            "shorten the intervals, or sample more coarsely (a larger `dt`) \
                             with longer segments (a larger `tau`) in `planner { ... }`",
                        ),
                    );
                    return None;
                }
                let (segments, per_segment) = (segments as usize, per_segment as usize);
                let m = Mission {
                    agents: std::mem::take(&mut self.agents),
                    fleets: std::mem::take(&mut self.fleets),
                    regions: std::mem::take(&mut self.regions),
                    planner: self.planner.clone(),
                    formula,
                    horizon,
                    segments,
                    samples: segments * per_segment + 1,
                };
                self.unreachable_regions(&m);
                Some(m)
            }
        }
    }

    fn define(&mut self, name: &'a Ident, g: Global) {
        if let Some((_, first)) = self.globals.get(name.name.as_str()) {
            let first = *first;
            self.push(
                Diagnostic::new(
                    Code::DuplicateDefinition,
                    name.span,
                    format!("`{}` is defined more than once", name.name),
                )
                .label("defined again here")
                .also(first, "first defined here")
                .help("rename one of them; names are visible in the whole file"),
            );
        } else {
            self.globals.insert(name.name.as_str(), (g, name.span));
        }
    }

    fn set_global(&mut self, name: &str, g: Global) {
        if let Some(entry) = self.globals.get_mut(name) {
            entry.0 = g;
        }
    }
}

fn plural(n: usize, what: &str) -> String {
    if n == 1 {
        format!("1 {what}")
    } else {
        format!("{n} {what}s")
    }
}

fn given(n: usize) -> String {
    if n == 1 {
        "1 was".to_string()
    } else {
        format!("{n} were")
    }
}

fn agent_help(name: &str) -> String {
    format!(
        "use a signal of the agent: `{name}.pos`, `{name}.vel`, or a component such as `{name}.x`"
    )
}

fn span_text_hint(e: &ast::Expr) -> &str {
    match &e.kind {
        ExprKind::Index { name, .. } => &name.name,
        _ => "x",
    }
}

fn neg(t: Term, span: Span) -> Term {
    match t.kind {
        TermKind::Const(c) => term(TermKind::Const(-c), span),
        _ => term(TermKind::Neg(Box::new(t)), span),
    }
}

fn add(sub: bool, a: Term, b: Term, span: Span) -> Term {
    match (konst(&a), konst(&b)) {
        (Some(x), Some(y)) => term(TermKind::Const(if sub { x - y } else { x + y }), span),
        _ if sub => term(TermKind::Sub(Box::new(a), Box::new(b)), span),
        _ => term(TermKind::Add(Box::new(a), Box::new(b)), span),
    }
}

fn scale(c: f64, v: Val, span: Span) -> Val {
    let s = |t: Term| match t.kind {
        TermKind::Const(x) => term(TermKind::Const(c * x), span),
        // `(a.x * 2) * 3` is `6 * a.x`: one coefficient, checked as a whole.
        TermKind::Scale(d, inner) => term(TermKind::Scale(c * d, inner), span),
        _ => term(TermKind::Scale(c, Box::new(t)), span),
    };
    match v {
        Val::Scalar(t) => Val::Scalar(s(t)),
        Val::Vector(v) => Val::Vector(Box::new(v.map(s))),
        Val::Error => Val::Error,
    }
}

/// Flattens nested conjunctions (or disjunctions) into one n-ary node.
fn flatten(parts: Vec<Formula>, and: bool) -> Vec<Formula> {
    let mut out = Vec::with_capacity(parts.len());
    for p in parts {
        match p.kind {
            FormulaKind::And(xs) if and => out.extend(xs),
            FormulaKind::Or(xs) if !and => out.extend(xs),
            _ => out.push(p),
        }
    }
    out
}
