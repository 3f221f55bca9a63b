//! The acceleration-structure interface: closest hit and occlusion over the scene's
//! triangles, at a ray's time.
//!
//! Every backend answers the same question on the same [`SceneGeometry`]: the same meshes,
//! the same mesh and triangle numbering, both faces hit (no culling), hits in the open
//! interval `(0, t_max)`. The path engine is generic over [`Accel`], so its per-ray call
//! is monomorphised; the wavefront engine calls a batch of rays at a time through `dyn
//! Accel`, so its kernels are compiled once. `--accel` picks the backend once
//! ([`backend`]).

pub mod backend;
pub mod brute;
pub mod bvh;
pub mod embree;
pub mod mbvh;
mod ray_batch;

pub use ray_batch::{RayBatch, RayBlock, RAY_BLOCK};

use crate::geometry::{Aabb, Hit, Ray, TriangleMesh};
use crate::motion::Instance;
use glam::Vec3;

/// A closest-hit and any-hit query engine over a built scene; safe to share between threads.
pub trait Accel: Send + Sync {
    /// The closest hit with `t` in `(0, t_max)`, or `None`. Invalid rays (see
    /// [`Ray::is_valid`]) miss; `ray.time` is clamped to [0, 1].
    fn intersect(&self, ray: &Ray, t_max: f32) -> Option<Hit>;
    /// Whether anything is hit with `t` in `(0, t_max)`. Agrees with
    /// `intersect(ray, t_max).is_some()`.
    fn occluded(&self, ray: &Ray, t_max: f32) -> bool;

    /// Closest hits of a batch: `out[i]` answers ray `i` of `rays` ([`RayBatch::get`])
    /// exactly as [`Accel::intersect`] would (`out` is as long as `rays`). Backends may
    /// trace the batch in SIMD packets; the default asks one ray at a time.
    fn intersect_batch(&self, rays: &RayBatch, out: &mut [Option<Hit>]) {
        for (o, (r, t)) in out.iter_mut().zip(rays.iter()) {
            *o = self.intersect(&r, t);
        }
    }

    /// Occlusion of a batch: `out[i]` answers ray `i` of `rays` exactly as
    /// [`Accel::occluded`] would.
    fn occluded_batch(&self, rays: &RayBatch, out: &mut [bool]) {
        for (o, (r, t)) in out.iter_mut().zip(rays.iter()) {
            *o = self.occluded(&r, t);
        }
    }
}

/// A group of meshes in object space, placed in the world only through instances
/// (instancing: many instances share one prototype, and its triangles are stored and
/// bounded once). A mesh belongs to at most one prototype; a mesh in none is in world
/// space. Prototypes do not nest.
#[derive(Clone, Debug, Default)]
pub struct Prototype {
    /// Its meshes: indices into [`SceneGeometry::meshes`].
    pub meshes: Vec<u32>,
}

/// Everything an accelerator builds from.
#[derive(Clone, Debug, Default)]
pub struct SceneGeometry {
    /// All meshes. A mesh of no prototype is in world space; a prototype's meshes are in
    /// object space and reached only through the prototype's instances.
    pub meshes: Vec<TriangleMesh>,
    /// Groups of meshes that instances place.
    pub prototypes: Vec<Prototype>,
    /// Rigid placements of prototypes.
    pub instances: Vec<Instance>,
}

impl SceneGeometry {
    /// Places `mesh` through its own one-mesh prototype with the rigid motion `keys`
    /// (a rigidly moving shape); returns the instance's index.
    pub fn instance_mesh(&mut self, mesh: u32, keys: Vec<crate::motion::Trs>) -> u32 {
        self.prototypes.push(Prototype { meshes: vec![mesh] });
        self.instances.push(Instance {
            prototype: self.prototypes.len() as u32 - 1,
            keys,
        });
        self.instances.len() as u32 - 1
    }

    /// Per mesh: whether it belongs to a prototype (and so is not in the top level).
    pub fn instanced_mask(&self) -> Vec<bool> {
        let mut mask = vec![false; self.meshes.len()];
        for &m in self.prototypes.iter().flat_map(|p| &p.meshes) {
            if let Some(m) = mask.get_mut(m as usize) {
                *m = true;
            }
        }
        mask
    }

    /// World-space bounds over the whole shutter (conservative).
    pub fn bounds(&self) -> Aabb {
        let instanced = self.instanced_mask();
        let mut b = Aabb::EMPTY;
        for (mesh, _) in self.meshes.iter().zip(&instanced).filter(|(_, &i)| !i) {
            b = b.union(mesh.bounds());
        }
        for ib in self.instance_bounds() {
            b = b.union(ib);
        }
        b
    }

    /// Object-space bounds of prototype `p` over the whole shutter (empty for an unknown
    /// prototype or mesh).
    pub fn prototype_bounds(&self, p: u32) -> Aabb {
        self.prototypes.get(p as usize).map_or(Aabb::EMPTY, |p| {
            p.meshes
                .iter()
                .filter_map(|&m| self.meshes.get(m as usize))
                .fold(Aabb::EMPTY, |b, m| b.union(m.bounds()))
        })
    }

