//! `stlc view`: one self-contained HTML page (no network, no third-party script) that plays a
//! plan back in 3-D: regions as boxes and spheres, trajectories, moving agents, a time slider,
//! play/pause, mouse orbit and zoom. The renderer (`view.js`) draws on a 2-D canvas with its
//! own perspective camera.

use super::{PALETTE, PlanDoc, Role, VizError, is_workspace, region_name, region_roles};
use crate::sema::{Mission, RegionId, Shape};
use serde_json::{Value, json};

const TEMPLATE: &str = include_str!("view.html");
const SCRIPT: &str = include_str!("view.js");

fn hex((r, g, b): (u8, u8, u8)) -> String {
    format!("#{r:02x}{g:02x}{b:02x}")
}

fn rgba((r, g, b): (u8, u8, u8), a: f64) -> String {
    format!("rgba({r}, {g}, {b}, {a})")
}

fn escape_html(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// Positions are written to 0.1 mm: the page is a picture, not a data file.
fn round(p: &[f64; 3]) -> Value {
    json!(p.map(|x| (x * 1e4).round() / 1e4))
}

/// The scene the page draws, as JSON.
pub fn scene(doc: &PlanDoc, m: &Mission) -> Result<Value, VizError> {
    doc.match_agents(m)?;
    let roles = region_roles(m);
    let regions: Vec<Value> = m
        .regions
        .iter()
        .enumerate()
        .filter(|(i, _)| !is_workspace(m, RegionId(*i)))
        .map(|(i, region)| {
            let r = RegionId(i);
            let role = roles[i];
            let c = super::role_color(role);
            let alpha = if role == Role::Unused { 0.08 } else { 0.22 };
            let mut v = json!({
                "name": region_name(m, r),
                "role": role.describe(),
                "fill": rgba(c, alpha),
                "fill_light": rgba(c, alpha / 3.0),
                "stroke": hex(c),
            });
            match region.shape {
                Shape::Box { lo, hi } => {
                    v["kind"] = json!("box");
                    v["lo"] = json!([lo[0], lo[1], lo[2]]);
                    v["hi"] = json!([hi[0], hi[1], hi[2]]);
                }
                Shape::Ball { center, radius } => {
                    v["kind"] = json!("ball");
                    v["center"] = json!([center[0], center[1], center[2]]);
                    v["radius"] = json!(radius);
                }
            }
            v
        })
        .collect();
    let agents: Vec<Value> = doc
        .agents
        .iter()
        .enumerate()
        .map(|(i, t)| {
            json!({
                "name": t.name,
                "color": hex(PALETTE[i % PALETTE.len()]),
                "p": t.p.iter().map(round).collect::<Vec<_>>(),
            })
        })
        .collect();
    let mut title = doc.spec.clone().unwrap_or_else(|| "plan".into());
    if let Some(r) = doc.robustness {
        title += &format!(
            ": robustness {:.4} ({})",
            r,
            if r > 0.0 {
                "satisfied"
            } else {
                "NOT satisfied"
            }
        );
    }
    Ok(json!({
        "title": title,
        "dt": doc.dt,
        "workspace": m.planner.workspace.map(|(lo, hi)| json!({
            "lo": [lo[0], lo[1], lo[2]],
            "hi": [hi[0], hi[1], hi[2]],
        })),
        "regions": regions,
        "agents": agents,
    }))
}

/// The HTML page of a plan for mission `m`.
pub fn page(doc: &PlanDoc, m: &Mission) -> Result<String, VizError> {
    let scene = scene(doc, m)?;
    let title = scene["title"].as_str().unwrap_or("plan").to_string();
    // `</script>` cannot occur inside the data block once every `</` is escaped.
    let data = serde_json::to_string(&scene)
        .expect("JSON of finite numbers")
        .replace("</", "<\\/");
    let roles = region_roles(m);
    let mut legend = String::new();
    for (i, t) in doc.agents.iter().enumerate() {
        legend += &format!(
            "<span style=\"--c: {}\">{}</span>",
            hex(PALETTE[i % PALETTE.len()]),
            escape_html(&t.name)
        );
    }
    for role in [Role::Reach, Role::Avoid, Role::Both] {
        if roles.contains(&role) {
            legend += &format!(
                "<span style=\"--c: {}\">{}</span>",
                hex(super::role_color(role)),
                role.describe()
            );
        }
    }
    Ok(TEMPLATE
        .replace("{{TITLE}}", &escape_html(&format!("stlc view: {title}")))
        .replace("{{LEGEND}}", &legend)
        .replace("{{SCRIPT}}", SCRIPT)
        .replace("{{DATA}}", &data))
}
