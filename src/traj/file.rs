//! Trajectory files (`stlc eval`): `{"dt": 0.05, "agents": [{"name": "uav[1]", "p": [[x, y, z], ...],
//! "v": [...], "a": [...]}, ...]}` → [`Signals`] for a mission's tape.
//!
//! Pure: takes the JSON text, returns the signals or every problem found. A trajectory file is
//! read as a [`PlanFile`] (the one type of plan.json) whose optional keys are absent, so a
//! `plan.json` written by `stlc plan` is a trajectory file too.

use super::plan_file::PlanFile;
use crate::diag::Code;
use crate::ir::{Signals, Tape};
use crate::sema::{AgentId, Axis, Mission, Signal};
use serde_json::Value;

/// One problem with a trajectory file.
#[derive(Clone, Debug, PartialEq)]
pub struct TrajError {
    /// The kind (a `stlc::traj-*` code).
    pub code: Code,
    /// What is wrong, naming the place in the file (a JSON path such as `agents[1].p[17]`).
    pub message: String,
    /// Line and column (from 1) where the JSON could not be read.
    pub position: Option<(usize, usize)>,
}

/// How many agents a trajectory (or plan) file lists, when it is JSON with an `agents` list;
/// read without the rest of the checks, to size the mission's fleet before reading it.
pub fn agent_count(json: &str) -> Option<usize> {
    #[derive(serde::Deserialize)]
    struct Agents {
        agents: Vec<serde::de::IgnoredAny>,
    }
    serde_json::from_str::<Agents>(json)
        .ok()
        .map(|a| a.agents.len())
}

impl TrajError {
    /// As a diagnostic against the file's `text`.
    pub fn diagnostic(&self, text: &str) -> crate::diag::Diagnostic {
        crate::diag::in_file(self.code, &self.message, self.position, text)
    }
}

impl std::fmt::Display for TrajError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "[{}] {}", self.code.as_str(), self.message)
    }
}

fn err(code: Code, message: impl Into<String>) -> TrajError {
    TrajError {
        code,
        message: message.into(),
        position: None,
    }
}

/// A JSON syntax error; NaN, infinities and numbers beyond f64 get their own code.
fn json_error(json: &str, e: &serde_json::Error) -> TrajError {
    let (line, column) = (e.line(), e.column());
    let position = Some((line, column));
    let at = json
        .split_inclusive('\n')
        .take(line.saturating_sub(1))
        .map(str::len)
        .sum::<usize>()
        + column.saturating_sub(1);
    let here = json.get(at..).unwrap_or("");
    let rest = here.trim_start_matches('-');
    let before = json.get(..at).unwrap_or("");
    let sign = if rest.len() < here.len() || before.ends_with('-') {
        "-"
    } else {
        ""
    };
    let word: String = rest
        .chars()
        .take_while(|c| c.is_ascii_alphabetic())
        .collect();
    let msg = e.to_string();
    if msg.starts_with("number out of range") {
        return TrajError {
            code: Code::TrajNonFinite,
            message: "a number too large for a 64-bit float".into(),
            position,
        };
    }
    if ["NaN", "nan", "Infinity", "inf", "infinity", "Inf"].contains(&word.as_str()) {
        return TrajError {
            code: Code::TrajNonFinite,
            message: format!("`{sign}{word}` is not a finite number (and not valid JSON)"),
            position,
        };
    }
    TrajError {
        code: Code::TrajFormat,
        message: format!("not valid JSON: {e}"),
        position,
    }
}

/// Reads `json` as the trajectory of `mission`'s agents, sampled for `tape`.
///
/// The data is read through the one plan-file type, [`PlanFile`] (a trajectory file is a
/// plan file whose optional keys are absent). First the file is checked element by element
/// ([`check`]), so that every problem is reported with its place (`agents[1].p[17]`) and its
/// code; a file that passes is then deserialized as a [`PlanFile`] and its samples copied.
pub fn parse(json: &str, mission: &Mission, tape: &Tape) -> Result<Signals, Vec<TrajError>> {
    check(json, mission, tape)?;
    let file = PlanFile::parse(json).map_err(|e| {
        vec![TrajError {
            code: Code::TrajFormat,
            message: e.message,
            position: e.position,
        }]
    })?;
    let mut out = Signals::zeros(mission.agents.len(), tape.samples());
    for track in &file.agents {
        let Some(id) = mission.agents.iter().position(|x| x.name == track.name) else {
            continue; // `check` refused unknown names
        };
        for (list, signal) in [
            (&track.p, Signal::Pos),
            (&track.v, Signal::Vel),
            (&track.a, Signal::Acc),
        ] {
            for ax in Axis::ALL {
                let c = out.component_mut(AgentId(id), signal, ax);
                for (k, pt) in list.iter().enumerate().take(c.len()) {
                    c[k] = pt[ax as usize];
                }
            }
        }
    }
    Ok(out)
}

