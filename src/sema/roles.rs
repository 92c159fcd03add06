//! What the mission asks of each region, from the polarity of its memberships `a in R`: used
//! by the checker (a goal outside the workspace) and by the pictures (colours).

use super::mission::{Formula, FormulaKind, Mission, RegionId};

/// What the mission asks of a region, from the polarity of its memberships `a in R`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    /// Only under an even number of negations: a region to reach (or stay in).
    Reach,
    /// Only under an odd number: a region to avoid.
    Avoid,
    /// Under both.
    Both,
    /// Not in the mission formula (start regions, the arena).
    Unused,
}

impl Role {
    /// `reach`, `avoid`, `reach and avoid`, `not in the mission`.
    pub fn describe(self) -> &'static str {
        match self {
            Role::Reach => "reach",
            Role::Avoid => "avoid",
            Role::Both => "reach and avoid",
            Role::Unused => "not in the mission",
        }
    }
}

/// The role of every region of the mission, by [`RegionId`].
pub fn region_roles(m: &Mission) -> Vec<Role> {
    let mut pos = vec![false; m.regions.len()];
    let mut neg = vec![false; m.regions.len()];
    walk(&m.formula, true, &mut pos, &mut neg);
    pos.iter()
        .zip(&neg)
        .map(|(&p, &n)| match (p, n) {
            (true, false) => Role::Reach,
            (false, true) => Role::Avoid,
            (true, true) => Role::Both,
            (false, false) => Role::Unused,
        })
        .collect()
}

fn walk(f: &Formula, positive: bool, pos: &mut [bool], neg: &mut [bool]) {
    use FormulaKind::*;
    match &f.kind {
        True | False | Pred { .. } => {}
        In { region, .. } => {
            let r: RegionId = *region;
            if positive {
                pos[r.0] = true;
            } else {
                neg[r.0] = true;
            }
        }
        Not(a) => walk(a, !positive, pos, neg),
        And(xs) | Or(xs) => xs.iter().for_each(|x| walk(x, positive, pos, neg)),
        Implies(a, b) => {
            walk(a, !positive, pos, neg);
            walk(b, positive, pos, neg);
        }
        Iff(a, b) => {
            for x in [a, b] {
                walk(x, true, pos, neg);
                walk(x, false, pos, neg);
            }
        }
        Always { body, .. } | Eventually { body, .. } => walk(body, positive, pos, neg),
        Until { lhs, rhs, .. } => {
            walk(lhs, positive, pos, neg);
            walk(rhs, positive, pos, neg);
        }
    }
}
