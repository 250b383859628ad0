//! What a simulator is given (its options) and gives back (probe data, work counters).

use crate::builder::BuildOptions;
use crate::error::BuildError;

/// Options of a simulator.
#[derive(Clone, Default)]
pub struct SimOptions {
    /// Worker threads; `None` = all cores, `Some(1)` = single-threaded.
    pub threads: Option<usize>,
    /// Build options (decoder cache, progress).
    pub build: BuildOptions,
}

/// Recorded data of one probe: one row per recorded step.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ProbeData {
    /// Values per row.
    pub width: usize,
    /// Simulated time of each row in seconds.
    pub times: Vec<f64>,
    /// Row-major values.
    pub data: Vec<f64>,
}

impl ProbeData {
    /// Number of recorded rows.
    pub fn rows(&self) -> usize {
        self.times.len()
    }
    /// Row `i`.
    pub fn row(&self, i: usize) -> &[f64] {
        &self.data[i * self.width..(i + 1) * self.width]
    }
    /// Column `k` as a vector.
    pub fn column(&self, k: usize) -> Vec<f64> {
        (0..self.rows())
            .map(|i| self.data[i * self.width + k])
            .collect()
    }
}

/// Counters of work done, for runtime and energy models.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SimCounters {
    /// Steps run.
    pub steps: u64,
    /// Neuron updates (neurons × steps).
    pub neuron_updates: u64,
    /// Spikes emitted (negative ones included).
    pub spikes: u64,
    /// Decoder-row additions (spikes × outgoing decoded values).
    pub synaptic_events: u64,
}

pub(crate) fn zero_threads() -> BuildError {
    BuildError::InvalidParameter {
        object: "simulator".into(),
        field: "threads".into(),
        value: "0".into(),
        allowed: ">= 1".into(),
    }
}
