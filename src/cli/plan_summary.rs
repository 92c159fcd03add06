//! What `stlc plan` prints: the summary of a plan, and how it reads a starts file.

use super::{Color, Exit};
use std::fmt::Write;
use stlc::plan::{self, Method, Plan, Problem};
use stlc::sema::print::num;

/// Reads the starts file (`{"starts": [[x, y, z], ...]}`, [`stlc::traj::StartsFile`]).
pub fn read_starts(
    path: &str,
    agents: usize,
    color: Color,
) -> Result<Vec<nalgebra::Vector3<f64>>, Exit> {
    use stlc::diag::{Code, in_file};
    let src = super::read_source(path)?;
    let file: stlc::traj::StartsFile = serde_json::from_str(&src.text).map_err(|e| {
        let d = in_file(Code::PlanStarts, e.to_string(), Some((e.line(), e.column())), &src.text)
            .help("a starts file is {\"starts\": [[x, y, z], ...]}, one point per agent in the mission's order");
        let d = [d];
        super::report(&d, &src, color);
        super::exit_for(&d)
    })?;
    if file.starts.len() != agents {
        let d = in_file(
            Code::PlanStarts,
            format!(
                "{} starts given, but the mission has {agents} agents",
                file.starts.len()
            ),
            None,
            &src.text,
        );
        let d = [d];
        super::report(&d, &src, color);
        return Err(super::exit_for(&d));
    }
    Ok(file
        .starts
        .iter()
        .map(|p| nalgebra::Vector3::new(p[0], p[1], p[2]))
        .collect())
}

/// Why a phase stopped, in words.
fn stop_reason(stop: plan::StopReason, method: &Method) -> String {
    match stop {
        plan::StopReason::MaxIter => "iteration limit".to_string(),
        plan::StopReason::Budget => "iteration budget used up".to_string(),
        plan::StopReason::Stalled => match method {
            Method::Fbdl { settings: s, .. } => format!(
                "best robustness gained < {} in {} iterations",
                s.threshold, s.patience
            ),
            Method::Centralized(_) => format!(
                "best robustness gained < {} in {} iterations",
                plan::central::SPG_THRESHOLD,
                plan::central::SPG_PATIENCE
            ),
        },
        // (SPG: the projected gradient below its tolerance; SQP: the QP step's predicted
        // ascent below its own)
        plan::StopReason::Converged => "local optimum: a first-order point".to_string(),
        plan::StopReason::LineSearch => {
            "local optimum: no ascent along the search direction".to_string()
        }
        plan::StopReason::SolverFailed => "the QP solver failed".to_string(),
        plan::StopReason::TimeBudget => "time budget used up".to_string(),
        plan::StopReason::Interrupted => "interrupted".to_string(),
        plan::StopReason::PeerLost => "an agent was lost".to_string(),
    }
}

/// The lowest terms the summary names.
const LOWEST_SHOWN: usize = 3;
/// Terms longer than this many characters are cut in the summary (plan.json has them whole).
const TERM_WIDTH: usize = 64;

