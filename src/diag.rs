//! Diagnostics as plain data, and the one place where they are rendered.
//!
//! Every phase pushes [`Diagnostic`]s into a list instead of failing at the first problem; the
//! CLI renders the whole list with [`render`] (miette's graphical report) at the edge. Each
//! diagnostic has a stable [`Code`]; `tests/` holds a smallest-trigger fixture for every code.

use crate::span::Span;
use std::fmt;

/// How bad a diagnostic is. Only errors make `stlc check` fail (unless `--deny-warnings`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Severity {
    /// The file is accepted but something is probably not what the author meant.
    Warning,
    /// The file is rejected.
    Error,
}

macro_rules! codes {
    ($( $(#[$doc:meta])* $variant:ident = $name:literal, $sev:ident; )*) => {
        /// The stable identifier of a kind of diagnostic, printed as `stlc::NAME`.
        #[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
        pub enum Code {
            $( $(#[$doc])* $variant, )*
        }

        impl Code {
            /// Every code, in declaration order.
            pub const ALL: &'static [Code] = &[$(Code::$variant),*];

            /// The printed form, e.g. `stlc::unknown-name`.
            pub fn as_str(self) -> &'static str {
                match self { $(Code::$variant => concat!("stlc::", $name),)* }
            }

            /// Whether the code is about an input file other than the mission (a trajectory,
            /// a plan, a starts file) or a request, not about mission source text:
            /// `traj-*`, `export-*` and `plan-*`.
            pub fn is_file(self) -> bool {
                let name = self.as_str().trim_start_matches("stlc::");
                ["traj-", "export-", "plan-"].iter().any(|p| name.starts_with(p))
            }

            /// The severity a diagnostic of this code has.
            pub fn severity(self) -> Severity {
                match self { $(Code::$variant => Severity::$sev,)* }
            }
        }
    };
}

codes! {
    /// The text does not follow the grammar: `param x = ;`
    Syntax = "syntax", Error;
    /// A `/*` comment is never closed: `/* note`
    UnterminatedComment = "unterminated-comment", Error;
    /// Brackets nested deeper than the front end accepts (256 levels).
    NestingTooDeep = "nesting-too-deep", Error;
    /// A number literal that does not fit an f64: `param x = 1e400;`
    NumberRange = "number-range", Error;
    /// A name that is not defined: `mission eventually[0,1] (uav in Gaol);`
    UnknownName = "unknown-name", Error;
    /// A name defined twice: `param a = 1; param a = 2;`
    DuplicateDefinition = "duplicate-definition", Error;
    /// A name of the wrong kind: a region where an agent is needed, `G in G`.
    WrongKind = "wrong-kind", Error;
    /// A vector where a scalar is needed, or the reverse: `a.pos >= 1`.
    TypeMismatch = "type-mismatch", Error;
    /// `==` or `!=` in a predicate: `a.x == 1`.
    EqualityPredicate = "equality-predicate", Error;
    /// A temporal operator without a bounded interval: `always (a in G)`, `F[0, inf] ...`.
    UnboundedInterval = "unbounded-interval", Error;
    /// An interval whose lower bound exceeds its upper bound: `G[3, 1] ...`.
    ReversedInterval = "reversed-interval", Error;
    /// An interval bound below zero: `G[-1, 1] ...`.
    NegativeInterval = "negative-interval", Error;
    /// An interval bound that is not a whole multiple of `dt`: `G[0, 0.33] ...` with `dt = 0.05s`.
    IntervalOffGrid = "interval-off-grid", Warning;
    /// `A U[..] B U[..] C` without parentheses.
    UntilChain = "until-chain", Error;
    /// A macro called with the wrong number of arguments.
    MacroArity = "macro-arity", Error;
    /// A macro (or named formula) that refers to itself, directly or through others.
    RecursiveMacro = "recursive-macro", Error;
    /// A macro parameter used as two different kinds in its body, or as a formula.
    MacroParamKind = "macro-param-kind", Error;
    /// A param whose value depends on itself: `param a = b; param b = a;`
    RecursiveParam = "recursive-param", Error;
    /// A fleet size that is not a positive whole number (or is too large): `fleet uav[0] {...}`.
    FleetSize = "fleet-size", Error;
    /// A fleet named `G`, `F` or `U`, which would be read as an operator.
    ReservedFleetName = "reserved-fleet-name", Error;
    /// A box whose lower corner exceeds its upper corner on some axis.
    EmptyBox = "empty-box", Error;
    /// A box that is flat on some axis (lower = upper): nothing is strictly inside it.
    DegenerateBox = "degenerate-box", Warning;
    /// A ball whose radius is zero or negative.
    BallRadius = "ball-radius", Error;
    /// An agent or fleet without a `start` field.
    MissingStart = "missing-start", Error;
    /// A file without a `mission` item.
    NoMission = "no-mission", Error;
    /// A file with more than one `mission` item.
    DuplicateMission = "duplicate-mission", Error;
    /// `tau` or `dt` zero or negative.
    NonPositiveStep = "non-positive-step", Error;
    /// `tau` not a whole multiple of `dt`.
    TauNotMultiple = "tau-not-multiple", Error;
    /// A product or quotient of two signals: `a.x * b.x`.
    NonlinearTerm = "nonlinear-term", Error;
    /// Division by a constant zero: `a.x / 0`.
    DivisionByZero = "division-by-zero", Error;
    /// A fleet member index outside `1..=n`, or not a whole number: `uav[5]` in a fleet of 4.
    IndexOutOfRange = "index-out-of-range", Error;
    /// A field an agent or fleet does not have: `agent a { spead = 1; }`
    UnknownField = "unknown-field", Error;
    /// A planner setting that does not exist: `planner { tua = 1s; }`
    UnknownSetting = "unknown-setting", Error;
    /// A field or setting given twice in one block.
    DuplicateField = "duplicate-field", Error;
    /// More than one `planner` block.
    DuplicatePlanner = "duplicate-planner", Error;
    /// Velocity or acceleration bounds that do not contain 0 (hovering must stay feasible).
    BadBounds = "bad-bounds", Error;
    /// A range `a..b` of an index quantifier with bounds that are not whole numbers, or too
    /// many values: `forall i in 1..2.5: ...`
    BadRange = "bad-range", Error;
    /// `count(FLEET)` where fleet sizes are not known yet: in a param, a region or the
    /// planner block.
    CountOutsideFormula = "count-outside-formula", Error;
    /// A vector literal with the wrong number of components: `start = [0, 1];`
    VectorLength = "vector-length", Error;
    /// A time unit where a length or a plain number is needed: `a.x >= 2s`.
    UnitNotAllowed = "unit-not-allowed", Error;
    /// A fixed start outside the planner's workspace.
    StartOutsideWorkspace = "start-outside-workspace", Error;
    /// `--agents N` given for a file that has no fleet.
    AgentsWithoutFleet = "agents-without-fleet", Error;
    /// `--agents N` given for a file with several fleets.
    AgentsAmbiguous = "agents-ambiguous", Error;
    /// A quantifier variable or macro parameter that hides a global name.
    ShadowedName = "shadowed-name", Warning;
    /// A fleet whose members all get the same fixed start.
    SharedStart = "shared-start", Warning;
    /// A fleet given a list of starts whose length is not the fleet size.
    StartCount = "start-count", Error;
    /// The formula, once macros and quantifiers are expanded, is too large to plan with.
    FormulaTooLarge = "formula-too-large", Error;
    /// A value out of its allowed range: a negative smoothing constant, a fractional seed, ...
    BadValue = "bad-value", Error;
    /// A horizon, sample count or trajectory model larger than stlc supports:
    /// `always[0, 1e300] ...`, or `dt = 1e-9s` over a 1 s mission.
    MissionTooLarge = "mission-too-large", Error;
    /// A constant expression whose value is infinite or not a number: `param p = 1e308 * 10;`,
    /// `a.x / 1e-320`.
    NonFinite = "non-finite", Error;
    /// A region the mission asks an agent to be in, lying wholly outside the planner's
    /// workspace: no plan can satisfy that part.
    UnreachableRegion = "unreachable-region", Warning;
    /// A trajectory or plan file that is not JSON, or not the expected shape.
    TrajFormat = "traj-format", Error;
    /// A trajectory sampled at another `dt` than the mission's.
    TrajDt = "traj-dt", Error;
    /// A trajectory agent the mission does not have, given twice, or missing.
    TrajAgent = "traj-agent", Error;
    /// A point that is not `[x, y, z]`, or sample lists of different lengths.
    TrajRagged = "traj-ragged", Error;
    /// NaN or an infinite value in a trajectory.
    TrajNonFinite = "traj-non-finite", Error;
    /// Fewer samples than the mission's horizon needs.
    TrajShort = "traj-short", Error;
    /// The mission reads velocity or acceleration that the trajectory does not give.
    TrajMissingSignal = "traj-missing-signal", Error;
    /// A plan with no waypoints or no `tau` (a trajectory file, not a plan): cannot export.
    ExportNoWaypoints = "export-no-waypoints", Error;
    /// The waypoints do not reproduce the plan's samples (an edited or mixed-up file).
    ExportMismatch = "export-mismatch", Error;
    /// The plan is marked unsatisfied or incomplete (export it anyway with `--force`).
    ExportRefused = "export-refused", Error;
    /// A bad `--rate`, or one that would write too many rows.
    ExportRate = "export-rate", Error;
    /// Two agents whose names give the same file name.
    ExportName = "export-name", Error;
    /// A planner setting out of range: `--alpha -1`.
    PlanSetting = "plan-setting", Error;
    /// A start that cannot be drawn or is infeasible (outside the workspace, ...).
    PlanStart = "plan-start", Error;
    /// A starts file with the wrong number of starts.
    PlanStarts = "plan-starts", Error;
    /// A plan file that cannot be read or does not fit its mission.
    PlanFile = "plan-file", Error;
}

impl fmt::Display for Code {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A span with a message, drawn under the source text.
#[derive(Clone, Debug, PartialEq)]
pub struct Label {
    /// Where.
    pub span: Span,
    /// What is said there.
    pub message: String,
}

/// One problem found in a mission file.
#[derive(Clone, Debug, PartialEq)]
pub struct Diagnostic {
    /// The stable code.
    pub code: Code,
    /// Error or warning (from the code).
    pub severity: Severity,
    /// The headline.
    pub message: String,
    /// The primary label (the offending text), if the problem has a place in the source.
    pub primary: Option<Label>,
    /// Further places (the earlier definition, the macro call that led here, ...).
    pub secondary: Vec<Label>,
    /// How to fix it, where the fix is clear.
    pub help: Option<String>,
    /// Further facts, printed after the help.
    pub notes: Vec<String>,
}

impl Diagnostic {
    /// A diagnostic with the given code and headline, placed at `span`.
    pub fn new(code: Code, span: Span, message: impl Into<String>) -> Self {
        Diagnostic {
            code,
            severity: code.severity(),
            message: message.into(),
            primary: Some(Label {
                span,
                message: String::new(),
            }),
            secondary: Vec::new(),
            help: None,
            notes: Vec::new(),
        }
    }

    /// A diagnostic that has no place in the source (for example one about command-line options).
    pub fn unplaced(code: Code, message: impl Into<String>) -> Self {
        Diagnostic {
            primary: None,
            ..Diagnostic::new(code, Span::default(), message)
        }
    }

    /// Sets the text of the primary label.
    pub fn label(mut self, message: impl Into<String>) -> Self {
        if let Some(p) = &mut self.primary {
            p.message = message.into();
        }
        self
    }

    /// Adds a secondary label.
    pub fn also(mut self, span: Span, message: impl Into<String>) -> Self {
        self.secondary.push(Label {
            span,
            message: message.into(),
        });
        self
    }

    /// Sets the help line.
    pub fn help(mut self, help: impl Into<String>) -> Self {
        self.help = Some(help.into());
        self
    }

    /// Adds a note.
    pub fn note(mut self, note: impl Into<String>) -> Self {
        self.notes.push(note.into());
        self
    }

    /// True for errors.
    pub fn is_error(&self) -> bool {
        self.severity == Severity::Error
    }

    /// Where the diagnostic sorts: by its primary span, unplaced ones first.
    fn sort_key(&self) -> (usize, usize) {
        self.primary
            .as_ref()
            .map_or((0, 0), |l| (l.span.start, l.span.end))
    }
}

/// The one-character span at `line` and `column` (both from 1, as serde_json reports them)
/// of `text`, for errors in JSON inputs; clamped to the text and to character boundaries.
pub fn span_at(text: &str, line: usize, column: usize) -> Span {
    let start = text
        .split_inclusive('\n')
        .take(line.saturating_sub(1))
        .map(str::len)
        .sum::<usize>()
        .min(text.len());
    let line_len = text[start..].find('\n').unwrap_or(text.len() - start);
    let mut at = (start + column.saturating_sub(1)).min(start + line_len);
    while !text.is_char_boundary(at) {
        at -= 1;
    }
    let end = text[at..].chars().next().map_or(at, |c| at + c.len_utf8());
    Span::new(at, end)
}

/// A diagnostic about a JSON input file (`text`): at `position` (line, column) when known.
pub fn in_file(
    code: Code,
    message: impl Into<String>,
    position: Option<(usize, usize)>,
    text: &str,
) -> Diagnostic {
    match position {
        Some((l, c)) => Diagnostic::new(code, span_at(text, l, c), message).label("here"),
        None => Diagnostic::unplaced(code, message),
    }
}

/// Sorts by location (stable, so diagnostics at one place keep the order they were found in) and
/// drops exact repeats (a macro expanded twice reports a problem in its body once).
pub fn normalize(diags: &mut Vec<Diagnostic>) {
    diags.sort_by_key(Diagnostic::sort_key);
    let mut seen: Vec<Diagnostic> = Vec::with_capacity(diags.len());
    for d in diags.drain(..) {
        let dup = seen
            .iter()
            .any(|s| s.code == d.code && s.primary == d.primary && s.message == d.message);
        if !dup {
            seen.push(d);
        }
    }
    *diags = seen;
}

/// True if any diagnostic is an error.
pub fn has_errors(diags: &[Diagnostic]) -> bool {
    diags.iter().any(Diagnostic::is_error)
}

/// The summary line after rendered diagnostics: `name: 2 errors, 1 warning` (`None` when
/// there are none).
pub fn summary(diags: &[Diagnostic], name: &str) -> Option<String> {
    if diags.is_empty() {
        return None;
    }
    let errors = diags.iter().filter(|d| d.is_error()).count();
    let warnings = diags.len() - errors;
    let plural = |n: usize, w: &str| {
        if n == 1 {
            format!("1 {w}")
        } else {
            format!("{n} {w}s")
        }
    };
    Some(match (errors, warnings) {
        (0, w) => format!("{name}: {}", plural(w, "warning")),
        (e, 0) => format!("{name}: {}", plural(e, "error")),
        (e, w) => format!("{name}: {}, {}", plural(e, "error"), plural(w, "warning")),
    })
}

/// How [`render`] draws.
#[derive(Clone, Copy, Debug)]
pub struct RenderStyle {
    /// ANSI colours.
    pub color: bool,
    /// Line width to wrap at.
    pub width: usize,
}

impl RenderStyle {
    /// No colour, 80 columns: what the tests snapshot.
    pub fn plain() -> Self {
        RenderStyle {
            color: false,
            width: 80,
        }
    }
}

struct Report<'a> {
    diag: &'a Diagnostic,
    help: Option<String>,
    source: &'a miette::NamedSource<String>,
    /// Whether the source lines are shown (not when a label sits on a line too long to show).
    snippet: bool,
}

/// Lines longer than this many characters are not shown under a diagnostic; its places are
/// given as `file:line:column` instead.
pub const MAX_SNIPPET_LINE: usize = 1000;

/// The line and column (both from 1; the column in characters) of byte `offset` of `src`.
pub fn line_column(src: &str, offset: usize) -> (usize, usize) {
    let (line, col, _) = line_col(src, offset);
    (line, col)
}

/// The line (from 1), column (from 1, in characters) and length in characters of the line
/// that byte `offset` of `src` is on.
fn line_col(src: &str, offset: usize) -> (usize, usize, usize) {
    let offset = offset.min(src.len());
    let start = src[..offset].rfind('\n').map_or(0, |i| i + 1);
    let end = src[offset..].find('\n').map_or(src.len(), |i| offset + i);
    let line = src[..start].matches('\n').count() + 1;
    let col = src[start..offset].chars().count() + 1;
    (line, col, src[start..end].chars().count())
}

impl fmt::Debug for Report<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.diag.message)
    }
}

