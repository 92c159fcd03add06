//! Pictures of a plan: the SVG of `stlc plot` ([`svg::plot`]) and the self-contained 3-D
//! playback page of `stlc view` ([`view::page`]).
//!
//! Pure, like the rest of the library: both take a [`PlanDoc`] (a plan.json read by
//! [`PlanDoc::parse`]) and the checked mission it was planned for, and return text.

use crate::sema::{Mission, RegionId, Shape};
use serde::Deserialize;

pub mod svg;
pub mod view;

/// A problem with a plan file, or a plan that does not fit its mission.
#[derive(Clone, Debug, PartialEq)]
pub struct VizError {
    /// What is wrong, naming the place in the file (`agents[1].v[17]`) when there is one.
    pub message: String,
    /// Line and column (from 1) where the JSON could not be read.
    pub position: Option<(usize, usize)>,
}

impl std::fmt::Display for VizError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.position {
            Some((l, c)) => write!(f, "{l}:{c}: {}", self.message),
            None => f.write_str(&self.message),
        }
    }
}

fn err(message: impl Into<String>) -> VizError {
    VizError {
        message: message.into(),
        position: None,
    }
}

/// Robustness values as plan.json writes them: a number, or `"inf"` / `"-inf"` for a mission
/// that holds (or fails) whatever the trajectory (JSON has no infinities).
pub mod extended {
    use serde::{Deserialize, Deserializer, de::Error};

    /// A number, or the strings `"inf"`, `"+inf"`, `"-inf"`.
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Ext {
        Num(f64),
        Text(String),
    }

    fn to_f64<E: Error>(e: Ext) -> Result<f64, E> {
        match e {
            Ext::Num(x) => Ok(x),
            Ext::Text(t) => match t.as_str() {
                "inf" | "+inf" => Ok(f64::INFINITY),
                "-inf" => Ok(f64::NEG_INFINITY),
                _ => Err(E::custom(format!(
                    "expected a number, \"inf\" or \"-inf\", found \"{t}\""
                ))),
            },
        }
    }

    /// Reads one robustness value.
    pub fn f64<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        to_f64(Ext::deserialize(d)?)
    }

    /// Reads an optional robustness value (`null` or absent is `None`).
    pub fn option<'de, D: Deserializer<'de>>(d: D) -> Result<Option<f64>, D::Error> {
        Option::<Ext>::deserialize(d)?.map(to_f64).transpose()
    }

    /// How plan.json writes a robustness value: a number when finite, else `"inf"` or
    /// `"-inf"` (`null` for NaN, which no evaluation produces).
    pub fn to_json(x: f64) -> serde_json::Value {
        if x.is_finite() {
            serde_json::Value::from(x)
        } else if x.is_nan() {
            serde_json::Value::Null
        } else if x > 0.0 {
            "inf".into()
        } else {
            "-inf".into()
        }
    }
}

/// One agent of a plan file.
#[derive(Clone, Debug, PartialEq, Deserialize)]
pub struct Track {
    /// `uav[1]`, ...
    pub name: String,
    /// The start (defaults to the first position sample).
    #[serde(default)]
    pub start: Option<[f64; 3]>,
    /// Waypoints `p^0 .. p^N`, one every `tau` (empty when the file has none).
    #[serde(default)]
    pub waypoints: Vec<[f64; 3]>,
    /// Positions, one every `dt`.
    pub p: Vec<[f64; 3]>,
    /// Velocities (empty when the file has none).
    #[serde(default)]
    pub v: Vec<[f64; 3]>,
    /// Accelerations (empty when the file has none).
    #[serde(default)]
    pub a: Vec<[f64; 3]>,
}

/// One iterate of a plan's history.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
pub struct Iterate {
    /// Iteration.
    pub iter: usize,
    /// Exact robustness.
    #[serde(deserialize_with = "extended::f64")]
    pub robustness: f64,
    /// Smooth robustness.
    #[serde(deserialize_with = "extended::f64")]
    pub smooth_robustness: f64,
}

