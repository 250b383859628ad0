//! Inputs of a CPG run: drives per side over time, external perturbations per oscillator over
//! time, and the initial state.
//!
//! # Perturbation semantics
//! A [`Perturbation`] is what a Nengo Node connected into dimension k of an oscillator ensemble
//! does in that preset's network, written for the ODE:
//! - `paper` dynamics (NEF recipe, input scaled by the recurrent τ): components 0–1 are added to
//!   (ẋ, ẏ) (state units per s); component 2 is added to ω̄ (rad/s); component 3 is added to R.
//! - `published` dynamics (the authors' style, transform 1): the ensemble's value is
//!   v = s + p, so components 0–1 are added to the x, y values that f, the coupling and the output
//!   see (state units); component 2 is added to `state[2]` and component 3 to `state[3]` = R.
//!
//! The published preset's start-up kick is applied the same way as a perturbation on x.

use crate::params::CpgParams;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// High-level drive per side (unitless; oscillators stop outside [d_low, d_high]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Drives {
    /// Drive of the left (even-index) oscillators.
    pub left: f64,
    /// Drive of the right (odd-index) oscillators.
    pub right: f64,
}

impl Drives {
    /// Drives with these values.
    pub fn new(left: f64, right: f64) -> Self {
        Drives { left, right }
    }

    /// The same drive on both sides.
    pub fn both(d: f64) -> Self {
        Drives { left: d, right: d }
    }
}

/// One entry of a piecewise-constant drive schedule: from `t_s` on, the drives are `drives`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DriveStep {
    /// Time from which these drives hold (s).
    pub t_s: f64,
    /// Drives from then on.
    pub drives: Drives,
}

/// Drives over time: a piecewise-constant schedule plus an optional closed-loop override.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DriveSchedule {
    steps: Vec<DriveStep>,
    #[serde(skip)]
    override_drives: Option<Drives>,
}

impl DriveSchedule {
    /// Constant drives for all time.
    pub fn constant(drives: Drives) -> Self {
        DriveSchedule {
            steps: vec![DriveStep { t_s: 0.0, drives }],
            override_drives: None,
        }
    }

    /// A schedule from steps; the first must start at t = 0 s and times must increase.
    pub fn from_steps(steps: Vec<DriveStep>) -> Result<Self, InputError> {
        let s = DriveSchedule {
            steps,
            override_drives: None,
        };
        s.validate()?;
        Ok(s)
    }

    /// Check the schedule: non-empty, starts at 0 s, strictly increasing finite times, finite drives.
    pub fn validate(&self) -> Result<(), InputError> {
        let first = self.steps.first().ok_or(InputError::EmptySchedule)?;
        if first.t_s != 0.0 {
            return Err(InputError::ScheduleStart { t_s: first.t_s });
        }
        for (k, st) in self.steps.iter().enumerate() {
            if !st.t_s.is_finite() || (k > 0 && st.t_s <= self.steps[k - 1].t_s) {
                return Err(InputError::ScheduleTime {
                    index: k,
                    t_s: st.t_s,
                });
            }
            check_drives(st.drives, st.t_s)?;
        }
        Ok(())
    }

    /// The schedule's steps.
    pub fn steps(&self) -> &[DriveStep] {
        &self.steps
    }

    /// Set (or clear with `None`) a closed-loop override that replaces the schedule.
    pub fn set_override(&mut self, drives: Option<Drives>) {
        self.override_drives = drives;
    }

    /// The override now in force, if any.
    pub fn override_drives(&self) -> Option<Drives> {
        self.override_drives
    }

    /// Drives at time t (s): the override if set, else the last step with t_s ≤ t.
    pub fn at(&self, t_s: f64) -> Drives {
        if let Some(d) = self.override_drives {
            return d;
        }
        let k = self.steps.partition_point(|s| s.t_s <= t_s);
        self.steps[k.saturating_sub(1)].drives
    }
}

/// Check that drives are finite (values outside [d_low, d_high] are allowed: oscillators stop).
pub fn check_drives(d: Drives, t_s: f64) -> Result<(), InputError> {
    for (side, v) in [("left", d.left), ("right", d.right)] {
        if !v.is_finite() {
            return Err(InputError::NonFiniteDrive {
                side,
                value: v,
                t_s,
            });
        }
    }
    Ok(())
}

/// An external input into one oscillator during [start_s, end_s) (see the module doc for units).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Perturbation {
    /// Oscillator index (even = left).
    pub oscillator: usize,
    /// Start of the window (s), inclusive.
    pub start_s: f64,
    /// End of the window (s), exclusive.
    pub end_s: f64,
    /// Value per state component [x, y, ω̄, R].
    pub value: [f64; 4],
}

