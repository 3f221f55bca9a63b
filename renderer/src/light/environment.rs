//! The environment: radiance arriving from infinitely far away, constant or from a
//! lat-long map ([`EnvironmentMap`], whose file documents the map convention).

use super::envmap::EnvironmentMap;
use super::sampler::infinite_power;
use super::{LightPoint, LightSample};
use crate::math::luminance;
use crate::math::{sample_uniform_sphere, Rgb};
use glam::{Vec2, Vec3};
use std::f32::consts::PI;

/// Light from every direction, `radiance(dir)` arriving along `-dir`.
#[derive(Clone, Debug)]
pub enum Environment {
    /// The same radiance from every direction, sampled uniformly over the sphere.
    Constant(Rgb),
    /// A lat-long map, importance-sampled by luminance (boxed: it is large and rare).
    Map(Box<EnvironmentMap>),
}

impl Environment {
    /// Whether it emits nothing (and so is not a light).
    pub fn is_black(&self) -> bool {
        match self {
            Environment::Constant(le) => !(le.max_element() > 0.0),
            Environment::Map(m) => m.is_black(),
        }
    }

    /// The radiance, if it is the same from every direction.
    pub fn constant_radiance(&self) -> Option<Rgb> {
        match self {
            Environment::Constant(le) => Some(*le),
            Environment::Map(_) => None,
        }
    }

    /// The map, if it is one.
    pub fn map(&self) -> Option<&EnvironmentMap> {
        match self {
            Environment::Map(m) => Some(m),
            Environment::Constant(_) => None,
        }
    }

    /// Radiance arriving along `-dir` (`dir` unit, pointing away from the scene).
    #[inline]
    pub fn radiance(&self, dir: Vec3) -> Rgb {
        match self {
            Environment::Constant(le) => *le,
            Environment::Map(m) => m.radiance(dir),
        }
    }

    /// Power weight for light selection in a scene of bounding radius `radius`.
    pub fn power(&self, radius: f32) -> f32 {
        match self {
            Environment::Constant(le) => infinite_power(luminance(*le), radius),
            Environment::Map(m) => m.power(radius),
        }
    }

    /// A direction towards the environment; `pmf` is the probability it was chosen.
    pub fn sample(&self, pmf: f32, u: Vec2) -> LightSample {
        match self {
            Environment::Constant(le) => LightSample {
                le: *le,
                wi: sample_uniform_sphere(u),
                pdf: pmf / (4.0 * PI),
                point: LightPoint::Infinite,
            },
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

    /// Solid-angle density of [`Environment::sample`] in direction `dir`, with the
    /// choice probability `pmf`.
    pub fn pdf(&self, dir: Vec3, pmf: f32) -> f32 {
        match self {
            Environment::Constant(_) => pmf / (4.0 * PI),
            Environment::Map(m) => pmf * m.pdf(dir),
        }
    }
}
