//! Fresnel reflectance.

use crate::math::Rgb;

/// Unpolarised Fresnel reflectance of a dielectric interface for incident cosine `cos_i`
/// (positive: on the side the normal points to) and relative index `eta` = n(inside) /
/// n(outside). Handles total internal reflection (returns 1). Selects only, no early
/// return: the lane kernel runs it across lanes.
#[inline(always)]
pub fn dielectric(cos_i: f32, eta: f32) -> f32 {
    let (cos_i, eta) = if cos_i < 0.0 {
        (-cos_i, 1.0 / eta)
    } else {
        (cos_i, eta)
    };
    let sin2_i = (1.0 - cos_i * cos_i).max(0.0);
    let sin2_t = sin2_i / (eta * eta);
    let cos_t = (1.0 - sin2_t).max(0.0).sqrt();
    let r_par = (eta * cos_i - cos_t) / (eta * cos_i + cos_t);
    let r_perp = (cos_i - eta * cos_t) / (cos_i + eta * cos_t);
    let r = 0.5 * (r_par * r_par + r_perp * r_perp);
    if sin2_t >= 1.0 {
        1.0
    } else {
        r
    }
}

/// Schlick's approximation with normal-incidence reflectance `f0`.
#[inline(always)]
pub fn schlick(f0: Rgb, cos_i: f32) -> Rgb {
    let m = (1.0 - cos_i.clamp(0.0, 1.0)).powi(5);
    f0 + (Rgb::ONE - f0) * m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dielectric_known_values() {
        // Normal incidence: ((η-1)/(η+1))² = 0.04 for η = 1.5.
        assert!((dielectric(1.0, 1.5) - 0.04).abs() < 1e-6);
        // From inside beyond the critical angle (41.8° for 1.5): total reflection.
        assert_eq!(dielectric(-(50f32.to_radians().cos()), 1.5), 1.0);
        // Grazing: total reflection from outside too.
        assert!((dielectric(1e-6, 1.5) - 1.0).abs() < 1e-4);
        // η = 1: no interface.
        assert!(dielectric(0.5, 1.0).abs() < 1e-7);
    }
}
