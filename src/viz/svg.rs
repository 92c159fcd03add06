//! `stlc plot`: one SVG with (a) top and side views of the trajectories over the mission's
//! regions, (b) robustness against iteration, (c) every agent's per-axis velocity and
//! acceleration against time with the bounds.
//!
//! Drawn with plotters' SVG backend and no font library: text is written as SVG `<text>` and
//! laid out by the viewer.

use super::{PALETTE, PlanDoc, Role, VizError, err, is_workspace, region_name, region_roles};
use crate::sema::{Mission, RegionId, Shape};
use plotters::coord::Shift;
use plotters::prelude::*;

/// Width of the picture, px.
pub const WIDTH: u32 = 1200;
const MAP_H: u32 = 540;
const ROB_H: u32 = 320;
const AGENT_H: u32 = 210;

fn rgb(c: (u8, u8, u8)) -> RGBColor {
    RGBColor(c.0, c.1, c.2)
}

/// Agent `i`'s colour.
pub fn agent_color(i: usize) -> RGBColor {
    rgb(PALETTE[i % PALETTE.len()])
}

/// Axis colours for the velocity and acceleration panels: x, y, z.
pub const AXIS_COLORS: [RGBColor; 3] = [RGBColor(200, 40, 40), RGBColor(30, 140, 60), BLUE];

type Res<T> = Result<T, VizError>;

fn fail<E: std::fmt::Debug>(e: E) -> VizError {
    err(format!("cannot draw the picture: {e:?}"))
}

/// The largest magnitude an axis may reach: past it (say 1e308), plotters' tick computation
/// does not terminate, and no trajectory of metres or seconds gets there.
const MAX_AXIS: f64 = 1e15;

/// An axis range plotters can lay out: both ends finite and within [`MAX_AXIS`], and wide
/// enough at its magnitude that ticks advance in f64 (at least 1e-6 of it).
fn axis(lo: f64, hi: f64, what: &str) -> Res<std::ops::Range<f64>> {
    let m = lo.abs().max(hi.abs());
    if m.is_nan() || m > MAX_AXIS {
        return Err(err(format!(
            "the plan's {what} reach {m:e}, too large to draw (at most {MAX_AXIS:e})"
        )));
    }
    let min = (m * 1e-6).max(1e-9);
    if hi - lo < min {
        let mid = 0.5 * (lo + hi);
        return Ok(mid - min / 2.0..mid + min / 2.0);
    }
    Ok(lo..hi)
}

/// The SVG of a plan for mission `m`.
pub fn plot(doc: &PlanDoc, m: &Mission) -> Res<String> {
    let ids = doc.match_agents(m)?;
    for (i, t) in doc.agents.iter().enumerate() {
        for (key, list) in [
            ("p", &t.p),
            ("v", &t.v),
            ("a", &t.a),
            ("waypoints", &t.waypoints),
        ] {
            if let Some((k, x)) = list.iter().enumerate().find_map(|(k, q)| {
                q.iter()
                    .find(|x| x.is_nan() || x.abs() > MAX_AXIS)
                    .map(|x| (k, x))
            }) {
                return Err(err(format!(
                    "agents[{i}].{key}[{k}] is {x:e}, too large to draw (at most {MAX_AXIS:e})"
                )));
            }
        }
    }
    let height = MAP_H + ROB_H + AGENT_H * doc.agents.len() as u32;
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, (WIDTH, height)).into_drawing_area();
        root.fill(&WHITE).map_err(fail)?;
        let (maps, rest) = root.split_vertically(MAP_H);
        let (rob, kin) = rest.split_vertically(ROB_H);
        let (xy, xz) = maps.split_horizontally(WIDTH / 2);
        map_view(&xy, doc, m, [0, 1], true)?;
        map_view(&xz, doc, m, [0, 2], false)?;
        robustness(&rob, doc)?;
        let rows = kin.split_evenly((doc.agents.len(), 2));
        for (i, &id) in ids.iter().enumerate() {
            let a = &m.agents[id];
            kinematics(
                &rows[2 * i],
                doc,
                i,
                "velocity",
                "m/s",
                &doc.agents[i].v,
                a.vel,
            )?;
            kinematics(
                &rows[2 * i + 1],
                doc,
                i,
                "acceleration",
                "m/s²",
                &doc.agents[i].a,
                a.acc,
            )?;
        }
        root.present().map_err(fail)?;
    }
    Ok(out)
}

