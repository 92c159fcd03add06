//! The abstract syntax tree: what the file says, before names are resolved.
//!
//! Every node carries the [`Span`] of the text it was parsed from.

use crate::span::Span;

/// A name as written, with where it was written.
#[derive(Clone, Debug, PartialEq)]
pub struct Ident {
    /// The name.
    pub name: String,
    /// Where.
    pub span: Span,
}

/// A parsed file: its items in source order.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct File {
    /// The items.
    pub items: Vec<Item>,
}

/// One top-level item.
#[derive(Clone, Debug, PartialEq)]
pub struct Item {
    /// What it is.
    pub kind: ItemKind,
    /// The whole item.
    pub span: Span,
}

/// The kinds of item (LANGUAGE.md "Items").
#[derive(Clone, Debug, PartialEq)]
pub enum ItemKind {
    /// `param NAME = EXPR;`
    Param {
        /// The name.
        name: Ident,
        /// The value.
        value: Expr,
    },
    /// `region NAME = box(..) | ball(..);`
    Region {
        /// The name.
        name: Ident,
        /// The shape.
        shape: RegionExpr,
    },
    /// `agent NAME { FIELD; ... }`
    Agent {
        /// The name.
        name: Ident,
        /// The fields.
        fields: Vec<Field>,
    },
    /// `fleet NAME[EXPR] { FIELD; ... }`
    Fleet {
        /// The name.
        name: Ident,
        /// The size as written.
        size: Expr,
        /// `(i)`: the name of the member's number (from 1) in the fields.
        index: Option<Ident>,
        /// The fields.
        fields: Vec<Field>,
    },
    /// `planner { SETTING; ... }`
    Planner {
        /// The settings.
        fields: Vec<Field>,
        /// The `planner` keyword.
        keyword: Span,
    },
    /// `let NAME = FORMULA;` or `let NAME(ARG, ...) = FORMULA;`
    Let {
        /// The name.
        name: Ident,
        /// `None` for a named formula without parentheses.
        params: Option<Vec<Ident>>,
        /// The body.
        body: Formula,
    },
    /// `mission FORMULA;`
    Mission {
        /// The objective.
        body: Formula,
        /// The `mission` keyword.
        keyword: Span,
    },
}

/// A field of an agent, fleet or planner block.
#[derive(Clone, Debug, PartialEq)]
pub struct Field {
    /// The field name.
    pub name: Ident,
    /// What follows the name.
    pub kind: FieldKind,
    /// The whole field.
    pub span: Span,
}

/// The two field forms.
#[derive(Clone, Debug, PartialEq)]
pub enum FieldKind {
    /// `NAME = VALUE;`
    Assign(Value),
    /// `NAME in REGION [except REGION, ...];`
    In {
        /// The region.
        region: RegionRef,
        /// Regions excluded from it.
        except: Vec<RegionRef>,
    },
}

/// The right-hand side of `NAME = ...` in a block.
#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    /// A number, vector, list ...
    Expr(Expr),
    /// `box(..)` or `ball(..)`.
    Region(RegionExpr),
}

/// `box(lo, hi)` or `ball(centre, radius)` written inline.
#[derive(Clone, Debug, PartialEq)]
pub struct RegionExpr {
    /// Box or ball.
    pub shape: ShapeKind,
    /// First argument: lower corner or centre.
    pub a: Expr,
    /// Second argument: upper corner or radius.
    pub b: Expr,
    /// The whole expression.
    pub span: Span,
}

/// Which shape a [`RegionExpr`] is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ShapeKind {
    /// Axis-aligned box.
    Box,
    /// Euclidean ball.
    Ball,
}

/// A region named or written inline.
#[derive(Clone, Debug, PartialEq)]
pub enum RegionRef {
    /// A name (a region, or a macro parameter standing for one).
    Name(Ident),
    /// An inline shape.
    Inline(RegionExpr),
    /// `NAME[INDEX]` where a region is expected: never valid (regions are not indexed; this
    /// is usually a fleet member), kept so that the checker reports what it is.
    Indexed {
        /// The indexed name.
        name: Ident,
        /// The index.
        index: Box<Expr>,
        /// The whole reference.
        span: Span,
    },
}

impl RegionRef {
    /// Where it was written.
    pub fn span(&self) -> Span {
        match self {
            RegionRef::Name(i) => i.span,
            RegionRef::Inline(r) => r.span,
            RegionRef::Indexed { span, .. } => *span,
        }
    }
}

/// A real-valued (or vector-valued) term.
#[derive(Clone, Debug, PartialEq)]
pub struct Expr {
    /// What it is.
    pub kind: ExprKind,
    /// Where.
    pub span: Span,
}

/// Time units on number literals.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Unit {
    /// Seconds.
    S,
    /// Milliseconds.
    Ms,
}

/// Binary arithmetic operators.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BinOp {
    /// `+`
    Add,
    /// `-`
    Sub,
    /// `*`
    Mul,
    /// `/`
    Div,
}

