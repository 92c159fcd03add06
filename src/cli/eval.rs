//! `stlc eval FILE TRAJ.json`: the robustness of a given trajectory.

use super::{Color, Exit, SmoothArgs};
use std::fmt::Write;
use stlc::sema::print::num;

/// Arguments of `stlc eval`.
#[derive(clap::Args)]
#[command(allow_negative_numbers = true)]
pub struct Args {
    /// The mission file (`-` reads standard input).
    file: String,
    /// The trajectory: `{"dt": .., "agents": [{"name": "uav[1]", "p": [[x,y,z], ..], "v": .., "a": ..}]}`
    /// (a plan.json written by `stlc plan` works too). `-` reads standard input.
    trajectory: String,
    /// Override the size of the file's fleet.
    #[arg(long, value_name = "N", value_parser = super::fleet_size)]
    agents: Option<u64>,
    /// Print `{"robustness", "smooth_robustness", "delta", "satisfied", "lowest"}` as JSON
    /// (`lowest`: the five lowest terms of the mission's conjunction, each `{"term",
    /// "agents", "robustness", "time_s"}`, lowest first).
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    smooth: SmoothArgs,
    /// Colour diagnostics.
    #[arg(long, value_enum, default_value_t = Color::Auto)]
    color: Color,
}

fn json_num(x: f64) -> String {
    // JSON has no infinities: `true`/`false` missions give +-inf, printed as null.
    if x.is_finite() {
        format!("{x}")
    } else {
        "null".to_string()
    }
}

/// Runs `stlc eval`. Exit 0 when the trajectory satisfies the mission (robustness > 0), 3 when
/// it does not.
pub fn run(args: Args) -> Exit {
    if args.file == "-" && args.trajectory == "-" {
        eprintln!("error: the mission and the trajectory cannot both be read from standard input");
        return Exit::Usage;
    }
    let traj = match super::read_source(&args.trajectory) {
        Ok(s) => s,
        Err(e) => return e,
    };
    // A plan made with `--agents N` has N agents: the mission is checked at that size.
    let fit = stlc::traj::agent_count(&traj.text);
    let super::Loaded {
        mission: m,
        tape,
        smoothing,
        k,
        ..
    } = match super::load_tape_fit(&args.file, args.agents, fit, args.color, &args.smooth) {
        Ok(x) => x,
        Err(e) => return e,
    };
    let signals = match stlc::traj::parse(&traj.text, &m, &tape) {
        Ok(s) => s,
        Err(errors) => {
            let diags: Vec<_> = errors.iter().map(|e| e.diagnostic(&traj.text)).collect();
            super::report(&diags, &traj, args.color);
            return super::exit_for(&diags);
        }
    };
    let mut ev = stlc::ir::Evaluator::new(&tape);
    let smooth = ev.smooth(&signals, k);
    let exact = ev.exact(&signals);
    let (down, up) = tape.error_bound(k);
    let delta = down.max(up);
    let satisfied = stlc::ir::satisfies(exact);
    let mut o = String::new();
    if args.json {
        let lowest = stlc::traj::LowestTerm::list(&ev, stlc::plan::file::LOWEST_TERMS);
        writeln!(
            o,
            "{{\"robustness\": {}, \"smooth_robustness\": {}, \"delta\": {}, \"satisfied\": {satisfied}, \"lowest\": {}}}",
            json_num(exact),
            json_num(smooth),
            json_num(delta),
            serde_json::to_string(&lowest).expect("JSON of strings and numbers")
        )
        .unwrap();
    } else {
        let verdict = if satisfied {
            "satisfied"
        } else if exact == 0.0 {
            "inconclusive: exactly on the boundary"
        } else {
            "violated"
        };
        writeln!(o, "robustness         {}  ({verdict})", num(exact)).unwrap();
        let kind = match smoothing {
            stlc::ir::Smoothing::Lse => "lse",
            stlc::ir::Smoothing::Under => "under",
        };
        writeln!(
            o,
            "smooth robustness  {}  (k = {}, {kind}; smooth is within [exact - {}, exact + {}], delta = {})",
            num(smooth),
            num(k),
            num(down),
            num(up),
            num(delta)
        )
        .unwrap();
        // The conjunct with the lowest robustness, and when it is attained.
        if let Some(l) = stlc::ir::eval::lowest_conjuncts(&ev, 1).first() {
            let label = if tape.conjuncts().len() > 1 {
                "lowest conjunct"
            } else {
                "mission"
            };
            writeln!(
                o,
                "{label:<18} {}  = {} at t = {} s",
                l.conjunct.text,
                num(l.value),
                num(l.sample as f64 * tape.dt())
            )
            .unwrap();
        }
    }
    super::out(&o);
    if satisfied {
        Exit::Ok
    } else {
        Exit::Unsatisfied
    }
}
