//! Sampled signals of every agent: the tape's input, and its gradient's shape.

use crate::sema::{AgentId, Axis, Signal};

/// Position, velocity and acceleration of every agent at every sample, in one flat buffer
/// indexed `[agent][signal][axis][sample]`.
#[derive(Clone, Debug, PartialEq)]
pub struct Signals {
    /// Samples per component.
    pub samples: usize,
    /// Number of agents.
    pub agents: usize,
    /// The values.
    pub data: Vec<f64>,
}

impl Signals {
    /// All zeros.
    pub fn zeros(agents: usize, samples: usize) -> Self {
        Signals {
            samples,
            agents,
            data: vec![0.0; agents * 9 * samples],
        }
    }

    fn base(&self, agent: AgentId, signal: Signal, axis: Axis) -> usize {
        Signals::flat_index(self.samples, agent.0, signal, axis, 0)
    }

    /// The index in [`Signals::data`] of `agent`'s `signal` component `axis` at sample `k`,
    /// with `samples` samples per component.
    pub fn flat_index(samples: usize, agent: usize, signal: Signal, axis: Axis, k: usize) -> usize {
        ((agent * 3 + signal as usize) * 3 + axis as usize) * samples + k
    }

    /// One component over all samples.
    pub fn component(&self, agent: AgentId, signal: Signal, axis: Axis) -> &[f64] {
        let b = self.base(agent, signal, axis);
        &self.data[b..b + self.samples]
    }

    /// One component over all samples, mutable.
    pub fn component_mut(&mut self, agent: AgentId, signal: Signal, axis: Axis) -> &mut [f64] {
        let b = self.base(agent, signal, axis);
        &mut self.data[b..b + self.samples]
    }

    /// Per agent, the largest change of any of its signal values from `old` (the same shape):
    /// what [`crate::ir::Evaluator::exact_and_gradient_drifted`] is told (+∞ for an agent
    /// with a value that is not a number in either).
    pub fn drifts(&self, old: &Signals) -> Vec<f64> {
        assert_eq!(self.data.len(), old.data.len(), "signals of another shape");
        let per = self.data.len() / self.agents.max(1);
        (0..self.agents)
            .map(|a| {
                let run = a * per..(a + 1) * per;
                (self.data[run.clone()].iter())
                    .zip(&old.data[run])
                    .map(|(x, y)| (x - y).abs())
                    .fold(
                        0.0,
                        |m, d| if d.is_nan() { f64::INFINITY } else { m.max(d) },
                    )
            })
            .collect()
    }

    /// Sets every value to 0.
    pub fn clear(&mut self) {
        self.data.iter_mut().for_each(|x| *x = 0.0);
    }
}

impl Signal {
    /// All three, in order.
    pub const ALL: [Signal; 3] = [Signal::Pos, Signal::Vel, Signal::Acc];
}
