//! Trajectories: the min-jerk spline model (waypoints → samples) and trajectory files.

pub mod file;
pub mod poly;
pub mod spline;

pub use file::{TrajCode, TrajError, parse};
pub use spline::SplineMap;
