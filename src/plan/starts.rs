//! Start positions: fixed ones checked, random ones drawn from the seed.
//!
//! A random start (`start in R except E1, E2;`) is drawn by rejection sampling, uniformly in
//! `R` minus the `except` regions, inside the workspace when there is one, and at least the
//! planner's `start_separation` (∞-norm) away from every start placed before it. Fixed starts
//! are placed first, then the random ones in agent order, all from one ChaCha8 stream seeded
//! with the seed: the same seed gives the same starts on every machine.

use super::PlanError;
use crate::sema::{Mission, Start};
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Draws per agent before giving up on a random start.
pub const MAX_DRAWS: usize = 100_000;

/// Whether `p` lies in the workspace box (closed).
pub fn in_workspace(ws: &Option<(Vector3<f64>, Vector3<f64>)>, p: &Vector3<f64>) -> bool {
    match ws {
        None => true,
        Some((lo, hi)) => (0..3).all(|l| lo[l] <= p[l] && p[l] <= hi[l]),
    }
}

/// The start of every agent, in [`Mission::agents`] order.
pub fn resolve(m: &Mission, seed: u64) -> Result<Vec<Vector3<f64>>, PlanError> {
    let ws = m.planner.workspace;
    let sep = m.planner.start_separation;
    let mut starts: Vec<Option<Vector3<f64>>> = vec![None; m.agents.len()];
    for (i, a) in m.agents.iter().enumerate() {
        if let Start::Fixed(p) = a.start {
            starts[i] = Some(p);
        }
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for (i, a) in m.agents.iter().enumerate() {
        let Start::Random { region, except } = &a.start else {
            continue;
        };
        let shape = m.regions[*region].shape;
        let (mut lo, mut hi) = shape.bounding_box();
        if let Some((wlo, whi)) = ws {
            lo = lo.sup(&wlo);
            hi = hi.inf(&whi);
        }
        let found = if (0..3).any(|l| lo[l] > hi[l]) {
            None
        } else {
            (0..MAX_DRAWS).find_map(|_| {
                let p = Vector3::from_fn(|l, _| {
                    if lo[l] == hi[l] {
                        lo[l]
                    } else {
                        rng.random_range(lo[l]..hi[l])
                    }
                });
                let ok = shape.robustness(&p) >= 0.0
                    && except
                        .iter()
                        .all(|&e| m.regions[e].shape.robustness(&p) < 0.0)
                    && in_workspace(&ws, &p)
                    && starts.iter().flatten().all(|q| (p - q).amax() >= sep);
                ok.then_some(p)
            })
        };
        match found {
            Some(p) => starts[i] = Some(p),
            None => {
                return Err(PlanError::NoStart {
                    agent: a.name.clone(),
                    why: format!(
                        "no point of its start region (outside the excepted regions{}) at least {} m from the other starts was found in {MAX_DRAWS} draws",
                        if ws.is_some() {
                            ", inside the workspace"
                        } else {
                            ""
                        },
                        sep
                    ),
                });
            }
        }
    }
    Ok(starts
        .into_iter()
        .map(|p| p.expect("every start placed"))
        .collect())
}
