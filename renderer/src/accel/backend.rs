//! Choosing and building a traversal backend: the one place that knows every backend, so
//! that every command builds them alike and runs generic code on whichever was chosen.
//!
//! The renderer stays generic over [`Accel`] (the per-ray call is monomorphised): code
//! that needs the backend is written as an [`AccelTask`] and handed to
//! [`Backend::run`], which calls it with the concrete accelerator.

use super::bvh::BvhAccel;
use super::embree::{Device, EmbreeAccel, EmbreeError};
use super::{Accel, BuildOptions, SceneGeometry};

/// The traversal backends.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum AccelKind {
    /// Intel Embree.
    #[default]
    Embree,
    /// The pure-Rust BVH (obvhs CWBVH for static meshes, our motion BVH for moving ones; a watertight triangle test).
    Bvh,
}

crate::names::named_enum!(AccelKind, "backend", {
    Embree => "embree",
    Bvh => "bvh",
});

/// Code to run on a built accelerator, whichever backend it is.
pub trait AccelTask {
    /// What the task returns.
    type Output;
    /// Runs the task on `accel`.
    fn run<A: Accel>(self, accel: &A) -> Self::Output;
}

/// A built accelerator of either backend.
pub enum Backend {
    /// Embree, with the device that owns it.
    Embree {
        /// The device (its memory monitor counts the scene's bytes).
        device: Device,
        /// The committed scene.
        accel: EmbreeAccel,
        /// The build options it was built with.
        options: BuildOptions,
    },
    /// The Rust BVH (boxed: it is much larger than the Embree handles).
    Bvh(Box<BvhAccel>),
}

impl Backend {
    /// Builds `kind` over `geometry` on the current rayon pool; `threads` (0: all) is
    /// passed to Embree's own thread pool.
    pub fn build(
        kind: AccelKind,
        geometry: &SceneGeometry,
        options: &BuildOptions,
        threads: usize,
    ) -> Result<Backend, EmbreeError> {
        Ok(match kind {
            AccelKind::Embree => {
                let config = if threads > 0 {
                    format!("threads={threads}")
                } else {
                    String::new()
                };
                let device = Device::new(&config)?;
                let accel = EmbreeAccel::build(&device, geometry, options)?;
                Backend::Embree {
                    device,
                    accel,
                    options: *options,
                }
            }
            AccelKind::Bvh => {
                Backend::Bvh(Box::new(BvhAccel::build_with(geometry, options.motion)))
            }
        })
    }

    /// Which backend this is.
    pub fn kind(&self) -> AccelKind {
        match self {
            Backend::Embree { .. } => AccelKind::Embree,
            Backend::Bvh(_) => AccelKind::Bvh,
        }
    }

    /// A label for reports, e.g. "Embree 31305 (medium build, packets of 8)".
    pub fn label(&self) -> String {
        match self {
            Backend::Embree { accel, options, .. } => format!(
                "Embree {} ({} build, packets of {})",
                accel.embree_version(),
                options.quality,
                accel.packet_width()
            ),
            Backend::Bvh(_) => "Rust BVH (obvhs; motion BVH for moving meshes)".to_string(),
        }
    }

    /// Bytes the accelerator holds (Embree: its memory monitor's count, which includes
    /// its copy of the vertices and indices).
    pub fn memory_bytes(&self) -> u64 {
        match self {
            Backend::Embree { device, .. } => device.allocated_bytes(),
            Backend::Bvh(b) => b.memory_bytes() as u64,
        }
    }

    /// Runs `task` on the accelerator.
    pub fn run<T: AccelTask>(&self, task: T) -> T::Output {
        match self {
            Backend::Embree { accel, .. } => task.run(accel),
            Backend::Bvh(b) => task.run(b.as_ref()),
        }
    }
}