/// Data ranges for a map view: the workspace, else everything drawn, padded so that one
/// metre is about as long on both axes.
fn extent(doc: &PlanDoc, m: &Mission, ax: [usize; 2], px: (f64, f64)) -> [(f64, f64); 2] {
    let mut lo = [f64::INFINITY; 2];
    let mut hi = [f64::NEG_INFINITY; 2];
    let mut add = |p: [f64; 3]| {
        for k in 0..2 {
            lo[k] = lo[k].min(p[ax[k]]);
            hi[k] = hi[k].max(p[ax[k]]);
        }
    };
    if let Some((wlo, whi)) = m.planner.workspace {
        add([wlo[0], wlo[1], wlo[2]]);
        add([whi[0], whi[1], whi[2]]);
    }
    for t in &doc.agents {
        t.p.iter().chain(&t.waypoints).for_each(|p| add(*p));
    }
    for r in &m.regions {
        let (l, h) = r.shape.bounding_box();
        add([l[0], l[1], l[2]]);
        add([h[0], h[1], h[2]]);
    }
    let mut span = [0.0; 2];
    for k in 0..2 {
        let pad = 0.04 * (hi[k] - lo[k]).max(0.5);
        lo[k] -= pad;
        hi[k] += pad;
        span[k] = hi[k] - lo[k];
    }
    // Equal scale: widen the axis whose metre is longer on screen.
    let scale = (px.0 / span[0]).min(px.1 / span[1]);
    for (k, p) in [px.0, px.1].into_iter().enumerate() {
        let want = p / scale;
        let grow = (want - span[k]) / 2.0;
        lo[k] -= grow;
        hi[k] += grow;
    }
    [(lo[0], hi[0]), (lo[1], hi[1])]
}

