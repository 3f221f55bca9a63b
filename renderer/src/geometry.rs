//! Rays, the backend-neutral hit record, and triangle meshes as the accelerators see them.
//!
//! Conventions: world space is right-handed; `Ray::d` need not be normalised (the hit
//! distance `t` is in units of `|d|`); `Ray::time` is the normalised shutter time in
//! [0, 1], the same convention as Embree's ray time.

use glam::Vec3;

/// A ray `o + t·d` at shutter time `time` ∈ [0, 1].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    /// Origin.
    pub o: Vec3,
    /// Direction (not necessarily unit length).
    pub d: Vec3,
    /// Normalised shutter time in [0, 1].
    pub time: f32,
}

impl Ray {
    /// A ray at shutter time `time`.
    pub fn new(o: Vec3, d: Vec3, time: f32) -> Self {
        Self { o, d, time }
    }

    /// The point at parameter `t`.
    pub fn at(&self, t: f32) -> Vec3 {
        self.o + self.d * t
    }

    /// The ray time clamped to [0, 1] (a NaN time counts as 0): what every backend
    /// traces with.
    pub fn clamped_time(&self) -> f32 {
        crate::motion::clamp_time(self.time)
    }

    /// Whether origin and direction are finite and the direction is non-zero: the only rays
    /// an accelerator accepts (others miss).
    #[inline(always)]
    pub fn is_valid(&self) -> bool {
        // `&` and `|`, not `&&` and `||`: no branch per coordinate (this runs for every
        // ray a backend is given).
        let finite = |v: Vec3| v.x.is_finite() & v.y.is_finite() & v.z.is_finite();
        let d = self.d;
        finite(self.o) & finite(d) & ((d.x != 0.0) | (d.y != 0.0) | (d.z != 0.0))
    }
}

/// The preliminary hit an accelerator returns; shading data is derived from it in shared
/// code ([`crate::scene::Scene::interaction`]), so both backends shade identically.
///
/// Barycentrics follow Embree: the hit point is `(1-b1-b2)·p0 + b1·p1 + b2·p2`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Ray parameter of the hit, in units of `|ray.d|`.
    pub t: f32,
    /// The scene's mesh index (stable across backends).
    pub mesh: u32,
    /// Triangle index within the mesh.
    pub prim: u32,
    /// Barycentric coordinate of vertex 1.
    pub b1: f32,
    /// Barycentric coordinate of vertex 2.
    pub b2: f32,
    /// The instance the mesh was reached through (rigid motion), if any.
    pub instance: Option<u32>,
}

/// Vertex `i` of per-key vertex arrays `keys` (positions or normals) at the key interval
/// and weight `(k, w)` of [`TriangleMesh::key_at`]: `(1-w)·keys[k][i] + w·keys[k+1][i]`.
#[inline]
pub fn vertex_at(keys: &[Vec<Vec3>], (k, w): (usize, f32), i: u32) -> Vec3 {
    let p0 = keys[k][i as usize];
    if w == 0.0 {
        p0
    } else {
        p0.lerp(keys[k + 1][i as usize], w)
    }
}

/// An axis-aligned box.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    /// Minimum corner.
    pub min: Vec3,
    /// Maximum corner.
    pub max: Vec3,
}

impl Aabb {
    /// The empty box (grows from nothing).
    pub const EMPTY: Aabb = Aabb {
        min: Vec3::splat(f32::INFINITY),
        max: Vec3::splat(f32::NEG_INFINITY),
    };

    /// The box grown to contain `p`.
    pub fn grow(self, p: Vec3) -> Aabb {
        Aabb {
            min: self.min.min(p),
            max: self.max.max(p),
        }
    }

    /// The union of two boxes.
    pub fn union(self, o: Aabb) -> Aabb {
        Aabb {
            min: self.min.min(o.min),
            max: self.max.max(o.max),
        }
    }

    /// Whether the box contains nothing.
    pub fn is_empty(&self) -> bool {
        self.min.cmpgt(self.max).any()
    }

    /// The box's diagonal (zero for the empty box).
    pub fn diagonal(&self) -> Vec3 {
        if self.is_empty() {
            Vec3::ZERO
        } else {
            self.max - self.min
        }
    }
}

/// A triangle mesh as the accelerators see it: indices and one vertex array per time step.
///
/// One key (`keys.len() == 1`) is a static mesh. `N ≥ 2` keys are positions at `N` equally
/// spaced times over `time_range` (normalised shutter time), interpolated linearly, which is
/// Embree's time-step model. Outside `time_range` the mesh does not exist.
#[derive(Clone, Debug, Default)]
pub struct TriangleMesh {
    /// Vertex indices, three per triangle, all `< keys[k].len()`.
    pub indices: Vec<[u32; 3]>,
    /// Vertex positions per time step; every key has the same length.
    pub keys: Vec<Vec<Vec3>>,
    /// The part of the shutter in which the mesh exists; `(0, 1)` is always.
    pub time_range: (f32, f32),
    /// The alpha cut-out, if the mesh has one (None: opaque, tested by nothing).
    pub alpha: Option<std::sync::Arc<crate::alpha::AlphaMask>>,
}

impl TriangleMesh {
    /// Whether the mesh has more than one time step.
    pub fn is_deforming(&self) -> bool {
        self.keys.len() > 1
    }

    /// Whether the mesh exists at time `time` (normalised shutter time).
    pub fn exists_at(&self, time: f32) -> bool {
        time >= self.time_range.0 && time <= self.time_range.1
    }

    /// The key interval and blend weight at `time`: positions are
    /// `(1-w)·keys[k] + w·keys[k+1]`. Mirrors Embree's mapping of ray time onto steps within
    /// the geometry's time range.
    #[inline(always)]
    pub fn key_at(&self, time: f32) -> (usize, f32) {
        crate::motion::key_blend(time, self.keys.len(), self.time_range)
    }

    /// The three corners of triangle `prim` at `time`.
    #[inline(always)]
    pub fn triangle_at(&self, prim: u32, time: f32) -> [Vec3; 3] {
        let idx = self.indices[prim as usize];
        let key = self.key_at(time);
        // Written out: `idx.map(..)` costs 3 % of a Cornell render's instructions here.
        [
            vertex_at(&self.keys, key, idx[0]),
            vertex_at(&self.keys, key, idx[1]),
            vertex_at(&self.keys, key, idx[2]),
        ]
    }

    /// Bounds over all time steps (conservative for linear motion).
    pub fn bounds(&self) -> Aabb {
        self.keys
            .iter()
            .flatten()
            .fold(Aabb::EMPTY, |b, &p| b.grow(p))
    }
}
