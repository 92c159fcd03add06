//! Plans in the formats flight stacks take (`stlc export`): Crazyswarm piecewise polynomials,
//! fixed-rate setpoint streams (PX4 offboard, ROS 2), and a JSON list of pieces.
//!
//! Pure text in and text out, like the rest of the library: [`Fleet::from_plan`] rebuilds each
//! agent's pieces ([`crate::traj::poly`]) from a plan's waypoints and checks them against the
//! plan's own samples; [`crazyswarm_csv`], [`setpoints_csv`] and [`pieces_json`] format them.
//! The min-jerk segments *are* quintic polynomials, so nothing is fitted or interpolated.

use crate::diag::Code;
use crate::traj::PlanFile as PlanDoc;
use crate::traj::poly::{self, Piece};
use serde::Serialize;
use std::fmt::Write;

/// How many uncompressed pieces the Crazyflie's trajectory memory (4 KB) holds.
pub const CRAZYFLIE_MAX_PIECES: usize = 31;

/// The largest setpoint file written: rows per agent (`--rate` × duration).
pub const MAX_SETPOINT_ROWS: usize = 10_000_000;

/// How far (m, m/s, m/s²) the pieces may be from the plan's samples before the plan is taken
/// as edited or inconsistent.
pub const SAMPLE_TOLERANCE: f64 = 1e-6;

/// Why a plan cannot be exported.
#[derive(Clone, Debug, PartialEq)]
pub struct ExportError {
    /// The kind (a `stlc::export-*` code).
    pub code: Code,
    /// What is wrong, naming the agent or the key.
    pub message: String,
    /// What to do about it.
    pub help: Option<String>,
}

impl ExportError {
    /// As a diagnostic (about the plan file as a whole).
    pub fn diagnostic(&self) -> crate::diag::Diagnostic {
        let d = crate::diag::Diagnostic::unplaced(self.code, &self.message);
        match &self.help {
            Some(h) => d.help(h),
            None => d,
        }
    }
}

impl std::fmt::Display for ExportError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "[{}] {}", self.code.as_str(), self.message)
    }
}

fn err(code: Code, message: impl Into<String>) -> ExportError {
    ExportError {
        code,
        message: message.into(),
        help: None,
    }
}

/// The coordinate frame of a setpoint stream.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Frame {
    /// The mission's own frame: x east, y north, z up (ROS's ENU, Crazyswarm's frame).
    #[default]
    Enu,
    /// PX4's local frame: x north, y east, z down. `(x, y, z)_ned = (y, x, -z)_enu` for
    /// positions, velocities and accelerations alike; `yaw_ned = π/2 - yaw_enu` (wrapped to
    /// `(-π, π]`), the same heading measured from north, clockwise.
    Ned,
}

impl Frame {
    /// `enu` or `ned`.
    pub fn name(self) -> &'static str {
        match self {
            Frame::Enu => "enu",
            Frame::Ned => "ned",
        }
    }

    /// A vector of the mission's frame in this frame.
    pub fn vector(self, v: [f64; 3]) -> [f64; 3] {
        match self {
            Frame::Enu => v,
            Frame::Ned => [v[1], v[0], -v[2]],
        }
    }

    /// A yaw of the mission's frame (rad, from +x towards +y) in this frame.
    pub fn yaw(self, yaw: f64) -> f64 {
        match self {
            Frame::Enu => yaw,
            Frame::Ned => {
                let y = std::f64::consts::FRAC_PI_2 - yaw;
                // Wrap into (-π, π].
                let w = y - (y / std::f64::consts::TAU).round() * std::f64::consts::TAU;
                if w <= -std::f64::consts::PI {
                    w + std::f64::consts::TAU
                } else {
                    w
                }
            }
        }
    }
}

/// One agent's trajectory as pieces.
#[derive(Clone, Debug, PartialEq)]
pub struct Vehicle {
    /// The agent's name in the mission (`uav[3]`).
    pub name: String,
    /// The file name its per-agent files get, without extension (`uav_3`).
    pub file_stem: String,
    /// Its min-jerk segments, in order.
    pub pieces: Vec<Piece>,
}

/// Every agent of a plan, ready to export.
#[derive(Clone, Debug, PartialEq)]
pub struct Fleet {
    /// The agents, in the plan's order.
    pub vehicles: Vec<Vehicle>,
}

/// The file name of an agent's files: brackets replaced (`uav[3]` → `uav_3`), and anything
/// but letters, digits, `_`, `-` and `.` replaced by `_`.
pub fn file_stem(name: &str) -> String {
    let mut out = String::with_capacity(name.len());
    for c in name.chars() {
        match c {
            '[' => out.push('_'),
            ']' => {}
            c if c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.') => out.push(c),
            _ => out.push('_'),
        }
    }
    out
}

