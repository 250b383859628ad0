//! Typed errors of network description, build and simulation.

use std::sync::Arc;

use thiserror::Error;

/// An invalid network description or a failed build: always names the object and the bad value.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum BuildError {
    /// A parameter of an object is outside its allowed range.
    #[error("{object}: {field} = {value} is invalid (allowed: {allowed})")]
    InvalidParameter {
        /// The object, e.g. `ensemble "osc0"` or `connection 3 (a -> b)`.
        object: String,
        /// The parameter name.
        field: String,
        /// The offending value, formatted.
        value: String,
        /// The allowed range, in words.
        allowed: String,
    },
    /// Sizes that must agree do not.
    #[error("{object}: dimension mismatch: {what} (expected {expected}, got {got})")]
    DimensionMismatch {
        /// The object.
        object: String,
        /// Which sizes disagree.
        what: String,
        /// The expected size.
        expected: usize,
        /// The actual size.
        got: usize,
    },
    /// A slice reaches past the end of the object it slices.
    #[error("{object}: slice {start}..{end} out of range for size {size}")]
    SliceOutOfRange {
        /// The sliced object.
        object: String,
        /// Slice start (inclusive).
        start: usize,
        /// Slice end (exclusive).
        end: usize,
        /// The size of the object.
        size: usize,
    },
    /// A cycle of connections none of which has a synapse (Nengo: "algebraic loop").
    #[error("algebraic loop with no synapse through: {objects}")]
    AlgebraicLoop {
        /// The objects on the loop, in order.
        objects: String,
    },
    /// A user function returned the wrong number of values or a non-finite value.
    #[error("{object}: function {problem}")]
    BadFunction {
        /// The connection or node owning the function.
        object: String,
        /// What went wrong, with the values.
        problem: String,
    },
    /// A handle does not belong to this network.
    #[error("unknown {kind} handle {index}")]
    UnknownHandle {
        /// Kind of handle (ensemble, node, probe).
        kind: &'static str,
        /// Its index.
        index: usize,
    },
    /// A backend (e.g. a chip model) could not build the network; `source` is its own error.
    #[error("{backend} backend: {source}")]
    Backend {
        /// The backend's name, e.g. `loihi`.
        backend: String,
        /// The backend's own error.
        #[source]
        source: BackendError,
    },
    /// The thread pool for the decoder solves could not be created.
    #[error("could not create a thread pool of {threads} threads: {reason}")]
    ThreadPool {
        /// Threads asked for (0 = one per core).
        threads: usize,
        /// The operating system's or rayon's reason.
        reason: String,
    },
    /// The build was cancelled through [`crate::BuildOptions::cancel`] (checked before each
    /// ensemble's decoder solve and between its phases).
    #[error("build cancelled")]
    Cancelled,
    /// The simulator's stepping threads could not be started.
    #[error("could not start {helpers} stepping threads (of {threads}): {reason}")]
    ThreadTeam {
        /// Helper threads asked for (the calling thread is the last one).
        helpers: usize,
        /// Threads in all.
        threads: usize,
        /// The operating system's reason.
        reason: String,
    },
    /// An internal invariant of the built simulator does not hold (a bug in `nef`: please
    /// report it with the network).
    #[error("internal error: {what}")]
    Internal {
        /// The invariant that failed.
        what: String,
    },
    /// The decoder solve failed (e.g. a non-positive pivot in the Cholesky factorisation).
    #[error("{object}: decoder solve failed: {reason}")]
    SolverFailed {
        /// The ensemble whose Gram matrix failed.
        object: String,
        /// Why.
        reason: String,
    },
    /// The build would need more memory than the machine has available: refused before any
    /// allocation (the estimate is [`crate::builder::estimate_build_bytes`]: decoder solves hold
    /// an eval-points × neurons activity matrix and a neurons × neurons Gram matrix).
    #[error(
        "{object}: the build needs about {:.1} GiB of memory (estimated, decoder solves of \
         activities and Gram matrix), more than the {:.1} GiB available",
        gib(*.bytes_needed),
        gib(*.bytes_available)
    )]
    TooLarge {
        /// The largest ensemble (name, neurons, eval points) and the count solved at a time.
        object: String,
        /// Estimated peak bytes of the build.
        bytes_needed: u64,
        /// Bytes available (`MemAvailable` of `/proc/meminfo`).
        bytes_available: u64,
    },
}

/// Bytes in GiB, for messages.
fn gib(bytes: u64) -> f64 {
    bytes as f64 / (1u64 << 30) as f64
}

/// A backend's own build error inside [`BuildError::Backend`]: shared, so the error stays
/// `Clone`; two are equal when their messages are.
#[derive(Debug, Clone)]
pub struct BackendError(pub Arc<dyn std::error::Error + Send + Sync + 'static>);

impl BackendError {
    /// Wraps a backend's error.
    pub fn new(e: impl std::error::Error + Send + Sync + 'static) -> Self {
        BackendError(Arc::new(e))
    }
    /// The backend's error, to downcast to its own type.
    pub fn inner(&self) -> &(dyn std::error::Error + Send + Sync + 'static) {
        &*self.0
    }
}

impl std::fmt::Display for BackendError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.0.fmt(f)
    }
}

impl std::error::Error for BackendError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        self.0.source()
    }
}

impl PartialEq for BackendError {
    fn eq(&self, other: &Self) -> bool {
        self.0.to_string() == other.0.to_string()
    }
}

/// A failure while simulating: names the object and the time step.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum SimError {
    /// A node or Direct-mode function misbehaved at run time.
    #[error("{object} at step {step} (t = {time_s:.6} s): {problem}")]
    BadValue {
        /// The node or connection.
        object: String,
        /// Step number (first step is 1).
        step: u64,
        /// Simulated time in seconds.
        time_s: f64,
        /// What went wrong, with the values.
        problem: String,
    },
    /// A value given to the simulator from outside (e.g. `set_input`) is invalid.
    #[error("{object}: {problem}")]
    BadInput {
        /// The object addressed.
        object: String,
        /// What is wrong.
        problem: String,
    },
    /// The requested run length is not a non-negative finite number of seconds.
    #[error("run length {seconds} s is invalid (allowed: finite, >= 0)")]
    BadDuration {
        /// The requested duration in seconds.
        seconds: f64,
    },
}
