//! The checked mission: names resolved, params folded, macros and quantifiers expanded.
//!
//! This is what every later phase (tape lowering, planner) consumes. Nothing in it refers to
//! the syntax tree; spans point back into the source for diagnostics.

use crate::span::Span;
use nalgebra::Vector3;

/// Index of an agent in [`Mission::agents`] (and in the signal buffer).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct AgentId(pub usize);

/// Index of a region in [`Mission::regions`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct RegionId(pub usize);

impl AgentId {
    /// The index.
    pub fn index(self) -> usize {
        self.0
    }
}

impl RegionId {
    /// The index.
    pub fn index(self) -> usize {
        self.0
    }
}

impl std::ops::Index<AgentId> for Vec<Agent> {
    type Output = Agent;
    fn index(&self, a: AgentId) -> &Agent {
        &self[a.0]
    }
}

impl std::ops::Index<RegionId> for Vec<Region> {
    type Output = Region;
    fn index(&self, r: RegionId) -> &Region {
        &self[r.0]
    }
}

/// A checked mission file.
#[derive(Clone, Debug, PartialEq)]
pub struct Mission {
    /// Every agent, fleets expanded to their members (`uav[1]` .. `uav[n]`), in file order.
    pub agents: Vec<Agent>,
    /// The fleets, with their (possibly overridden) sizes.
    pub fleets: Vec<Fleet>,
    /// Every region: the named ones in file order, then inline ones in order of use.
    pub regions: Vec<Region>,
    /// The planner settings, defaults filled in.
    pub planner: Planner,
    /// The objective, with macros and quantifiers expanded and `&&`/`||` flattened.
    pub formula: Formula,
    /// `hrz` of LANGUAGE.md, in seconds.
    pub horizon: f64,
    /// `N = max(1, ceil(hrz / tau))`.
    pub segments: usize,
    /// `N * tau / dt + 1` samples per signal, at `t_k = k * dt`.
    pub samples: usize,
}

/// A fleet `NAME[n]`.
#[derive(Clone, Debug, PartialEq)]
pub struct Fleet {
    /// The name.
    pub name: String,
    /// The number of members.
    pub size: usize,
    /// The first member's index in [`Mission::agents`]; members are contiguous.
    pub first: usize,
    /// The fleet's item in the source.
    pub span: Span,
}

/// Per-axis bounds `[lo, hi]` (the same on x, y and z).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bounds {
    /// Lower bound (≤ 0).
    pub lo: f64,
    /// Upper bound (≥ 0).
    pub hi: f64,
}

/// Where an agent starts.
#[derive(Clone, Debug, PartialEq)]
pub enum Start {
    /// `start = [x, y, z];`
    Fixed(Vector3<f64>),
    /// `start in R except E1, E2;`: drawn uniformly from `region` minus the `except` regions,
    /// from the planner's seed.
    Random {
        /// Where to draw from.
        region: RegionId,
        /// Where not to.
        except: Vec<RegionId>,
    },
}

/// One vehicle.
#[derive(Clone, Debug, PartialEq)]
pub struct Agent {
    /// `a` for `agent a`, `uav[2]` for the second member of `fleet uav`.
    pub name: String,
    /// The fleet it belongs to (index into [`Mission::fleets`]).
    pub fleet: Option<usize>,
    /// Its start.
    pub start: Start,
    /// Velocity bounds per axis, m/s.
    pub vel: Bounds,
    /// Acceleration bounds per axis, m/s².
    pub acc: Bounds,
    /// The agent's (or fleet's) item.
    pub span: Span,
}

/// A region of space.
#[derive(Clone, Debug, PartialEq)]
pub struct Region {
    /// The name, `None` for one written inline.
    pub name: Option<String>,
    /// The shape.
    pub shape: Shape,
    /// Where it was defined.
    pub span: Span,
}

/// The shapes of [`Region`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shape {
    /// Axis-aligned box.
    Box {
        /// Lower corner.
        lo: Vector3<f64>,
        /// Upper corner.
        hi: Vector3<f64>,
    },
    /// Euclidean ball.
    Ball {
        /// Centre.
        center: Vector3<f64>,
        /// Radius (> 0).
        radius: f64,
    },
}

