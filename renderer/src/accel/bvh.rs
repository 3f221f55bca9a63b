//! The pure-Rust backend: `obvhs`' compressed wide BVH8 (CWBVH, PLOC build) for static
//! triangles and our motion BVH ([`super::mbvh`]) for moving or time-limited ones, both
//! with our watertight triangle test.
//!
//! Same semantics as the Embree backend: the same meshes and numbering, both faces hit,
//! `t` in `(0, t_max)` in units of `|d|`, ray time clamped to [0, 1]. Motion follows
//! Embree's model: equally spaced time steps with linear vertex interpolation (bounded by
//! linear bounds over each motion-BVH node's time interval), time ranges outside which a
//! mesh does not exist, and instances with a TRS transform per time
//! step (scale and translation lerped, rotation slerped). Instances are a second level:
//! each instanced mesh has its own BVH in object space, and the ray is transformed into it
//! at its time.
//!
//! Why obvhs: it is the fastest well-kept pure-Rust BVH we measured (README, "Rust BVH").

use super::mbvh::{MotionBuildOptions, MotionBvh};
use super::{Accel, SceneGeometry};
use crate::geometry::{Aabb, Hit, Ray, TriangleMesh};
use crate::motion::Instance;
use crate::triangle::WatertightRay;
use glam::{Affine3A, Vec3, Vec3A};
use obvhs::cwbvh::CwBvh;
use obvhs::{Boundable, BvhBuildParams};
use std::time::Duration;

/// Marks a primitive reference whose triangle must be fetched at the ray's time.
const TIMED: u32 = 1 << 31;
/// Marks a primitive reference whose mesh has an alpha cut-out ([`crate::alpha`]).
const ALPHA: u32 = 1 << 30;
/// The mesh index of a primitive reference.
const MESH: u32 = !(TIMED | ALPHA);

/// obvhs 0.4's node test clamps the entry distance to 1e-4 (`cwbvh::node::EPSILON`), so
/// nodes entirely closer than that to the ray origin are skipped, which would lose every
/// nearby hit (contact shadows, scenes at small scales). We traverse with the origin
/// moved back by this distance along the unit direction, so every node in front of the
/// real origin is beyond the clamp; triangle tests still use the real ray.
const ORIGIN_SHIFT: f32 = 2e-4;

/// The traversal ray for `ray` (unit direction, shifted origin) and the factor from
/// `ray`'s `t` to traversal distance: `t' = t·len + ORIGIN_SHIFT`.
fn traversal_ray(ray: &Ray, t_max: f32) -> (obvhs::ray::Ray, f32) {
    let len = ray.d.length();
    let mut dir = ray.d / len;
    // obvhs' node test misses boxes for a direction component of exactly zero (its
    // reciprocal is clamped to ±1/ε and the slab arithmetic loses the hit); a component
    // of ±1e-20 is the same ray to within rounding and traverses correctly.
    for i in 0..3 {
        if dir[i] == 0.0 {
            dir[i] = 1e-20f32.copysign(dir[i]);
        }
    }
    let o = ray.o - dir * ORIGIN_SHIFT;
    (
        obvhs::ray::Ray::new(
            Vec3A::from(o),
            Vec3A::from(dir),
            0.0,
            t_max * len + ORIGIN_SHIFT,
        ),
        len,
    )
}

/// One BVH over a set of triangles (of one or several meshes).
struct Blas {
    bvh: CwBvh,
    /// Per BVH primitive (in BVH order): mesh (with `TIMED` set for moving or
    /// time-limited meshes, `ALPHA` for cut-outs) and triangle index.
    refs: Vec<(u32, u32)>,
    /// Per BVH primitive: the triangle, for static ones (copied in BVH order for locality).
    tris: Vec<[Vec3; 3]>,
}

struct PrimBounds(obvhs::aabb::Aabb);

impl Boundable for PrimBounds {
    fn aabb(&self) -> obvhs::aabb::Aabb {
        self.0
    }
}

fn to_obvhs(b: Aabb) -> obvhs::aabb::Aabb {
    obvhs::aabb::Aabb::new(Vec3A::from(b.min), Vec3A::from(b.max))
}

/// A primitive's box padded by a few ulps on every side: an axis-aligned triangle has a
/// flat box, which the slab test can miss by one rounding.
fn padded(b: Aabb) -> Aabb {
    let pad = |v: Vec3| v.abs() * (4.0 * f32::EPSILON) + Vec3::splat(f32::MIN_POSITIVE);
    Aabb {
        min: b.min - pad(b.min),
        max: b.max + pad(b.max),
    }
}

