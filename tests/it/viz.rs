//! `stlc plot` (SVG structure), `stlc view` (self-contained page, rendered in headless
//! Chromium) and the region roles both draw from.

use super::common::{stlc_cli, tmpdir};
use std::path::{Path, PathBuf};
use stlc::viz::{self, Role};

/// Plans reach_avoid with `agents` agents (a short run: only the pictures matter here).
fn small_plan(dir: &Path, agents: usize, plot: bool) -> (PathBuf, serde_json::Value) {
    let out = dir.join("plan.json");
    let svg = dir.join("plan-from-plan.svg");
    let n = agents.to_string();
    let mut args = vec![
        "plan",
        "specs/reach_avoid.stl",
        "--agents",
        &n,
        "--max-iter",
        "120",
        "--out",
        out.to_str().unwrap(),
    ];
    if plot {
        args.extend(["--plot", svg.to_str().unwrap()]);
    }
    let o = stlc_cli(&args);
    assert!(
        matches!(o.status.code(), Some(0 | 3)),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let doc = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    (out, doc)
}

/// The opening tags `<NAME ...` of an SVG, without their `points`.
fn tags<'a>(svg: &'a str, name: &str) -> Vec<&'a str> {
    let open = format!("<{name} ");
    svg.match_indices(&open)
        .map(|(i, _)| {
            let rest = &svg[i..];
            &rest[..rest.find('>').unwrap()]
        })
        .collect()
}

fn count(tags: &[&str], attrs: &[&str]) -> usize {
    tags.iter()
        .filter(|t| attrs.iter().all(|a| t.contains(a)))
        .count()
}

/// The text of every `<text>` element.
fn texts(svg: &str) -> Vec<String> {
    svg.match_indices("<text ")
        .map(|(i, _)| {
            let rest = &svg[i..];
            let body = &rest[rest.find('>').unwrap() + 1..];
            body[..body.find("</text>").unwrap()].trim().to_string()
        })
        .collect()
}

fn hex(c: (u8, u8, u8)) -> String {
    format!("#{:02X}{:02X}{:02X}", c.0, c.1, c.2)
}