/// The kinds of term.
#[derive(Clone, Debug, PartialEq)]
pub enum ExprKind {
    /// A number, possibly with a time unit (the value is as written, not converted).
    Number {
        /// The value as written.
        value: f64,
        /// The unit, if any.
        unit: Option<Unit>,
    },
    /// A name.
    Name(Ident),
    /// `NAME[EXPR]`: a fleet member.
    Index {
        /// The fleet.
        name: Ident,
        /// The member number (from 1).
        index: Box<Expr>,
    },
    /// `NAME(ARG, ...)`: a built-in function.
    Call {
        /// The function.
        name: Ident,
        /// The arguments.
        args: Vec<Arg>,
    },
    /// `[a, b, ...]`
    Vector(Vec<Expr>),
    /// `-e`
    Neg(Box<Expr>),
    /// `a op b`
    Binary {
        /// The operator.
        op: BinOp,
        /// Where the operator is.
        op_span: Span,
        /// Left.
        lhs: Box<Expr>,
        /// Right.
        rhs: Box<Expr>,
    },
    /// `e.NAME` (`.pos`, `.vel`, `.acc`, `.x`, `.y`, `.z`).
    Field {
        /// The value accessed.
        base: Box<Expr>,
        /// The field.
        field: Ident,
    },
}

/// An argument of a call: a term or an inline region.
#[derive(Clone, Debug, PartialEq)]
pub enum Arg {
    /// A term (which may be a bare name).
    Expr(Expr),
    /// `box(..)` / `ball(..)`.
    Region(RegionExpr),
}

impl Arg {
    /// Where it was written.
    pub fn span(&self) -> Span {
        match self {
            Arg::Expr(e) => e.span,
            Arg::Region(r) => r.span,
        }
    }
}

/// A comparison operator.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CmpOp {
    /// `<` (same meaning as `<=`)
    Lt,
    /// `<=`
    Le,
    /// `>` (same meaning as `>=`)
    Gt,
    /// `>=`
    Ge,
    /// `==` (rejected by the checker)
    Eq,
    /// `!=` (rejected by the checker)
    Ne,
}

/// `[a, b]` after a temporal operator.
#[derive(Clone, Debug, PartialEq)]
pub struct Interval {
    /// Lower bound.
    pub lo: Expr,
    /// Upper bound.
    pub hi: Expr,
    /// The brackets and what is inside.
    pub span: Span,
}

/// `forall` or `exists`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Quant {
    /// Conjunction over the instances.
    Forall,
    /// Disjunction over the instances.
    Exists,
}

/// What a quantifier binds.
#[derive(Clone, Debug, PartialEq)]
pub enum Binder {
    /// `x`
    One(Ident),
    /// `pair (x, y)`
    Pair(Ident, Ident),
}

/// The set a quantifier ranges over.
#[derive(Clone, Debug, PartialEq)]
pub enum SetExpr {
    /// A fleet name.
    Fleet(Ident),
    /// `agents`: every agent and fleet member.
    All(Span),
    /// `{a, b, ...}`
    Literal(Vec<Expr>, Span),
    /// `lo..hi`: the integers from `lo` to `hi` (an index quantifier).
    Range(Box<Expr>, Box<Expr>, Span),
}

/// A formula.
#[derive(Clone, Debug, PartialEq)]
pub struct Formula {
    /// What it is.
    pub kind: FormulaKind,
    /// Where.
    pub span: Span,
}

/// The kinds of formula.
#[derive(Clone, Debug, PartialEq)]
pub enum FormulaKind {
    /// `true`
    True,
    /// `false`
    False,
    /// A named formula.
    Ref(Ident),
    /// A macro call.
    Call {
        /// The macro.
        name: Ident,
        /// The arguments.
        args: Vec<Arg>,
    },
    /// `lhs op rhs`
    Pred {
        /// Left term.
        lhs: Expr,
        /// The comparison.
        op: CmpOp,
        /// Where the comparison is.
        op_span: Span,
        /// Right term.
        rhs: Expr,
    },
    /// `x in R`
    In {
        /// The agent (as written).
        agent: Expr,
        /// The region.
        region: RegionRef,
    },
    /// `!A`
    Not(Box<Formula>),
    /// `A && B && ...` (flattened as written; parenthesised groups stay nested)
    And(Vec<Formula>),
    /// `A || B || ...`
    Or(Vec<Formula>),
    /// `A -> B`
    Implies(Box<Formula>, Box<Formula>),
    /// `A <-> B`
    Iff(Box<Formula>, Box<Formula>),
    /// `always[a, b] A`
    Always {
        /// `None` when no interval was written.
        interval: Option<Interval>,
        /// Where the operator is.
        op_span: Span,
        /// The operand.
        body: Box<Formula>,
    },
    /// `eventually[a, b] A`
    Eventually {
        /// `None` when no interval was written.
        interval: Option<Interval>,
        /// Where the operator is.
        op_span: Span,
        /// The operand.
        body: Box<Formula>,
    },
    /// `A until[a, b] B`
    Until {
        /// `None` when no interval was written.
        interval: Option<Interval>,
        /// Where the operator is.
        op_span: Span,
        /// Left operand (must hold until ...).
        lhs: Box<Formula>,
        /// Right operand (... this holds).
        rhs: Box<Formula>,
    },
    /// `forall x in S: A`, `exists pair (x, y) in S: A`, ...
    Quant {
        /// Which quantifier.
        quant: Quant,
        /// What it binds.
        binder: Binder,
        /// The set.
        set: SetExpr,
        /// The body.
        body: Box<Formula>,
    },
}