/// Why a plan should not be flown, when it says so itself: `"complete": false`, or
/// `"satisfied": false` (or a robustness ≤ 0 when it has no `satisfied`).
pub fn refusal(doc: &PlanDoc) -> Option<ExportError> {
    if doc.complete == Some(false) {
        return Some(ExportError {
            code: Code::ExportRefused,
            message:
                "the plan is marked incomplete (`\"complete\": false`): planning was cut short"
                    .into(),
            help: Some("plan again, or pass --force to export it anyway".into()),
        });
    }
    let satisfied = doc.satisfied.or(doc.robustness.map(crate::ir::satisfies));
    if satisfied == Some(false) {
        let rho = doc
            .robustness
            .map(|r| format!(" (robustness {r})"))
            .unwrap_or_default();
        return Some(ExportError {
            code: Code::ExportRefused,
            message: format!("the plan does not satisfy its mission{rho}"),
            help: Some(
                "a plan that violates its mission may collide or leave the workspace; plan again \
                 (another --seed, more --restarts), or pass --force to export it anyway"
                    .into(),
            ),
        });
    }
    None
}

impl Fleet {
    /// Rebuilds every agent's pieces from the plan's waypoints and `tau`, and checks that they
    /// reproduce the plan's sampled `p`, `v` and `a` (within [`SAMPLE_TOLERANCE`]), so an
    /// edited or mixed-up file is not flown.
    pub fn from_plan(doc: &PlanDoc) -> Result<Fleet, ExportError> {
        let Some(tau) = doc.tau.filter(|t| t.is_finite() && *t > 0.0) else {
            return Err(ExportError {
                help: Some("export a plan written by `stlc plan --out`".into()),
                ..err(
                    Code::ExportNoWaypoints,
                    "the plan has no positive `tau` (segment length)",
                )
            });
        };
        let mut vehicles: Vec<Vehicle> = Vec::with_capacity(doc.agents.len());
        for (i, track) in doc.agents.iter().enumerate() {
            if track.waypoints.len() < 2 {
                return Err(ExportError {
                    help: Some("export a plan written by `stlc plan --out`".into()),
                    ..err(
                        Code::ExportNoWaypoints,
                        format!(
                            "agents[{i}] (`{}`) has {} waypoint{}; a trajectory needs at least 2",
                            track.name,
                            track.waypoints.len(),
                            if track.waypoints.len() == 1 { "" } else { "s" }
                        ),
                    )
                });
            }
            let pieces = poly::pieces(&track.waypoints, tau);
            let segments = pieces.len();
            let expected = segments as f64 * tau / doc.dt;
            if (expected - expected.round()).abs() > 1e-6
                || expected.round() as usize + 1 != track.p.len()
            {
                return Err(err(
                    Code::ExportMismatch,
                    format!(
                        "agents[{i}] (`{}`): {segments} segments of {tau} s sampled every {} s give {} samples, but `p` has {}",
                        track.name,
                        doc.dt,
                        expected.round() as usize + 1,
                        track.p.len()
                    ),
                ));
            }
            for (k, p) in track.p.iter().enumerate() {
                let (pp, vv, aa) = poly::at(&pieces, k as f64 * doc.dt);
                let checks = [
                    ("p", Some(p), pp),
                    ("v", track.v.get(k), vv),
                    ("a", track.a.get(k), aa),
                ];
                for (key, sample, got) in checks {
                    let Some(s) = sample else { continue };
                    let off = (0..3).map(|c| (s[c] - got[c]).abs()).fold(0.0, f64::max);
                    if off.is_nan() || off > SAMPLE_TOLERANCE {
                        return Err(ExportError {
                            help: Some(
                                "the file was edited or its waypoints belong to another plan; \
                                 plan again with `stlc plan --out`"
                                    .into(),
                            ),
                            ..err(
                                Code::ExportMismatch,
                                format!(
                                    "agents[{i}].{key}[{k}] is {off:e} away from the trajectory through the waypoints"
                                ),
                            )
                        });
                    }
                }
            }
            let file_stem = file_stem(&track.name);
            if let Some(o) = vehicles.iter().find(|v| v.file_stem == file_stem) {
                return Err(err(
                    Code::ExportName,
                    format!(
                        "agents `{}` and `{}` would both be written to `{file_stem}`",
                        o.name, track.name
                    ),
                ));
            }
            vehicles.push(Vehicle {
                name: track.name.clone(),
                file_stem,
                pieces,
            });
        }
        Ok(Fleet { vehicles })
    }
}

/// A number as text that reads back to the same f64 (`-0` written as `0`).
fn num(x: f64) -> String {
    format!("{:?}", x + 0.0)
}

/// One agent's trajectory in Crazyswarm's `uav_trajectory` CSV layout: a header
/// `Duration,x^0,...,x^7,y^0,...,y^7,z^0,...,z^7,yaw^0,...,yaw^7` and one row per piece, the
/// coefficients in ascending powers of the piece's local time (quintics: `^6` and `^7` are 0;
/// yaw is 0, the mission has none).
pub fn crazyswarm_csv(pieces: &[Piece]) -> String {
    let mut o = String::from("Duration");
    for axis in ["x", "y", "z", "yaw"] {
        for i in 0..8 {
            write!(o, ",{axis}^{i}").unwrap();
        }
    }
    o.push('\n');
    for p in pieces {
        o.push_str(&num(p.duration));
        for c in &p.axes {
            for ci in c {
                write!(o, ",{}", num(*ci)).unwrap();
            }
            o.push_str(",0,0");
        }
        o.push_str(",0,0,0,0,0,0,0,0\n");
    }
    o
}