/// Initial oscillator state (x, y) per oscillator.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InitialState {
    /// All oscillators at the origin (the published script's start; the paper ODE stays there).
    Zero,
    /// Given (x, y) per oscillator, 2·n_segments entries.
    Given(Vec<[f64; 2]>),
    /// Uniform in the disc of `radius` (area-uniform), drawn from ChaCha8 seeded with `seed`.
    Random {
        /// Seed of the ChaCha8 generator.
        seed: u64,
        /// Radius of the disc (state units).
        radius: f64,
    },
}

impl InitialState {
    /// The (x, y) per oscillator for n oscillators; same seed, same bits on every platform.
    pub fn resolve(&self, n: usize) -> Result<Vec<[f64; 2]>, InputError> {
        match self {
            InitialState::Zero => Ok(vec![[0.0, 0.0]; n]),
            InitialState::Given(v) => {
                if v.len() != n {
                    return Err(InputError::InitialStateLength {
                        got: v.len(),
                        expected: n,
                    });
                }
                for (i, s) in v.iter().enumerate() {
                    if !s[0].is_finite() || !s[1].is_finite() {
                        return Err(InputError::NonFiniteInitialState { oscillator: i });
                    }
                }
                Ok(v.clone())
            }
            InitialState::Random { seed, radius } => {
                if !radius.is_finite() || *radius <= 0.0 {
                    return Err(InputError::InitialRadius { radius: *radius });
                }
                let mut rng = ChaCha8Rng::seed_from_u64(*seed);
                Ok((0..n)
                    .map(|_| {
                        let u: f64 = rng.random();
                        let v: f64 = rng.random();
                        let r = radius * u.sqrt();
                        let th = std::f64::consts::TAU * v;
                        [r * th.cos(), r * th.sin()]
                    })
                    .collect())
            }
        }
    }
}

/// Everything fed to a CPG run besides its parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CpgInputs {
    /// Drives per side over time.
    pub drives: DriveSchedule,
    /// External perturbations.
    pub perturbations: Vec<Perturbation>,
    /// Initial state.
    pub initial: InitialState,
}

impl CpgInputs {
    /// Constant drives, no perturbation, the given initial state.
    pub fn constant(drives: Drives, initial: InitialState) -> Self {
        CpgInputs {
            drives: DriveSchedule::constant(drives),
            perturbations: Vec::new(),
            initial,
        }
    }

    /// Add a perturbation (builder style).
    pub fn with_perturbation(mut self, p: Perturbation) -> Self {
        self.perturbations.push(p);
        self
    }

    /// Check the inputs against the parameters (oscillator indices, windows, state length).
    pub fn validate(&self, params: &CpgParams) -> Result<(), InputError> {
        self.drives.validate()?;
        let n = params.n_oscillators();
        for (k, p) in self.perturbations.iter().enumerate() {
            if p.oscillator >= n {
                return Err(InputError::PerturbationOscillator {
                    index: k,
                    oscillator: p.oscillator,
                    n,
                });
            }
            if !p.start_s.is_finite() || !p.end_s.is_finite() || p.end_s < p.start_s {
                return Err(InputError::PerturbationWindow {
                    index: k,
                    start_s: p.start_s,
                    end_s: p.end_s,
                });
            }
            if p.value.iter().any(|v| !v.is_finite()) {
                return Err(InputError::PerturbationValue { index: k });
            }
        }
        self.initial.resolve(n)?;
        Ok(())
    }

    /// Sum of active perturbations (with the preset's kick on x) at time t, per oscillator.
    pub fn perturbation_at(&self, params: &CpgParams, t_s: f64, out: &mut [[f64; 4]]) {
        out.iter_mut().for_each(|o| *o = [0.0; 4]);
        if params.kick.value != 0.0 && t_s >= 0.0 && t_s < params.kick.until_s {
            out.iter_mut().for_each(|o| o[0] += params.kick.value);
        }
        for p in &self.perturbations {
            if t_s >= p.start_s && t_s < p.end_s {
                if let Some(o) = out.get_mut(p.oscillator) {
                    for (o, v) in o.iter_mut().zip(p.value) {
                        *o += v;
                    }
                }
            }
        }
    }
}

