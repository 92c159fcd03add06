//! plan.json and the starts file: the library's one type for each ([`PlanFile`],
//! [`StartsFile`]). `stlc plan` writes a [`PlanFile`] (built by `plan::file`); `eval`, `plot`,
//! `view`, `export` and `bench` read it with [`PlanFile::parse`]. docs/cli.md's schema is
//! checked against it by a test.

use crate::sema::Mission;
use serde::{Deserialize, Serialize};

/// A problem with a plan file, or a plan that does not fit its mission.
#[derive(Clone, Debug, PartialEq)]
pub struct PlanFileError {
    /// What is wrong, naming the place in the file (`agents[1].v[17]`) when there is one.
    pub message: String,
    /// Line and column (from 1) where the JSON could not be read.
    pub position: Option<(usize, usize)>,
}

impl PlanFileError {
    /// As a diagnostic (`stlc::plan-file`) against the file's `text`.
    pub fn diagnostic(&self, text: &str) -> crate::diag::Diagnostic {
        crate::diag::in_file(
            crate::diag::Code::PlanFile,
            &self.message,
            self.position,
            text,
        )
    }
}

impl std::fmt::Display for PlanFileError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.position {
            Some((l, c)) => write!(f, "{l}:{c}: {}", self.message),
            None => f.write_str(&self.message),
        }
    }
}

fn err(message: impl Into<String>) -> PlanFileError {
    PlanFileError {
        message: message.into(),
        position: None,
    }
}

/// Robustness values as plan.json writes them: a number, or `"inf"` / `"-inf"` for a mission
/// that holds (or fails) whatever the trajectory (JSON has no infinities).
pub mod extended {
    use serde::{Deserialize, Deserializer, Serialize, Serializer, de::Error};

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

    /// Writes one robustness value (see [`to_json`]).
    pub fn write<S: Serializer>(x: &f64, s: S) -> Result<S::Ok, S::Error> {
        to_json(*x).serialize(s)
    }