fn map_view(
    area: &DrawingArea<SVGBackend, Shift>,
    doc: &PlanDoc,
    m: &Mission,
    ax: [usize; 2],
    regions_legend: bool,
) -> Res<()> {
    let names = ["x", "y", "z"];
    let title = if ax[1] == 1 {
        "Top view (x–y)"
    } else {
        "Side view (x–z)"
    };
    let (w, h) = area.dim_in_pixel();
    let [(x0, x1), (y0, y1)] = extent(doc, m, ax, (w as f64 - 80.0, h as f64 - 90.0));
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(axis(x0, x1, "positions")?, axis(y0, y1, "positions")?)
        .map_err(fail)?;
    chart
        .configure_mesh()
        .x_desc(format!("{} [m]", names[ax[0]]))
        .y_desc(format!("{} [m]", names[ax[1]]))
        .light_line_style(WHITE)
        .draw()
        .map_err(fail)?;

    if let Some((lo, hi)) = m.planner.workspace {
        let (a0, a1, b0, b1) = (lo[ax[0]], hi[ax[0]], lo[ax[1]], hi[ax[1]]);
        let anno = chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(a0, b0), (a1, b0), (a1, b1), (a0, b1), (a0, b0)],
                BLACK.stroke_width(2),
            )))
            .map_err(fail)?;
        if regions_legend {
            let name = (0..m.regions.len())
                .map(RegionId)
                .find(|&r| is_workspace(m, r))
                .map_or("workspace".to_string(), |r| {
                    format!("{} (workspace)", region_name(m, r))
                });
            anno.label(name).legend(|(x, y)| {
                Rectangle::new([(x, y - 6), (x + 14, y + 6)], BLACK.stroke_width(2))
            });
        }
    }
    let roles = region_roles(m);
    let starts: Vec<RegionId> = m
        .agents
        .iter()
        .filter_map(|a| match a.start {
            crate::sema::Start::Random { region, .. } => Some(region),
            crate::sema::Start::Fixed(_) => None,
        })
        .collect();
    for (i, region) in m.regions.iter().enumerate() {
        let r = RegionId(i);
        if is_workspace(m, r) {
            continue;
        }
        let role = roles[i];
        let color = rgb(super::role_color(role));
        let label = if role == Role::Unused && starts.contains(&r) {
            format!("{} (start region)", region_name(m, r))
        } else {
            format!("{} ({})", region_name(m, r), role.describe())
        };
        let (fill, stroke) = if role == Role::Unused {
            (color.mix(0.08).filled(), color.stroke_width(1))
        } else {
            (color.mix(0.30).filled(), color.stroke_width(2))
        };
        let outline: Vec<(f64, f64)> = match region.shape {
            Shape::Box { lo, hi } => {
                let (a0, a1, b0, b1) = (lo[ax[0]], hi[ax[0]], lo[ax[1]], hi[ax[1]]);
                vec![(a0, b0), (a1, b0), (a1, b1), (a0, b1)]
            }
            Shape::Ball { center, radius } => (0..72)
                .map(|i| {
                    let t = i as f64 * std::f64::consts::TAU / 72.0;
                    (
                        center[ax[0]] + radius * t.cos(),
                        center[ax[1]] + radius * t.sin(),
                    )
                })
                .collect(),
        };
        let anno = chart
            .draw_series(std::iter::once(Polygon::new(outline.clone(), fill)))
            .map_err(fail)?;
        if regions_legend {
            anno.label(label)
                .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 14, y + 6)], fill));
        }
        let mut closed = outline;
        closed.push(closed[0]);
        chart
            .draw_series(std::iter::once(PathElement::new(closed, stroke)))
            .map_err(fail)?;
    }

    for (i, t) in doc.agents.iter().enumerate() {
        let c = agent_color(i);
        let pts: Vec<(f64, f64)> = t.p.iter().map(|p| (p[ax[0]], p[ax[1]])).collect();
        let anno = chart
            .draw_series(LineSeries::new(pts, c.stroke_width(2)))
            .map_err(fail)?;
        if !regions_legend {
            anno.label(t.name.clone()).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(3))
            });
        }
        chart
            .draw_series(
                t.waypoints
                    .iter()
                    .skip(1)
                    .map(|p| Cross::new((p[ax[0]], p[ax[1]]), 4, c.stroke_width(1))),
            )
            .map_err(fail)?;
        let s = t.start.unwrap_or(t.p[0]);
        chart
            .draw_series(std::iter::once(Circle::new(
                (s[ax[0]], s[ax[1]]),
                5,
                c.filled(),
            )))
            .map_err(fail)?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.5))
        .label_font(("sans-serif", 13))
        .draw()
        .map_err(fail)?;
    if !regions_legend {
        area.draw_text(
            "● start   × waypoint",
            &("sans-serif", 13).into_font().color(&BLACK.mix(0.7)),
            (w as i32 - 150, h as i32 - 18),
        )
        .map_err(fail)?;
    }
    Ok(())
}

