//! Command-line values that name library types (`--solver`, `--polish`), and how the
//! planner's refusals are shown: shared by `stlc plan` and `stlc bench`.

use super::{Color, Exit};
use stlc::plan::qp::Projector;
use stlc::plan::{self, Polish, Solver};

/// `--polish` values: the library's [`Polish`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PolishArg(pub Polish);

impl clap::ValueEnum for PolishArg {
    fn value_variants<'a>() -> &'a [Self] {
        &[
            PolishArg(Polish::Never),
            PolishArg(Polish::Unsatisfied),
            PolishArg(Polish::Always),
        ]
    }

    fn to_possible_value(&self) -> Option<clap::builder::PossibleValue> {
        use clap::builder::PossibleValue;
        Some(match self.0 {
            Polish::Never => PossibleValue::new("never").help("Never: FBDL's plan as it is"),
            Polish::Unsatisfied => PossibleValue::new("unsatisfied").help(
                "Only when FBDL's plan does not satisfy the mission (a last attempt before giving up)",
            ),
            Polish::Always => PossibleValue::new("always").help("Always (for robustness)"),
        })
    }
}

/// `--solver` values: the library's [`Solver`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SolverArg(pub Solver);

impl clap::ValueEnum for SolverArg {
    fn value_variants<'a>() -> &'a [Self] {
        &[SolverArg(Solver::Fbdl), SolverArg(Solver::Centralized)]
    }

    fn to_possible_value(&self) -> Option<clap::builder::PossibleValue> {
        use clap::builder::PossibleValue;
        let help = match self.0 {
            Solver::Fbdl => {
                "Fly-by-Distributed-Logic: Algorithm 1, one convex subproblem per agent of a group"
            }
            Solver::Centralized => {
                "Centralized: every agent's waypoints at once, by --central (spectral projected \
                 gradient, or SQP), run to a local optimum"
            }
        };
        Some(PossibleValue::new(self.0.name()).help(help))
    }
}

/// `--projection` values: the library's [`Projector`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ProjectionArg(pub Projector);

impl clap::ValueEnum for ProjectionArg {
    fn value_variants<'a>() -> &'a [Self] {
        &[
            ProjectionArg(Projector::ActiveSet),
            ProjectionArg(Projector::Clarabel),
        ]
    }

    fn to_possible_value(&self) -> Option<clap::builder::PossibleValue> {
        use clap::builder::PossibleValue;
        let help = match self.0 {
            Projector::ActiveSet => {
                "Exact dual active-set method, warm-started from the last active set (clarabel \
                 only if it fails)"
            }
            Projector::Clarabel => "Clarabel's interior-point method every time (the reference)",
        };
        Some(PossibleValue::new(self.0.name()).help(help))
    }
}

/// `--central`: the centralized solver's algorithm.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CentralArg(pub plan::Algorithm);

impl clap::ValueEnum for CentralArg {
    fn value_variants<'a>() -> &'a [Self] {
        &[
            CentralArg(plan::Algorithm::Spg),
            CentralArg(plan::Algorithm::Sqp),
        ]
    }

    fn to_possible_value(&self) -> Option<clap::builder::PossibleValue> {
        use clap::builder::PossibleValue;
        let help = match self.0 {
            plan::Algorithm::Spg => {
                "Spectral projected gradient: each agent's exact projection, one tape pass per \
                 iteration"
            }
            plan::Algorithm::Sqp => {
                "Sequential quadratic programming with an L-BFGS matrix, one QP of the whole \
                 fleet per iteration (as Fly-by-Logic with IPOPT; slower)"
            }
        };
        Some(PossibleValue::new(self.0.name()).help(help))
    }
}

/// What the planner refused (a setting, said with its command-line flag; a start; ...),
/// rendered as a diagnostic; exit 2.
pub fn plan_error(e: plan::PlanError, color: Color) -> Exit {
    let d = match &e {
        plan::PlanError::Invalid { setting, rule } => stlc::diag::Diagnostic::unplaced(
            e.code(),
            format!("`--{}` {rule}", setting.replace('_', "-")),
        ),
        _ => e.diagnostic(),
    };
    super::report_plain(std::slice::from_ref(&d), color);
    super::exit_for(&[d])
}

/// `--time-budget DURATION`: seconds, written `30`, `30s`, `500ms` or `2min`; positive and
/// finite.
pub fn duration(s: &str) -> Result<f64, String> {
    let t = s.trim();
    let (num, scale) = if let Some(n) = t.strip_suffix("ms") {
        (n, 1e-3)
    } else if let Some(n) = t.strip_suffix("min") {
        (n, 60.0)
    } else if let Some(n) = t.strip_suffix('s') {
        (n, 1.0)
    } else {
        (t, 1.0)
    };
    match num.trim().parse::<f64>() {
        Ok(x) if x.is_finite() && x > 0.0 && (x * scale).is_finite() => Ok(x * scale),
        _ => Err(format!(
            "expected a positive duration such as `30s`, `500ms`, `2min` or `30` (seconds), found `{s}`"
        )),
    }
}
