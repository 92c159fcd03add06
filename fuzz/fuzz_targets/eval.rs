//! (b) Random *valid* missions and trajectories through lowering and the exact, smooth and
//! gradient passes. The fuzzer's bytes drive a generator that writes mission text from the
//! grammar (regions, agents, planner settings, every operator, quantifiers, intervals on the
//! sample grid) and a trajectory; the checks:
//! - the mission checks and lowers (the generator writes only valid missions);
//! - the exact robustness is not NaN; where it is finite, the smooth robustness (LSE and
//!   under-approximating) is finite and within the tape's reported bounds around it, and the
//!   under-approximation is not above the exact value;
//! - the gradient pass returns the smooth value and only finite partial derivatives;
//! - an incremental evaluator's planner pass (`exact_and_gradient`: incremental, restricted to
//!   the agents wanted, culled) gives the same bits as the whole passes, before and after one
//!   agent's signals change.
#![no_main]

use arbitrary::{Result, Unstructured};
use libfuzzer_sys::fuzz_target;
use stlc::ir::{Evaluator, Signals, Smoothing};
use stlc::sema::{AgentId, Axis, Signal};

struct Gen<'u, 'd> {
    u: &'u mut Unstructured<'d>,
    agents: Vec<String>,
    regions: Vec<String>,
    dt: f64,
    depth: usize,
}

impl Gen<'_, '_> {
    fn num(&mut self, lo: i32, hi: i32) -> Result<f64> {
        // Quarter steps: exact in binary, so bounds and thresholds stay on their grids.
        Ok(f64::from(self.u.int_in_range(lo * 4..=hi * 4)?) / 4.0)
    }

    fn pick<'a>(&mut self, xs: &'a [String]) -> Result<&'a str> {
        Ok(xs[self.u.choose_index(xs.len())?].as_str())
    }

    /// `[a, b]` on the sample grid, at most 2 s long.
    fn interval(&mut self) -> Result<String> {
        let a = self.u.int_in_range(0..=10)?;
        let b = a + self.u.int_in_range(0..=(2.0 / self.dt) as u32)?;
        Ok(format!(
            "[{}, {}]",
            f64::from(a) * self.dt,
            f64::from(b) * self.dt
        ))
    }

    fn agent_ref(&mut self, bound: &[String]) -> Result<String> {
        if !bound.is_empty() && self.u.arbitrary::<bool>()? {
            return Ok(self.pick(bound)?.to_string());
        }
        let agents = self.agents.clone();
        Ok(self.pick(&agents)?.to_string())
    }

    fn term(&mut self, bound: &[String], depth: usize) -> Result<String> {
        let a = self.agent_ref(bound)?;
        let axis = ["x", "y", "z"][self.u.choose_index(3)?];
        let sig = ["pos", "vel", "acc"][self.u.choose_index(3)?];
        Ok(match self.u.int_in_range(0..=9)? {
            0 => format!("{a}.{axis}"),
            1 => format!("{a}.{sig}.{axis}"),
            2 => format!(
                "norm({a}.pos - [{}, {}, {}])",
                self.num(-2, 2)?,
                self.num(-2, 2)?,
                self.num(0, 2)?
            ),
            3 => format!("dist({a}, {})", self.agent_ref(bound)?),
            4 => format!("dist_inf({a}, {})", self.agent_ref(bound)?),
            5 => format!("abs({a}.{axis})"),
            6 => format!("norm_inf({a}.{sig})"),
            7 if depth < 3 => format!(
                "{} {} {}",
                self.term(bound, depth + 1)?,
                ["+", "-"][self.u.choose_index(2)?],
                self.term(bound, depth + 1)?
            ),
            8 if depth < 3 => format!("{} * ({})", self.num(-3, 3)?, self.term(bound, depth + 1)?),
            9 if depth < 3 => format!(
                "{}({}, {})",
                ["min", "max"][self.u.choose_index(2)?],
                self.term(bound, depth + 1)?,
                self.term(bound, depth + 1)?
            ),
            _ => format!("-{a}.{axis}"),
        })
    }

    fn atom(&mut self, bound: &[String]) -> Result<String> {
        Ok(match self.u.int_in_range(0..=5)? {
            0 | 1 => {
                let regions = self.regions.clone();
                format!("({} in {})", self.agent_ref(bound)?, self.pick(&regions)?)
            }
            2 | 3 => format!(
                "({} {} {})",
                self.term(bound, 0)?,
                [">=", "<=", ">", "<"][self.u.choose_index(4)?],
                self.num(-3, 3)?
            ),
            4 => ["true", "false"][self.u.choose_index(2)?].to_string(),
            _ => format!("({} >= {})", self.term(bound, 0)?, self.term(bound, 0)?),
        })
    }

    fn formula(&mut self, bound: &mut Vec<String>) -> Result<String> {
        if self.depth >= 5 || self.u.ratio(1, 3)? {
            return self.atom(bound);
        }
        self.depth += 1;
        let f = match self.u.int_in_range(0..=11)? {
            0 => format!("!({})", self.formula(bound)?),
            1 => format!("({} && {})", self.formula(bound)?, self.formula(bound)?),
            2 => format!("({} || {})", self.formula(bound)?, self.formula(bound)?),
            3 => format!("({} -> {})", self.formula(bound)?, self.formula(bound)?),
            4 => format!("({} <-> {})", self.formula(bound)?, self.formula(bound)?),
            5 | 6 => format!("always{} {}", self.interval()?, self.paren(bound)?),
            7 | 8 => format!("eventually{} {}", self.interval()?, self.paren(bound)?),
            9 => format!(
                "({} U{} {})",
                self.paren(bound)?,
                self.interval()?,
                self.paren(bound)?
            ),
            10 => {
                let v = format!("q{}", bound.len());
                bound.push(v.clone());
                let body = self.formula(bound)?;
                bound.pop();
                let q = ["forall", "exists"][self.u.choose_index(2)?];
                format!("({q} {v} in agents: {body})")
            }
            _ => {
                let (x, y) = (format!("q{}", bound.len()), format!("q{}", bound.len() + 1));
                bound.push(x.clone());
                bound.push(y.clone());
                let body = self.formula(bound)?;
                bound.truncate(bound.len() - 2);
                format!("(forall pair ({x}, {y}) in agents: {body})")
            }
        };
        self.depth -= 1;
        Ok(f)
    }

    fn paren(&mut self, bound: &mut Vec<String>) -> Result<String> {
        Ok(format!("({})", self.formula(bound)?))
    }
}