    /// World-space bounds of every instance over the whole shutter
    /// ([`transformed_bounds`]; each prototype is bounded once, not once per instance).
    pub fn instance_bounds(&self) -> Vec<Aabb> {
        let protos: Vec<Aabb> = (0..self.prototypes.len() as u32)
            .map(|p| self.prototype_bounds(p))
            .collect();
        self.instances
            .iter()
            .map(|inst| {
                let ob = protos.get(inst.prototype as usize).copied();
                transformed_bounds(ob.unwrap_or(Aabb::EMPTY), inst, (0.0, 1.0))
            })
            .collect()
    }

    /// The world-space corners of triangle `prim` of `mesh` at `time`, placed by
    /// `instance` (an index into [`SceneGeometry::instances`]) when the mesh is instanced.
    pub fn world_triangle(
        &self,
        mesh: u32,
        instance: Option<u32>,
        prim: u32,
        time: f32,
    ) -> [Vec3; 3] {
        let tri = self.meshes[mesh as usize].triangle_at(prim, time);
        match instance {
            Some(i) => {
                let m = self.instances[i as usize].transform_at(time).matrix();
                tri.map(|p| m.transform_point3(p))
            }
            None => tri,
        }
    }

    /// Total triangles over all meshes (a prototype's triangles once).
    pub fn triangle_count(&self) -> usize {
        self.meshes.iter().map(|m| m.indices.len()).sum()
    }

    /// Triangles as the world sees them: world-space meshes plus, per instance, its
    /// prototype's triangles.
    pub fn instanced_triangle_count(&self) -> u64 {
        let instanced = self.instanced_mask();
        let world: u64 = (self.meshes.iter().zip(&instanced))
            .filter(|(_, &i)| !i)
            .map(|(m, _)| m.indices.len() as u64)
            .sum();
        let per_proto: Vec<u64> = (self.prototypes.iter())
            .map(|p| {
                (p.meshes.iter())
                    .filter_map(|&m| self.meshes.get(m as usize))
                    .map(|m| m.indices.len() as u64)
                    .sum()
            })
            .collect();
        world
            + (self.instances.iter())
                .map(|i| per_proto.get(i.prototype as usize).copied().unwrap_or(0))
                .sum::<u64>()
    }
}

/// World-space bounds of object-space box `ob` placed by `inst` over the time interval
/// `[t0, t1]` (conservative: the motion is sampled densely, since rotations sweep arcs
/// between keys, and padded by the chord error of that sampling).
pub fn transformed_bounds(ob: Aabb, inst: &Instance, (t0, t1): (f32, f32)) -> Aabb {
    if ob.is_empty() {
        return Aabb::EMPTY;
    }
    let steps = if inst.keys.len() > 1 { 256 } else { 1 };
    let mut b = Aabb::EMPTY;
    for s in 0..=steps {
        let t = t0 + (t1 - t0) * s as f32 / steps as f32;
        let m = inst.transform_at(t).matrix();
        for c in 0..8 {
            let corner = Vec3::new(
                if c & 1 == 0 { ob.min.x } else { ob.max.x },
                if c & 2 == 0 { ob.min.y } else { ob.max.y },
                if c & 4 == 0 { ob.min.z } else { ob.max.z },
            );
            b = b.grow(m.transform_point3(corner));
        }
    }
    if steps > 1 {
        // Between samples a point on a circle of radius r leaves the chord by at most
        // r·(1 - cos(Δθ/2)); Δθ ≤ π/steps per key interval for turns up to a half turn
        // per key. Pad by a generous 1e-3 of the extent.
        let pad = b.diagonal().length() * 1e-3;
        b = Aabb {
            min: b.min - Vec3::splat(pad),
            max: b.max + Vec3::splat(pad),
        };
    }
    b
}

/// How much effort the builder spends: a choice of the caller (scene-dependent).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum BuildQuality {
    /// Fast build, slower traversal.
    Low,
    /// Embree's default.
    #[default]
    Medium,
    /// Spatial splits: slowest build; faster traversal for coherent packets, not
    /// necessarily for single incoherent rays (measure with `ember bench`).
    High,
}

crate::names::named_enum!(BuildQuality, "build quality", {
    Low => "low",
    Medium => "medium",
    High => "high",
});

/// Rays per packet in batched queries ([`Accel::intersect_batch`]), for backends that
/// trace packets (Embree; the Rust BVH answers batches ray by ray).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum PacketWidth {
    /// The widest packet the CPU runs natively (Embree's `NATIVE_RAY16` / `NATIVE_RAY8`
    /// device properties: 16 with AVX-512, 8 with AVX2), else single rays.
    #[default]
    Auto,
    /// 16-ray packets (`rtcIntersect16`), emulated by Embree where not native.
    Sixteen,
    /// 8-ray packets (`rtcIntersect8`).
    Eight,
    /// One ray at a time.
    Single,
}

crate::names::named_enum!(PacketWidth, "packet width", {
    Auto => "auto",
    Sixteen => "16",
    Eight => "8",
    Single => "1",
});

/// Options for building an accelerator.
#[derive(Clone, Copy, Debug, Default)]
pub struct BuildOptions {
    /// Builder quality.
    pub quality: BuildQuality,
    /// Favour traversal robustness over speed (Embree's `RTC_SCENE_FLAG_ROBUST`).
    pub robust: bool,
    /// Favour a compact structure (Embree's `RTC_SCENE_FLAG_COMPACT`).
    pub compact: bool,
    /// Packet width of batched queries.
    pub packets: PacketWidth,
    /// The Rust BVH's motion-BVH construction choices (for ablations; Embree ignores them).
    pub motion: mbvh::MotionBuildOptions,
}
