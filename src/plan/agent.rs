//! The agent seam of FBDL: an [`Agent`] owns one vehicle's waypoints and projections and
//! does its step of Algorithm 1; an [`Exchange`] is how agents publish their waypoints and
//! read the ones they need.
//!
//! Algorithm 1 (line 6 to 8) for agent `d` of the group updated at iteration `r`, given the
//! gradient `g = ∇_{y_d} ρ̃(y[r-1])` of the smooth robustness with respect to its own
//! waypoints: `ŷ_d = Π_{Y_d}(y_d + g/α)` (one projection per axis, [`super::qp`]) and
//! `y_d ← y_d + γ (ŷ_d − y_d)`. Only the waypoints `j ≥ 1` move; `j = 0` is the start.
//!
//! The in-process planner drives every agent through [`Shared`], one flat copy of every
//! agent's waypoints; one process per vehicle needs only another [`Exchange`].

use super::active_set::Polytope;
use super::outcome::{Projections, QpFailures};
use super::qp::{AxisQp, Outcome, Projector, Rows};
use super::{PlanError, Problem};
use std::collections::HashMap;
use std::collections::hash_map::Entry;

/// One vehicle of FBDL.
pub struct Agent {
    index: usize,
    n1: usize,
    qps: Vec<AxisQp>,
    /// Waypoints, `(N+1) × 3` column-major (`y[axis (N+1) + j]`).
    y: Vec<f64>,
    /// The hover point (every waypoint at the start), same layout.
    hover: Vec<f64>,
    z: Vec<f64>,
    out: Vec<f64>,
    failures: QpFailures,
    projections: Projections,
}

impl Agent {
    /// Agent `a` of `p`, hovering at its start.
    pub fn new(p: &Problem, a: usize, projector: Projector) -> Result<Agent, PlanError> {
        let n1 = p.n1();
        let mut qps = Vec::with_capacity(3);
        for l in 0..3 {
            let qp =
                AxisQp::new(&p.map, p.starts[a][l], &p.limits[a][l], projector).map_err(|why| {
                    PlanError::InfeasibleStart {
                        agent: p.names[a].clone(),
                        why: format!("on the {} axis, {why}", ["x", "y", "z"][l]),
                    }
                })?;
            qps.push(qp);
        }
        let mut hover = vec![0.0; 3 * n1];
        for l in 0..3 {
            hover[l * n1..(l + 1) * n1].fill(p.starts[a][l]);
        }
        Ok(Agent {
            index: a,
            n1,
            qps,
            y: hover.clone(),
            hover,
            z: vec![0.0; n1 - 1],
            out: vec![0.0; n1 - 1],
            failures: QpFailures::default(),
            projections: Projections::default(),
        })
    }

    /// Makes the agents' projections hold one copy of each distinct constraint matrix
    /// ([`AxisQp::share`]): in a plan every agent and axis has the same rows (they depend on
    /// the spline map only), so a fleet of `D` reads one matrix instead of `3 D` of them,
    /// which keeps a large fleet's projections in the cache. The bounds depend on the start
    /// coordinate too: the projections of agents that start at the same coordinate on an axis
    /// (found by the bounds' bits) hold one copy of them. The same answers, bit for bit.
    pub fn share_matrices(agents: &mut [Agent]) {
        let mut distinct: Vec<(Rows, Option<Polytope>)> = Vec::new();
        let mut bounds: HashMap<Vec<u64>, (Rows, Option<Polytope>)> = HashMap::new();
        for qp in agents.iter_mut().flat_map(|a| a.qps.iter_mut()) {
            if !distinct.iter().any(|(r, p)| qp.share_with(r, p.as_ref())) {
                distinct.push(qp.matrices());
            }
            match bounds.entry(qp.bound_bits()) {
                Entry::Occupied(e) => {
                    let (r, p) = e.get();
                    qp.share_with(r, p.as_ref());
                }
                Entry::Vacant(e) => {
                    e.insert(qp.matrices());
                }
            }
        }
    }

    /// Its index in the problem.
    pub fn index(&self) -> usize {
        self.index
    }

    /// Its waypoints, `(N+1) × 3` column-major.
    pub fn waypoints(&self) -> &[f64] {
        &self.y
    }

    /// Sets its waypoints (a feasible point, e.g. the best iterate of a run).
    pub fn set_waypoints(&mut self, y: &[f64]) {
        self.y.copy_from_slice(y);
    }