/// Bounds of a triangle over the time interval `[t0, t1]`: the triangle at both ends and
/// at every key strictly inside (exact for linear motion between keys).
fn swept_bounds(mesh: &TriangleMesh, prim: u32, (t0, t1): (f32, f32)) -> Aabb {
    let mut b = Aabb::EMPTY;
    for p in mesh
        .triangle_at(prim, t0)
        .into_iter()
        .chain(mesh.triangle_at(prim, t1))
    {
        b = b.grow(p);
    }
    let n = mesh.keys.len();
    if n > 1 {
        let (r0, r1) = mesh.time_range;
        let idx = mesh.indices[prim as usize];
        for (k, key) in mesh.keys.iter().enumerate() {
            let tk = r0 + (r1 - r0) * k as f32 / (n - 1) as f32;
            if tk > t0 && tk < t1 {
                for &i in &idx {
                    b = b.grow(key[i as usize]);
                }
            }
        }
    }
    b
}

impl Blas {
    /// Builds over the given `(mesh, triangle)` references, bounding each over the time
    /// interval `span` (the whole shutter: the union over all time steps).
    fn build(meshes: &[TriangleMesh], prims: Vec<(u32, u32)>, span: (f32, f32)) -> Blas {
        let bounds: Vec<PrimBounds> = prims
            .iter()
            .map(|&(m, p)| PrimBounds(to_obvhs(padded(swept_bounds(&meshes[m as usize], p, span)))))
            .collect();
        let bvh = if bounds.is_empty() {
            CwBvh::default()
        } else {
            obvhs::cwbvh::builder::build_cwbvh(
                &bounds,
                BvhBuildParams::medium_build(),
                &mut Duration::default(),
            )
        };
        let mut refs = Vec::with_capacity(prims.len());
        let mut tris = Vec::with_capacity(prims.len());
        for &i in &bvh.primitive_indices {
            let (m, p) = prims[i as usize];
            let mesh = &meshes[m as usize];
            let timed = mesh.is_deforming() || mesh.time_range != (0.0, 1.0);
            let flags =
                if timed { TIMED } else { 0 } | if mesh.alpha.is_some() { ALPHA } else { 0 };
            refs.push((m | flags, p));
            tris.push(if timed {
                [Vec3::ZERO; 3]
            } else {
                mesh.triangle_at(p, 0.0)
            });
        }
        Blas { bvh, refs, tris }
    }

    /// Closest hit of `ray` (world or object space) with `t < t_max`; `seed` is the world
    /// ray's [`crate::alpha::ray_seed`] (for alpha cut-outs).
    fn intersect(
        &self,
        meshes: &[TriangleMesh],
        ray: &Ray,
        time: f32,
        t_max: f32,
        seed: u32,
    ) -> Option<(f32, u32, u32, f32, f32)> {
        if self.refs.is_empty() {
            return None;
        }
        let wt = WatertightRay::new(ray.o, ray.d);
        let (traverse, len) = traversal_ray(ray, t_max);
        let mut best: Option<(f32, u32, u32, f32, f32)> = None;
        let mut hit = obvhs::ray::RayHit::none();
        self.bvh.ray_traverse(traverse, &mut hit, |_, i| {
            let limit = best.map_or(t_max, |b| b.0);
            match self.test(meshes, &wt, i, time, limit, seed) {
                Some((t, m, p, b1, b2)) => {
                    best = Some((t, m, p, b1, b2));
                    t * len + ORIGIN_SHIFT
                }
                None => f32::INFINITY,
            }
        });
        best
    }

    fn occluded(
        &self,
        meshes: &[TriangleMesh],
        ray: &Ray,
        time: f32,
        t_max: f32,
        seed: u32,
    ) -> bool {
        if self.refs.is_empty() {
            return false;
        }
        let wt = WatertightRay::new(ray.o, ray.d);
        let (traverse, _) = traversal_ray(ray, t_max);
        !self.bvh.ray_traverse_miss(traverse, |_, i| {
            match self.test(meshes, &wt, i, time, t_max, seed) {
                // Any hit ends the traversal: report it inside the traversal range.
                Some(_) => 0.0,
                None => f32::INFINITY,
            }
        })
    }