/// The number of setpoint rows at `rate` Hz over `duration` s: `t = i / rate` for every `i`
/// with `t ≤ duration` (the last one included when `duration × rate` is a whole number).
pub fn setpoint_rows(duration: f64, rate: f64) -> Result<usize, ExportError> {
    if !(rate.is_finite() && rate > 0.0) {
        return Err(err(
            Code::ExportRate,
            format!("the rate must be a positive number of Hz, found {rate}"),
        ));
    }
    let n = (duration * rate + 1e-9).floor();
    if n.is_nan() || n >= MAX_SETPOINT_ROWS as f64 {
        return Err(ExportError {
            help: Some("choose a lower --rate".into()),
            ..err(
                Code::ExportRate,
                format!(
                    "{rate} Hz over {duration} s is more than {MAX_SETPOINT_ROWS} setpoints per agent"
                ),
            )
        });
    }
    Ok(n as usize + 1)
}

/// One agent's setpoints at `rate` Hz from `t = 0` to the end of its last piece: a header
/// `t,x,y,z,vx,vy,vz,ax,ay,az,yaw` and one row per setpoint, evaluated from the polynomials,
/// in `frame`.
pub fn setpoints_csv(pieces: &[Piece], rate: f64, frame: Frame) -> Result<String, ExportError> {
    let rows = setpoint_rows(poly::duration(pieces), rate)?;
    let mut o = String::with_capacity(rows * 120);
    o.push_str("t,x,y,z,vx,vy,vz,ax,ay,az,yaw\n");
    let yaw = num(frame.yaw(0.0));
    for i in 0..rows {
        let t = i as f64 / rate;
        let (p, v, a) = poly::at(pieces, t);
        o.push_str(&num(t));
        for x in [frame.vector(p), frame.vector(v), frame.vector(a)]
            .iter()
            .flatten()
        {
            write!(o, ",{}", num(*x)).unwrap();
        }
        writeln!(o, ",{yaw}").unwrap();
    }
    Ok(o)
}

#[derive(Serialize)]
struct JsonFleet<'a> {
    agents: Vec<JsonAgent<'a>>,
}

#[derive(Serialize)]
struct JsonAgent<'a> {
    name: &'a str,
    pieces: Vec<JsonPiece<'a>>,
}

#[derive(Serialize)]
struct JsonPiece<'a> {
    duration: f64,
    x: &'a [f64; 6],
    y: &'a [f64; 6],
    z: &'a [f64; 6],
}

/// Every agent's pieces in one JSON document:
/// `{"agents": [{"name": ..., "pieces": [{"duration": ..., "x": [c0, ..., c5], "y": ..., "z": ...}]}]}`,
/// coefficients in ascending powers of each piece's local time.
pub fn pieces_json(fleet: &Fleet) -> String {
    let doc = JsonFleet {
        agents: fleet
            .vehicles
            .iter()
            .map(|v| JsonAgent {
                name: &v.name,
                pieces: v
                    .pieces
                    .iter()
                    .map(|p| JsonPiece {
                        duration: p.duration,
                        x: &p.axes[0],
                        y: &p.axes[1],
                        z: &p.axes[2],
                    })
                    .collect(),
            })
            .collect(),
    };
    serde_json::to_string(&doc).expect("finite numbers") + "\n"
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn file_stems() {
        assert_eq!(file_stem("uav[3]"), "uav_3");
        assert_eq!(file_stem("scout"), "scout");
        assert_eq!(file_stem("a b/c"), "a_b_c");
    }

    #[test]
    fn ned_maps_axes_and_yaw() {
        assert_eq!(Frame::Ned.vector([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0]);
        assert!((Frame::Ned.yaw(0.0) - std::f64::consts::FRAC_PI_2).abs() < 1e-15);
        assert!((Frame::Ned.yaw(std::f64::consts::FRAC_PI_2)).abs() < 1e-15);
        // Facing west (π in ENU) is -π/2 in NED; the result stays in (-π, π].
        assert!((Frame::Ned.yaw(std::f64::consts::PI) + std::f64::consts::FRAC_PI_2).abs() < 1e-15);
        assert!(
            (Frame::Ned.yaw(-std::f64::consts::FRAC_PI_2) - std::f64::consts::PI).abs() < 1e-15
        );
    }

    #[test]
    fn setpoint_row_counts() {
        assert_eq!(setpoint_rows(8.0, 100.0).unwrap(), 801);
        assert_eq!(setpoint_rows(8.0, 3.0).unwrap(), 25);
        assert_eq!(setpoint_rows(1.0, 0.5).unwrap(), 1);
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY, 1e12] {
            assert_eq!(setpoint_rows(8.0, bad).unwrap_err().code, Code::ExportRate);
        }
    }
}