    /// One step of Algorithm 1 with `gradient`, the smooth robustness's gradient with respect
    /// to its waypoints (same layout), proximal weight `alpha` and step size `gamma`. An axis
    /// whose projection fails keeps its waypoints (counted in [`Agent::take_failures`]).
    pub fn step(&mut self, gradient: &[f64], alpha: f64, gamma: f64) {
        let (n1, n) = (self.n1, self.n1 - 1);
        for l in 0..3 {
            let col = l * n1 + 1..(l + 1) * n1;
            for j in 0..n {
                self.z[j] = self.y[col.start + j] + gradient[col.start + j] / alpha;
            }
            match self.qps[l].project(&self.z, &self.y[col.clone()], &mut self.out) {
                Outcome::Solved(how) => self.projections.add(how),
                Outcome::Failed(status) => self.failures.add(&status),
            }
            for (y, yh) in self.y[col].iter_mut().zip(&self.out) {
                *y += gamma * (yh - *y);
            }
        }
    }

    /// A restart's initial point: the projection of "every waypoint at `target`" (it flies as
    /// fast as its limits allow towards it); the hover point on an axis whose projection fails.
    pub fn fly_towards(&mut self, target: [f64; 3]) {
        let n1 = self.n1;
        for (l, &goal) in target.iter().enumerate() {
            let col = l * n1 + 1..(l + 1) * n1;
            self.z.fill(goal);
            match self.qps[l].project(&self.z, &self.hover[col.clone()], &mut self.out) {
                Outcome::Solved(how) => self.projections.add(how),
                Outcome::Failed(status) => self.failures.add(&status),
            }
            self.y[col].copy_from_slice(&self.out);
        }
    }

    /// The failed projections since the last call.
    pub fn take_failures(&mut self) -> QpFailures {
        std::mem::take(&mut self.failures)
    }

    /// How its projections were solved since the last call.
    pub fn take_projections(&mut self) -> Projections {
        std::mem::take(&mut self.projections)
    }
}

/// How agents share their waypoints.
pub trait Exchange {
    /// Makes agent `a`'s waypoints (its own, after its step) known to those who need them.
    fn publish(&mut self, a: usize, waypoints: &[f64]);
    /// Agent `b`'s waypoints as last published.
    fn waypoints(&self, b: usize) -> &[f64];
}

/// The in-process [`Exchange`]: one flat copy of every agent's waypoints, laid out as
/// [`Problem::hover`].
pub struct Shared {
    y: Vec<f64>,
    per_agent: usize,
}

impl Shared {
    /// Every agent at `y0` (laid out as [`Problem::hover`]), `per_agent` values each.
    pub fn new(y0: Vec<f64>, per_agent: usize) -> Shared {
        Shared { y: y0, per_agent }
    }

    /// Every agent's waypoints, laid out as [`Problem::hover`].
    pub fn all(&self) -> &[f64] {
        &self.y
    }
}

impl Exchange for Shared {
    fn publish(&mut self, a: usize, waypoints: &[f64]) {
        self.y[a * self.per_agent..(a + 1) * self.per_agent].copy_from_slice(waypoints);
    }

    fn waypoints(&self, b: usize) -> &[f64] {
        &self.y[b * self.per_agent..(b + 1) * self.per_agent]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_row_of_uavs_shares_the_bounds_of_the_axes_it_starts_alike_on() {
        // swarm's UAVs start on a row along x, all at y = 0 and z = 1.
        let study = &crate::bench::suite("scale:16").unwrap()[0];
        let inst = crate::bench::instance(study, 1).unwrap();
        let p = Problem::new(&inst.mission, &inst.tape, inst.starts.clone()).unwrap();
        let mut fleet: Vec<Agent> = (0..p.agents())
            .map(|a| Agent::new(&p, a, Projector::ActiveSet).unwrap())
            .collect();
        let bounds = |f: &[Agent], l: usize| -> Vec<*const f64> {
            f.iter()
                .map(|a| a.qps[l].rows().bound_data().as_ptr())
                .collect()
        };
        let distinct = |v: Vec<*const f64>| {
            let mut v = v;
            v.sort();
            v.dedup();
            v.len()
        };
        let n = p.agents();
        assert!((0..3).all(|l| distinct(bounds(&fleet, l)) == n));
        Agent::share_matrices(&mut fleet);
        assert_eq!(distinct(bounds(&fleet, 0)), n, "x: every start its own");
        assert_eq!(distinct(bounds(&fleet, 1)), 1, "y: one copy");
        assert_eq!(distinct(bounds(&fleet, 2)), 1, "z: one copy");
        // (and one matrix for every agent and axis)
        let rows: Vec<*const f64> = (fleet.iter())
            .flat_map(|a| a.qps.iter().map(|q| q.rows().row_data().as_ptr()))
            .collect();
        assert_eq!(distinct(rows), 1);
    }
}