impl fmt::Display for Report<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.diag.message)
    }
}

impl std::error::Error for Report<'_> {}

impl miette::Diagnostic for Report<'_> {
    fn code<'b>(&'b self) -> Option<Box<dyn fmt::Display + 'b>> {
        Some(Box::new(self.diag.code.as_str()))
    }

    fn severity(&self) -> Option<miette::Severity> {
        Some(match self.diag.severity {
            Severity::Error => miette::Severity::Error,
            Severity::Warning => miette::Severity::Warning,
        })
    }

    fn help<'b>(&'b self) -> Option<Box<dyn fmt::Display + 'b>> {
        self.help
            .as_ref()
            .map(|h| Box::new(h.as_str()) as Box<dyn fmt::Display>)
    }

    fn source_code(&self) -> Option<&dyn miette::SourceCode> {
        if self.snippet && (self.diag.primary.is_some() || !self.diag.secondary.is_empty()) {
            Some(self.source)
        } else {
            None
        }
    }

    fn labels(&self) -> Option<Box<dyn Iterator<Item = miette::LabeledSpan> + '_>> {
        if !self.snippet {
            return None;
        }
        let to_span = |s: Span| miette::SourceSpan::new(s.start.into(), s.len());
        let text = |m: &str| {
            if m.is_empty() {
                None
            } else {
                Some(m.to_string())
            }
        };
        let mut out = Vec::new();
        if let Some(p) = &self.diag.primary {
            out.push(miette::LabeledSpan::new_primary_with_span(
                text(&p.message),
                to_span(p.span),
            ));
        }
        for l in &self.diag.secondary {
            out.push(miette::LabeledSpan::new_with_span(
                text(&l.message),
                to_span(l.span),
            ));
        }
        if out.is_empty() {
            None
        } else {
            Some(Box::new(out.into_iter()))
        }
    }
}