/// Every problem of `json` as a trajectory of `mission` for `tape`, each with its place and
/// code (the JSON is walked element by element so that all are found, not the first).
fn check(json: &str, mission: &Mission, tape: &Tape) -> Result<(), Vec<TrajError>> {
    let root: Value = serde_json::from_str(json).map_err(|e| vec![json_error(json, &e)])?;
    let mut errors = Vec::new();
    let Some(obj) = root.as_object() else {
        return Err(vec![err(
            Code::TrajFormat,
            "the top level must be an object with `dt` and `agents`",
        )]);
    };
    let dt = obj.get("dt").and_then(Value::as_f64);
    match dt {
        None if obj.contains_key("dt") => errors.push(err(
            Code::TrajFormat,
            format!("`dt` must be a number of seconds, found {}", obj["dt"]),
        )),
        None => errors.push(err(Code::TrajFormat, "missing `dt` (the sampling time, s)")),
        Some(dt) if (dt - tape.dt()).abs() > 1e-9 * tape.dt().max(1.0) => errors.push(err(
            Code::TrajDt,
            format!(
                "`dt` is {dt} s but the mission samples every {} s",
                tape.dt()
            ),
        )),
        _ => {}
    }
    let Some(agents) = obj.get("agents").and_then(Value::as_array) else {
        errors.push(err(
            Code::TrajFormat,
            "missing `agents` (a list of {\"name\", \"p\", \"v\", \"a\"})",
        ));
        return Err(errors);
    };
    let needed = tape.signals_used();
    let samples = tape.samples();
    let mut seen: Vec<Option<usize>> = vec![None; mission.agents.len()];
    let mut length: Option<(usize, String)> = None;
    for (i, a) in agents.iter().enumerate() {
        let at = format!("agents[{i}]");
        let Some(a) = a.as_object() else {
            errors.push(err(Code::TrajFormat, format!("{at} must be an object")));
            continue;
        };
        let Some(name) = a.get("name").and_then(Value::as_str) else {
            errors.push(err(Code::TrajFormat, format!("{at} has no `name`")));
            continue;
        };
        let Some(id) = mission.agents.iter().position(|x| x.name == name) else {
            let names: Vec<&str> = mission.agents.iter().map(|x| x.name.as_str()).collect();
            errors.push(err(
                Code::TrajAgent,
                format!(
                    "{at}: the mission has no agent `{name}` (its agents: {})",
                    names.join(", ")
                ),
            ));
            continue;
        };
        if let Some(first) = seen[id] {
            errors.push(err(
                Code::TrajAgent,
                format!("{at}: agent `{name}` is given twice (first in agents[{first}])"),
            ));
            continue;
        }
        seen[id] = Some(i);
        for (key, signal) in [("p", Signal::Pos), ("v", Signal::Vel), ("a", Signal::Acc)] {
            let used = needed.contains(&(AgentId(id), signal));
            let Some(v) = a.get(key) else {
                if signal == Signal::Pos {
                    errors.push(err(
                        Code::TrajFormat,
                        format!("{at} (`{name}`) has no positions `p`"),
                    ));
                } else if used {
                    errors.push(err(
                        Code::TrajMissingSignal,
                        format!(
                            "the mission uses `{name}.{}`, but {at} gives no `{key}`",
                            signal.name()
                        ),
                    ));
                }
                continue;
            };
            let path = format!("{at}.{key}");
            let Some(points) = v.as_array() else {
                errors.push(err(
                    Code::TrajFormat,
                    format!("{path} must be a list of [x, y, z]"),
                ));
                continue;
            };
            match &length {
                None => length = Some((points.len(), path.clone())),
                Some((n, first)) if *n != points.len() => {
                    errors.push(err(
                        Code::TrajRagged,
                        format!("{path} has {} samples but {first} has {n}", points.len()),
                    ));
                    continue;
                }
                _ => {}
            }
            if points.len() < samples {
                // Reported once below, for the whole file.
                continue;
            }
            for (k, pt) in points.iter().enumerate().take(samples) {
                let xyz = pt.as_array().filter(|c| c.len() == 3);
                let Some(xyz) = xyz else {
                    let got = pt
                        .as_array()
                        .map_or("not a list".to_string(), |c| format!("{} values", c.len()));
                    errors.push(err(
                        Code::TrajRagged,
                        format!("{path}[{k}] must be [x, y, z], found {got}"),
                    ));
                    break;
                };
                for ax in Axis::ALL {
                    match xyz[ax as usize].as_f64() {
                        Some(x) if x.is_finite() => {}
                        Some(_) => {
                            errors.push(err(
                                Code::TrajNonFinite,
                                format!("{path}[{k}] is not finite"),
                            ));
                        }
                        None => errors.push(err(
                            Code::TrajFormat,
                            format!("{path}[{k}] must hold numbers"),
                        )),
                    }
                }
            }
        }
    }
    for (id, s) in seen.iter().enumerate() {
        if s.is_none() {
            errors.push(err(
                Code::TrajAgent,
                format!(
                    "agent `{}` of the mission is missing from the file",
                    mission.agents[id].name
                ),
            ));
        }
    }
    if let Some((n, path)) = &length {
        if *n < samples {
            let dt = tape.dt();
            errors.push(err(
                Code::TrajShort,
                format!(
                    "{path} has {n} samples (t = 0 .. {} s), but the mission's horizon needs {samples} (t = 0 .. {} s)",
                    crate::sema::print::num(n.saturating_sub(1) as f64 * dt),
                    crate::sema::print::num((samples - 1) as f64 * dt)
                ),
            ));
        }
    }
    if errors.is_empty() {
        Ok(())
    } else {
        Err(errors)
    }
}

