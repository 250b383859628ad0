//! # scpg — the closed-loop spiking CPG + swimming lamprey robot app
//!
//! The product a user runs (docs/closed_loop.md): scenario files (`scenarios/*.toml`, schema in
//! `docs/scenarios.md`), the closed loop at 1 ms (CPG → joint targets → body → sensors → heading
//! controller → drives), and run folders with the resolved scenario, `summary.json`, time series
//! (CSV, NPZ), plots (PNG with an embedded font, SVG) and an animation (GIF + snapshot strip).
//!
//! - [`scenario`]: [`Scenario`], loading with `--set` overrides, range checks ([`ScenarioError`]).
//! - [`control`]: [`HeadingController`] (paper eqs. 14–15) and its sign convention.
//! - [`sim`]: the closed loop ([`sim::run`]), the CPG as `Box<dyn cpg::Cpg>` ([`sim::build_cpg`]).
//! - [`summary`]: the headline numbers ([`Summary`]).
//! - [`output`], [`plots`], [`anim`]: files of the run folder, all written atomically; [`draw`]:
//!   the drawing helpers plots and animation share (font, colours, PNG/SVG, bounds, robot outline).
//! - [`app`]: one run into its folder ([`app::execute`]); [`builtin`]: the scenarios compiled in.
//! - [`viewer`]: `viewer.html`, the run in the browser (self-contained); [`serve`]: `scpg view`.
//! - [`sweep`]: parameter sweeps over any scenario key, locally or on Slurm (`scpg sweep`).

#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod anim;
pub mod app;
pub mod builtin;
pub mod control;
pub mod draw;
pub mod live;
pub mod output;
pub mod plots;
pub mod scenario;
pub mod serve;
pub mod sim;
pub mod stream;
pub mod summary;
pub mod sweep;
pub mod viewer;

pub use control::HeadingController;
pub use scenario::{CpgModel, Scenario, ScenarioError};
pub use sim::{run, BuiltCpg, CpgBackend, Progress, RunOutcome, RunRecord, SimError, StopReason};
pub use summary::Summary;