/// Renders diagnostics against the source they point into, as a terminal would show them.
///
/// `name` is the file name shown in the report (a path, or `<stdin>`).
pub fn render(diags: &[Diagnostic], name: &str, src: &str, style: RenderStyle) -> String {
    use miette::{GraphicalReportHandler, GraphicalTheme};
    let theme = if style.color {
        GraphicalTheme::unicode()
    } else {
        GraphicalTheme::unicode_nocolor()
    };
    let source = miette::NamedSource::new(name, src.to_string());
    let mut out = String::new();
    for d in diags {
        let mut handler = GraphicalReportHandler::new_themed(theme.clone())
            .with_width(style.width)
            .with_links(false)
            .with_wrap_lines(true);
        let labels: Vec<&Label> = d.primary.iter().chain(&d.secondary).collect();
        let places: Vec<(usize, usize, usize)> =
            labels.iter().map(|l| line_col(src, l.span.start)).collect();
        let snippet = places.iter().all(|p| p.2 <= MAX_SNIPPET_LINE);
        let mut footer: Vec<String> = Vec::new();
        if !snippet {
            // miette cannot lay out very long lines (and nobody could read them): say where.
            for (l, (line, col, width)) in labels.iter().zip(&places) {
                let what = if l.message.is_empty() {
                    String::new()
                } else {
                    format!(": {}", l.message)
                };
                footer.push(format!("at {name}:{line}:{col}{what}"));
                if *width > MAX_SNIPPET_LINE {
                    footer.push(format!(
                        "(line {line} is {width} characters long, too long to show)"
                    ));
                }
            }
        }
        footer.extend(d.notes.iter().map(|n| format!("note: {n}")));
        if !footer.is_empty() {
            handler = handler.with_footer(footer.join("\n"));
        }
        let report = Report {
            diag: d,
            help: d.help.clone(),
            source: &source,
            snippet,
        };
        // Writing into a String cannot fail.
        let _ = handler.render_report(&mut out, &report);
    }
    out
}