#[test]
fn plot_draws_every_agent_region_label_and_legend() {
    let d = tmpdir("plot");
    let agents = 3;
    let (plan, doc) = small_plan(&d, agents, true);
    let svg_path = d.join("plan.svg");
    let o = stlc_cli(&[
        "plot",
        plan.to_str().unwrap(),
        "--out",
        svg_path.to_str().unwrap(),
    ]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let svg = std::fs::read_to_string(&svg_path).unwrap();
    // `plan --plot` draws the same picture.
    assert_eq!(
        svg,
        std::fs::read_to_string(d.join("plan-from-plan.svg")).unwrap()
    );
    assert!(svg.starts_with("<svg"), "{}", &svg[..100]);
    assert!(svg.trim_end().ends_with("</svg>"));

    let lines = tags(&svg, "polyline");
    let segments = tags(&svg, "line");
    let waypoints = doc["agents"][0]["waypoints"].as_array().unwrap().len();
    for i in 0..agents {
        let c = format!("stroke=\"{}\"", hex(viz::PALETTE[i]));
        // One path per agent in each of the two map views, and its legend sample.
        assert_eq!(count(&lines, &[&c, "stroke-width=\"2\""]), 2, "agent {i}");
        assert_eq!(
            count(&lines, &[&c, "stroke-width=\"3\""]),
            1,
            "agent {i} legend"
        );
        // Waypoints p^1..p^N as crosses (two strokes each) in both views.
        assert_eq!(
            count(&segments, &[&c]),
            2 * 2 * (waypoints - 1),
            "agent {i}"
        );
    }
    // Starts: one dot per agent and view.
    assert_eq!(tags(&svg, "circle").len(), 2 * agents);
    // One filled shape per region and view, coloured by role: G to reach, U to avoid; the
    // workspace is an outline (width 2, black) in both views.
    let shapes = tags(&svg, "polygon");
    let reach = format!("fill=\"{}\"", hex(viz::role_color(Role::Reach)));
    let avoid = format!("fill=\"{}\"", hex(viz::role_color(Role::Avoid)));
    assert_eq!(shapes.len(), 4, "{shapes:?}");
    assert_eq!(count(&shapes, &[&reach]), 2);
    assert_eq!(count(&shapes, &[&avoid]), 2);
    assert_eq!(
        count(&lines, &["stroke=\"#000000\"", "stroke-width=\"2\""]),
        2
    );
    // Velocity and acceleration: one line per axis, agent and panel.
    for c in ["#C82828", "#1E8C3C", "#0000FF"] {
        let s = format!("stroke=\"{c}\"");
        assert_eq!(
            count(&lines, &[&s, "stroke-width=\"1\""]),
            2 * agents,
            "{c}"
        );
    }

    let t = texts(&svg);
    let has = |s: &str| t.iter().filter(|x| x.as_str() == s).count();
    assert_eq!(has("x [m]"), 2);
    assert_eq!(has("y [m]"), 1);
    assert_eq!(has("z [m]"), 1);
    assert_eq!(has("iteration"), 1);
    assert_eq!(has("robustness [m]"), 1);
    assert_eq!(has("t [s]"), 2 * agents);
    assert_eq!(has("velocity [m/s]"), agents);
    assert_eq!(has("acceleration [m/s²]"), agents);
    for name in ["uav[1]", "uav[2]", "uav[3]"] {
        assert_eq!(has(name), 1, "legend entry {name}");
        assert_eq!(has(&format!("{name}: velocity per axis")), 1);
    }
    assert_eq!(has("G (reach)"), 1);
    assert_eq!(has("U (avoid)"), 1);
    assert_eq!(has("arena (workspace)"), 1);
    assert_eq!(has("exact robustness"), 1);
    assert_eq!(has("smooth robustness"), 1);
    let first = doc["history"]
        .as_array()
        .unwrap()
        .iter()
        .find(|h| h["robustness"].as_f64().unwrap() > 0.0)
        .map(|h| h["iter"].as_u64().unwrap());
    match first {
        Some(i) => assert_eq!(has(&format!("first satisfied (iteration {i})")), 1),
        None => assert!(!t.iter().any(|x| x.starts_with("first satisfied"))),
    }
}

#[test]
fn region_roles_follow_polarity() {
    let src = "
        region A = box([0, 0, 0], [1, 1, 1]);
        region B = box([2, 0, 0], [3, 1, 1]);
        region C = box([4, 0, 0], [5, 1, 1]);
        region D = ball([6, 0, 0], 0.5);
        region E = box([8, 0, 0], [9, 1, 1]);
        region F = box([10, 0, 0], [11, 1, 1]);
        region H = box([12, 0, 0], [13, 1, 1]);
        agent a { start = [0.5, 0.5, 0.5]; }
        mission eventually[0, 5] (a in A)
            && always[0, 5] !(a in B)
            && ((a in C) -> !(a in D))
            && ((a in E) <-> (a in A))
            && !((a in A) until[0, 2] (a in H))
            && eventually[0, 5] (a in H);
    ";
    let out = stlc::compile(src, &Default::default());
    let m = out
        .mission
        .unwrap_or_else(|| panic!("{:?}", out.diagnostics));
    assert_eq!(
        viz::region_roles(&m),
        vec![
            Role::Both,   // A: reached; under the iff and the negated until too
            Role::Avoid,  // B: negated
            Role::Avoid,  // C: the antecedent of an implication
            Role::Avoid,  // D: a negated consequent
            Role::Both,   // E: a side of an iff
            Role::Unused, // F: not in the formula
            Role::Both,   // H: under a negated until, and reached
        ]
    );
}

#[test]
fn plot_and_view_errors() {
    let d = tmpdir("plot-errors");
    let (plan, _) = small_plan(&d, 2, false);
    let plan = plan.to_str().unwrap();
    let out = d.join("x.svg");
    let out = out.to_str().unwrap();
    let run = |args: &[&str]| {
        let o = stlc_cli(args);
        (
            o.status.code(),
            String::from_utf8_lossy(&o.stderr).into_owned(),
        )
    };

    let (code, err) = run(&["plot", "no/such/plan.json", "--out", out]);
    assert_eq!(code, Some(2));
    assert!(
        err.contains("cannot read `no/such/plan.json`: no such file"),
        "{err}"
    );

    let bad = d.join("bad.json");
    std::fs::write(
        &bad,
        "{\"dt\": 0.05, \"agents\": [\n  {\"name\": \"uav[1]\", \"p\": [[0, 0, NaN]]}]}",
    )
    .unwrap();
    let (code, err) = run(&["plot", bad.to_str().unwrap(), "--out", out]);
    assert_eq!(code, Some(1));
    assert!(
        err.contains("stlc::plan-file") && err.contains("bad.json:2:35"),
        "{err}"
    );

    let text = std::fs::read_to_string(plan).unwrap();
    let moved = d.join("moved.json");
    std::fs::write(
        &moved,
        text.replace("specs/reach_avoid.stl", "nowhere/gone.stl"),
    )
    .unwrap();
    let (code, err) = run(&["view", moved.to_str().unwrap(), "--out", out]);
    assert_eq!(code, Some(2));
    assert!(
        err.contains("`nowhere/gone.stl` cannot be found") && err.contains("--spec"),
        "{err}"
    );
    // --spec finds it.
    let (code, err) = run(&[
        "view",
        moved.to_str().unwrap(),
        "--spec",
        "specs/reach_avoid.stl",
        "--out",
        out,
    ]);
    assert_eq!(code, Some(0), "{err}");

    // A mission whose agents are not the plan's.
    let (code, err) = run(&[
        "plot",
        plan,
        "--spec",
        "specs/surveillance.stl",
        "--out",
        out,
    ]);
    assert_eq!(code, Some(1));
    assert!(
        err.contains("the plan's agent `uav[1]` is not in the mission"),
        "{err}"
    );

    let ragged = d.join("ragged.json");
    std::fs::write(&ragged, "{\"dt\": 0.05, \"agents\": [{\"name\": \"uav[1]\", \"p\": [[0, 0, 1], [0, 0, 1]], \"v\": [[0, 0, 0]]}]}").unwrap();
    let (code, err) = run(&[
        "plot",
        ragged.to_str().unwrap(),
        "--spec",
        "specs/reach_avoid.stl",
        "--out",
        out,
    ]);
    assert_eq!(code, Some(1));
    assert!(
        err.contains("agents[0].v has 1 samples, agents[0].p has 2"),
        "{err}"
    );
}

#[test]
fn view_is_one_self_contained_page() {
    let d = tmpdir("view");
    let (plan, _) = small_plan(&d, 2, false);
    let page = d.join("plan.html");
    let o = stlc_cli(&[
        "view",
        plan.to_str().unwrap(),
        "--out",
        page.to_str().unwrap(),
    ]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let html = std::fs::read_to_string(&page).unwrap();
    assert!(html.starts_with("<!DOCTYPE html>"));
    assert!(html.contains("<canvas id=\"view\""));
    for remote in ["src=", "href=", "http://", "https://", "@import"] {
        assert!(!html.contains(remote), "the page refers to `{remote}`");
    }
    // The three script blocks (error hook, data, renderer) and nothing closes them early.
    assert_eq!(html.matches("<script").count(), 3);
    assert_eq!(html.matches("</script>").count(), 3);
    for part in [
        "uav[1]",
        "uav[2]",
        "\"name\":\"G\"",
        "\"kind\":\"box\"",
        "id=\"time\"",
        "id=\"play\"",
    ] {
        assert!(html.contains(part), "missing {part}");
    }
}

/// Debian's Chromium, or `STLC_CHROMIUM`. `.ci/run` installs it and sets
/// `STLC_REQUIRE_BROWSER=1`, which turns its absence into a failure.
fn chromium() -> Option<PathBuf> {
    let found = std::env::var_os("STLC_CHROMIUM")
        .map(PathBuf::from)
        .or_else(|| {
            ["/usr/bin/chromium", "/usr/bin/chromium-browser"]
                .iter()
                .map(PathBuf::from)
                .find(|p| p.exists())
        });
    if found.is_none() {
        assert!(
            std::env::var_os("STLC_REQUIRE_BROWSER").is_none(),
            "STLC_REQUIRE_BROWSER is set but Chromium is not installed"
        );
        eprintln!("skipped: no Chromium (install Debian's `chromium` to run this test)");
    }
    found
}

fn headless(browser: &Path, profile: &Path, extra: &[&str], page: &Path) -> std::process::Output {
    std::process::Command::new(browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--hide-scrollbars",
            "--virtual-time-budget=3000",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .args(extra)
        .arg(format!("file://{}", page.display()))
        .output()
        .expect("running chromium")
}

/// Whether the page rendered without a script error, from its DOM after the scripts ran.
fn rendered_cleanly(browser: &Path, dir: &Path, page: &Path) -> (bool, String) {
    let o = headless(browser, &dir.join("profile-dom"), &["--dump-dom"], page);
    let dom = String::from_utf8_lossy(&o.stdout).into_owned();
    let tag = |name: &str| {
        dom.find(&format!("<{name}"))
            .map(|i| dom[i..i + dom[i..].find('>').unwrap_or(0)].to_string())
            .unwrap_or_default()
    };
    let ok = tag("body").contains("data-rendered=\"1\"") && !tag("html").contains("data-errors");
    (ok, dom)
}

#[test]
fn view_renders_in_headless_chromium() {
    let Some(browser) = chromium() else { return };
    let d = tmpdir("chromium");
    let (plan, _) = small_plan(&d, 2, false);
    let page = d.join("plan.html");
    let o = stlc_cli(&[
        "view",
        plan.to_str().unwrap(),
        "--out",
        page.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0));

    let (ok, dom) = rendered_cleanly(&browser, &d, &page);
    assert!(
        ok,
        "script error or no render:\n{}",
        &dom[dom.len().saturating_sub(2000)..]
    );

    let shot = d.join("shot.png");
    let (w, h) = (900u32, 640u32);
    let o = headless(
        &browser,
        &d.join("profile-shot"),
        &[
            &format!("--window-size={w},{h}"),
            &format!("--screenshot={}", shot.display()),
        ],
        &page,
    );
    assert!(
        shot.exists(),
        "no screenshot: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&shot).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!((info.width, info.height), (w, h));
    let px = info.color_type.samples();
    let pixels: Vec<[u8; 3]> = buf[..info.buffer_size()]
        .chunks(px)
        .map(|c| [c[0], c[1], c[2]])
        .collect();
    // Not blank: the canvas background is #f6f8fa; regions, paths and text cover a good
    // part of the picture, and the first agent's colour is on it.
    let background = pixels
        .iter()
        .filter(|p| **p == [0xf6, 0xf8, 0xfa] || **p == [255, 255, 255])
        .count();
    let drawn = pixels.len() - background;
    assert!(
        drawn * 50 > pixels.len(),
        "only {drawn} of {} pixels drawn",
        pixels.len()
    );
    let close = |p: &[u8; 3], c: (u8, u8, u8)| {
        (p[0] as i32 - c.0 as i32).abs()
            + (p[1] as i32 - c.1 as i32).abs()
            + (p[2] as i32 - c.2 as i32).abs()
            < 40
    };
    for (i, c) in viz::PALETTE[..2].iter().enumerate() {
        let n = pixels.iter().filter(|p| close(p, *c)).count();
        assert!(n > 20, "agent {i}'s colour is on {n} pixels only");
    }
    let n = pixels
        .iter()
        .filter(|p| close(p, viz::role_color(Role::Avoid)))
        .count();
    assert!(n > 100, "the avoid region's colour is on {n} pixels only");

    // Spheres (a ball region) and a file with no history render too.
    let spec = d.join("ball.stl");
    std::fs::write(
        &spec,
        "region B = ball([1, 1, 1], 0.5);\nplanner { dt = 500ms; }\nagent a { start = [0, 0, 1]; }\nmission eventually[0, 1] (a in B);\n",
    )
    .unwrap();
    let traj = d.join("traj.json");
    std::fs::write(
        &traj,
        r#"{"dt": 0.5, "agents": [{"name": "a", "p": [[0, 0, 1], [0.5, 0.5, 1], [1, 1, 1]]}]}"#,
    )
    .unwrap();
    let ball = d.join("ball.html");
    let o = stlc_cli(&[
        "view",
        traj.to_str().unwrap(),
        "--spec",
        spec.to_str().unwrap(),
        "--out",
        ball.to_str().unwrap(),
    ]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let (ok, dom) = rendered_cleanly(&browser, &d, &ball);
    assert!(ok, "ball page: {}", &dom[dom.len().saturating_sub(2000)..]);
    let o = stlc_cli(&[
        "plot",
        traj.to_str().unwrap(),
        "--spec",
        spec.to_str().unwrap(),
        "--out",
        d.join("ball.svg").to_str().unwrap(),
    ]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );

    // The check can fail: the same page with a script error is caught.
    let broken = d.join("broken.html");
    let html = std::fs::read_to_string(&page).unwrap();
    std::fs::write(
        &broken,
        html.replace(
            "resize();\n  draw();",
            "resize();\n  draw(undefinedThing.x);",
        ),
    )
    .unwrap();
    let (ok, _) = rendered_cleanly(&browser, &d, &broken);
    assert!(!ok, "a script error went unnoticed");
}