impl Shape {
    /// Signed robustness of membership of `p` (LANGUAGE.md "Meaning").
    pub fn robustness(&self, p: &Vector3<f64>) -> f64 {
        match self {
            Shape::Box { lo, hi } => (0..3)
                .map(|l| (p[l] - lo[l]).min(hi[l] - p[l]))
                .fold(f64::INFINITY, f64::min),
            Shape::Ball { center, radius } => radius - (p - center).norm(),
        }
    }

    /// Whether the shape contains the whole box `[lo, hi]`.
    pub fn covers(&self, lo: &Vector3<f64>, hi: &Vector3<f64>) -> bool {
        match *self {
            Shape::Box { lo: a, hi: b } => (0..3).all(|l| a[l] <= lo[l] && hi[l] <= b[l]),
            Shape::Ball { center, radius } => (0..8).all(|corner| {
                let p = Vector3::from_fn(|l, _| if corner >> l & 1 == 1 { hi[l] } else { lo[l] });
                (p - center).norm() <= radius
            }),
        }
    }

    /// The smallest axis-aligned box containing the shape.
    pub fn bounding_box(&self) -> (Vector3<f64>, Vector3<f64>) {
        match *self {
            Shape::Box { lo, hi } => (lo, hi),
            Shape::Ball { center, radius } => {
                let r = Vector3::repeat(radius);
                (center - r, center + r)
            }
        }
    }
}

/// Planner settings (`planner { ... }`), defaults filled in.
#[derive(Clone, Debug, PartialEq)]
pub struct Planner {
    /// Spline segment length, s (default 1).
    pub tau: f64,
    /// Sampling time, s (default 0.05).
    pub dt: f64,
    /// Default velocity bounds (default [-0.75, 0.75]).
    pub vel: Bounds,
    /// Default acceleration bounds (default [-1, 1]).
    pub acc: Bounds,
    /// Box every sampled position must stay in (default: none).
    pub workspace: Option<(Vector3<f64>, Vector3<f64>)>,
    /// Smoothing constant of the smooth robustness, if the file sets one.
    pub k: Option<f64>,
    /// Seed for random starts and the planner, if the file sets one.
    pub seed: Option<u64>,
    /// Minimum ∞-norm distance between random starts, m (default 0.3).
    pub start_separation: f64,
}

impl Default for Planner {
    fn default() -> Self {
        Planner {
            tau: 1.0,
            dt: 0.05,
            vel: Bounds {
                lo: -0.75,
                hi: 0.75,
            },
            acc: Bounds { lo: -1.0, hi: 1.0 },
            workspace: None,
            k: None,
            seed: None,
            start_separation: 0.3,
        }
    }
}

/// Which signal of an agent.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Signal {
    /// Position, m.
    Pos,
    /// Velocity, m/s.
    Vel,
    /// Acceleration, m/s².
    Acc,
}

impl Signal {
    /// `pos`, `vel` or `acc`.
    pub fn name(self) -> &'static str {
        match self {
            Signal::Pos => "pos",
            Signal::Vel => "vel",
            Signal::Acc => "acc",
        }
    }
}

/// A coordinate axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Axis {
    /// x
    X = 0,
    /// y
    Y = 1,
    /// z
    Z = 2,
}

impl Axis {
    /// All three, in order.
    pub const ALL: [Axis; 3] = [Axis::X, Axis::Y, Axis::Z];

    /// `x`, `y` or `z`.
    pub fn name(self) -> &'static str {
        ["x", "y", "z"][self as usize]
    }
}

/// A real-valued term (vectors are expanded to their three components).
#[derive(Clone, Debug, PartialEq)]
pub struct Term {
    /// What it is.
    pub kind: TermKind,
    /// Where it came from.
    pub span: Span,
}