/// A plan.json as written by `stlc plan` (any trajectory file with `dt` and `agents` works;
/// the other keys are optional).
#[derive(Clone, Debug, PartialEq, Deserialize)]
pub struct PlanDoc {
    /// The mission file the plan was made for, as given to `stlc plan`.
    #[serde(default)]
    pub spec: Option<String>,
    /// `fbdl` or `centralized`.
    #[serde(default)]
    pub solver: Option<String>,
    /// Exact robustness of the plan.
    #[serde(default, deserialize_with = "extended::option")]
    pub robustness: Option<f64>,
    /// Smooth robustness of the plan.
    #[serde(default, deserialize_with = "extended::option")]
    pub smooth_robustness: Option<f64>,
    /// Whether the plan satisfies its mission.
    #[serde(default)]
    pub satisfied: Option<bool>,
    /// `false` when planning was cut short (a lost peer, an interrupt).
    #[serde(default)]
    pub complete: Option<bool>,
    /// Sampling time, s.
    pub dt: f64,
    /// Segment length, s.
    #[serde(default)]
    pub tau: Option<f64>,
    /// The agents.
    pub agents: Vec<Track>,
    /// Every iterate's robustness.
    #[serde(default)]
    pub history: Vec<Iterate>,
}

impl PlanDoc {
    /// Reads a plan file. Non-finite numbers cannot be written in JSON; ragged lists, a
    /// non-positive `dt`, and an empty plan are errors.
    pub fn parse(json: &str) -> Result<PlanDoc, VizError> {
        let doc: PlanDoc = serde_json::from_str(json).map_err(|e| VizError {
            message: e.to_string(),
            position: Some((e.line(), e.column())),
        })?;
        if !(doc.dt.is_finite() && doc.dt > 0.0) {
            return Err(err(format!("`dt` must be positive, found {}", doc.dt)));
        }
        if doc.agents.is_empty() {
            return Err(err("`agents` is empty"));
        }
        let n = doc.agents[0].p.len();
        for (i, t) in doc.agents.iter().enumerate() {
            if t.p.is_empty() {
                return Err(err(format!("agents[{i}].p is empty")));
            }
            if t.p.len() != n {
                return Err(err(format!(
                    "agents[{i}].p has {} samples, agents[0].p has {n}",
                    t.p.len()
                )));
            }
            for (key, list) in [("v", &t.v), ("a", &t.a)] {
                if !list.is_empty() && list.len() != n {
                    return Err(err(format!(
                        "agents[{i}].{key} has {} samples, agents[{i}].p has {n}",
                        list.len()
                    )));
                }
            }
            if doc.agents[..i].iter().any(|o| o.name == t.name) {
                return Err(err(format!("agent `{}` is given twice", t.name)));
            }
        }
        Ok(doc)
    }

    /// The number of samples per signal.
    pub fn samples(&self) -> usize {
        self.agents[0].p.len()
    }

    /// The first iteration whose exact robustness is positive.
    pub fn first_satisfied(&self) -> Option<usize> {
        self.history
            .iter()
            .find(|h| h.robustness > 0.0)
            .map(|h| h.iter)
    }

    /// For each track, the mission's agent of the same name. A plan sampled at another `dt`
    /// than the mission's does not fit it (as `stlc eval` says too).
    pub fn match_agents(&self, m: &Mission) -> Result<Vec<usize>, VizError> {
        let dt = m.planner.dt;
        if (self.dt - dt).abs() > 1e-9 * dt.max(1.0) {
            return Err(err(format!(
                "the plan is sampled every {} s but the mission every {dt} s: it was made for another mission",
                self.dt
            )));
        }
        self.agents
            .iter()
            .map(|t| {
                m.agents
                    .iter()
                    .position(|a| a.name == t.name)
                    .ok_or_else(|| {
                        err(format!(
                            "the plan's agent `{}` is not in the mission (it has {})",
                            t.name,
                            m.agents
                                .iter()
                                .map(|a| format!("`{}`", a.name))
                                .collect::<Vec<_>>()
                                .join(", ")
                        ))
                    })
            })
            .collect()
    }
}

pub use crate::sema::roles::{Role, region_roles};

/// A region's display name: its name, or `region #i` for an inline one.
pub fn region_name(m: &Mission, r: RegionId) -> String {
    m.regions[r]
        .name
        .clone()
        .unwrap_or_else(|| format!("region #{}", r + 1))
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
