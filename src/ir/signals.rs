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

    /// Sets every value to 0.
    pub fn clear(&mut self) {
        self.data.iter_mut().for_each(|x| *x = 0.0);
    }
}

impl Signal {
    /// All three, in order.
    pub const ALL: [Signal; 3] = [Signal::Pos, Signal::Vel, Signal::Acc];
}
