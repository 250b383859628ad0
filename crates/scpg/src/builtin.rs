//! The scenarios of docs/closed_loop.md §4, compiled into the binary so `scpg run NAME` works from
//! any folder.

use crate::scenario::{Scenario, ScenarioError};
use std::path::Path;

/// (name, TOML text) of every built-in scenario, in the order of docs/closed_loop.md §4.
pub const SCENARIOS: &[(&str, &str)] = &[
    (
        "i1_limit_cycle",
        include_str!("../../../scenarios/i1_limit_cycle.toml"),
    ),
    (
        "i2_neuron_sweep",
        include_str!("../../../scenarios/i2_neuron_sweep.toml"),
    ),
    (
        "i3_perturbation",
        include_str!("../../../scenarios/i3_perturbation.toml"),
    ),
    (
        "i4_asymmetric_drive",
        include_str!("../../../scenarios/i4_asymmetric_drive.toml"),
    ),
    (
        "s1_neuron_count",
        include_str!("../../../scenarios/s1_neuron_count.toml"),
    ),
    (
        "s2_straight",
        include_str!("../../../scenarios/s2_straight.toml"),
    ),
    (
        "s3_speed_direction",
        include_str!("../../../scenarios/s3_speed_direction.toml"),
    ),
    (
        "s4_barrier",
        include_str!("../../../scenarios/s4_barrier.toml"),
    ),
    (
        "s5_barrier_adaptive",
        include_str!("../../../scenarios/s5_barrier_adaptive.toml"),
    ),
];

/// The scenario `scpg run` runs without an argument: S5, the barrier with heading control.
pub const DEFAULT: &str = "s5_barrier_adaptive";

/// The TOML text of a built-in scenario by name (with or without `.toml`).
pub fn get(name: &str) -> Option<&'static str> {
    let name = name.strip_suffix(".toml").unwrap_or(name);
    SCENARIOS.iter().find(|(n, _)| *n == name).map(|(_, t)| *t)
}

/// Load a scenario as `scpg run ARG` does: the file `arg` when it exists, else the built-in
/// scenario of that name (named `scenarios/<name>.toml` in errors and in the resolved
/// scenario), with `key.path=value` overrides; returns the scenario and the file name it goes
/// by. Neither a file nor a built-in name: [`ScenarioError::Io`] listing the built-in names.
pub fn load(arg: &str, overrides: &[String]) -> Result<(Scenario, String), ScenarioError> {
    let p = Path::new(arg);
    if p.exists() {
        return Ok((Scenario::load(p, overrides)?, arg.to_string()));
    }
    if let Some(text) = get(arg) {
        let file = format!("scenarios/{}.toml", arg.trim_end_matches(".toml"));
        return Ok((Scenario::from_toml_str(text, &file, overrides)?, file));
    }
    Err(ScenarioError::Io {
        file: arg.to_string(),
        source: std::io::Error::new(
            std::io::ErrorKind::NotFound,
            format!(
                "no such file and no built-in scenario of that name (built-in: {})",
                SCENARIOS
                    .iter()
                    .map(|(n, _)| *n)
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        ),
    })
}
