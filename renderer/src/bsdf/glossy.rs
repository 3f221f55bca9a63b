//! Glossy: a Lambertian base plus a GGX specular lobe, added as in the MTL `illum 2`
//! model (`Kd` + `Ks`). Energy is conserved when `Kd + Ks ≤ 1` per channel away from
//! grazing angles (Schlick's Fresnel rises towards 1 there).
//!
//! ```toml
//! [materials.plastic]
//! type = "glossy"
//! diffuse = [0.5, 0.1, 0.1]
//! specular = 0.04
//! roughness = 0.1
//! ```

use super::{BsdfSample, Diffuse, RoughConductor};
use crate::math::{luminance, Rgb};
use glam::{Vec2, Vec3};

/// Diffuse + GGX, both sampled (one chosen by `uc` in proportion to their albedo).
#[derive(Clone, Copy, Debug)]
pub struct Glossy {
    /// The diffuse lobe.
    pub diffuse: Diffuse,
    /// The specular lobe.
    pub specular: RoughConductor,
}

impl Glossy {
    /// Probability of sampling the specular lobe.
    pub fn p_specular(&self) -> f32 {
        let s = luminance(self.specular.f0);
        let d = luminance(self.diffuse.reflectance);
        if s + d <= 0.0 {
            0.5
        } else {
            (s / (s + d)).clamp(0.1, 0.9)
        }
    }

    /// Sum of both lobes.
    pub fn eval(&self, wo: Vec3, wi: Vec3) -> Rgb {
        self.diffuse.eval(wo, wi) + self.specular.eval(wo, wi)
    }

    /// Mixture of both lobes' densities.
    pub fn pdf(&self, wo: Vec3, wi: Vec3) -> f32 {
        let ps = self.p_specular();
        ps * self.specular.pdf(wo, wi) + (1.0 - ps) * self.diffuse.pdf(wo, wi)
    }

    /// Samples one lobe, then weights by the full mixture (one-sample MIS over lobes).
    pub fn sample(&self, wo: Vec3, uc: f32, u: Vec2) -> Option<BsdfSample> {
        let ps = self.p_specular();
        let s = if uc < ps {
            self.specular.sample(wo, u)
        } else {
            self.diffuse.sample(wo, u)
        }?;
        let pdf = self.pdf(wo, s.wi);
        if !(pdf > 0.0) {
            return None;
        }
        Some(BsdfSample {
            f: self.eval(wo, s.wi),
            pdf,
            ..s
        })
    }
}