    // Why always: since the motion BVH joined this module's callers, a plain hint no longer
    // inlined it into the traversal closures (callgrind: 5 % more instructions on the
    // static Cornell box).
    #[inline(always)]
    fn test(
        &self,
        meshes: &[TriangleMesh],
        wt: &WatertightRay,
        i: usize,
        time: f32,
        t_max: f32,
        seed: u32,
    ) -> Option<(f32, u32, u32, f32, f32)> {
        let (m, p) = self.refs[i];
        let h = if m & TIMED == 0 {
            wt.intersect(&self.tris[i], t_max)?
        } else {
            let mesh = &meshes[(m & MESH) as usize];
            if !mesh.exists_at(time) {
                return None;
            }
            wt.intersect(&mesh.triangle_at(p, time), t_max)?
        };
        if m & ALPHA != 0 {
            let mask = meshes[(m & MESH) as usize].alpha.as_ref()?;
            if !mask.keeps(p, h.b1, h.b2, seed) {
                return None;
            }
        }
        Some((h.t, m & MESH, p, h.b1, h.b2))
    }
}

/// An instance: its mesh's object-space BVH and its world bounds over the shutter.
struct InstanceAccel {
    blas: Blas,
    /// The motion BVH instead, when the instanced mesh deforms or is time-limited.
    moving: Option<MotionBvh>,
    bounds: obvhs::aabb::Aabb,
    instance: Instance,
    /// The inverse transform, when it does not change over the shutter.
    fixed_inverse: Option<Affine3A>,
}

/// The pure-Rust accelerator.
///
/// World-space triangles are split in two: static ones in one obvhs BVH, and moving (or
/// time-limited) ones in one motion BVH ([`MotionBvh`]: linear bounds lerped at the ray's
/// time, temporal splits). Bounds over the whole shutter in one static BVH made a
/// fast-moving triangle's box cover its whole path and the BVH degrade to a near-linear
/// search (the killeroo pair traced 45× slower than Embree that way).
pub struct BvhAccel {
    geometry: SceneGeometry,
    /// Whether any mesh has an alpha cut-out (else rays need no seed).
    has_alpha: bool,
    world: Blas,
    moving: MotionBvh,
    instances: Vec<InstanceAccel>,
}

/// Whether a mesh's triangles must be fetched and bounded at the ray's time.
fn timed(m: &TriangleMesh) -> bool {
    m.is_deforming() || m.time_range != (0.0, 1.0)
}

impl BvhAccel {
    /// Builds the BVHs (in parallel with rayon).
    pub fn build(geometry: &SceneGeometry) -> BvhAccel {
        Self::build_with(geometry, MotionBuildOptions::default())
    }

    /// Builds with the given motion-BVH options (for ablations).
    pub fn build_with(geometry: &SceneGeometry, opts: MotionBuildOptions) -> BvhAccel {
        let instanced = geometry.instanced_mask();
        type Prims = Vec<(u32, u32)>;
        let (moving_prims, static_prims): (Prims, Prims) = geometry
            .meshes
            .iter()
            .enumerate()
            .filter(|(m, _)| !instanced[*m])
            .flat_map(|(m, mesh)| (0..mesh.indices.len() as u32).map(move |p| (m as u32, p)))
            .partition(|&(m, _)| timed(&geometry.meshes[m as usize]));
        let (world, moving) = rayon::join(
            || Blas::build(&geometry.meshes, static_prims, (0.0, 1.0)),
            || MotionBvh::build(&geometry.meshes, &moving_prims, opts),
        );
        let instances = geometry
            .instances
            .iter()
            .map(|inst| {
                let mesh = &geometry.meshes[inst.mesh as usize];
                let prims: Vec<(u32, u32)> = (0..mesh.indices.len() as u32)
                    .map(|p| (inst.mesh, p))
                    .collect();
                let fixed = !inst.is_moving();
                let (blas, moving) = if timed(mesh) {
                    (
                        Blas::build(&geometry.meshes, Vec::new(), (0.0, 1.0)),
                        Some(MotionBvh::build(&geometry.meshes, &prims, opts)),
                    )
                } else {
                    (Blas::build(&geometry.meshes, prims, (0.0, 1.0)), None)
                };
                InstanceAccel {
                    blas,
                    moving,
                    bounds: to_obvhs(geometry.instance_bounds(inst)),
                    fixed_inverse: fixed.then(|| inst.keys[0].matrix().inverse()),
                    instance: inst.clone(),
                }
            })
            .collect();
        BvhAccel {
            has_alpha: geometry.meshes.iter().any(|m| m.alpha.is_some()),
            geometry: geometry.clone(),
            world,
            moving,
            instances,
        }
    }