/// The kinds of [`Term`].
#[derive(Clone, Debug, PartialEq)]
pub enum TermKind {
    /// A constant (params folded).
    Const(f64),
    /// One component of an agent's signal.
    Signal {
        /// The agent.
        agent: AgentId,
        /// Which signal.
        signal: Signal,
        /// Which component.
        axis: Axis,
    },
    /// `a + b`
    Add(Box<Term>, Box<Term>),
    /// `a - b`
    Sub(Box<Term>, Box<Term>),
    /// `c * a` with a constant `c`
    Scale(f64, Box<Term>),
    /// `-a`
    Neg(Box<Term>),
    /// `abs(a)`
    Abs(Box<Term>),
    /// `min(a, b, ...)`
    Min(Vec<Term>),
    /// `max(a, b, ...)`
    Max(Vec<Term>),
    /// `norm(v)`, Euclidean, of the three components
    Norm(Box<[Term; 3]>),
    /// `norm_inf(v)` of the three components
    NormInf(Box<[Term; 3]>),
}

/// Comparison of a predicate (`<` is `<=`, `>` is `>=`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Cmp {
    /// `lhs >= rhs`: robustness `lhs - rhs`.
    Ge,
    /// `lhs <= rhs`: robustness `rhs - lhs`.
    Le,
}

/// A checked formula.
#[derive(Clone, Debug, PartialEq)]
pub struct Formula {
    /// What it is.
    pub kind: FormulaKind,
    /// Where it came from (inside a macro body for expanded macros).
    pub span: Span,
}

/// The kinds of [`Formula`]. Interval bounds are in seconds.
#[derive(Clone, Debug, PartialEq)]
pub enum FormulaKind {
    /// `true`: robustness +∞.
    True,
    /// `false`: robustness −∞.
    False,
    /// `lhs >= rhs` or `lhs <= rhs`.
    Pred {
        /// Left term.
        lhs: Term,
        /// The comparison.
        op: Cmp,
        /// Right term.
        rhs: Term,
    },
    /// `agent in region`.
    In {
        /// The agent.
        agent: AgentId,
        /// The region.
        region: RegionId,
    },
    /// `!A`
    Not(Box<Formula>),
    /// n-ary conjunction (no child is itself an `And`).
    And(Vec<Formula>),
    /// n-ary disjunction (no child is itself an `Or`).
    Or(Vec<Formula>),
    /// `A -> B`
    Implies(Box<Formula>, Box<Formula>),
    /// `A <-> B`
    Iff(Box<Formula>, Box<Formula>),
    /// `always[lo, hi] A`
    Always {
        /// Lower bound, s.
        lo: f64,
        /// Upper bound, s.
        hi: f64,
        /// Operand.
        body: Box<Formula>,
    },
    /// `eventually[lo, hi] A`
    Eventually {
        /// Lower bound, s.
        lo: f64,
        /// Upper bound, s.
        hi: f64,
        /// Operand.
        body: Box<Formula>,
    },
    /// `A until[lo, hi] B`
    Until {
        /// Lower bound, s.
        lo: f64,
        /// Upper bound, s.
        hi: f64,
        /// Must hold from `t` up to and including the instant `B` is met.
        lhs: Box<Formula>,
        /// Must hold at some instant of `t + [lo, hi]`.
        rhs: Box<Formula>,
    },
}

impl Formula {
    /// `hrz` of LANGUAGE.md "Meaning", in seconds.
    pub fn horizon(&self) -> f64 {
        use FormulaKind::*;
        match &self.kind {
            True | False | Pred { .. } | In { .. } => 0.0,
            Not(a) => a.horizon(),
            And(xs) | Or(xs) => xs.iter().map(Formula::horizon).fold(0.0, f64::max),
            Implies(a, b) | Iff(a, b) => a.horizon().max(b.horizon()),
            Always { hi, body, .. } | Eventually { hi, body, .. } => hi + body.horizon(),
            Until { hi, lhs, rhs, .. } => hi + lhs.horizon().max(rhs.horizon()),
        }
    }

    /// Number of formula nodes (predicates and memberships included, terms not).
    pub fn size(&self) -> usize {
        use FormulaKind::*;
        1 + match &self.kind {
            True | False | Pred { .. } | In { .. } => 0,
            Not(a) | Always { body: a, .. } | Eventually { body: a, .. } => a.size(),
            And(xs) | Or(xs) => xs.iter().map(Formula::size).sum(),
            Implies(a, b) | Iff(a, b) | Until { lhs: a, rhs: b, .. } => a.size() + b.size(),
        }
    }
}
