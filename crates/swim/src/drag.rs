//! Hydrodynamics: the Ekeberg (1993) quadratic drag on each body segment (paper §2.4, eqs. 10–13;
//! docs/body.md §4).
//!
//! For a segment with unit body axis ê∥ = (cos θ, sin θ) (θ its yaw, ê∥ pointing to the head) and
//! lateral axis ê⊥ = (−sin θ, cos θ), and with the velocity of its drag point *relative to the water*
//!
//! ```text
//!     v = v_point − v_water(point),      v∥ = v·ê∥,      v⊥ = v·ê⊥,
//! ```
//!
//! the force on the segment, applied at the drag point (by default its centre of gravity), is
//!
//! ```text
//!     F = −λ∥ |v∥| v∥ ê∥ − λ⊥ |v⊥| v⊥ ê⊥          (N)
//!     λ = ½ C S ρ                                   (N·s²/m²)
//! ```
//!
//! with C the drag coefficient (dimensionless), S the reference area of the segment for that
//! direction (m²; the paper: "the surface of the link perpendicular to the link movement") and ρ the
//! water density (kg/m³). The published Gazebo plugin lumps λ∥ = 1 and λ⊥ = 250 N·s²/m² and applies
//! them to the nine modules at their CoG, with no angular drag; those are the defaults here. The
//! magnitudes are Ekeberg's E = λ v² (paper eqs. 10–11), the sign opposes the relative motion.
//!
//! The force is explicit (evaluated from the state at the start of the step, as Gazebo does). For a
//! segment of mass m it is stable while λ⊥ |v⊥| Δt / m < 1, i.e. |v⊥| < 0.94 m/s for the defaults at
//! Δt = 1 ms; a run that leaves that regime blows up and is reported by [`crate::Body::step`].

use serde::{Deserialize, Serialize};

use crate::error::{check_non_negative, SwimError};

/// One drag coefficient, given either as a lumped λ or as the physical triple (C, S, ρ).
///
/// Exactly one form must be given: `lambda` alone, or all of `c`, `area_m2` and `rho_kg_m3`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct DragCoefficient {
    /// Lumped coefficient λ = ½ C S ρ (N·s²/m²).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lambda: Option<f64>,
    /// Dimensionless drag coefficient C.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub c: Option<f64>,
    /// Reference area S (m²).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub area_m2: Option<f64>,
    /// Water density ρ (kg/m³).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rho_kg_m3: Option<f64>,
}

impl DragCoefficient {
    /// A lumped coefficient λ (N·s²/m²).
    pub fn lambda(lambda: f64) -> Self {
        DragCoefficient {
            lambda: Some(lambda),
            ..Default::default()
        }
    }

    /// A coefficient from C (dimensionless), S (m²) and ρ (kg/m³): λ = ½ C S ρ.
    pub fn physical(c: f64, area_m2: f64, rho_kg_m3: f64) -> Self {
        DragCoefficient {
            lambda: None,
            c: Some(c),
            area_m2: Some(area_m2),
            rho_kg_m3: Some(rho_kg_m3),
        }
    }

    /// Resolves to λ (N·s²/m²), or names `field` and the rule it breaks.
    pub fn resolve(&self, field: &str) -> Result<f64, SwimError> {
        match (self.lambda, self.c, self.area_m2, self.rho_kg_m3) {
            (Some(l), None, None, None) => {
                check_non_negative(&format!("{field}.lambda"), l)?;
                Ok(l)
            }
            (None, Some(c), Some(s), Some(rho)) => {
                check_non_negative(&format!("{field}.c"), c)?;
                check_non_negative(&format!("{field}.area_m2"), s)?;
                check_non_negative(&format!("{field}.rho_kg_m3"), rho)?;
                Ok(0.5 * c * s * rho)
            }
            _ => Err(SwimError::invalid(
                field,
                format!("{self:?}"),
                "either `lambda` alone, or all three of `c`, `area_m2`, `rho_kg_m3`",
            )),
        }
    }
}

/// Default parallel (body-axis) coefficient of the published plugin: λ∥ = 1 N·s²/m².
pub const PUBLISHED_LAMBDA_PARALLEL: f64 = 1.0;
/// Default perpendicular (lateral) coefficient of the published plugin: λ⊥ = 250 N·s²/m².
pub const PUBLISHED_LAMBDA_PERPENDICULAR: f64 = 250.0;

fn default_parallel() -> DragCoefficient {
    DragCoefficient::lambda(PUBLISHED_LAMBDA_PARALLEL)
}

fn default_perpendicular() -> DragCoefficient {
    DragCoefficient::lambda(PUBLISHED_LAMBDA_PERPENDICULAR)
}