fn mission(u: &mut Unstructured) -> Result<(String, f64)> {
    let dt = [0.05, 0.1, 0.25, 0.5][u.choose_index(4)?];
    let tau = [1.0, 2.0][u.choose_index(2)?];
    let n = u.int_in_range(1..=3)?;
    let mut g = Gen {
        u,
        agents: (1..=n).map(|i| format!("uav[{i}]")).collect(),
        regions: Vec::new(),
        dt,
        depth: 0,
    };
    let mut src = String::new();
    for r in 0..g.u.int_in_range(1..=3)? {
        let (x, y, z) = (g.num(-2, 1)?, g.num(-2, 1)?, g.num(0, 1)?);
        let (w, h, d) = (g.num(1, 2)?, g.num(1, 2)?, g.num(1, 2)?);
        if g.u.arbitrary::<bool>()? {
            src += &format!(
                "region R{r} = box([{x}, {y}, {z}], [{}, {}, {}]);\n",
                x + w,
                y + h,
                z + d
            );
        } else {
            src += &format!("region R{r} = ball([{x}, {y}, {z}], {w});\n");
        }
        g.regions.push(format!("R{r}"));
    }
    let k = [10.0, 50.0, 200.0][g.u.choose_index(3)?];
    src += &format!("planner {{ dt = {dt}s; tau = {tau}s; k = {k}; }}\n");
    src += &format!("fleet uav[{n}] {{ start = [");
    for i in 0..n {
        src += &format!("{}[{}, 0, 1]", if i > 0 { ", " } else { "" }, i);
    }
    src += "]; }\n";
    let body = g.formula(&mut Vec::new())?;
    src += &format!("mission {body};\n");
    Ok((src, k))
}

