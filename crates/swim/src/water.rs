//! Water: a velocity field made of a uniform current plus rectangular zones with their own velocity
//! (the paper's "speed barrier", §2.4.1 and docs/body.md §5).
//!
//! A point takes the velocity of the **last** zone in the list that contains it (zones are
//! axis-aligned rectangles in world coordinates, bounds inclusive); a point in no zone takes the
//! uniform current. A zone's velocity *replaces* the current there; it does not add to it.

use serde::{Deserialize, Serialize};

use crate::error::{check_finite2, SwimError};

/// One rectangular region of water with its own velocity (world frame).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WaterZone {
    /// Name used in errors and plots.
    #[serde(default)]
    pub name: String,
    /// Lower-left corner (x_min, y_min) of the rectangle (m).
    pub min_m: [f64; 2],
    /// Upper-right corner (x_max, y_max) of the rectangle (m).
    pub max_m: [f64; 2],
    /// Water velocity inside the rectangle (m/s, world frame).
    pub velocity_mps: [f64; 2],
}

impl WaterZone {
    /// Whether the point `p` (m) lies in the rectangle (bounds inclusive).
    #[inline]
    pub fn contains(&self, p: [f64; 2]) -> bool {
        p[0] >= self.min_m[0]
            && p[0] <= self.max_m[0]
            && p[1] >= self.min_m[1]
            && p[1] <= self.max_m[1]
    }
}

/// The water velocity field: uniform current plus zones.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct WaterField {
    /// Velocity of the water outside every zone (m/s, world frame).
    #[serde(default)]
    pub current_mps: [f64; 2],
    /// Rectangular zones; later entries win where they overlap.
    #[serde(default)]
    pub zones: Vec<WaterZone>,
}

impl WaterField {
    /// Still water everywhere.
    pub fn still() -> Self {
        WaterField::default()
    }

    /// A uniform current `v` (m/s) everywhere.
    pub fn uniform(v: [f64; 2]) -> Self {
        WaterField {
            current_mps: v,
            zones: Vec::new(),
        }
    }

    /// Checks every value, naming the field (`water.zones[1].max_m`, …) that is wrong.
    pub fn validate(&self) -> Result<(), SwimError> {
        check_finite2("water.current_mps", self.current_mps)?;
        for (i, z) in self.zones.iter().enumerate() {
            let f = |k: &str| format!("water.zones[{i}].{k}");
            check_finite2(&f("min_m"), z.min_m)?;
            check_finite2(&f("max_m"), z.max_m)?;
            check_finite2(&f("velocity_mps"), z.velocity_mps)?;
            for d in 0..2 {
                if z.max_m[d] <= z.min_m[d] {
                    return Err(SwimError::invalid(
                        f("max_m"),
                        format!("{:?}", z.max_m),
                        format!("each component > min_m = {:?}", z.min_m),
                    ));
                }
            }
        }
        Ok(())
    }

    /// Water velocity (m/s, world frame) at the point `p` (m).
    #[inline]
    pub fn velocity_at(&self, p: [f64; 2]) -> [f64; 2] {
        self.zones
            .iter()
            .rev()
            .find(|z| z.contains(p))
            .map_or(self.current_mps, |z| z.velocity_mps)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn zone(min: [f64; 2], max: [f64; 2], v: [f64; 2]) -> WaterZone {
        WaterZone {
            name: String::new(),
            min_m: min,
            max_m: max,
            velocity_mps: v,
        }
    }

    #[test]
    fn zones_replace_the_current_and_the_last_one_wins() {
        let w = WaterField {
            current_mps: [0.1, 0.0],
            zones: vec![
                zone([0.0, -1.0], [2.0, 1.0], [-0.2, 0.0]),
                zone([1.0, 0.0], [3.0, 1.0], [0.0, 0.3]),
            ],
        };
        assert_eq!(w.velocity_at([-1.0, 0.0]), [0.1, 0.0]);
        assert_eq!(w.velocity_at([0.5, 0.0]), [-0.2, 0.0]);
        assert_eq!(w.velocity_at([1.5, 0.5]), [0.0, 0.3]);
        assert_eq!(w.velocity_at([2.5, -0.5]), [0.1, 0.0]);
        assert_eq!(w.velocity_at([2.0, 1.0]), [0.0, 0.3]);
    }

    #[test]
    fn inverted_zone_is_rejected_with_its_index() {
        let w = WaterField {
            current_mps: [0.0, 0.0],
            zones: vec![
                zone([0.0, 0.0], [1.0, 1.0], [0.0, 0.0]),
                zone([0.0, 0.0], [1.0, -1.0], [0.0, 0.0]),
            ],
        };
        let e = w.validate().unwrap_err().to_string();
        assert!(e.contains("water.zones[1].max_m"), "{e}");
        let nan = WaterField::uniform([f64::NAN, 0.0])
            .validate()
            .unwrap_err()
            .to_string();
        assert!(nan.contains("water.current_mps"), "{nan}");
    }
}