    /// Writes an optional robustness value (`null` for `None`).
    pub fn write_option<S: Serializer>(x: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
        x.map_or(serde_json::Value::Null, to_json).serialize(s)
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

/// One agent of a plan file. (Fields in alphabetical order: the order they are written in.)
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
pub struct Track {
    /// Accelerations (empty when the file has none).
    #[serde(default)]
    pub a: Vec<[f64; 3]>,
    /// `uav[1]`, ...
    pub name: String,
    /// Positions, one every `dt`.
    pub p: Vec<[f64; 3]>,
    /// The start (defaults to the first position sample).
    #[serde(default)]
    pub start: Option<[f64; 3]>,
    /// Velocities (empty when the file has none).
    #[serde(default)]
    pub v: Vec<[f64; 3]>,
    /// Waypoints `p^0 .. p^N`, one every `tau` (empty when the file has none).
    #[serde(default)]
    pub waypoints: Vec<[f64; 3]>,
}

/// A term of the mission's top-level conjunction at its lowest (plan.json's `lowest`).
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
pub struct LowestTerm {
    /// The agents it reads.
    pub agents: Vec<String>,
    /// Its exact robustness on the plan.
    #[serde(deserialize_with = "extended::f64", serialize_with = "extended::write")]
    pub robustness: f64,
    /// The checked formula, printed.
    pub term: String,
    /// Its critical time: when that value is attained, s.
    pub time_s: f64,
}

impl LowestTerm {
    /// The `n` lowest terms after the last (whole) exact pass of `ev`, lowest first
    /// ([`crate::ir::eval::lowest_conjuncts`]), with the tape's agent names and sample times.
    pub fn list(ev: &crate::ir::Evaluator, n: usize) -> Vec<LowestTerm> {
        let tape = ev.tape();
        crate::ir::eval::lowest_conjuncts(ev, n)
            .into_iter()
            .map(|l| LowestTerm {
                agents: l
                    .agents
                    .iter()
                    .map(|a| tape.agent_names()[a.0].clone())
                    .collect(),
                robustness: l.value,
                term: l.conjunct.text.clone(),
                time_s: l.sample as f64 * tape.dt(),
            })
            .collect()
    }
}

/// One iterate of a plan's history.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize, Serialize)]
pub struct Iterate {
    /// Iteration.
    pub iter: usize,
    /// Exact robustness.
    #[serde(deserialize_with = "extended::f64", serialize_with = "extended::write")]
    pub robustness: f64,
    /// Smooth robustness.
    #[serde(deserialize_with = "extended::f64", serialize_with = "extended::write")]
    pub smooth_robustness: f64,
    /// Wall-clock time since the start of the solve, s.
    #[serde(default)]
    pub time_s: f64,
}

/// One phase of the solve that made a plan (FBDL, then perhaps the centralized polish).
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
pub struct PhaseRecord {
    /// Iterations of the phase.
    pub iterations: usize,
    /// The best exact robustness when it stopped.
    #[serde(deserialize_with = "extended::f64", serialize_with = "extended::write")]
    pub robustness: f64,
    /// `fbdl` or `centralized`.
    pub solver: String,
    /// Why it stopped (`Stalled`, `MaxIter`, `Budget`, `Converged`, `LineSearch`,
    /// `SolverFailed`).
    pub stop: String,
    /// Its wall-clock time, s.
    pub time_s: f64,
}

/// What the agents of a distributed plan said to each other (`distributed` in plan.json).
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
pub struct Distributed {
    /// Per agent, in the mission's order.
    pub agents: Vec<AgentTraffic>,
    /// `conjunction` (agents hear the agents they share a term with) or `whole mission` (the
    /// top level is not a conjunction: everyone it mentions hears everyone).
    pub coupling: String,
    /// The agent that was lost and why, when one was.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lost: Option<String>,
    /// The mission id in the key expressions (16 hex digits).
    pub mission: String,
    /// Messages and bytes per agent per iteration, averaged over agents and iterations.
    pub per_agent_per_iteration: Traffic,
}

/// Messages and bytes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Deserialize, Serialize)]
pub struct Traffic {
    /// Bytes (encoded messages).
    pub bytes: f64,
    /// Messages.
    pub messages: f64,
}

/// One agent's messages in a distributed plan.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
pub struct AgentTraffic {
    /// Messages dropped: not decodable, another mission's, from an agent it is not coupled
    /// with.
    pub dropped: std::collections::BTreeMap<String, u64>,
    /// The agents whose waypoints it received (it is coupled with them).
    pub heard: Vec<String>,
    /// The agent.
    pub name: String,
    /// Received and used, by kind (`waypoints`, `terms`, `halt`).
    pub received: std::collections::BTreeMap<String, Traffic>,
    /// Sent, by kind.
    pub sent: std::collections::BTreeMap<String, Traffic>,
}

/// How FBDL's projections were solved (see [`crate::plan::Projections`]).
#[derive(Clone, Debug, Default, PartialEq, Eq, Deserialize, Serialize)]
pub struct ProjectionCounts {
    /// By the active-set method.
    pub active_set: usize,
    /// By clarabel (`--projection clarabel`).
    pub clarabel: usize,
    /// Active-set failures that clarabel then solved, by failure.
    pub fallbacks: std::collections::BTreeMap<String, usize>,
    /// Inside the polytope already: no solve.
    pub inside: usize,
}

/// plan.json: what `stlc plan --out` writes, and what `eval`, `plot`, `view`, `export` and
/// the starts reader read. Any trajectory file with `dt` and `agents` reads as one (the
/// other keys are optional). Fields are in alphabetical order, the order they are written in.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
pub struct PlanFile {
    /// The agents.
    pub agents: Vec<Track>,
    /// FBDL's proximal weight (`null` for the centralized solver).
    #[serde(
        default,
        skip_serializing_if = "is_absent",
        deserialize_with = "present"
    )]
    pub alpha: Option<Option<f64>>,
    /// The iteration the plan comes from.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub best_iteration: Option<usize>,
    /// `false` when planning was cut short (a lost peer, an interrupt).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub complete: Option<bool>,
    /// The bound `δ` at the plan's `k`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub delta: Option<f64>,
    /// How a distributed plan (`stlc plan --distributed`) communicated.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub distributed: Option<Distributed>,
    /// Sampling time, s.
    pub dt: f64,
    /// Every iterate's robustness.
    #[serde(default)]
    pub history: Vec<Iterate>,
    /// Iterations run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub iterations: Option<usize>,
    /// The smoothing constant.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub k: Option<f64>,
    /// The lowest terms of the mission's top-level conjunction on the plan, lowest first:
    /// what limits its margin.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lowest: Option<Vec<LowestTerm>>,
    /// The phases of the solve.
    #[serde(default)]
    pub phases: Vec<PhaseRecord>,
    /// Whether the centralized solver polished an FBDL plan.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub polish: Option<bool>,
    /// How FBDL's projections were solved.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub projections: Option<ProjectionCounts>,
    /// Subproblems that failed, by solver status.
    #[serde(default)]
    pub qp_failures: std::collections::BTreeMap<String, usize>,
    /// Exact robustness of the plan.
    #[serde(
        default,
        deserialize_with = "extended::option",
        serialize_with = "extended::write_option"
    )]
    pub robustness: Option<f64>,
    /// Whether the plan satisfies its mission.
    #[serde(default)]
    pub satisfied: Option<bool>,
    /// The seed of the starts and restarts.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// Smooth robustness of the plan.
    #[serde(
        default,
        deserialize_with = "extended::option",
        serialize_with = "extended::write_option"
    )]
    pub smooth_robustness: Option<f64>,
    /// `fbdl` or `centralized`.
    #[serde(default)]
    pub solver: Option<String>,
    /// The mission file the plan was made for, as given to `stlc plan`.
    #[serde(default)]
    pub spec: Option<String>,
    /// Why the last phase stopped.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stop: Option<String>,
    /// Time to the first satisfying iterate, s (`null`: never).
    #[serde(
        default,
        skip_serializing_if = "is_absent",
        deserialize_with = "present"
    )]
    pub t_sat_s: Option<Option<f64>>,
    /// Time of the whole solve, s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub t_term_s: Option<f64>,
    /// Segment length, s.
    #[serde(default)]
    pub tau: Option<f64>,
}