fn robustness(area: &DrawingArea<SVGBackend, Shift>, doc: &PlanDoc) -> Res<()> {
    let h = &doc.history;
    if h.is_empty() {
        area.draw_text(
            "Robustness: the file has no history",
            &("sans-serif", 16).into_font().color(&BLACK),
            (60, 40),
        )
        .map_err(fail)?;
        return Ok(());
    }
    let last = h.iter().map(|e| e.iter).max().unwrap_or(0).max(1) as f64;
    let (mut lo, mut hi) = (0.0f64, 0.0f64);
    for e in h {
        for v in [e.robustness, e.smooth_robustness] {
            if v.is_finite() {
                lo = lo.min(v);
                hi = hi.max(v);
            }
        }
    }
    let pad = 0.05 * (hi - lo).max(1e-3);
    let mut chart = ChartBuilder::on(area)
        .caption("Robustness against iteration", ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(
            axis(0.0, last, "iterations")?,
            axis(lo - pad, hi + pad, "robustness values")?,
        )
        .map_err(fail)?;
    chart
        .configure_mesh()
        .x_desc("iteration")
        .y_desc("robustness [m]")
        .light_line_style(WHITE)
        .draw()
        .map_err(fail)?;
    chart
        .draw_series(std::iter::once(PathElement::new(
            vec![(0.0, 0.0), (last, 0.0)],
            BLACK.mix(0.4),
        )))
        .map_err(fail)?;
    let exact = RGBColor(11, 61, 145);
    let smooth = RGBColor(232, 163, 61);
    chart
        .draw_series(LineSeries::new(
            h.iter().map(|e| (e.iter as f64, e.robustness)),
            exact.stroke_width(2),
        ))
        .map_err(fail)?
        .label("exact robustness")
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], exact.stroke_width(3)));
    chart
        .draw_series(LineSeries::new(
            h.iter()
                .filter(|e| e.smooth_robustness.is_finite())
                .map(|e| (e.iter as f64, e.smooth_robustness)),
            smooth.stroke_width(2),
        ))
        .map_err(fail)?
        .label("smooth robustness")
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], smooth.stroke_width(3)));
    if let Some(s) = doc.first_satisfied() {
        let green = RGBColor(46, 160, 67);
        chart
            .draw_series(DashedLineSeries::new(
                vec![(s as f64, lo - pad), (s as f64, hi + pad)],
                6,
                4,
                green.stroke_width(2),
            ))
            .map_err(fail)?
            .label(format!("first satisfied (iteration {s})"))
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], green.stroke_width(3))
            });
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.5))
        .label_font(("sans-serif", 13))
        .draw()
        .map_err(fail)?;
    Ok(())
}

fn kinematics(
    area: &DrawingArea<SVGBackend, Shift>,
    doc: &PlanDoc,
    agent: usize,
    what: &str,
    unit: &str,
    data: &[[f64; 3]],
    bounds: crate::sema::Bounds,
) -> Res<()> {
    let name = &doc.agents[agent].name;
    if data.is_empty() {
        area.draw_text(
            &format!("{name}: the file has no {what}"),
            &("sans-serif", 15).into_font().color(&BLACK),
            (60, 40),
        )
        .map_err(fail)?;
        return Ok(());
    }
    let t_end = (data.len().saturating_sub(1)) as f64 * doc.dt;
    let mut lo = bounds.lo;
    let mut hi = bounds.hi;
    for p in data {
        for &x in p {
            lo = lo.min(x);
            hi = hi.max(x);
        }
    }
    let pad = 0.08 * (hi - lo).max(1e-3);
    let mut chart = ChartBuilder::on(area)
        .caption(format!("{name}: {what} per axis"), ("sans-serif", 16))
        .margin(8)
        .x_label_area_size(32)
        .y_label_area_size(55)
        .build_cartesian_2d(
            axis(0.0, t_end.max(doc.dt), "times")?,
            axis(lo - pad, hi + pad, what)?,
        )
        .map_err(fail)?;
    chart
        .configure_mesh()
        .x_desc("t [s]")
        .y_desc(format!("{what} [{unit}]"))
        .light_line_style(WHITE)
        .draw()
        .map_err(fail)?;
    let gray = BLACK.mix(0.55);
    for (n, b) in [bounds.lo, bounds.hi].into_iter().enumerate() {
        let anno = chart
            .draw_series(DashedLineSeries::new(
                vec![(0.0, b), (t_end, b)],
                6,
                4,
                gray.stroke_width(1),
            ))
            .map_err(fail)?;
        if n == 0 {
            anno.label(format!("bounds [{}, {}]", bounds.lo, bounds.hi))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 14, y)], gray));
        }
    }
    for (k, axis) in ["x", "y", "z"].into_iter().enumerate() {
        let c = AXIS_COLORS[k];
        chart
            .draw_series(LineSeries::new(
                data.iter()
                    .enumerate()
                    .map(|(j, p)| (j as f64 * doc.dt, p[k])),
                c.stroke_width(1),
            ))
            .map_err(fail)?
            .label(axis)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 14, y)], c.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.5))
        .label_font(("sans-serif", 12))
        .draw()
        .map_err(fail)?;
    Ok(())
}