pub fn summary(
    name: &str,
    m: &stlc::sema::Mission,
    p: &Problem,
    method: &Method,
    seed: u64,
    r: &Plan,
    lowest: &[stlc::traj::LowestTerm],
) -> String {
    let mut o = String::new();
    let sat = r.satisfied();
    let polish = r.polished();
    let k = method.k();
    let method_text = match method {
        Method::Fbdl {
            settings: s,
            schedule: sched,
            sqp,
            ..
        } => format!(
            "fbdl{}, alpha = {}, {} group{}{}",
            if polish {
                format!(
                    " + centralized polish ({})",
                    sqp.algorithm.name().to_uppercase()
                )
            } else {
                String::new()
            },
            s.alpha,
            sched.groups.len(),
            if sched.groups.len() == 1 { "" } else { "s" },
            if sched.block > 1 {
                format!(" (block-cyclic, {} iterations each)", sched.block)
            } else {
                String::new()
            }
        ),
        Method::Centralized(sqp) => match sqp.algorithm {
            plan::Algorithm::Spg => format!(
                "centralized SPG (non-monotone memory {})",
                plan::central::SPG_MEMORY
            ),
            plan::Algorithm::Sqp => {
                format!("centralized SQP (L-BFGS memory {})", plan::central::MEMORY)
            }
        },
    };
    writeln!(
        o,
        "plan: {name}: {} agent{}, seed {seed}, k = {}, {method_text}",
        p.agents(),
        if p.agents() == 1 { "" } else { "s" },
        num(k),
    )
    .unwrap();
    writeln!(
        o,
        "result             {}",
        if sat { "satisfied" } else { "NOT satisfied" }
    )
    .unwrap();
    writeln!(o, "robustness         {}  (exact)", num(r.robustness)).unwrap();
    writeln!(
        o,
        "smooth robustness  {}  (delta = {})",
        num(r.smooth_robustness),
        num(r.delta)
    )
    .unwrap();
    let why = if polish {
        r.phases
            .iter()
            .filter(|ph| ph.solver != plan::finish::PHASE)
            .map(|ph| format!("{}: {}", ph.solver, stop_reason(ph.stop, method)))
            .collect::<Vec<_>>()
            .join("; then ")
    } else {
        stop_reason(r.stop, method)
    };
    writeln!(
        o,
        "iterations         {} (best at {}; stopped: {why})",
        r.iterations, r.best_iter
    )
    .unwrap();
    // The finishing phase: what it raised, from the phase before it.
    if let Some(i) = r
        .phases
        .iter()
        .position(|ph| ph.solver == plan::finish::PHASE)
    {
        let ph = &r.phases[i];
        // (the best of the phases before it: the plan it started from)
        let before = r.phases[..i]
            .iter()
            .map(|ph| ph.robustness)
            .fold(f64::NEG_INFINITY, f64::max);
        writeln!(
            o,
            "finishing phase    {} sweep{}, robustness {} -> {} ({:.3} s; {})",
            ph.iterations,
            if ph.iterations == 1 { "" } else { "s" },
            num(before),
            num(ph.robustness),
            ph.time_s,
            match ph.stop {
                plan::StopReason::MaxIter => "sweep limit".to_string(),
                plan::StopReason::TimeBudget => "time budget used up".to_string(),
                _ => "converged".to_string(),
            }
        )
        .unwrap();
    }
    match (r.t_sat, r.sat_iter) {
        (Some(t), Some(i)) => writeln!(o, "T_sat              {t:.4} s (iteration {i})").unwrap(),
        _ => writeln!(o, "T_sat              - (never satisfied)").unwrap(),
    }
    writeln!(
        o,
        "T_term             {:.4} s (wall clock, gradients included; {} ms/iteration: {:.0}% subproblems, {:.0}% robustness and gradient)",
        r.t_term,
        {
            // Three significant digits: 0.0962, 1.08, 40.8.
            let ms = 1e3 * r.t_term / r.iterations.max(1) as f64;
            let digits = if ms > 0.0 && ms.is_finite() {
                (2 - ms.log10().floor() as i32).clamp(0, 6) as usize
            } else {
                1
            };
            format!("{ms:.digits$}")
        },
        100.0 * r.qp_s / r.t_term.max(1e-12),
        100.0 * r.tape_s / r.t_term.max(1e-12)
    )
    .unwrap();
    // What limits the margin: the lowest terms, their agents and critical times.
    for (i, t) in lowest.iter().take(LOWEST_SHOWN).enumerate() {
        let mut text = t.term.clone();
        if text.chars().count() > TERM_WIDTH {
            text = text.chars().take(TERM_WIDTH - 3).collect::<String>() + "...";
        }
        writeln!(
            o,
            "{:<18} {:>9}  {text}  ({}; t = {} s)",
            if i == 0 { "lowest terms" } else { "" },
            num(t.robustness),
            t.agents.join(", "),
            num(t.time_s)
        )
        .unwrap();
    }
    if r.qp_failures.total() > 0 {
        let by: Vec<String> = r
            .qp_failures
            .0
            .iter()
            .map(|(status, n)| format!("{status} {n}"))
            .collect();
        writeln!(
            o,
            "warning            {} subproblem(s) failed to solve ({}); those agents kept their waypoints",
            r.qp_failures.total(),
            by.join(", ")
        )
        .unwrap();
    }
    let w = p
        .names
        .iter()
        .map(|n| n.len())
        .filter(|n| *n <= stlc::sema::print::MAX_ALIGN)
        .max()
        .unwrap_or(5)
        .max(5);
    writeln!(
        o,
        "{:<w$}  {:<26}  {:>17}  {:>17}  {:>8}  {:>8}",
        "agent", "start", "peak |v_axis|/max", "peak |a_axis|/max", "peak |v|", "peak |a|"
    )
    .unwrap();
    for (i, a) in m.agents.iter().enumerate() {
        let st = p.starts[i];
        let pk = &plan::peaks(&p.map, &r.waypoints[i], plan::peak_steps(&p.map));
        let vmax = a.vel.hi.max(-a.vel.lo);
        let amax = a.acc.hi.max(-a.acc.lo);
        writeln!(
            o,
            "{:<w$}  {:<26}  {:>17}  {:>17}  {:>8.3}  {:>8.3}",
            a.name,
            format!("[{:.3}, {:.3}, {:.3}]", st[0], st[1], st[2]),
            format!(
                "{:.3} / {}",
                pk.vel.iter().fold(0.0f64, |x, y| x.max(*y)),
                num(vmax)
            ),
            format!(
                "{:.3} / {}",
                pk.acc.iter().fold(0.0f64, |x, y| x.max(*y)),
                num(amax)
            ),
            pk.speed,
            pk.accel
        )
        .unwrap();
    }
    o
}