/// For keys written as `null` when known to be empty (`Some(None)`), and left out when
/// unknown (`None`).
fn is_absent<T>(x: &Option<Option<T>>) -> bool {
    x.is_none()
}

/// A key that is present, perhaps as `null` (`Some(None)`); an absent key is `None` (by
/// `default`).
fn present<'de, D, T>(d: D) -> Result<Option<Option<T>>, D::Error>
where
    D: serde::Deserializer<'de>,
    T: Deserialize<'de>,
{
    Option::<T>::deserialize(d).map(Some)
}

/// The starts file of `stlc plan --starts`: one `[x, y, z]` per agent, in the mission's order.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct StartsFile {
    /// The starts.
    pub starts: Vec<[f64; 3]>,
}

impl PlanFile {
    /// Reads a plan file. Non-finite numbers cannot be written in JSON; ragged lists, a
    /// non-positive `dt`, and an empty plan are errors.
    pub fn parse(json: &str) -> Result<PlanFile, PlanFileError> {
        let doc: PlanFile = serde_json::from_str(json).map_err(|e| PlanFileError {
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
            .find(|h| crate::ir::satisfies(h.robustness))
            .map(|h| h.iter)
    }

    /// For each track, the mission's agent of the same name. A plan sampled at another `dt`
    /// than the mission's does not fit it (as `stlc eval` says too).
    pub fn match_agents(&self, m: &Mission) -> Result<Vec<usize>, PlanFileError> {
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
