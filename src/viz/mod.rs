//! Pictures of a plan: the SVG of `stlc plot` ([`svg::plot`]) and the self-contained 3-D
//! playback page of `stlc view` ([`view::page`]).
//!
//! Pure, like the rest of the library: both take a [`PlanDoc`] (a plan.json read by
//! [`PlanDoc::parse`]) and the checked mission it was planned for, and return text.

use crate::sema::{Mission, RegionId, Shape};

pub mod svg;
pub mod view;

pub use crate::traj::plan_file::{
    Iterate, PlanFile as PlanDoc, PlanFileError as VizError, Track, extended,
};

pub(crate) fn err(message: impl Into<String>) -> VizError {
    VizError {
        message: message.into(),
        position: None,
    }
}

pub use crate::sema::roles::{Role, region_roles};

/// A region's display name: its name, or `region #i` for an inline one.
pub fn region_name(m: &Mission, r: RegionId) -> String {
    m.regions[r]
        .name
        .clone()
        .unwrap_or_else(|| format!("region #{}", r.0 + 1))
}

/// Whether region `r` is the planner's workspace box.
pub fn is_workspace(m: &Mission, r: RegionId) -> bool {
    match (m.regions[r].shape, m.planner.workspace) {
        (Shape::Box { lo, hi }, Some((wlo, whi))) => lo == wlo && hi == whi,
        _ => false,
    }
}

/// Agent colours (Tableau 10), cycled.
pub const PALETTE: [(u8, u8, u8); 10] = [
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (127, 127, 127),
    (188, 189, 34),
    (23, 190, 207),
];

/// The fill colour of a region of role `r`.
pub fn role_color(r: Role) -> (u8, u8, u8) {
    match r {
        Role::Reach => (46, 160, 67),
        Role::Avoid => (207, 34, 46),
        Role::Both => (191, 135, 0),
        Role::Unused => (150, 150, 150),
    }
}
