//! Trajectories: the min-jerk spline model (waypoints → samples), trajectory files and plan.json.

pub mod file;
pub mod plan_file;
pub mod poly;
pub mod spline;

pub use file::{Arrays, TrajError, agent_count, from_arrays, parse};
pub use plan_file::{LowestTerm, PlanFile, ProjectionCounts, StartsFile};
pub use spline::SplineMap;
