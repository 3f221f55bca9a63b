//! The environment: radiance arriving from infinitely far away, constant or from a
//! lat-long map ([`EnvironmentMap`], whose file documents the map convention).
//!
//! Next-event estimation samples a constant environment in proportion to the cosine at
//! the receiver, over the hemisphere on the side light can arrive from: every lobe that
//! is lit by light sampling reflects (the smooth dielectric's delta lobes are not), and
//! reflection counts only on the geometric side the path arrived from
//! ([`crate::integrator::Vertex::valid`]), so the other hemisphere holds nothing to find.
//! A direction below the horizon, which uniform sampling of the sphere gives half the
//! time, is a wasted sample, and where the sky is seen through an opening (Sponza's
//! roof) the cosine is the integrand's one known factor.

use super::envmap::{EnvSampling, EnvironmentMap};
use super::sampler::infinite_power;
use super::{LightPoint, LightSample};
use crate::math::luminance;
use crate::math::{sample_cosine_hemisphere, sample_uniform_sphere, Frame, Rgb};
use glam::{Vec2, Vec3};
use std::f32::consts::PI;

/// Light from every direction, `radiance(dir)` arriving along `-dir`.
#[derive(Clone, Debug)]
pub enum Environment {
    /// The same radiance from every direction.
    Constant {
        /// The radiance.
        radiance: Rgb,
        /// How next-event estimation samples it: [`EnvSampling::Importance`], in
        /// proportion to the cosine at the receiver (the module doc), or
        /// [`EnvSampling::Uniform`] over the sphere.
        sampling: EnvSampling,
    },
    /// A lat-long map, importance-sampled by luminance (boxed: it is large and rare).
    Map(Box<EnvironmentMap>),
}

impl Environment {
    /// Whether it emits nothing (and so is not a light).
    pub fn is_black(&self) -> bool {
        match self {
            Environment::Constant { radiance, .. } => !(radiance.max_element() > 0.0),
            Environment::Map(m) => m.is_black(),
        }
    }

    /// The radiance, if it is the same from every direction.
    pub fn constant_radiance(&self) -> Option<Rgb> {
        match self {
            Environment::Constant { radiance, .. } => Some(*radiance),
            Environment::Map(_) => None,
        }
    }

    /// How next-event estimation samples it.
    pub fn sampling(&self) -> EnvSampling {
        match self {
            Environment::Constant { sampling, .. } => *sampling,
            Environment::Map(m) => m.sampling(),
        }
    }

    /// Sets how next-event estimation samples it.
    pub fn set_sampling(&mut self, to: EnvSampling) {
        match self {
            Environment::Constant { sampling, .. } => *sampling = to,
            Environment::Map(m) => m.set_sampling(to),
        }
    }

    /// The map, if it is one.
    pub fn map(&self) -> Option<&EnvironmentMap> {
        match self {
            Environment::Map(m) => Some(m),
            Environment::Constant { .. } => None,
        }
    }

    /// Radiance arriving along `-dir` (`dir` unit, pointing away from the scene).
    #[inline]
    pub fn radiance(&self, dir: Vec3) -> Rgb {
        match self {
            Environment::Constant { radiance, .. } => *radiance,
            Environment::Map(m) => m.radiance(dir),
        }
    }

    /// Power weight for light selection in a scene of bounding radius `radius`.
    pub fn power(&self, radius: f32) -> f32 {
        match self {
            Environment::Constant { radiance, .. } => infinite_power(luminance(*radiance), radius),
            Environment::Map(m) => m.power(radius),
        }
    }

    /// A direction towards the environment, seen from a receiver whose unit geometric
    /// normal on the side light may arrive from is `lit_normal` (a reflecting lobe's:
    /// the side of `wo`); `pmf` is the probability it was chosen. The pdf is per solid
    /// angle, `pmf` included; a constant environment sampled by importance gives
    /// directions only above `lit_normal`'s horizon (the module doc).
    #[inline]
    pub fn sample(&self, pmf: f32, u: Vec2, lit_normal: Vec3) -> LightSample {
        match self {
            Environment::Constant { radiance, sampling } => {
                let wi = match sampling {
                    EnvSampling::Importance => {
                        Frame::from_normal(lit_normal).from_local(sample_cosine_hemisphere(u))
                    }
                    EnvSampling::Uniform => sample_uniform_sphere(u),
                };
                LightSample {
                    le: *radiance,
                    wi,
                    // The density `pdf` gives, so that MIS weighs a BSDF sample of this
                    // direction with the very same number.
                    pdf: self.pdf(wi, pmf, lit_normal),
                    point: LightPoint::Infinite,
                }
            }
            Environment::Map(m) => {
                let (wi, le, pdf) = m.sample(u);
                LightSample {
                    le,
                    wi,
                    pdf: pmf * pdf,
                    point: LightPoint::Infinite,
                }
            }
        }
    }

    /// Solid-angle density of [`Environment::sample`] in direction `dir` (unit), with the
    /// choice probability `pmf`, for the receiver whose lit side's normal is
    /// `lit_normal`.
    #[inline]
    pub fn pdf(&self, dir: Vec3, pmf: f32, lit_normal: Vec3) -> f32 {
        match self {
            Environment::Constant { sampling, .. } => match sampling {
                EnvSampling::Importance => pmf * dir.dot(lit_normal).max(0.0) / PI,
                EnvSampling::Uniform => pmf / (4.0 * PI),
            },
            Environment::Map(m) => pmf * m.pdf(dir),
        }
    }
}