/// Sampled signals held in arrays, as numpy holds them: `p[(agent * samples + k) * 3 + axis]`
/// (shape `(agents, samples, 3)`, row-major), velocities and accelerations alike when given.
#[derive(Clone, Copy, Debug)]
pub struct Arrays<'a> {
    /// Agents (the first dimension).
    pub agents: usize,
    /// Samples per agent (the second dimension), at the mission's `dt`.
    pub samples: usize,
    /// Positions.
    pub p: &'a [f64],
    /// Velocities, if given.
    pub v: Option<&'a [f64]>,
    /// Accelerations, if given.
    pub a: Option<&'a [f64]>,
}

/// [`parse`] for [`Arrays`]: the same checks (one array per signal, the mission's agents in
/// its order, enough samples, finite values, every signal the mission reads), named by the
/// array and index (`positions[1, 17, 2]`).
pub fn from_arrays(x: &Arrays, mission: &Mission, tape: &Tape) -> Result<Signals, Vec<TrajError>> {
    let mut errors = Vec::new();
    let agents = mission.agents.len();
    if x.agents != agents {
        let names: Vec<&str> = mission.agents.iter().map(|a| a.name.as_str()).collect();
        errors.push(err(
            Code::TrajAgent,
            format!(
                "the trajectory has {} agents but the mission has {agents} ({})",
                x.agents,
                names.join(", ")
            ),
        ));
        return Err(errors);
    }
    let samples = tape.samples();
    if x.samples < samples {
        let dt = tape.dt();
        errors.push(err(
            Code::TrajShort,
            format!(
                "the trajectory has {} samples (t = 0 .. {} s), but the mission's horizon needs {samples} (t = 0 .. {} s)",
                x.samples,
                crate::sema::print::num(x.samples.saturating_sub(1) as f64 * dt),
                crate::sema::print::num((samples - 1) as f64 * dt)
            ),
        ));
        return Err(errors);
    }
    let needed = tape.signals_used();
    let mut out = Signals::zeros(agents, samples);
    for (name, list, signal) in [
        ("positions", Some(x.p), Signal::Pos),
        ("velocities", x.v, Signal::Vel),
        ("accelerations", x.a, Signal::Acc),
    ] {
        let Some(list) = list else {
            if let Some((id, _)) = needed.iter().find(|(_, s)| *s == signal) {
                errors.push(err(
                    Code::TrajMissingSignal,
                    format!(
                        "the mission uses `{}.{}`, but no {name} are given",
                        mission.agents[id.0].name,
                        signal.name()
                    ),
                ));
            }
            continue;
        };
        if list.len() != x.agents * x.samples * 3 {
            errors.push(err(
                Code::TrajRagged,
                format!(
                    "{name} hold {} values, not {} x {} x 3",
                    list.len(),
                    x.agents,
                    x.samples
                ),
            ));
            continue;
        }
        let mut bad = 0;
        for (i, v) in list.iter().enumerate() {
            if !v.is_finite() && (i / 3) % x.samples < samples {
                if bad < 5 {
                    let (a, k, ax) = (i / 3 / x.samples, (i / 3) % x.samples, i % 3);
                    errors.push(err(
                        Code::TrajNonFinite,
                        format!("{name}[{a}, {k}, {ax}] is {v}, not a finite number"),
                    ));
                }
                bad += 1;
            }
        }
        for a in 0..agents {
            for ax in Axis::ALL {
                let c = out.component_mut(AgentId(a), signal, ax);
                for (k, slot) in c.iter_mut().enumerate() {
                    *slot = list[(a * x.samples + k) * 3 + ax as usize];
                }
            }
        }
        if bad > 5 {
            errors.push(err(
                Code::TrajNonFinite,
                format!("... and {} more non-finite {name}", bad - 5),
            ));
        }
    }
    if errors.is_empty() {
        Ok(out)
    } else {
        Err(errors)
    }
}
