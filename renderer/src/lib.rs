//! Ember's renderer: everything above ray traversal, plus the safe Embree layer.
#![deny(unsafe_code)]
#![warn(missing_docs)]

pub mod accel;
pub mod bsdf;
pub mod camera;
pub mod film;
pub mod geometry;
pub mod integrator;
pub mod light;
pub mod math;
pub mod render;
pub mod sampler;
pub mod scene;
pub mod sobol;
pub mod spawn;
pub mod testing;