    /// Bytes used by the BVH nodes and primitive data (not the meshes).
    pub fn memory_bytes(&self) -> usize {
        let blas = |b: &Blas| {
            b.bvh.nodes.len() * std::mem::size_of::<obvhs::cwbvh::node::CwBvhNode>()
                + b.bvh.primitive_indices.len() * 4
                + b.refs.len() * 8
                + b.tris.len() * 36
        };
        blas(&self.world)
            + self.moving.memory_bytes()
            + self
                .instances
                .iter()
                .map(|i| blas(&i.blas) + i.moving.as_ref().map_or(0, MotionBvh::memory_bytes))
                .sum::<usize>()
    }

    /// The motion BVH of the world's moving triangles.
    pub fn motion_bvh(&self) -> &MotionBvh {
        &self.moving
    }

    fn to_object(inst: &InstanceAccel, ray: &Ray, time: f32) -> Ray {
        let inv = inst
            .fixed_inverse
            .unwrap_or_else(|| inst.instance.transform_at(time).matrix().inverse());
        Ray::new(
            inv.transform_point3(ray.o),
            inv.transform_vector3(ray.d),
            time,
        )
    }

    /// The ray's alpha seed, computed only when some mesh has a cut-out.
    #[inline]
    fn seed(&self, ray: &Ray) -> u32 {
        if self.has_alpha {
            crate::alpha::ray_seed(ray.o, ray.d, ray.clamped_time())
        } else {
            0
        }
    }

    fn hits_box(b: &obvhs::aabb::Aabb, ray: &Ray, t_max: f32) -> bool {
        let inv = Vec3A::ONE / Vec3A::from(ray.d);
        let o = Vec3A::from(ray.o);
        let t0 = (b.min - o) * inv;
        let t1 = (b.max - o) * inv;
        let near = t0.min(t1).max_element().max(0.0);
        let far = t0.max(t1).min_element().min(t_max);
        // NaN (0·inf on a slab boundary) counts as a hit: conservative.
        !(near > far)
    }
}

impl Accel for BvhAccel {
    fn intersect(&self, ray: &Ray, t_max: f32) -> Option<Hit> {
        if !ray.is_valid() || !(t_max > 0.0) {
            return None;
        }
        let time = ray.clamped_time();
        let meshes = &self.geometry.meshes;
        let seed = self.seed(ray);
        let to_hit = |(t, m, p, b1, b2): (f32, u32, u32, f32, f32)| Hit {
            t,
            mesh: m,
            prim: p,
            b1,
            b2,
            instance: None,
        };
        let mut best = self
            .world
            .intersect(meshes, ray, time, t_max, seed)
            .map(to_hit);
        if !self.moving.is_empty() {
            let limit = best.map_or(t_max, |h| h.t);
            if let Some(h) = self.moving.intersect(meshes, ray, time, limit, seed) {
                best = Some(to_hit(h));
            }
        }
        for (i, inst) in self.instances.iter().enumerate() {
            let limit = best.map_or(t_max, |h| h.t);
            if !Self::hits_box(&inst.bounds, ray, limit) {
                continue;
            }
            let local = Self::to_object(inst, ray, time);
            let h = match &inst.moving {
                Some(bvh) => bvh.intersect(meshes, &local, time, limit, seed),
                None => inst.blas.intersect(meshes, &local, time, limit, seed),
            };
            if let Some((t, m, p, b1, b2)) = h {
                best = Some(Hit {
                    t,
                    mesh: m,
                    prim: p,
                    b1,
                    b2,
                    instance: Some(i as u32),
                });
            }
        }
        best
    }

    fn occluded(&self, ray: &Ray, t_max: f32) -> bool {
        if !ray.is_valid() || !(t_max > 0.0) {
            return false;
        }
        let time = ray.clamped_time();
        let meshes = &self.geometry.meshes;
        let seed = self.seed(ray);
        if self.world.occluded(meshes, ray, time, t_max, seed)
            || (!self.moving.is_empty() && self.moving.occluded(meshes, ray, time, t_max, seed))
        {
            return true;
        }
        self.instances.iter().any(|inst| {
            if !Self::hits_box(&inst.bounds, ray, t_max) {
                return false;
            }
            let local = Self::to_object(inst, ray, time);
            match &inst.moving {
                Some(bvh) => bvh.occluded(meshes, &local, time, t_max, seed),
                None => inst.blas.occluded(meshes, &local, time, t_max, seed),
            }
        })
    }
}
