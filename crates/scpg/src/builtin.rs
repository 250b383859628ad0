//! The scenarios of docs/closed_loop.md §4, compiled into the binary so `scpg run NAME` works from
//! any folder.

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
