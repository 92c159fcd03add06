//! What a caller asks of the planner, in the words of `stlc plan`'s options (and of the
//! Python package's keyword arguments): a [`Request`], every field optional or defaulted as
//! the command line defaults it, resolved against a checked mission into the seed and the
//! [`Method`] that [`super::solve`] runs. Both front ends build a `Request`, so a plan asked
//! for with the same options is the same plan whichever asked.

use super::central::{Algorithm, Polish, SqpSettings};
use super::qp::Projector;
use super::{
    DEFAULT_ALPHA, DEFAULT_BUDGET, DEFAULT_FINISH, DEFAULT_IMPROVE, DEFAULT_K_STEPS,
    DEFAULT_MAX_ITER, DEFAULT_PATIENCE, DEFAULT_RESTARTS, DEFAULT_THRESHOLD, Method, PlanError,
    Schedule, Settings, Solver, StepRule, invalid,
};
use crate::sema::Mission;

/// A planning request; [`Request::default`] is `stlc plan` without options.
#[derive(Clone, Debug, PartialEq)]
pub struct Request {
    /// FBDL or the centralized baseline.
    pub solver: Solver,
    /// Seed of the random starts and restarts (default: the file's `seed`, else 1).
    pub seed: Option<u64>,
    /// Iteration limit of one run (default: 2000 for FBDL and the centralized solver's SPG,
    /// 500 for its SQP).
    pub max_iter: Option<usize>,
    /// FBDL stops when the best robustness has not grown by more than `threshold` in this
    /// many iterations.
    pub patience: usize,
    /// See `patience`, m.
    pub threshold: f64,
    /// FBDL's proximal weight `α`.
    pub alpha: f64,
    /// Multi-start, both solvers: runs from random feasible points after an unsatisfied run.
    pub restarts: usize,
    /// Improvement restarts, both solvers: runs from random feasible points after the
    /// mission is satisfied, keeping the best plan ([`Settings::improve`]).
    pub improve: usize,
    /// Sweeps of the finishing phase, both solvers ([`Settings::finish`]).
    pub finish: usize,
    /// FBDL continuation on `k` (× 4 per step) after an unsatisfied run.
    pub k_steps: usize,
    /// When the centralized solver polishes FBDL's plan.
    pub polish: Polish,
    /// The centralized solver's algorithm (its own runs and the polish).
    pub central: Algorithm,
    /// FBDL: iterations of all runs together.
    pub budget: usize,
    /// FBDL: how the projections are solved.
    pub projector: Projector,
    /// A constant step size instead of the paper's `0.99^r + 0.001`.
    pub gamma: Option<f64>,
    /// The smoothing constant (default: the file's `k`, else [`crate::ir::DEFAULT_K`]).
    pub k: Option<f64>,
    /// FBDL: the number of agent groups (default: the two halves of a fleet, else one group
    /// per agent).
    pub groups: Option<usize>,
    /// FBDL: consecutive iterations per group.
    pub block: usize,
    /// FBDL: threads for the agents of a group and the evaluation (default: all cores); the plan does not
    /// depend on it.
    pub threads: Option<usize>,
    /// Anytime planning: seconds to spend improving the plan ([`Settings::time_budget`]).
    pub time_budget: Option<f64>,
}

impl Default for Request {
    fn default() -> Self {
        Request {
            solver: Solver::Fbdl,
            seed: None,
            max_iter: None,
            patience: DEFAULT_PATIENCE,
            threshold: DEFAULT_THRESHOLD,
            alpha: DEFAULT_ALPHA,
            restarts: DEFAULT_RESTARTS,
            improve: DEFAULT_IMPROVE,
            finish: DEFAULT_FINISH,
            k_steps: DEFAULT_K_STEPS,
            polish: Polish::Unsatisfied,
            central: Algorithm::Spg,
            budget: DEFAULT_BUDGET,
            projector: Projector::ActiveSet,
            gamma: None,
            k: None,
            groups: None,
            block: 1,
            threads: None,
            time_budget: None,
        }
    }
}

impl Request {
    /// The seed used for mission `m`.
    pub fn seed(&self, m: &Mission) -> u64 {
        self.seed.or(m.planner.seed).unwrap_or(1)
    }

    /// The smoothing constant used for mission `m`.
    pub fn k(&self, m: &Mission) -> f64 {
        self.k.or(m.planner.k).unwrap_or(crate::ir::DEFAULT_K)
    }

    /// Checks every setting that does not depend on the mission, so that a bad option is
    /// refused before a file is read.
    pub fn validate(&self) -> Result<(), PlanError> {
        let k = self.k.unwrap_or(crate::ir::DEFAULT_K);
        self.checked(k, 1).map(|_| ())
    }

    /// FBDL's and the centralized solver's settings for `k` and `seed`, every range checked.
    fn checked(&self, k: f64, seed: u64) -> Result<(Settings, SqpSettings), PlanError> {
        let (settings, sqp) = self.settings(k, seed);
        settings.validate()?;
        sqp.validate()?;
        if self.block == 0 {
            invalid("block", "must be at least 1")?;
        }
        if self.threads == Some(0) {
            invalid("threads", "must be at least 1")?;
        }
        if self.groups == Some(0) {
            invalid("groups", "must be at least 1")?;
        }
        Ok((settings, sqp))
    }

    /// The method (solver and every setting) for mission `m`.
    pub fn method(&self, m: &Mission) -> Result<Method, PlanError> {
        let (settings, sqp) = self.checked(self.k(m), self.seed(m))?;
        let agents = m.agents.len();
        let schedule = match self.groups {
            None => Schedule {
                block: self.block,
                ..Schedule::default_for(m)
            },
            Some(g) if g >= 1 && g <= agents => Schedule::split(agents, g, self.block),
            Some(g) => {
                return Err(PlanError::Invalid {
                    setting: "groups",
                    rule: format!("must be between 1 and {agents} (the agents), found {g}"),
                });
            }
        };
        Ok(match self.solver {
            Solver::Fbdl => Method::Fbdl {
                settings,
                schedule,
                polish: self.polish,
                sqp,
            },
            Solver::Centralized => Method::Centralized(sqp),
        })
    }

    /// FBDL's settings and the centralized solver's (its own run, or the polish).
    fn settings(&self, k: f64, seed: u64) -> (Settings, SqpSettings) {
        let max_iter = self.max_iter.unwrap_or(match self.solver {
            Solver::Fbdl => DEFAULT_MAX_ITER,
            Solver::Centralized => self.central.default_max_iter(),
        });
        let settings = Settings {
            k,
            alpha: self.alpha,
            step: self.gamma.map_or(StepRule::Paper, StepRule::Constant),
            max_iter,
            budget: self.budget,
            patience: self.patience,
            threshold: self.threshold,
            threads: self.threads.unwrap_or(0),
            restarts: self.restarts,
            improve: self.improve,
            seed,
            k_steps: self.k_steps,
            projector: self.projector,
            finish: self.finish,
            time_budget: self.time_budget,
        };
        let sqp = SqpSettings {
            algorithm: self.central,
            k,
            max_iter: match self.solver {
                Solver::Centralized => max_iter,
                Solver::Fbdl => self.central.default_max_iter(),
            },
            time_budget: self.time_budget,
            finish: self.finish,
            restarts: self.restarts,
            improve: self.improve,
            seed,
            ..SqpSettings::default()
        };
        (settings, sqp)
    }
}