/// Drag parameters of one segment.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SegmentDrag {
    /// Coefficient along the body axis, λ∥ (N·s²/m²), default 1.
    #[serde(default = "default_parallel")]
    pub parallel: DragCoefficient,
    /// Coefficient across the body axis, λ⊥ (N·s²/m²), default 250.
    #[serde(default = "default_perpendicular")]
    pub perpendicular: DragCoefficient,
    /// Where the force acts, in the segment frame (m); `None` = the segment's centre of gravity.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub point_m: Option<[f64; 2]>,
}

impl Default for SegmentDrag {
    fn default() -> Self {
        SegmentDrag {
            parallel: default_parallel(),
            perpendicular: default_perpendicular(),
            point_m: None,
        }
    }
}

impl SegmentDrag {
    /// Drag with zero coefficients (the segment feels no water).
    pub fn none() -> Self {
        SegmentDrag {
            parallel: DragCoefficient::lambda(0.0),
            perpendicular: DragCoefficient::lambda(0.0),
            point_m: None,
        }
    }
}

/// Resolved drag coefficients of one segment, ready for the hot loop.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DragLaw {
    /// λ∥ along the body axis (N·s²/m²).
    pub lambda_parallel: f64,
    /// λ⊥ across the body axis (N·s²/m²).
    pub lambda_perpendicular: f64,
}

impl DragLaw {
    /// Drag force (N, world frame) on a segment of yaw `yaw_rad` whose drag point moves at
    /// `v_rel_mps` (world frame) relative to the water: F = −λ∥|v∥|v∥ ê∥ − λ⊥|v⊥|v⊥ ê⊥.
    #[inline]
    pub fn force(&self, yaw_rad: f64, v_rel_mps: [f64; 2]) -> [f64; 2] {
        let (s, c) = yaw_rad.sin_cos();
        self.force_with_axis([c, s], v_rel_mps)
    }

    /// Same as [`DragLaw::force`], with the unit body axis ê∥ = (cos θ, sin θ) given directly.
    #[inline]
    pub fn force_with_axis(&self, axis: [f64; 2], v_rel_mps: [f64; 2]) -> [f64; 2] {
        let [c, s] = axis;
        let v_par = v_rel_mps[0] * c + v_rel_mps[1] * s;
        let v_perp = -v_rel_mps[0] * s + v_rel_mps[1] * c;
        let f_par = -self.lambda_parallel * v_par.abs() * v_par;
        let f_perp = -self.lambda_perpendicular * v_perp.abs() * v_perp;
        [f_par * c - f_perp * s, f_par * s + f_perp * c]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn physical_coefficient_is_half_c_s_rho() {
        let l = DragCoefficient::physical(1.2, 0.004, 1000.0)
            .resolve("x")
            .unwrap();
        assert!((l - 0.5 * 1.2 * 0.004 * 1000.0).abs() < 1e-12);
    }

    #[test]
    fn mixed_forms_are_rejected_with_the_field_name() {
        let bad = DragCoefficient {
            lambda: Some(1.0),
            c: Some(1.0),
            ..Default::default()
        };
        let e = bad.resolve("segments[2].drag.parallel").unwrap_err();
        assert!(e.to_string().contains("segments[2].drag.parallel"), "{e}");
        let neg = DragCoefficient::lambda(-1.0).resolve("p").unwrap_err();
        assert!(neg.to_string().contains("p.lambda"), "{neg}");
    }

    #[test]
    fn force_components_follow_the_body_axes() {
        let law = DragLaw {
            lambda_parallel: 1.0,
            lambda_perpendicular: 250.0,
        };
        // Segment pointing +y (yaw 90°), moving +y at 0.5 m/s: pure axial drag −1·0.25 along +y.
        let f = law.force(std::f64::consts::FRAC_PI_2, [0.0, 0.5]);
        assert!(f[0].abs() < 1e-12 && (f[1] + 0.25).abs() < 1e-12, "{f:?}");
        // Same segment moving +x at 0.1 m/s: lateral, −250·0.01 along +x.
        let f = law.force(std::f64::consts::FRAC_PI_2, [0.1, 0.0]);
        assert!((f[0] + 2.5).abs() < 1e-12 && f[1].abs() < 1e-12, "{f:?}");
        // At 45° the two components are independent quadratic laws.
        let th = 0.3_f64;
        let v = [0.2, -0.1];
        let f = law.force(th, v);
        let (s, c) = th.sin_cos();
        let vp = v[0] * c + v[1] * s;
        let vn = -v[0] * s + v[1] * c;
        let fp = f[0] * c + f[1] * s;
        let fn_ = -f[0] * s + f[1] * c;
        assert!((fp + vp * vp.abs()).abs() < 1e-12);
        assert!((fn_ + 250.0 * vn * vn.abs()).abs() < 1e-12);
    }
}