/// Invalid inputs.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum InputError {
    /// A drive is NaN or infinite.
    #[error("{side} drive = {value} at t = {t_s} s is not finite")]
    NonFiniteDrive {
        /// `left` or `right`.
        side: &'static str,
        /// The value.
        value: f64,
        /// Time (s).
        t_s: f64,
    },
    /// The drive schedule has no steps.
    #[error("drive schedule is empty: it needs a step at t = 0 s")]
    EmptySchedule,
    /// The first step is not at 0 s.
    #[error("drive schedule starts at t = {t_s} s: the first step must be at t = 0 s")]
    ScheduleStart {
        /// First step time (s).
        t_s: f64,
    },
    /// Times are not strictly increasing or not finite.
    #[error(
        "drive schedule step {index} at t = {t_s} s: times must be finite and strictly increasing"
    )]
    ScheduleTime {
        /// Step index.
        index: usize,
        /// Its time (s).
        t_s: f64,
    },
    /// A perturbation names an oscillator that does not exist.
    #[error("perturbation {index}: oscillator {oscillator} does not exist (allowed 0..{n})")]
    PerturbationOscillator {
        /// Perturbation index.
        index: usize,
        /// Oscillator named.
        oscillator: usize,
        /// Number of oscillators.
        n: usize,
    },
    /// A perturbation window is not finite or ends before it starts.
    #[error(
        "perturbation {index}: window [{start_s}, {end_s}) s must be finite with end >= start"
    )]
    PerturbationWindow {
        /// Perturbation index.
        index: usize,
        /// Start (s).
        start_s: f64,
        /// End (s).
        end_s: f64,
    },
    /// A perturbation value is not finite.
    #[error("perturbation {index}: every value component must be finite")]
    PerturbationValue {
        /// Perturbation index.
        index: usize,
    },
    /// A given initial state has the wrong length.
    #[error("initial state has {got} oscillators, expected {expected} (2 per segment)")]
    InitialStateLength {
        /// Length given.
        got: usize,
        /// Length expected.
        expected: usize,
    },
    /// A given initial state holds NaN or infinity.
    #[error("initial state of oscillator {oscillator} is not finite")]
    NonFiniteInitialState {
        /// Oscillator index.
        oscillator: usize,
    },
    /// The random initial radius is not positive.
    #[error("random initial state radius = {radius}: expected a finite number > 0")]
    InitialRadius {
        /// The radius given.
        radius: f64,
    },
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schedule_is_piecewise_constant_with_override() {
        let mut s = DriveSchedule::from_steps(vec![
            DriveStep {
                t_s: 0.0,
                drives: Drives::both(3.0),
            },
            DriveStep {
                t_s: 5.0,
                drives: Drives::new(2.0, 4.0),
            },
        ])
        .unwrap();
        assert_eq!(s.at(0.0), Drives::both(3.0));
        assert_eq!(s.at(4.999), Drives::both(3.0));
        assert_eq!(s.at(5.0), Drives::new(2.0, 4.0));
        assert_eq!(s.at(100.0), Drives::new(2.0, 4.0));
        s.set_override(Some(Drives::both(1.5)));
        assert_eq!(s.at(1.0), Drives::both(1.5));
        s.set_override(None);
        assert_eq!(s.at(1.0), Drives::both(3.0));
    }

    #[test]
    fn bad_schedules_are_errors() {
        assert!(DriveSchedule::from_steps(vec![]).is_err());
        let late = DriveStep {
            t_s: 1.0,
            drives: Drives::both(3.0),
        };
        assert!(matches!(
            DriveSchedule::from_steps(vec![late]),
            Err(InputError::ScheduleStart { .. })
        ));
        let nan = DriveStep {
            t_s: 0.0,
            drives: Drives::new(f64::NAN, 3.0),
        };
        let e = DriveSchedule::from_steps(vec![nan]).unwrap_err();
        assert!(e.to_string().contains("left"), "{e}");
    }

    #[test]
    fn random_initial_state_is_seeded_and_in_disc() {
        let a = InitialState::Random {
            seed: 7,
            radius: 0.5,
        }
        .resolve(16)
        .unwrap();
        let b = InitialState::Random {
            seed: 7,
            radius: 0.5,
        }
        .resolve(16)
        .unwrap();
        let c = InitialState::Random {
            seed: 8,
            radius: 0.5,
        }
        .resolve(16)
        .unwrap();
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert!(a.iter().all(|s| s[0].hypot(s[1]) <= 0.5));
        assert!(InitialState::Given(vec![[0.0; 2]; 3]).resolve(16).is_err());
    }

    #[test]
    fn perturbations_sum_in_their_window_and_are_checked() {
        let p = CpgParams::published();
        let inp = CpgInputs::constant(Drives::both(3.0), InitialState::Zero).with_perturbation(
            Perturbation {
                oscillator: 4,
                start_s: 4.8,
                end_s: 5.0,
                value: [1.0, 0.0, 0.0, 0.5],
            },
        );
        inp.validate(&p).unwrap();
        let mut out = vec![[0.0; 4]; 16];
        inp.perturbation_at(&p, 0.05, &mut out);
        assert_eq!(out[3], [0.1, 0.0, 0.0, 0.0]); // kick
        inp.perturbation_at(&p, 4.9, &mut out);
        assert_eq!(out[4], [1.0, 0.0, 0.0, 0.5]);
        assert_eq!(out[5], [0.0; 4]);
        inp.perturbation_at(&p, 5.0, &mut out);
        assert_eq!(out[4], [0.0; 4]);
        let bad = CpgInputs::constant(Drives::both(3.0), InitialState::Zero).with_perturbation(
            Perturbation {
                oscillator: 16,
                start_s: 0.0,
                end_s: 1.0,
                value: [0.0; 4],
            },
        );
        assert!(bad
            .validate(&p)
            .unwrap_err()
            .to_string()
            .contains("oscillator 16"));
    }
}