fuzz_target!(|data: &[u8]| {
    let mut u = Unstructured::new(data);
    let Ok((src, k)) = mission(&mut u) else {
        return;
    };
    let out = stlc::compile(&src, &Default::default());
    let Some(m) = out.mission else {
        panic!(
            "the generator wrote a mission that does not check:\n{src}\n{:?}",
            out.diagnostics
        );
    };
    for smoothing in [Smoothing::Lse, Smoothing::Under] {
        let tape = stlc::ir::lower(&m, smoothing).expect("a checked mission lowers");
        let mut sig = Signals::zeros(m.agents.len(), m.samples);
        for a in 0..m.agents.len() {
            for s in [Signal::Pos, Signal::Vel, Signal::Acc] {
                for ax in [Axis::X, Axis::Y, Axis::Z] {
                    for x in sig.component_mut(AgentId(a), s, ax) {
                        *x = match u.int_in_range(-1000i32..=1000) {
                            Ok(v) => f64::from(v) / 250.0,
                            Err(_) => 0.0,
                        };
                    }
                }
            }
        }
        let mut ev = Evaluator::new(&tape);
        let exact = ev.exact(&sig);
        assert!(!exact.is_nan(), "exact NaN:\n{src}");
        let smooth = ev.smooth(&sig, k);
        let (down, up) = tape.error_bound(k);
        if exact.is_finite() {
            assert!(smooth.is_finite(), "smooth {smooth}, exact {exact}:\n{src}");
            let tol = 1e-9 * (1.0 + exact.abs());
            assert!(
                smooth >= exact - down - tol && smooth <= exact + up + tol,
                "smooth {smooth} outside [{exact} - {down}, {exact} + {up}]:\n{src}"
            );
            if smoothing == Smoothing::Under {
                assert!(
                    smooth <= exact + tol,
                    "under-approximation {smooth} > exact {exact}:\n{src}"
                );
            }
        }
        let mut grad = Signals::zeros(m.agents.len(), m.samples);
        let g = ev.gradient(&sig, k, &mut grad);
        assert!(
            g == smooth || (g.is_nan() && smooth.is_nan()),
            "gradient pass value {g} != smooth {smooth}:\n{src}"
        );
        // The planner's pass on an incremental evaluator, then again after agent 0 moves (told
        // so, with other agents that did not move), half way back and forth again (told how
        // far), then back (not told: agent 0's copies were left behind by the told passes).
        let agents = m.agents.len();
        let want: Vec<bool> = (0..agents)
            .map(|_| u.arbitrary::<bool>().unwrap_or(true))
            .collect();
        let mut inc = Evaluator::incremental(&tape);
        let mut g2 = Signals::zeros(agents, m.samples);
        let mut moved = sig.clone();
        let shift = f64::from(u.int_in_range(-8i32..=8).unwrap_or(1)) / 4.0;
        for s in [Signal::Pos, Signal::Vel, Signal::Acc] {
            for ax in [Axis::X, Axis::Y, Axis::Z] {
                for x in moved.component_mut(AgentId(0), s, ax) {
                    *x += shift;
                }
            }
        }
        let told: Vec<bool> = (0..agents)
            .map(|a| a == 0 || u.arbitrary::<bool>().unwrap_or(false))
            .collect();
        // (then agent 0 half way back and forth again, told how far: the drifted passes)
        let mut half = moved.clone();
        for s in [Signal::Pos, Signal::Vel, Signal::Acc] {
            for ax in [Axis::X, Axis::Y, Axis::Z] {
                for x in half.component_mut(AgentId(0), s, ax) {
                    *x -= shift / 2.0;
                }
            }
        }
        let seq = [&sig, &moved, &half, &moved, &sig];
        for (i, &sg) in seq.iter().enumerate() {
            let mut whole = Evaluator::new(&tape);
            let mut gw = Signals::zeros(agents, m.samples);
            let (e, v) = match i {
                1 => inc.exact_and_gradient_moved(sg, k, &mut g2, &want, Some(&told)),
                2 | 3 => {
                    let d = sg.drifts(seq[i - 1]);
                    inc.exact_and_gradient_drifted(sg, k, &mut g2, &want, &told, &d)
                }
                _ => inc.exact_and_gradient(sg, k, &mut g2, &want),
            };
            let (we, wv) = (whole.exact(sg), whole.gradient(sg, k, &mut gw));
            assert!(
                e.to_bits() == we.to_bits()
                    && (v.to_bits() == wv.to_bits() || v.is_nan() && wv.is_nan()),
                "pass {i}: incremental ({e}, {v}) vs whole ({we}, {wv}):\n{src}"
            );
            for (a, &w) in want.iter().enumerate() {
                if !w {
                    continue;
                }
                for s in [Signal::Pos, Signal::Vel, Signal::Acc] {
                    for ax in [Axis::X, Axis::Y, Axis::Z] {
                        let (x, y) = (
                            g2.component(AgentId(a), s, ax),
                            gw.component(AgentId(a), s, ax),
                        );
                        assert!(
                            x.iter().zip(y).all(
                                |(x, y)| x.to_bits() == y.to_bits() || x.is_nan() && y.is_nan()
                            ),
                            "pass {i}: incremental gradient of agent {a} differs:\n{src}"
                        );
                    }
                }
            }
        }
        if exact.is_finite() {
            for a in 0..m.agents.len() {
                for s in [Signal::Pos, Signal::Vel, Signal::Acc] {
                    for ax in [Axis::X, Axis::Y, Axis::Z] {
                        assert!(
                            grad.component(AgentId(a), s, ax)
                                .iter()
                                .all(|x| x.is_finite()),
                            "non-finite gradient:\n{src}"
                        );
                    }
                }
            }
        }
    }
});
