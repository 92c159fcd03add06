//! The checker: from [`ast::File`] to [`Mission`], collecting every problem on the way.

use super::mission::*;
use super::print;
use crate::diag::{Code, Diagnostic};
use crate::span::Span;
use crate::syntax::MAX_DEPTH;
use crate::syntax::ast::{self, ExprKind, FieldKind, FormulaKind as AF, Ident};
use nalgebra::Vector3;
use std::collections::{HashMap, HashSet};

/// What the caller can change about a mission at check time.
#[derive(Clone, Debug, Default)]
pub struct Options {
    /// Overrides the size of the file's fleet (`--agents N`).
    pub agents: Option<usize>,
}

/// The largest fleet accepted.
pub const MAX_FLEET: usize = 4096;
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
                    self.define(name, Global::Region(id));
                }
                ast::ItemKind::Agent { name, .. } => self.define(name, Global::Agent(usize::MAX)),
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
                    None => self.bad_regions.push(region_id),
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

    // ------------------------------------------------------------ lookups and errors

    fn lookup(&self, name: &str, env: &Env) -> Option<Result<Binding, Global>> {
        if let Some((_, b)) = env.iter().rev().find(|(n, _)| n == name) {
            return Some(Ok(*b));
        }
        self.globals.get(name).map(|(g, _)| Err(*g))
    }

    fn unknown(&mut self, id: &Ident, env: &Env, what: &str) {
        if self.broken.contains(&id.name) {
            return;
        }
        // Names only: built-in functions are suggested for calls (`unknown function`), and
        // `Tmax` is not a misspelt `max`.
        let locals = env.iter().map(|(n, _)| n.as_str());
        let globals = self.globals.keys().copied();
        let names: Vec<&str> = locals.chain(globals).collect();
        let mut d = Diagnostic::new(
            Code::UnknownName,
            id.span,
            format!("unknown name `{}`", id.name),
        )
        .label(format!("no {what} has this name"));
        if let Some(s) = suggest(&id.name, names.iter().copied()) {
            d = d.help(format!("did you mean `{s}`?"));
        }
        self.push(d);
    }

    fn wrong_kind(&mut self, span: Span, found: &str, expected: &str, help: Option<String>) {
        let mut d = Diagnostic::new(
            Code::WrongKind,
            span,
            format!("expected {expected}, found {found}"),
        )
        .label(format!("this is {found}"));
        if let Some(h) = help {
            d = d.help(h);
        }
        self.push(d);
    }

    fn binding_kind(b: Binding) -> &'static str {
        match b {
            Binding::Agent(_) => "an agent",
            Binding::Region(_) => "a region",
            Binding::Number(_) => "a number",
            Binding::Poison => "an invalid value",
        }
    }

    // ------------------------------------------------------------ params and constants

    fn param_value(&mut self, i: usize, used_at: Option<Span>) -> Option<f64> {
        match self.params[i].state {
            ParamState::Done(v) => v,
            ParamState::Busy => {
                let name = self.params[i].name;
                let mut d = Diagnostic::new(
                    Code::RecursiveParam,
                    name.span,
                    format!("param `{}` depends on itself", name.name),
                )
                .label("this param");
                if let Some(u) = used_at {
                    d = d.also(u, "used in its own definition here");
                }
                self.push(d.help("give it a value that does not refer back to it"));
                self.params[i].state = ParamState::Done(None);
                None
            }
            ParamState::Todo => {
                self.params[i].state = ParamState::Busy;
                let expr = self.params[i].value;
                let saved = std::mem::replace(&mut self.time_context, true);
                let v = self.constant(expr, &Vec::new());
                self.time_context = saved;
                if let ParamState::Busy = self.params[i].state {
                    self.params[i].state = ParamState::Done(v);
                }
                match self.params[i].state {
                    ParamState::Done(v) => v,
                    _ => None,
                }
            }
        }
    }

    /// A constant number (params folded). Reports an error for anything else.
    fn constant(&mut self, e: &'a ast::Expr, env: &Env) -> Option<f64> {
        match self.term(e, env) {
            Val::Scalar(t) => match konst(&t) {
                Some(c) => Some(c),
                None => {
                    self.wrong_kind(e.span, "a signal", "a constant number", None);
                    None
                }
            },
            Val::Vector(_) => {
                self.push(
                    Diagnostic::new(
                        Code::TypeMismatch,
                        e.span,
                        "expected a number, found a vector",
                    )
                    .label("a vector"),
                );
                None
            }
            Val::Error => None,
        }
    }

    /// A time (units allowed, bare numbers are seconds).
    fn time(&mut self, e: &'a ast::Expr, env: &Env) -> Option<f64> {
        let saved = std::mem::replace(&mut self.time_context, true);
        let v = self.constant(e, env);
        self.time_context = saved;
        v
    }

    fn vec3(&mut self, e: &'a ast::Expr, env: &Env) -> Option<Vector3<f64>> {
        match self.term(e, env) {
            Val::Vector(v) => {
                let c: Vec<f64> = v.iter().filter_map(konst).collect();
                if c.len() == 3 {
                    Some(Vector3::new(c[0], c[1], c[2]))
                } else {
                    self.wrong_kind(e.span, "a signal", "a constant vector", None);
                    None
                }
            }
            Val::Scalar(_) => {
                self.push(
                    Diagnostic::new(
                        Code::TypeMismatch,
                        e.span,
                        "expected a vector `[x, y, z]`, found a number",
                    )
                    .label("a number"),
                );
                None
            }
            Val::Error => None,
        }
    }

    /// `[lo, hi]` bounds containing 0.
    fn bounds(&mut self, e: &'a ast::Expr, what: &str) -> Option<Bounds> {
        let ExprKind::Vector(items) = &e.kind else {
            self.push(
                Diagnostic::new(
                    Code::TypeMismatch,
                    e.span,
                    format!("`{what}` takes `[lo, hi]`"),
                )
                .label("not a pair of numbers")
                .help(format!(
                    "for example `{what} = [-1, 1];` (the same bounds on each axis)"
                )),
            );
            return None;
        };
        if items.len() != 2 {
            self.push(
                Diagnostic::new(
                    Code::VectorLength,
                    e.span,
                    format!("`{what}` takes `[lo, hi]`"),
                )
                .label(format!("{} values", items.len()))
                .help("give a lower and an upper bound, applied to each axis"),
            );
            return None;
        }
        let lo = self.constant(&items[0], &Vec::new());
        let hi = self.constant(&items[1], &Vec::new());
        let (lo, hi) = (lo?, hi?);
        if !(lo <= 0.0 && 0.0 <= hi && lo < hi) {
            self.push(
                Diagnostic::new(
                    Code::BadBounds,
                    e.span,
                    format!("`{what}` bounds [{lo}, {hi}] must satisfy lo <= 0 <= hi and lo < hi"),
                )
                .label("invalid bounds")
                .help("hovering (zero velocity and acceleration) must stay feasible"),
            );
            return None;
        }
        Some(Bounds { lo, hi })
    }

    // ------------------------------------------------------------ regions

    fn shape(&mut self, r: &'a ast::RegionExpr, env: &Env) -> Option<Shape> {
        let a = self.vec3(&r.a, env);
        match r.shape {
            ast::ShapeKind::Box => {
                let b = self.vec3(&r.b, env);
                let (lo, hi) = (a?, b?);
                let mut ok = true;
                for l in Axis::ALL {
                    let i = l as usize;
                    if lo[i] > hi[i] {
                        self.push(
                            Diagnostic::new(
                                Code::EmptyBox,
                                r.span,
                                format!("empty box: on the {} axis the lower corner {} exceeds the upper corner {}", l.name(), lo[i], hi[i]),
                            )
                            .label("this box contains no point")
                            .help("box(lo, hi) takes the lower corner first"),
                        );
                        ok = false;
                    } else if lo[i] == hi[i] {
                        self.push(
                            Diagnostic::new(Code::DegenerateBox, r.span, format!("box is flat on the {} axis", l.name()))
                                .label("lower and upper corner are equal here")
                                .note("membership robustness is at most 0 in a flat box, so `in` can never be satisfied robustly"),
                        );
                    }
                }
                ok.then_some(Shape::Box { lo, hi })
            }
            ast::ShapeKind::Ball => {
                let radius = self.constant(&r.b, env);
                let (center, radius) = (a?, radius?);
                if radius <= 0.0 {
                    self.push(
                        Diagnostic::new(
                            Code::BallRadius,
                            r.b.span,
                            format!("ball radius must be positive, found {radius}"),
                        )
                        .label("radius")
                        .help("ball(centre, radius) takes the radius second"),
                    );
                    return None;
                }
                Some(Shape::Ball { center, radius })
            }
        }
    }

    /// An inline `box(..)`/`ball(..)`: added to the mission's regions (once per distinct shape).
    fn inline_region(&mut self, e: &'a ast::RegionExpr, env: &Env) -> Option<RegionId> {
        let shape = self.shape(e, env)?;
        if let Some(i) = self
            .regions
            .iter()
            .position(|x| x.name.is_none() && x.shape == shape)
        {
            return Some(i);
        }
        self.regions.push(Region {
            name: None,
            shape,
            span: e.span,
        });
        Some(self.regions.len() - 1)
    }

    fn region(&mut self, r: &'a ast::RegionRef, env: &Env) -> Option<RegionId> {
        match r {
            ast::RegionRef::Inline(e) => self.inline_region(e, env),
            ast::RegionRef::Name(id) => match self.lookup(&id.name, env) {
                Some(Ok(Binding::Region(r))) => Some(r),
                Some(Ok(Binding::Poison)) => None,
                Some(Ok(b)) => {
                    self.wrong_kind(id.span, Self::binding_kind(b), "a region", None);
                    None
                }
                Some(Err(Global::Region(r))) if self.bad_regions.contains(&r) => None,
                Some(Err(Global::Region(r))) => Some(r),
                Some(Err(g)) => {
                    self.wrong_kind(id.span, g.kind(), "a region", None);
                    None
                }
                None => {
                    self.unknown(id, env, "region");
                    None
                }
            },
            ast::RegionRef::Indexed { name, span, .. } => {
                let found = match self.lookup(&name.name, env) {
                    Some(Ok(Binding::Poison)) => return None,
                    Some(Err(Global::Fleet(_))) => "an agent",
                    Some(Err(g)) => g.kind(),
                    Some(Ok(b)) => Self::binding_kind(b),
                    None => {
                        self.unknown(name, env, "fleet");
                        return None;
                    }
                };
                let help = "`in` needs a region on its right, and regions are not indexed; to \
                            keep two agents close, compare their distance: `dist(a, b) <= 0.5`";
                self.wrong_kind(*span, found, "a region", Some(help.into()));
                None
            }
        }
    }

    // ------------------------------------------------------------ planner

    fn planner(&mut self, fields: &'a [ast::Field]) {
        let mut seen: HashMap<&str, Span> = HashMap::new();
        let mut tau_span = None;
        let mut dt_span = None;
        for f in fields {
            let name = f.name.name.as_str();
            if !SETTINGS.contains(&name) {
                let mut d = Diagnostic::new(
                    Code::UnknownSetting,
                    f.name.span,
                    format!("unknown planner setting `{name}`"),
                )
                .label("not a setting");
                d = match suggest(name, SETTINGS.iter().copied()) {
                    Some(s) => d.help(format!("did you mean `{s}`?")),
                    None => d.help(format!("the settings are {}", SETTINGS.join(", "))),
                };
                self.push(d);
                continue;
            }
            if let Some(first) = seen.insert(name, f.name.span) {
                self.duplicate_field(&f.name, first);
                continue;
            }
            let value = match &f.kind {
                FieldKind::Assign(v) => v,
                FieldKind::In { .. } => {
                    self.push(
                        Diagnostic::new(
                            Code::Syntax,
                            f.span,
                            format!("`{name}` takes `=`, not `in`"),
                        )
                        .label("write `NAME = VALUE;`"),
                    );
                    continue;
                }
            };
            let expr = match value {
                ast::Value::Expr(e) => Some(e),
                ast::Value::Region(_) => None,
            };
            match (name, value, expr) {
                ("workspace", ast::Value::Region(r), _) => {
                    if r.shape != ast::ShapeKind::Box {
                        self.wrong_kind(
                            r.span,
                            "a ball",
                            "a box",
                            Some("the workspace is `box(lo, hi)`".into()),
                        );
                    } else if let Some(Shape::Box { lo, hi }) = self.shape(r, &Vec::new()) {
                        self.planner.workspace = Some((lo, hi));
                    }
                }
                ("workspace", _, Some(e)) => self.workspace_name(e),
                (_, ast::Value::Region(r), _) => {
                    self.wrong_kind(r.span, "a region", "a number", None);
                }
                ("tau" | "dt", _, Some(e)) => {
                    if let Some(v) = self.time(e, &Vec::new()) {
                        if v <= 0.0 {
                            self.push(
                                Diagnostic::new(
                                    Code::NonPositiveStep,
                                    e.span,
                                    format!("`{name}` must be positive, found {v}"),
                                )
                                .label("not positive")
                                .help(if name == "tau" {
                                    "the default is `tau = 1s;`"
                                } else {
                                    "the default is `dt = 50ms;`"
                                }),
                            );
                            self.planner_ok = false;
                        } else if name == "tau" {
                            self.planner.tau = v;
                            tau_span = Some(e.span);
                        } else {
                            self.planner.dt = v;
                            dt_span = Some(e.span);
                        }
                    } else {
                        self.planner_ok = false;
                    }
                }
                ("vel" | "acc", _, Some(e)) => {
                    if let Some(b) = self.bounds(e, name) {
                        if name == "vel" {
                            self.planner.vel = b;
                        } else {
                            self.planner.acc = b;
                        }
                    }
                }
                ("k" | "start_separation", _, Some(e)) => {
                    if let Some(v) = self.constant(e, &Vec::new()) {
                        let ok = if name == "k" { v > 0.0 } else { v >= 0.0 };
                        if !ok {
                            let need = if name == "k" {
                                "positive"
                            } else {
                                "zero or more"
                            };
                            self.push(
                                Diagnostic::new(
                                    Code::BadValue,
                                    e.span,
                                    format!("`{name}` must be {need}, found {v}"),
                                )
                                .label("out of range"),
                            );
                        } else if name == "k" {
                            self.planner.k = Some(v);
                        } else {
                            self.planner.start_separation = v;
                        }
                    }
                }
                ("seed", _, Some(e)) => {
                    if let Some(v) = self.constant(e, &Vec::new()) {
                        if v >= 0.0 && is_int(v) && v < 2f64.powi(53) {
                            self.planner.seed = Some(v.round() as u64);
                        } else {
                            self.push(
                                Diagnostic::new(
                                    Code::BadValue,
                                    e.span,
                                    format!("`seed` must be a whole number >= 0, found {v}"),
                                )
                                .label("out of range"),
                            );
                        }
                    }
                }
                _ => {}
            }
        }
        let (tau, dt) = (self.planner.tau, self.planner.dt);
        if self.planner_ok && !is_int(tau / dt) {
            let span = tau_span.or(dt_span).unwrap_or_default();
            let mut d = Diagnostic::new(
                Code::TauNotMultiple,
                span,
                format!("`tau` ({tau} s) is not a whole multiple of `dt` ({dt} s)"),
            )
            .label("tau / dt must be a whole number")
            .help("each spline segment is sampled every dt, so tau = n * dt for a whole n");
            if let (Some(t), Some(d2)) = (tau_span, dt_span) {
                if t != span {
                    d = d.also(t, "tau");
                }
                d = d.also(d2, "dt");
            }
            self.push(d);
            self.planner_ok = false;
        }
    }

    /// `workspace = NAME;` naming a box region.
    fn workspace_name(&mut self, e: &'a ast::Expr) {
        let help =
            || Some("the workspace is `box(lo, hi)` or the name of a box region".to_string());
        let ExprKind::Name(id) = &e.kind else {
            return self.wrong_kind(e.span, "a term", "a box", help());
        };
        match self.lookup(&id.name, &Vec::new()) {
            Some(Err(Global::Region(r))) if self.bad_regions.contains(&r) => {}
            Some(Err(Global::Region(r))) => match self.regions[r].shape {
                Shape::Box { lo, hi } => self.planner.workspace = Some((lo, hi)),
                Shape::Ball { .. } => self.wrong_kind(e.span, "a ball", "a box", help()),
            },
            Some(Err(g)) => self.wrong_kind(e.span, g.kind(), "a box", help()),
            _ => self.unknown(id, &Vec::new(), "region"),
        }
    }

    fn duplicate_field(&mut self, name: &Ident, first: Span) {
        self.push(
            Diagnostic::new(
                Code::DuplicateField,
                name.span,
                format!("`{}` is given twice", name.name),
            )
            .label("given again")
            .also(first, "first given here")
            .help("keep one"),
        );
    }

    // ------------------------------------------------------------ agents and fleets

    fn vehicles(&mut self, file: &'a ast::File) {
        let fleets = file
            .items
            .iter()
            .filter(|i| matches!(i.kind, ast::ItemKind::Fleet { .. }))
            .count();
        if let Some(n) = self.opts.agents {
            if fleets == 0 {
                self.push(
                    Diagnostic::unplaced(Code::AgentsWithoutFleet, format!("`--agents {n}` needs a fleet, and this file has none"))
                        .help("the file names its agents one by one; drop `--agents`, or declare `fleet NAME[n] { ... }`"),
                );
            } else if fleets > 1 {
                self.push(
                    Diagnostic::unplaced(
                        Code::AgentsAmbiguous,
                        format!("`--agents {n}` is ambiguous: the file has {fleets} fleets"),
                    )
                    .help("set each fleet's size in the file instead"),
                );
            }
        }
        let override_size = if fleets == 1 { self.opts.agents } else { None };
        for item in &file.items {
            match &item.kind {
                ast::ItemKind::Agent { name, fields } => {
                    let id = self.agents.len();
                    if let Some(a) = self.agent_fields(name, fields, item.span, None, 1) {
                        let [start] = <[Start; 1]>::try_from(a.0).expect("one start for one agent");
                        self.agents.push(Agent {
                            name: name.name.clone(),
                            fleet: None,
                            start,
                            vel: a.1,
                            acc: a.2,
                            span: item.span,
                        });
                    } else {
                        // Keep the agent so names resolve; the mission is rejected anyway.
                        self.agents.push(Agent {
                            name: name.name.clone(),
                            fleet: None,
                            start: Start::Fixed(Vector3::zeros()),
                            vel: self.planner.vel,
                            acc: self.planner.acc,
                            span: item.span,
                        });
                    }
                    if self
                        .globals
                        .get(name.name.as_str())
                        .is_some_and(|(_, s)| *s == name.span)
                    {
                        self.set_global(&name.name, Global::Agent(id));
                    }
                }
                ast::ItemKind::Fleet { name, size, fields } => {
                    if ["G", "F", "U"].contains(&name.name.as_str()) {
                        self.push(
                            Diagnostic::new(
                                Code::ReservedFleetName,
                                name.span,
                                format!("a fleet may not be named `{}`", name.name),
                            )
                            .label("reserved for the operator letter forms")
                            .help(format!(
                                "`{}[a, b]` is read as a temporal operator; pick another name",
                                name.name
                            )),
                        );
                    }
                    let written = self.constant(size, &Vec::new());
                    let n = match (override_size, written) {
                        (Some(n), _) => Some(n),
                        (None, Some(v)) if v >= 1.0 && is_int(v) && v <= MAX_FLEET as f64 => {
                            Some(v.round() as usize)
                        }
                        (None, Some(v)) => {
                            let why = if v > MAX_FLEET as f64 && is_int(v) {
                                format!("at most {MAX_FLEET} members are supported")
                            } else {
                                "a fleet has a whole, positive number of members".to_string()
                            };
                            self.push(
                                Diagnostic::new(
                                    Code::FleetSize,
                                    size.span,
                                    format!(
                                        "fleet size must be a positive whole number, found {v}"
                                    ),
                                )
                                .label("invalid size")
                                .help(why),
                            );
                            None
                        }
                        (None, None) => None,
                    };
                    if override_size.is_some_and(|n| n > MAX_FLEET) {
                        self.push(Diagnostic::unplaced(
                            Code::FleetSize,
                            format!("`--agents` must be at most {MAX_FLEET}"),
                        ));
                    }
                    let n = n.unwrap_or(1).min(MAX_FLEET);
                    let fid = self.fleets.len();
                    let first = self.agents.len();
                    let parts = self.agent_fields(name, fields, item.span, Some(size.span), n);
                    for i in 0..n {
                        let (start, vel, acc) = match &parts {
                            Some((starts, v, a)) => (starts[i].clone(), *v, *a),
                            None => (
                                Start::Fixed(Vector3::zeros()),
                                self.planner.vel,
                                self.planner.acc,
                            ),
                        };
                        self.agents.push(Agent {
                            name: format!("{}[{}]", name.name, i + 1),
                            fleet: Some(fid),
                            start,
                            vel,
                            acc,
                            span: item.span,
                        });
                    }
                    self.fleets.push(Fleet {
                        name: name.name.clone(),
                        size: n,
                        first,
                        span: item.span,
                    });
                    if self
                        .globals
                        .get(name.name.as_str())
                        .is_some_and(|(_, s)| *s == name.span)
                    {
                        self.set_global(&name.name, Global::Fleet(fid));
                    }
                }
                _ => {}
            }
        }
    }

    /// The fields of an agent (n = 1) or of a fleet of n: one start per member, vel, acc.
    #[allow(clippy::type_complexity)]
    fn agent_fields(
        &mut self,
        name: &Ident,
        fields: &'a [ast::Field],
        item: Span,
        fleet_size: Option<Span>,
        n: usize,
    ) -> Option<(Vec<Start>, Bounds, Bounds)> {
        let mut seen: HashMap<&str, Span> = HashMap::new();
        let (mut vel, mut acc) = (self.planner.vel, self.planner.acc);
        let mut starts: Option<Vec<Start>> = None;
        let mut ok = true;
        for f in fields {
            let fname = f.name.name.as_str();
            if !AGENT_FIELDS.contains(&fname) {
                let mut d = Diagnostic::new(
                    Code::UnknownField,
                    f.name.span,
                    format!("unknown field `{fname}`"),
                )
                .label("agents have `start`, `vel` and `acc`");
                if let Some(s) = suggest(fname, AGENT_FIELDS.iter().copied()) {
                    d = d.help(format!("did you mean `{s}`?"));
                }
                self.push(d);
                ok = false;
                continue;
            }
            if let Some(first) = seen.insert(fname, f.name.span) {
                self.duplicate_field(&f.name, first);
                ok = false;
                continue;
            }
            match (fname, &f.kind) {
                ("start", FieldKind::In { region, except }) => {
                    let r = self.region(region, &Vec::new());
                    let ex: Vec<Option<RegionId>> =
                        except.iter().map(|e| self.region(e, &Vec::new())).collect();
                    match (r, ex.iter().all(Option::is_some)) {
                        (Some(r), true) => {
                            let except: Vec<RegionId> = ex.into_iter().flatten().collect();
                            self.start_region_in_workspace(r, &except, region.span());
                            starts = Some(vec![Start::Random { region: r, except }; n]);
                        }
                        _ => ok = false,
                    }
                }
                ("start", FieldKind::Assign(ast::Value::Expr(e))) => {
                    if let ExprKind::Name(id) = &e.kind
                        && matches!(
                            self.globals.get(id.name.as_str()),
                            Some((Global::Region(_), _))
                        )
                    {
                        let name = &id.name;
                        self.wrong_kind(
                            e.span,
                            "a region",
                            "a point",
                            Some(format!(
                                "to draw the start from region `{name}`, write `start in {name};`"
                            )),
                        );
                        ok = false;
                        continue;
                    }
                    match self.starts(e, n, fleet_size) {
                        Some(s) => starts = Some(s),
                        None => ok = false,
                    }
                }
                ("vel" | "acc", FieldKind::Assign(ast::Value::Expr(e))) => {
                    match self.bounds(e, fname) {
                        Some(b) if fname == "vel" => vel = b,
                        Some(b) => acc = b,
                        None => ok = false,
                    }
                }
                (_, kind) => {
                    let span = match kind {
                        FieldKind::Assign(ast::Value::Region(r)) => r.span,
                        _ => f.span,
                    };
                    let help = if fname == "start" {
                        "write `start = [x, y, z];` or `start in REGION;`"
                    } else {
                        "write `vel = [lo, hi];`"
                    };
                    self.wrong_kind(span, "a region", "a value", Some(help.into()));
                    ok = false;
                }
            }
        }
        if starts.is_none() && !seen.contains_key("start") {
            let what = if fleet_size.is_some() {
                "fleet"
            } else {
                "agent"
            };
            self.push(
                Diagnostic::new(
                    Code::MissingStart,
                    name.span,
                    format!("{what} `{}` has no start", name.name),
                )
                .label("no `start` field")
                .also(item, "in this block")
                .help("add `start = [x, y, z];` or `start in REGION;`"),
            );
            ok = false;
        }
        if ok { Some((starts?, vel, acc)) } else { None }
    }

    fn starts(
        &mut self,
        e: &'a ast::Expr,
        n: usize,
        fleet_size: Option<Span>,
    ) -> Option<Vec<Start>> {
        // A list of vectors: one start per fleet member.
        if let (ExprKind::Vector(items), Some(size_span)) = (&e.kind, fleet_size) {
            if items
                .first()
                .is_some_and(|i| matches!(i.kind, ExprKind::Vector(_)))
            {
                let pts: Vec<Option<Vector3<f64>>> =
                    items.iter().map(|i| self.vec3(i, &Vec::new())).collect();
                if items.len() != n {
                    self.push(
                        Diagnostic::new(Code::StartCount, e.span, format!("{} starts for a fleet of {n}", items.len()))
                            .label("one start per member is needed")
                            .also(size_span, "fleet size")
                            .help("give one `[x, y, z]` per member, or `start in REGION;` for random starts"),
                    );
                    return None;
                }
                let pts: Option<Vec<_>> = pts.into_iter().collect();
                let pts = pts?;
                for p in &pts {
                    self.start_in_workspace(p, e.span);
                }
                return Some(pts.into_iter().map(Start::Fixed).collect());
            }
        }
        let p = self.vec3(e, &Vec::new())?;
        if n > 1 {
            self.push(
                Diagnostic::new(
                    Code::SharedStart,
                    e.span,
                    format!("all {n} members of the fleet start at the same point"),
                )
                .label("one start for every member")
                .help("give a list `start = [[x, y, z], ...];` or `start in REGION;`"),
            );
        }
        self.start_in_workspace(&p, e.span);
        Some(vec![Start::Fixed(p); n])
    }

    fn start_in_workspace(&mut self, p: &Vector3<f64>, span: Span) {
        if let Some((lo, hi)) = self.planner.workspace {
            if (0..3).any(|l| p[l] < lo[l] || p[l] > hi[l]) {
                self.push(
                    Diagnostic::new(Code::StartOutsideWorkspace, span, "start is outside the planner's workspace")
                        .label(format!("[{}, {}, {}]", p[0], p[1], p[2]))
                        .help(format!(
                            "the workspace is box([{}, {}, {}], [{}, {}, {}]); every sampled position must stay inside it",
                            lo[0], lo[1], lo[2], hi[0], hi[1], hi[2]
                        )),
                );
            }
        }
    }

    fn start_region_in_workspace(&mut self, r: RegionId, except: &[RegionId], span: Span) {
        let (lo, hi) = self.regions[r].shape.bounding_box();
        let Some((wlo, whi)) = self.planner.workspace else {
            if let Some(&e) = except
                .iter()
                .find(|&&e| self.regions[e].shape.covers(&lo, &hi))
            {
                self.push(
                    Diagnostic::new(
                        Code::StartOutsideWorkspace,
                        span,
                        "no start can be drawn from this region",
                    )
                    .label("every point of it is excluded")
                    .help(format!(
                        "`except {}` covers the whole region",
                        super::print::region_name_of(&self.regions, e)
                    )),
                );
            }
            return;
        };
        if (0..3).any(|l| hi[l] < wlo[l] || lo[l] > whi[l]) {
            self.push(
                Diagnostic::new(
                    Code::StartOutsideWorkspace,
                    span,
                    "start region does not meet the planner's workspace",
                )
                .label("no point of this region is in the workspace"),
            );
            return;
        }
        // The part of the region in the workspace (a box around it), all excluded?
        let (blo, bhi) = (lo.sup(&wlo), hi.inf(&whi));
        if let Some(&e) = except
            .iter()
            .find(|&&e| self.regions[e].shape.covers(&blo, &bhi))
        {
            self.push(
                Diagnostic::new(
                    Code::StartOutsideWorkspace,
                    span,
                    "no start can be drawn from this region inside the planner's workspace",
                )
                .label("every point of it in the workspace is excluded")
                .help(format!(
                    "`except {}` covers all of the region that lies in the workspace",
                    super::print::region_name_of(&self.regions, e)
                )),
            );
        }
    }

    /// Warns about a region the mission asks an agent to be in (only under an even number
    /// of negations) that lies wholly outside the workspace.
    fn unreachable_regions(&mut self, m: &Mission) {
        let Some((wlo, whi)) = m.planner.workspace else {
            return;
        };
        let roles = super::roles::region_roles(m);
        for (r, role) in roles.iter().enumerate() {
            if *role != super::roles::Role::Reach {
                continue;
            }
            let (lo, hi) = m.regions[r].shape.bounding_box();
            if (0..3).any(|l| hi[l] < wlo[l] || lo[l] > whi[l]) {
                self.push(
                    Diagnostic::new(
                        Code::UnreachableRegion,
                        m.regions[r].span,
                        format!(
                            "region `{}` lies outside the planner's workspace",
                            super::print::region_name_of(&m.regions, r)
                        ),
                    )
                    .label("no point of this region is in the workspace")
                    .help("the mission asks an agent to be in it, and every plan stays in the workspace: move the region or widen the workspace"),
                );
            }
        }
    }

    // ------------------------------------------------------------ macros

    fn macros(&mut self) {
        // Recursion: depth-first search over references between lets.
        let n = self.lets.len();
        let mut state = vec![0u8; n]; // 0 new, 1 on stack, 2 done
        for i in 0..n {
            if state[i] == 0 {
                self.let_cycles(i, &mut state, &mut Vec::new());
            }
        }
        // Infer parameter kinds callees first, so that a parameter passed on to another macro
        // takes the kind that macro gives it.
        let mut seen = vec![false; n];
        let mut order = Vec::with_capacity(n);
        for i in 0..n {
            self.callees_first(i, &mut seen, &mut order);
        }
        for i in order {
            self.infer_kinds(i);
        }
        // Check every body once on its own, with parameters unknown: reports problems in macros
        // that are never called, and those that do not depend on the arguments.
        for i in 0..n {
            if self.lets[i].unusable {
                continue;
            }
            let mut env: Env = Vec::new();
            for p in &self.lets[i].params {
                env.push((p.name.clone(), Binding::Poison));
            }
            let body = self.lets[i].body;
            let saved = self.nodes;
            self.standalone = true;
            let _ = self.formula(body, &mut env);
            self.standalone = false;
            self.nodes = saved;
            for (j, p) in self.lets[i].params.clone().iter().enumerate() {
                if self.lets[i].params[..j].iter().any(|q| q.name == p.name) {
                    let first = self.lets[i]
                        .params
                        .iter()
                        .find(|q| q.name == p.name)
                        .unwrap()
                        .span;
                    self.push(
                        Diagnostic::new(
                            Code::DuplicateDefinition,
                            p.span,
                            format!("parameter `{}` is listed twice", p.name),
                        )
                        .label("again")
                        .also(first, "first here"),
                    );
                } else if self.globals.contains_key(p.name.as_str()) {
                    self.shadow_warning(p);
                }
            }
        }
    }

    fn shadow_warning(&mut self, id: &Ident) {
        let (g, global) = self.globals[id.name.as_str()];
        self.push(
            Diagnostic::new(
                Code::ShadowedName,
                id.span,
                format!("`{}` hides {} of the same name", id.name, g.kind()),
            )
            .label("inside, the name means this")
            .also(global, "hidden")
            .help("rename it to keep both visible"),
        );
    }

    fn callees_first(&self, i: usize, seen: &mut Vec<bool>, order: &mut Vec<usize>) {
        if std::mem::replace(&mut seen[i], true) {
            return;
        }
        let params: Vec<&str> = self.lets[i]
            .params
            .iter()
            .map(|p| p.name.as_str())
            .collect();
        let mut refs = Vec::new();
        collect_refs(self.lets[i].body, &params, &mut refs);
        for (name, _) in refs {
            if let Some((Global::Let(j), _)) = self.globals.get(name.as_str()) {
                self.callees_first(*j, seen, order);
            }
        }
        order.push(i);
    }

    fn let_cycles(&mut self, i: usize, state: &mut Vec<u8>, stack: &mut Vec<(usize, Span)>) {
        state[i] = 1;
        let mut refs = Vec::new();
        let params: Vec<&str> = self.lets[i]
            .params
            .iter()
            .map(|p| p.name.as_str())
            .collect();
        collect_refs(self.lets[i].body, &params, &mut refs);
        for (name, span) in refs {
            let Some((Global::Let(j), _)) = self.globals.get(name.as_str()).copied() else {
                continue;
            };
            match state[j] {
                1 => {
                    // A cycle from j through the stack back to j.
                    let from = stack
                        .iter()
                        .position(|&(k, _)| k == j)
                        .map_or(stack.len(), |p| p);
                    let mut members: Vec<usize> = stack[from..].iter().map(|&(k, _)| k).collect();
                    members.push(i);
                    let path: Vec<String> = members
                        .iter()
                        .chain([&j])
                        .map(|&k| format!("`{}`", self.lets[k].name.name))
                        .collect();
                    let def = self.lets[j].name.span;
                    self.push(
                        Diagnostic::new(
                            Code::RecursiveMacro,
                            span,
                            format!("`{}` refers to itself", self.lets[j].name.name),
                        )
                        .label("recursive use")
                        .also(def, "defined here")
                        .help("formulas are expanded when checked, so they cannot be recursive")
                        .note(format!("cycle: {}", path.join(" -> "))),
                    );
                    for k in members {
                        self.lets[k].unusable = true;
                    }
                    self.lets[j].unusable = true;
                }
                0 => {
                    stack.push((i, span));
                    self.let_cycles(j, state, stack);
                    stack.pop();
                }
                _ => {}
            }
        }
        state[i] = 2;
    }

    /// Infers the kind of each parameter of let `i` from how its body uses it.
    fn infer_kinds(&mut self, i: usize) {
        let params: Vec<String> = self.lets[i].params.iter().map(|p| p.name.clone()).collect();
        if params.is_empty() {
            return;
        }
        let mut uses: Vec<(usize, Use, Span)> = Vec::new();
        let mut shadowed = Vec::new();
        let mut walker = UseWalker {
            params: &params,
            shadowed: &mut shadowed,
            uses: &mut uses,
            lets: &self.lets,
            globals: &self.globals,
        };
        walker.formula(self.lets[i].body);
        for (p, u, span) in uses {
            let kind = match u {
                Use::Kind(k) => k,
                Use::Formula | Use::Set => {
                    let what = if u == Use::Formula {
                        "a formula"
                    } else {
                        "a set"
                    };
                    self.push(
                        Diagnostic::new(
                            Code::MacroParamKind,
                            span,
                            format!("parameter `{}` is used as {what}", params[p]),
                        )
                        .label(format!("{what} is needed here"))
                        .help("macro arguments are agents, regions or numbers"),
                    );
                    self.lets[i].unusable = true;
                    continue;
                }
            };
            match self.lets[i].kinds[p] {
                None => self.lets[i].kinds[p] = Some((kind, span)),
                Some((k, first)) if k != kind => {
                    self.push(
                        Diagnostic::new(
                            Code::MacroParamKind,
                            span,
                            format!("parameter `{}` is used as {} and as {}", params[p], k.article(), kind.article()),
                        )
                        .label(format!("used as {} here", kind.article()))
                        .also(first, format!("used as {} here", k.article()))
                        .help("a parameter stands for one kind of thing: an agent, a region or a number"),
                    );
                    self.lets[i].unusable = true;
                }
                _ => {}
            }
        }
    }

    /// Binds the arguments of a call to let `li`; `None` when they do not fit.
    fn bind_args(&mut self, li: usize, call: Span, args: &'a [ast::Arg], env: &Env) -> Option<Env> {
        let (name, params) = (self.lets[li].name, self.lets[li].params.clone());
        if args.len() != params.len() {
            let takes = match params.len() {
                0 => "no arguments".to_string(),
                1 => "1 argument".to_string(),
                n => format!("{n} arguments"),
            };
            let sig: Vec<&str> = params.iter().map(|p| p.name.as_str()).collect();
            self.push(
                Diagnostic::new(
                    Code::MacroArity,
                    call,
                    format!(
                        "`{}` takes {takes} but {} given",
                        name.name,
                        given(args.len())
                    ),
                )
                .label(plural(args.len(), "argument"))
                .also(
                    name.span,
                    format!("defined as `{}({})`", name.name, sig.join(", ")),
                )
                .help(if params.is_empty() {
                    format!("write `{}` without arguments", name.name)
                } else {
                    format!("call it as `{}({})`", name.name, sig.join(", "))
                }),
            );
            return None;
        }
        let mut out: Env = Vec::new();
        for (j, (p, a)) in params.iter().zip(args).enumerate() {
            let kind = self.lets[li].kinds[j];
            let b = match (kind, a) {
                (None, _) => Some(Binding::Poison), // unused parameter
                (Some((ParamKind::Region, _)), ast::Arg::Region(r)) => {
                    self.inline_region(r, env).map(Binding::Region)
                }
                (
                    Some((ParamKind::Region, _)),
                    ast::Arg::Expr(ast::Expr {
                        kind: ExprKind::Name(id),
                        ..
                    }),
                ) => self.region_arg(id, env, p, kind.unwrap().1),
                (Some((ParamKind::Agent, first)), ast::Arg::Expr(e)) => {
                    self.agent_ref(e, env, Some((p, first))).map(Binding::Agent)
                }
                (Some((ParamKind::Number, _)), ast::Arg::Expr(e)) => {
                    self.time(e, env).map(Binding::Number)
                }
                (Some((k, first)), a) => {
                    let found = if matches!(a, ast::Arg::Region(_)) {
                        "a region"
                    } else {
                        "a term"
                    };
                    self.arg_kind_error(a.span(), found, k, p, first);
                    None
                }
            };
            match b {
                Some(b) => out.push((p.name.clone(), b)),
                None => out.push((p.name.clone(), Binding::Poison)),
            }
        }
        Some(out)
    }

    fn arg_kind_error(&mut self, at: Span, found: &str, k: ParamKind, p: &Ident, first: Span) {
        self.push(
            Diagnostic::new(
                Code::WrongKind,
                at,
                format!("expected {}, found {found}", k.article()),
            )
            .label(format!("`{}` must be {}", p.name, k.article()))
            .also(
                first,
                format!("`{}` is used as {} here", p.name, k.article()),
            ),
        );
    }

    fn region_arg(&mut self, id: &Ident, env: &Env, p: &Ident, first: Span) -> Option<Binding> {
        match self.lookup(&id.name, env) {
            Some(Ok(Binding::Region(r))) | Some(Err(Global::Region(r))) => Some(Binding::Region(r)),
            Some(Ok(Binding::Poison)) => None,
            Some(Ok(b)) => {
                self.arg_kind_error(id.span, Self::binding_kind(b), ParamKind::Region, p, first);
                None
            }
            Some(Err(g)) => {
                self.arg_kind_error(id.span, g.kind(), ParamKind::Region, p, first);
                None
            }
            None => {
                self.unknown(id, env, "region");
                None
            }
        }
    }

    // ------------------------------------------------------------ agents in formulas

    /// Resolves an agent reference: a name, a bound variable or `fleet[i]`.
    fn agent_ref(
        &mut self,
        e: &'a ast::Expr,
        env: &Env,
        param: Option<(&Ident, Span)>,
    ) -> Option<AgentId> {
        let kind_error =
            |this: &mut Self, span: Span, found: &str, help: Option<String>| match param {
                Some((p, first)) => this.arg_kind_error(span, found, ParamKind::Agent, p, first),
                None => this.wrong_kind(span, found, "an agent", help),
            };
        match &e.kind {
            ExprKind::Name(id) => match self.lookup(&id.name, env) {
                Some(Ok(Binding::Agent(a))) => Some(a),
                Some(Ok(Binding::Poison)) => None,
                Some(Ok(b)) => {
                    kind_error(self, id.span, Self::binding_kind(b), None);
                    None
                }
                Some(Err(Global::Agent(a))) if a != usize::MAX => Some(a),
                Some(Err(Global::Agent(_))) => None,
                Some(Err(Global::Fleet(_))) => {
                    let help = format!(
                        "name one member, `{0}[1]`, or quantify: `forall d in {0}: ...`",
                        id.name
                    );
                    kind_error(self, id.span, "a fleet", Some(help));
                    None
                }
                Some(Err(g)) => {
                    kind_error(self, id.span, g.kind(), None);
                    None
                }
                None => {
                    self.unknown(id, env, "agent");
                    None
                }
            },
            ExprKind::Index { name, index } => {
                let fid = match self.lookup(&name.name, env) {
                    Some(Err(Global::Fleet(f))) if f != usize::MAX => f,
                    Some(Err(Global::Fleet(_))) => return None,
                    Some(Ok(Binding::Poison)) => return None,
                    Some(Ok(b)) => {
                        self.wrong_kind(name.span, Self::binding_kind(b), "a fleet", None);
                        return None;
                    }
                    Some(Err(g)) => {
                        self.wrong_kind(
                            name.span,
                            g.kind(),
                            "a fleet",
                            Some("only fleet members are written `NAME[i]`".into()),
                        );
                        return None;
                    }
                    None => {
                        self.unknown(name, env, "fleet");
                        return None;
                    }
                };
                let i = self.constant(index, env)?;
                let fleet = &self.fleets[fid];
                if !is_int(i) || i < 1.0 || i > fleet.size as f64 {
                    let (fname, size) = (fleet.name.clone(), fleet.size);
                    self.push(
                        Diagnostic::new(
                            Code::IndexOutOfRange,
                            index.span,
                            format!("`{fname}` has no member {i}"),
                        )
                        .label(format!("members are {fname}[1] .. {fname}[{size}]"))
                        .note(
                            "with `--agents`, the fleet size is the one given on the command line",
                        ),
                    );
                    return None;
                }
                Some(fleet.first + i.round() as usize - 1)
            }
            _ => {
                kind_error(self, e.span, "a term", None);
                None
            }
        }
    }

    fn set(&mut self, s: &'a ast::SetExpr, env: &Env) -> Option<Vec<AgentId>> {
        match s {
            ast::SetExpr::All(_) => Some((0..self.agents.len()).collect()),
            ast::SetExpr::Fleet(id) => match self.lookup(&id.name, env) {
                Some(Err(Global::Fleet(f))) if f != usize::MAX => {
                    let fl = &self.fleets[f];
                    Some((fl.first..fl.first + fl.size).collect())
                }
                Some(Err(Global::Fleet(_))) | Some(Ok(Binding::Poison)) => None,
                Some(Ok(b)) => {
                    self.wrong_kind(id.span, Self::binding_kind(b), "a fleet", None);
                    None
                }
                Some(Err(g)) => {
                    let help = Some(format!(
                        "for a set of named agents write `{{{}, ...}}`",
                        id.name
                    ));
                    self.wrong_kind(id.span, g.kind(), "a fleet", help);
                    None
                }
                None => {
                    self.unknown(id, env, "fleet");
                    None
                }
            },
            ast::SetExpr::Literal(items, _) => {
                let ids: Vec<Option<AgentId>> =
                    items.iter().map(|e| self.agent_ref(e, env, None)).collect();
                ids.into_iter().collect()
            }
        }
    }

    // ------------------------------------------------------------ formulas

    fn grow(&mut self, by: usize, span: Span) -> bool {
        self.nodes += by;
        if self.nodes > MAX_FORMULA_NODES && !self.too_large {
            self.too_large = true;
            self.push(
                Diagnostic::new(
                    Code::FormulaTooLarge,
                    span,
                    format!("the expanded formula has more than {MAX_FORMULA_NODES} nodes"),
                )
                .label("expanding this makes it too large")
                .help("use fewer agents, or fewer nested quantifiers"),
            );
        }
        !self.too_large
    }

    fn interval(
        &mut self,
        iv: &'a Option<ast::Interval>,
        op: Span,
        env: &Env,
    ) -> Option<(f64, f64)> {
        let Some(iv) = iv else {
            self.push(
                Diagnostic::new(
                    Code::UnboundedInterval,
                    op,
                    "temporal operator without an interval",
                )
                .label("needs `[a, b]`")
                .help("STL operators here are bounded: write e.g. `always[0, 8]`"),
            );
            return None;
        };
        for bound in [&iv.lo, &iv.hi] {
            if let ExprKind::Name(id) = &bound.kind {
                if INFINITY_NAMES.contains(&id.name.as_str())
                    && self.lookup(&id.name, env).is_none()
                {
                    self.push(
                        Diagnostic::new(
                            Code::UnboundedInterval,
                            bound.span,
                            "interval bounds must be finite",
                        )
                        .label("unbounded")
                        .help("give a finite bound; the mission horizon must be finite to plan"),
                    );
                    return None;
                }
            }
        }
        let lo = self.time(&iv.lo, env);
        let hi = self.time(&iv.hi, env);
        let (lo, hi) = (lo?, hi?);
        if lo < 0.0 || hi < 0.0 {
            let at = if lo < 0.0 { iv.lo.span } else { iv.hi.span };
            self.push(
                Diagnostic::new(
                    Code::NegativeInterval,
                    at,
                    "interval bounds must not be negative",
                )
                .label(format!("{} s", if lo < 0.0 { lo } else { hi }))
                .help("time runs forward: intervals are `[a, b]` with 0 <= a <= b"),
            );
            return None;
        }
        if lo > hi {
            self.push(
                Diagnostic::new(
                    Code::ReversedInterval,
                    iv.span,
                    format!("interval [{lo}, {hi}] is reversed"),
                )
                .label("lower bound exceeds upper bound")
                .help(format!("did you mean `[{hi}, {lo}]`?")),
            );
            return None;
        }
        if self.planner_ok {
            let dt = self.planner.dt;
            let off: Vec<(f64, Span)> = [(lo, iv.lo.span), (hi, iv.hi.span)]
                .into_iter()
                .filter(|(v, _)| !is_int(v / dt))
                .collect();
            if let Some(&(v, span)) = off.first() {
                let below = (v / dt).floor() * dt;
                self.push(
                    Diagnostic::new(
                        Code::IntervalOffGrid,
                        span,
                        format!("interval bound {v} s is not a multiple of dt = {dt} s"),
                    )
                    .label("between two samples")
                    .help(format!(
                        "the interval covers only the samples inside it; write {} or {} to say so",
                        super::print::num(below),
                        super::print::num(below + dt)
                    )),
                );
            }
        }
        Some((lo, hi))
    }

    /// Goes one level deeper; false (reported once) past [`MAX_DEPTH`], which macro
    /// expansion can reach although every body is shallow.
    fn enter(&mut self, span: Span) -> bool {
        self.depth += 1;
        if self.depth <= MAX_DEPTH {
            return true;
        }
        self.depth -= 1;
        if !self.too_deep {
            self.too_deep = true;
            self.push(
                Diagnostic::new(
                    Code::NestingTooDeep,
                    span,
                    format!("operators nested more than {MAX_DEPTH} deep once macros are expanded"),
                )
                .label("nesting passes the limit here")
                .help("macros that call each other in a long chain nest their bodies; use fewer levels"),
            );
        }
        false
    }

    fn formula(&mut self, f: &'a ast::Formula, env: &mut Env) -> Formula {
        if !self.enter(f.span) {
            return fml(FormulaKind::True, f.span);
        }
        let out = self.formula_inner(f, env);
        self.depth -= 1;
        out
    }

    fn formula_inner(&mut self, f: &'a ast::Formula, env: &mut Env) -> Formula {
        let span = f.span;
        let bad = fml(FormulaKind::True, span);
        if !self.grow(1, span) {
            return bad;
        }
        let kind = match &f.kind {
            AF::True => FormulaKind::True,
            AF::False => FormulaKind::False,
            AF::Ref(id) => return self.use_let(id, &[], span, env, false),
            AF::Call { name, args } => return self.use_let(name, args, span, env, true),
            AF::Pred {
                lhs,
                op,
                op_span,
                rhs,
            } => {
                let l = self.term(lhs, env);
                let r = self.term(rhs, env);
                let op = match op {
                    ast::CmpOp::Ge | ast::CmpOp::Gt => Cmp::Ge,
                    ast::CmpOp::Le | ast::CmpOp::Lt => Cmp::Le,
                    ast::CmpOp::Eq | ast::CmpOp::Ne => {
                        let sym = if *op == ast::CmpOp::Eq { "==" } else { "!=" };
                        self.push(
                            Diagnostic::new(
                                Code::EqualityPredicate,
                                *op_span,
                                format!("`{sym}` is not a predicate"),
                            )
                            .label("exact (in)equality of real signals has no useful robustness")
                            .help(if sym == "==" {
                                "use a tolerance band, e.g. `abs(a - b) <= 0.05`"
                            } else {
                                "use a margin, e.g. `abs(a - b) >= 0.05`"
                            }),
                        );
                        return bad;
                    }
                };
                match (l, r) {
                    (Val::Scalar(lhs), Val::Scalar(rhs)) => FormulaKind::Pred { lhs, op, rhs },
                    (Val::Error, _) | (_, Val::Error) => return bad,
                    (l, r) => {
                        let at = if matches!(l, Val::Vector(_)) {
                            lhs.span
                        } else {
                            rhs.span
                        };
                        let _ = r;
                        self.push(
                            Diagnostic::new(Code::TypeMismatch, at, "cannot compare a vector")
                                .label("a vector")
                                .help("compare a number: `norm(...)`, `norm_inf(...)` or a component such as `.x`"),
                        );
                        return bad;
                    }
                }
            }
            AF::In { agent, region } => {
                let a = self.agent_ref(agent, env, None);
                let r = self.region(region, env);
                match (a, r) {
                    (Some(agent), Some(region)) => FormulaKind::In { agent, region },
                    _ => return bad,
                }
            }
            AF::Not(a) => FormulaKind::Not(Box::new(self.formula(a, env))),
            AF::And(xs) => {
                let parts = xs.iter().map(|x| self.formula(x, env)).collect();
                FormulaKind::And(flatten(parts, true))
            }
            AF::Or(xs) => {
                let parts = xs.iter().map(|x| self.formula(x, env)).collect();
                FormulaKind::Or(flatten(parts, false))
            }
            AF::Implies(a, b) => FormulaKind::Implies(
                Box::new(self.formula(a, env)),
                Box::new(self.formula(b, env)),
            ),
            AF::Iff(a, b) => FormulaKind::Iff(
                Box::new(self.formula(a, env)),
                Box::new(self.formula(b, env)),
            ),
            AF::Always {
                interval,
                op_span,
                body,
            }
            | AF::Eventually {
                interval,
                op_span,
                body,
            } => {
                let iv = self.interval(interval, *op_span, env);
                let body = Box::new(self.formula(body, env));
                let Some((lo, hi)) = iv else { return bad };
                if matches!(f.kind, AF::Always { .. }) {
                    FormulaKind::Always { lo, hi, body }
                } else {
                    FormulaKind::Eventually { lo, hi, body }
                }
            }
            AF::Until {
                interval,
                op_span,
                lhs,
                rhs,
            } => {
                let iv = self.interval(interval, *op_span, env);
                let lhs = Box::new(self.formula(lhs, env));
                let rhs = Box::new(self.formula(rhs, env));
                let Some((lo, hi)) = iv else { return bad };
                FormulaKind::Until { lo, hi, lhs, rhs }
            }
            AF::Quant {
                quant,
                binder,
                set,
                body,
            } => {
                let Some(members) = self.set(set, env) else {
                    // Check the body once with the variable unknown, for the other problems.
                    let names: Vec<&Ident> = match binder {
                        ast::Binder::One(x) => vec![x],
                        ast::Binder::Pair(x, y) => vec![x, y],
                    };
                    for n in &names {
                        env.push((n.name.clone(), Binding::Poison));
                    }
                    let _ = self.formula(body, env);
                    env.truncate(env.len() - names.len());
                    return bad;
                };
                let vars: Vec<&Ident> = match binder {
                    ast::Binder::One(x) => vec![x],
                    ast::Binder::Pair(x, y) => {
                        if x.name == y.name {
                            self.push(
                                Diagnostic::new(
                                    Code::DuplicateDefinition,
                                    y.span,
                                    format!("`{}` is bound twice", y.name),
                                )
                                .label("same name as the first of the pair")
                                .also(x.span, "first")
                                .help("name the two members differently: `pair (a, b)`"),
                            );
                            return bad;
                        }
                        vec![x, y]
                    }
                };
                for v in &vars {
                    if self.globals.contains_key(v.name.as_str()) {
                        self.shadow_warning(v);
                    }
                }
                let n = members.len();
                let count = if vars.len() == 1 {
                    n
                } else {
                    n * n.saturating_sub(1) / 2
                };
                // The members (or pairs, in the order (1,2), (1,3), .., (2,3), ...), made as
                // they are needed.
                let tuples = (0..n).flat_map(|i| {
                    let single = vars.len() == 1;
                    let from = if single { i } else { i + 1 };
                    let to = if single { i + 1 } else { n };
                    (from..to).map(move |j| (i, j))
                });
                let mut parts = Vec::new();
                for (idx, (i, j)) in tuples.enumerate() {
                    let before = self.nodes;
                    env.push((vars[0].name.clone(), Binding::Agent(members[i])));
                    if vars.len() == 2 {
                        env.push((vars[1].name.clone(), Binding::Agent(members[j])));
                    }
                    parts.push(self.formula(body, env));
                    env.truncate(env.len() - vars.len());
                    if self.too_large {
                        return bad;
                    }
                    if idx == 0 {
                        // Count the expansion before building it: every instance is as large
                        // as the first (the body is the same, only the agents differ).
                        let per = (self.nodes - before).max(1);
                        let rest = per.saturating_mul(count - 1);
                        if self.nodes.saturating_add(rest) > MAX_FORMULA_NODES {
                            self.grow(rest, body.span);
                            return bad;
                        }
                        parts.reserve_exact(count - 1);
                    }
                }
                let and = *quant == ast::Quant::Forall;
                match parts.len() {
                    0 => {
                        if and {
                            FormulaKind::True
                        } else {
                            FormulaKind::False
                        }
                    }
                    1 => return parts.pop().unwrap(),
                    _ => {
                        let parts = flatten(parts, and);
                        if and {
                            FormulaKind::And(parts)
                        } else {
                            FormulaKind::Or(parts)
                        }
                    }
                }
            }
        };
        fml(kind, span)
    }

    /// A named formula or macro call, expanded.
    fn use_let(
        &mut self,
        id: &'a Ident,
        args: &'a [ast::Arg],
        span: Span,
        env: &mut Env,
        call: bool,
    ) -> Formula {
        let bad = fml(FormulaKind::True, span);
        let li = match self.lookup(&id.name, env) {
            Some(Err(Global::Let(li))) => li,
            Some(Ok(Binding::Poison)) => return bad,
            Some(Ok(b)) => {
                self.wrong_kind(id.span, Self::binding_kind(b), "a formula", None);
                return bad;
            }
            Some(Err(g)) => {
                let help = match g {
                    Global::Agent(_) | Global::Fleet(_) => {
                        Some(format!("to say where it is, write `{} in REGION`", id.name))
                    }
                    Global::Region(_) => Some(format!(
                        "to say an agent is there, write `AGENT in {}`",
                        id.name
                    )),
                    _ => None,
                };
                self.wrong_kind(id.span, g.kind(), "a formula", help);
                return bad;
            }
            None if call && BUILTINS.iter().any(|(b, _)| *b == id.name) => {
                self.wrong_kind(
                    span,
                    "a number",
                    "a formula",
                    Some(format!(
                        "compare it to make a predicate, e.g. `{}(...) >= 0.2`",
                        id.name
                    )),
                );
                return bad;
            }
            None => {
                self.unknown(id, env, "formula");
                return bad;
            }
        };
        if self.lets[li].unusable || self.calls.iter().any(|&(l, _)| l == li) {
            return bad;
        }
        let Some(mut inner) = self.bind_args(li, span, args, env) else {
            return bad;
        };
        if self.standalone && inner.iter().all(|(_, b)| matches!(b, Binding::Poison)) {
            // The callee's body gets the same check on its own: expanding it here again would
            // make a chain of n macros cost n² (the arguments were checked by `bind_args`).
            return bad;
        }
        let body = self.lets[li].body;
        self.calls.push((li, span));
        let mut out = self.formula(body, &mut inner);
        self.calls.pop();
        // Keep the body's span: a problem found later points into the macro.
        if !call {
            out.span = body.span;
        }
        out
    }

    // ------------------------------------------------------------ terms

    fn term(&mut self, e: &'a ast::Expr, env: &Env) -> Val {
        if !self.enter(e.span) {
            return Val::Error;
        }
        let out = self.term_inner(e, env);
        self.depth -= 1;
        out
    }

    fn term_inner(&mut self, e: &'a ast::Expr, env: &Env) -> Val {
        let span = e.span;
        let scalar = |k: TermKind| Val::Scalar(term(k, span));
        match &e.kind {
            ExprKind::Number { value, unit } => {
                let v = match unit {
                    None => *value,
                    Some(u) if self.time_context => {
                        if *u == ast::Unit::Ms {
                            value / 1000.0
                        } else {
                            *value
                        }
                    }
                    Some(_) => {
                        self.push(
                            Diagnostic::new(Code::UnitNotAllowed, span, "a duration is not allowed here")
                                .label("time unit")
                                .help("units go on interval bounds, params and `tau`/`dt`; lengths are in metres without a unit"),
                        );
                        return Val::Error;
                    }
                };
                scalar(TermKind::Const(v))
            }
            ExprKind::Name(id) => match self.lookup(&id.name, env) {
                Some(Ok(Binding::Number(v))) => scalar(TermKind::Const(v)),
                Some(Ok(Binding::Poison)) => Val::Error,
                Some(Err(Global::Param(p))) => match self.param_value(p, Some(id.span)) {
                    Some(v) => scalar(TermKind::Const(v)),
                    None => Val::Error,
                },
                Some(Ok(b)) => {
                    let help = matches!(b, Binding::Agent(_)).then(|| agent_help(&id.name));
                    self.wrong_kind(id.span, Self::binding_kind(b), "a number", help);
                    Val::Error
                }
                Some(Err(g)) => {
                    let help = matches!(g, Global::Agent(_)).then(|| agent_help(&id.name));
                    self.wrong_kind(id.span, g.kind(), "a number", help);
                    Val::Error
                }
                None => {
                    if !self.broken.contains(&id.name) {
                        self.unknown(id, env, "param");
                    }
                    Val::Error
                }
            },
            ExprKind::Index { .. } => {
                if self.agent_ref(e, env, None).is_some() {
                    self.wrong_kind(
                        span,
                        "an agent",
                        "a number",
                        Some(agent_help(span_text_hint(e))),
                    );
                }
                Val::Error
            }
            ExprKind::Field { base, field } => self.field(base, field, span, env),
            ExprKind::Vector(items) => {
                let vals: Vec<Val> = items.iter().map(|i| self.term(i, env)).collect();
                if items.len() != 3 {
                    self.push(
                        Diagnostic::new(
                            Code::VectorLength,
                            span,
                            format!("a vector has 3 components, found {}", items.len()),
                        )
                        .label("not [x, y, z]"),
                    );
                    return Val::Error;
                }
                let mut comps = Vec::with_capacity(3);
                for (v, it) in vals.into_iter().zip(items) {
                    match v {
                        Val::Scalar(t) => comps.push(t),
                        Val::Error => return Val::Error,
                        Val::Vector(_) => {
                            self.push(
                                Diagnostic::new(
                                    Code::TypeMismatch,
                                    it.span,
                                    "a vector component must be a number",
                                )
                                .label("a vector"),
                            );
                            return Val::Error;
                        }
                    }
                }
                let arr: [Term; 3] = comps.try_into().expect("three components");
                Val::Vector(Box::new(arr))
            }
            ExprKind::Neg(a) => match self.term(a, env) {
                Val::Scalar(t) => Val::Scalar(neg(t, span)),
                Val::Vector(v) => Val::Vector(Box::new(v.map(|t| neg(t, span)))),
                Val::Error => Val::Error,
            },
            ExprKind::Binary {
                op,
                op_span,
                lhs,
                rhs,
            } => {
                let l = self.term(lhs, env);
                let r = self.term(rhs, env);
                let v = self.binary(*op, *op_span, l, r, lhs.span, rhs.span, span);
                self.finite(v, span)
            }
            ExprKind::Call { name, args } => {
                let v = self.call(name, args, span, env);
                self.finite(v, span)
            }
        }
    }

    /// Rejects a folded value that is infinite or NaN (`1e308 * 10`, `a.x / 1e-320`): the
    /// constant, or a signal's coefficient, at the top of the term just built. Its operands
    /// were checked when they were built.
    fn finite(&mut self, v: Val, span: Span) -> Val {
        let bad = |t: &Term| match t.kind {
            TermKind::Const(c) | TermKind::Scale(c, _) => (!c.is_finite()).then_some(c),
            _ => None,
        };
        let found = match &v {
            Val::Scalar(t) => bad(t),
            Val::Vector(ts) => ts.iter().find_map(bad),
            Val::Error => None,
        };
        let Some(c) = found else { return v };
        let what = if c.is_nan() {
            "is not a number (NaN)".to_string()
        } else {
            format!("overflows to {}", if c > 0.0 { "+inf" } else { "-inf" })
        };
        self.push(
            Diagnostic::new(Code::NonFinite, span, format!("this expression {what}"))
                .label("computed with f64, beyond about ±1.8e308")
                .help("use smaller numbers: every constant and coefficient must be finite"),
        );
        Val::Error
    }

    #[allow(clippy::too_many_arguments)]
    fn binary(
        &mut self,
        op: ast::BinOp,
        op_span: Span,
        l: Val,
        r: Val,
        ls: Span,
        rs: Span,
        span: Span,
    ) -> Val {
        use ast::BinOp::*;
        match (op, l, r) {
            (_, Val::Error, _) | (_, _, Val::Error) => Val::Error,
            (Add | Sub, Val::Scalar(a), Val::Scalar(b)) => Val::Scalar(add(op == Sub, a, b, span)),
            (Add | Sub, Val::Vector(a), Val::Vector(b)) => {
                let [a0, a1, a2] = *a;
                let [b0, b1, b2] = *b;
                let s = op == Sub;
                Val::Vector(Box::new([
                    add(s, a0, b0, span),
                    add(s, a1, b1, span),
                    add(s, a2, b2, span),
                ]))
            }
            (Add | Sub, l, _) => {
                let at = if matches!(l, Val::Vector(_)) { rs } else { ls };
                self.push(
                    Diagnostic::new(
                        Code::TypeMismatch,
                        op_span,
                        "cannot add a vector and a number",
                    )
                    .label("vector and number")
                    .also(at, "the number side")
                    .help("take a component (`.x`) or a norm (`norm(...)`) of the vector"),
                );
                Val::Error
            }
            (Mul, Val::Vector(_), Val::Vector(_)) => {
                self.push(
                    Diagnostic::new(Code::TypeMismatch, op_span, "cannot multiply two vectors")
                        .label("vector * vector")
                        .help("multiply a vector by a constant number, or compare components"),
                );
                Val::Error
            }
            (Mul, a, b) => {
                // One side must be a constant number.
                let (c, other) = match (&a, &b) {
                    (Val::Scalar(t), _) if konst(t).is_some() => (konst(t).unwrap(), b),
                    (_, Val::Scalar(t)) if konst(t).is_some() => (konst(t).unwrap(), a),
                    _ => {
                        self.push(
                            Diagnostic::new(Code::NonlinearTerm, op_span, "product of two signals")
                                .label("neither side is a constant")
                                .also(ls, "a signal")
                                .also(rs, "a signal")
                                .help(
                                    "terms are affine in the signals: multiply by constants only",
                                ),
                        );
                        return Val::Error;
                    }
                };
                scale(c, other, span)
            }
            (Div, a, Val::Scalar(t)) if konst(&t).is_some() => {
                let c = konst(&t).unwrap();
                if c == 0.0 {
                    self.push(
                        Diagnostic::new(Code::DivisionByZero, rs, "division by zero")
                            .label("this is 0"),
                    );
                    return Val::Error;
                }
                scale(1.0 / c, a, span)
            }
            (Div, _, Val::Vector(_)) => {
                self.push(
                    Diagnostic::new(Code::TypeMismatch, rs, "cannot divide by a vector")
                        .label("a vector"),
                );
                Val::Error
            }
            (Div, _, _) => {
                self.push(
                    Diagnostic::new(Code::NonlinearTerm, rs, "division by a signal")
                        .label("not a constant")
                        .help("terms are affine in the signals: divide by constants only"),
                );
                Val::Error
            }
        }
    }

    fn field(&mut self, base: &'a ast::Expr, field: &Ident, span: Span, env: &Env) -> Val {
        let f = field.name.as_str();
        let comp = |name: &str| match name {
            "x" => Some(Axis::X),
            "y" => Some(Axis::Y),
            "z" => Some(Axis::Z),
            _ => None,
        };
        // An agent: `.pos`, `.vel`, `.acc` or a position component.
        let names_agent = match &base.kind {
            ExprKind::Name(id) => matches!(
                self.lookup(&id.name, env),
                Some(Ok(Binding::Agent(_)))
                    | Some(Err(Global::Agent(_)))
                    | Some(Err(Global::Fleet(_)))
            ),
            ExprKind::Index { .. } => true,
            _ => false,
        };
        if names_agent {
            let Some(a) = self.agent_ref(base, env, None) else {
                return Val::Error;
            };
            let sig = |s| {
                Val::Vector(Box::new(Axis::ALL.map(|axis| {
                    term(
                        TermKind::Signal {
                            agent: a,
                            signal: s,
                            axis,
                        },
                        span,
                    )
                })))
            };
            return match f {
                "pos" => sig(Signal::Pos),
                "vel" => sig(Signal::Vel),
                "acc" => sig(Signal::Acc),
                _ => match comp(f) {
                    Some(axis) => Val::Scalar(term(
                        TermKind::Signal {
                            agent: a,
                            signal: Signal::Pos,
                            axis,
                        },
                        span,
                    )),
                    None => {
                        self.bad_field(field, "agents have `.pos`, `.vel`, `.acc` and the position components `.x`, `.y`, `.z`");
                        Val::Error
                    }
                },
            };
        }
        if let ExprKind::Name(id) = &base.kind {
            if matches!(self.lookup(&id.name, env), Some(Ok(Binding::Poison))) {
                return Val::Error;
            }
        }
        match self.term(base, env) {
            Val::Error => Val::Error,
            Val::Vector(v) => match comp(f) {
                Some(axis) => {
                    let [x, y, z] = *v;
                    let mut t = [x, y, z].into_iter().nth(axis as usize).unwrap();
                    t.span = span;
                    Val::Scalar(t)
                }
                None => {
                    self.bad_field(field, "vectors have the components `.x`, `.y`, `.z`");
                    Val::Error
                }
            },
            Val::Scalar(_) => {
                self.push(
                    Diagnostic::new(
                        Code::TypeMismatch,
                        field.span,
                        format!("a number has no field `.{f}`"),
                    )
                    .label("not a vector"),
                );
                Val::Error
            }
        }
    }

    fn bad_field(&mut self, field: &Ident, what: &str) {
        let mut d = Diagnostic::new(
            Code::UnknownField,
            field.span,
            format!("unknown field `.{}`", field.name),
        )
        .label(what.to_string());
        if let Some(s) = suggest(&field.name, SIGNAL_FIELDS.iter().copied()) {
            d = d.help(format!("did you mean `.{s}`?"));
        }
        self.push(d);
    }

    fn call(&mut self, name: &'a Ident, args: &'a [ast::Arg], span: Span, env: &Env) -> Val {
        let Some(&(fname, arity)) = BUILTINS.iter().find(|(b, _)| *b == name.name) else {
            match self.lookup(&name.name, env) {
                Some(Err(Global::Let(_))) => self.wrong_kind(
                    span,
                    "a formula",
                    "a number",
                    Some(format!(
                        "`{}` is a formula macro; use it as a formula, not inside a term",
                        name.name
                    )),
                ),
                Some(Ok(Binding::Poison)) => {}
                Some(_) => self.wrong_kind(name.span, "a name", "a function", None),
                None => {
                    if !self.broken.contains(&name.name) {
                        let builtins: Vec<&str> = BUILTINS.iter().map(|(b, _)| *b).collect();
                        let mut d = Diagnostic::new(
                            Code::UnknownName,
                            name.span,
                            format!("unknown function `{}`", name.name),
                        )
                        .label("not a built-in function");
                        d = match suggest(&name.name, builtins.iter().copied()) {
                            Some(s) => d.help(format!("did you mean `{s}`?")),
                            None => d.help(format!("the functions are {}", builtins.join(", "))),
                        };
                        self.push(d);
                    }
                }
            }
            return Val::Error;
        };
        let ok_arity = match arity {
            Some(n) => args.len() == n,
            None => !args.is_empty(),
        };
        if !ok_arity {
            let takes = match arity {
                Some(1) => "1 argument".to_string(),
                Some(n) => format!("{n} arguments"),
                None => "at least 1 argument".to_string(),
            };
            self.push(
                Diagnostic::new(
                    Code::MacroArity,
                    span,
                    format!("`{fname}` takes {takes} but {} given", given(args.len())),
                )
                .label(plural(args.len(), "argument")),
            );
            return Val::Error;
        }
        let exprs: Vec<&'a ast::Expr> = args
            .iter()
            .filter_map(|a| match a {
                ast::Arg::Expr(e) => Some(e),
                ast::Arg::Region(r) => {
                    self.wrong_kind(r.span, "a region", "a term", None);
                    None
                }
            })
            .collect();
        if exprs.len() != args.len() {
            return Val::Error;
        }
        if fname == "dist" || fname == "dist_inf" {
            let a = self.agent_ref(exprs[0], env, None);
            let b = self.agent_ref(exprs[1], env, None);
            let (Some(a), Some(b)) = (a, b) else {
                return Val::Error;
            };
            let comps = Axis::ALL.map(|axis| {
                let s = |agent| {
                    term(
                        TermKind::Signal {
                            agent,
                            signal: Signal::Pos,
                            axis,
                        },
                        span,
                    )
                };
                term(TermKind::Sub(Box::new(s(a)), Box::new(s(b))), span)
            });
            let k = if fname == "dist" {
                TermKind::Norm(Box::new(comps))
            } else {
                TermKind::NormInf(Box::new(comps))
            };
            return Val::Scalar(term(k, span));
        }
        let vals: Vec<Val> = exprs.iter().map(|e| self.term(e, env)).collect();
        if vals.iter().any(|v| matches!(v, Val::Error)) {
            return Val::Error;
        }
        match fname {
            "norm" | "norm_inf" => match vals.into_iter().next().unwrap() {
                Val::Vector(v) => {
                    if let Some(c) = v.iter().map(konst).collect::<Option<Vec<f64>>>() {
                        let n = if fname == "norm" {
                            c.iter().map(|x| x * x).sum::<f64>().sqrt()
                        } else {
                            c.iter().fold(0.0f64, |m, x| m.max(x.abs()))
                        };
                        return Val::Scalar(term(TermKind::Const(n), span));
                    }
                    let k = if fname == "norm" {
                        TermKind::Norm(v)
                    } else {
                        TermKind::NormInf(v)
                    };
                    Val::Scalar(term(k, span))
                }
                _ => {
                    self.push(
                        Diagnostic::new(
                            Code::TypeMismatch,
                            exprs[0].span,
                            format!("`{fname}` takes a vector, found a number"),
                        )
                        .label("a number")
                        .help("use `abs(...)` for the magnitude of a number"),
                    );
                    Val::Error
                }
            },
            _ => {
                let mut ts = Vec::with_capacity(vals.len());
                for (v, e) in vals.into_iter().zip(&exprs) {
                    match v {
                        Val::Scalar(t) => ts.push(t),
                        _ => {
                            let help = if fname == "abs" {
                                "use `norm(...)` for the length of a vector"
                            } else {
                                "take a component (`.x`) or a norm"
                            };
                            self.push(
                                Diagnostic::new(
                                    Code::TypeMismatch,
                                    e.span,
                                    format!("`{fname}` takes numbers, found a vector"),
                                )
                                .label("a vector")
                                .help(help),
                            );
                            return Val::Error;
                        }
                    }
                }
                let consts: Option<Vec<f64>> = ts.iter().map(konst).collect();
                if let Some(c) = consts {
                    let v = match fname {
                        "abs" => c[0].abs(),
                        "min" => c.iter().copied().fold(f64::INFINITY, f64::min),
                        _ => c.iter().copied().fold(f64::NEG_INFINITY, f64::max),
                    };
                    return Val::Scalar(term(TermKind::Const(v), span));
                }
                let k = match fname {
                    "abs" => TermKind::Abs(Box::new(ts.pop().unwrap())),
                    "min" if ts.len() == 1 => return Val::Scalar(ts.pop().unwrap()),
                    "max" if ts.len() == 1 => return Val::Scalar(ts.pop().unwrap()),
                    "min" => TermKind::Min(ts),
                    _ => TermKind::Max(ts),
                };
                Val::Scalar(term(k, span))
            }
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

/// Names of lets referred to in a formula (not hidden by `params`), with where.
fn collect_refs(f: &ast::Formula, params: &[&str], out: &mut Vec<(String, Span)>) {
    use AF::*;
    match &f.kind {
        Ref(id) | Call { name: id, .. } => {
            if !params.contains(&id.name.as_str()) {
                out.push((id.name.clone(), id.span));
            }
        }
        True | False | Pred { .. } | In { .. } => {}
        Not(a) | Always { body: a, .. } | Eventually { body: a, .. } | Quant { body: a, .. } => {
            collect_refs(a, params, out)
        }
        And(xs) | Or(xs) => xs.iter().for_each(|x| collect_refs(x, params, out)),
        Implies(a, b) | Iff(a, b) | Until { lhs: a, rhs: b, .. } => {
            collect_refs(a, params, out);
            collect_refs(b, params, out);
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Use {
    Kind(ParamKind),
    Formula,
    Set,
}

/// Walks a macro body recording how each parameter is used.
struct UseWalker<'w, 'a> {
    params: &'w [String],
    shadowed: &'w mut Vec<String>,
    uses: &'w mut Vec<(usize, Use, Span)>,
    lets: &'w [LetInfo<'a>],
    globals: &'w HashMap<&'a str, (Global, Span)>,
}

impl UseWalker<'_, '_> {
    fn param(&self, name: &str) -> Option<usize> {
        if self.shadowed.iter().any(|s| s == name) {
            return None;
        }
        self.params.iter().position(|p| p == name)
    }

    fn record(&mut self, id: &Ident, u: Use) {
        if let Some(p) = self.param(&id.name) {
            self.uses.push((p, u, id.span));
        }
    }

    fn formula(&mut self, f: &ast::Formula) {
        match &f.kind {
            AF::True | AF::False => {}
            AF::Ref(id) => self.record(id, Use::Formula),
            AF::Call { name, args } => {
                self.record(name, Use::Formula);
                let callee = match self.globals.get(name.name.as_str()) {
                    Some((Global::Let(l), _)) => Some(*l),
                    _ => None,
                };
                for (j, a) in args.iter().enumerate() {
                    match a {
                        ast::Arg::Region(r) => self.region_expr(r),
                        ast::Arg::Expr(e) => {
                            let kind = callee.and_then(|l| {
                                self.lets[l].kinds.get(j).copied().flatten().map(|(k, _)| k)
                            });
                            match (&e.kind, kind) {
                                (ExprKind::Name(id), Some(k)) => self.record(id, Use::Kind(k)),
                                (_, Some(ParamKind::Agent)) => self.agent(e),
                                _ => self.expr(e),
                            }
                        }
                    }
                }
            }
            AF::Pred { lhs, rhs, .. } => {
                self.expr(lhs);
                self.expr(rhs);
            }
            AF::In { agent, region } => {
                self.agent(agent);
                match region {
                    ast::RegionRef::Name(id) => self.record(id, Use::Kind(ParamKind::Region)),
                    ast::RegionRef::Inline(r) => self.region_expr(r),
                    ast::RegionRef::Indexed { index, .. } => self.expr(index),
                }
            }
            AF::Not(a) => self.formula(a),
            AF::And(xs) | AF::Or(xs) => xs.iter().for_each(|x| self.formula(x)),
            AF::Implies(a, b) | AF::Iff(a, b) => {
                self.formula(a);
                self.formula(b);
            }
            AF::Always { interval, body, .. } | AF::Eventually { interval, body, .. } => {
                self.interval(interval);
                self.formula(body);
            }
            AF::Until {
                interval, lhs, rhs, ..
            } => {
                self.interval(interval);
                self.formula(lhs);
                self.formula(rhs);
            }
            AF::Quant {
                binder, set, body, ..
            } => {
                match set {
                    ast::SetExpr::Fleet(id) => self.record(id, Use::Set),
                    ast::SetExpr::Literal(items, _) => items.iter().for_each(|e| self.agent(e)),
                    ast::SetExpr::All(_) => {}
                }
                let names: Vec<String> = match binder {
                    ast::Binder::One(x) => vec![x.name.clone()],
                    ast::Binder::Pair(x, y) => vec![x.name.clone(), y.name.clone()],
                };
                let n = names.len();
                self.shadowed.extend(names);
                self.formula(body);
                let len = self.shadowed.len();
                self.shadowed.truncate(len - n);
            }
        }
    }

    fn interval(&mut self, iv: &Option<ast::Interval>) {
        if let Some(iv) = iv {
            self.expr(&iv.lo);
            self.expr(&iv.hi);
        }
    }

    fn region_expr(&mut self, r: &ast::RegionExpr) {
        self.expr(&r.a);
        self.expr(&r.b);
    }

    fn agent(&mut self, e: &ast::Expr) {
        match &e.kind {
            ExprKind::Name(id) => self.record(id, Use::Kind(ParamKind::Agent)),
            _ => self.expr(e),
        }
    }

    fn expr(&mut self, e: &ast::Expr) {
        match &e.kind {
            ExprKind::Number { .. } => {}
            ExprKind::Name(id) => self.record(id, Use::Kind(ParamKind::Number)),
            ExprKind::Index { index, .. } => self.expr(index),
            ExprKind::Call { name, args } => {
                let agents = name.name == "dist" || name.name == "dist_inf";
                for a in args {
                    match a {
                        ast::Arg::Expr(x) if agents => self.agent(x),
                        ast::Arg::Expr(x) => self.expr(x),
                        ast::Arg::Region(r) => self.region_expr(r),
                    }
                }
            }
            ExprKind::Vector(xs) => xs.iter().for_each(|x| self.expr(x)),
            ExprKind::Neg(a) => self.expr(a),
            ExprKind::Binary { lhs, rhs, .. } => {
                self.expr(lhs);
                self.expr(rhs);
            }
            ExprKind::Field { base, .. } => self.agent(base),
        }
    }
}
