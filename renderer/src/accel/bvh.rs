//! The pure-Rust backend: `obvhs`' compressed wide BVH8 (CWBVH, PLOC build) for groups of
//! static triangles and our motion BVH ([`super::mbvh`]) for groups with any moving or
//! time-limited one (all the group's triangles), both with our watertight triangle test.
//!
//! Same semantics as the Embree backend: the same meshes and numbering, both faces hit,
//! `t` in `(0, t_max)` in units of `|d|`, ray time clamped to [0, 1]. Motion follows
//! Embree's model: equally spaced time steps with linear vertex interpolation (bounded by
//! linear bounds over each motion-BVH node's time interval), time ranges outside which a
//! mesh does not exist, and instances with a TRS transform per time
//! step (scale and translation lerped, rotation slerped). Instances are a second level:
//! each prototype has one BVH in object space, shared by its instances; a top level over
//! the instances finds them (a motion BVH over their linear bounds when any moves, else an
//! obvhs BVH over their boxes, or a list of up to 4), and the ray is
//! transformed into the prototype's space at its time.
//!
//! Why obvhs: it is the fastest well-kept pure-Rust BVH we measured (README, "Rust BVH").

use super::mbvh::{MotionBuildOptions, MotionBvh};
use super::{Accel, SceneGeometry};
use crate::geometry::{Aabb, Hit, Ray, TriangleMesh};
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

/// obvhs' traversal stack holds 32 entries and, when full, silently overwrites its top
/// (`faststack::StackStack::push` clamps its index), losing a subtree and so possibly the
/// closest hit. Traversal pushes at most one entry per level below the root, so a tree of
/// depth `OBVHS_STACK` or less is safe; a deeper one (pathological inputs: geometric
/// progressions of sizes and positions) is built as a motion BVH instead
/// ([`Group::build`]), whose stack grows.
const OBVHS_STACK: usize = 32;

/// Up to this many instances, the top level tests their boxes one after the other.
const LINEAR_INSTANCES: usize = 4;

/// Levels of a CWBVH (a lone root: 1). Inner children of a node are the `imask`'s count
/// of consecutive nodes from `child_base_idx`.
fn cwbvh_depth(bvh: &CwBvh) -> usize {
    if bvh.nodes.is_empty() {
        return 0;
    }
    let (mut max, mut stack) = (0, vec![(0usize, 1usize)]);
    while let Some((n, d)) = stack.pop() {
        max = max.max(d);
        let node = &bvh.nodes[n];
        let first = node.child_base_idx as usize;
        stack.extend((first..first + node.imask.count_ones() as usize).map(|c| (c, d + 1)));
    }
    max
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

    fn memory_bytes(&self) -> usize {
        self.bvh.nodes.len() * std::mem::size_of::<obvhs::cwbvh::node::CwBvhNode>()
            + self.bvh.primitive_indices.len() * 4
            + self.refs.len() * 8
            + self.tris.len() * 36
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

/// A group of meshes as one unit of traversal (the world-space meshes, or one prototype's
/// meshes in object space): its static triangles in an obvhs BVH, its moving or
/// time-limited ones in a motion BVH.
struct Group {
    blas: Blas,
    moving: MotionBvh,
}

impl Group {
    fn build(geometry: &SceneGeometry, meshes: &[u32], opts: MotionBuildOptions) -> Group {
        let all: Vec<(u32, u32)> = meshes
            .iter()
            .flat_map(|&m| {
                (0..geometry.meshes[m as usize].indices.len() as u32).map(move |p| (m, p))
            })
            .collect();
        let motion = |prims: &[(u32, u32)]| Group {
            blas: Blas::build(&geometry.meshes, Vec::new(), (0.0, 1.0)),
            moving: MotionBvh::build(&geometry.meshes, prims, opts),
        };
        // Some triangles move: every triangle into the motion BVH (static ones have one
        // key). Why: one tree culls what two searched separately (every shadow ray that
        // misses walked both); on killeroo-moving (static floor and walls, which were in
        // an obvhs BVH beside the motion BVH) the Rust BVH's instructions fell by 14 % on
        // closest hits and 14 % on shadow rays (callgrind).
        if meshes.iter().any(|&m| timed(&geometry.meshes[m as usize])) {
            return motion(&all);
        }
        let blas = Blas::build(&geometry.meshes, all.clone(), (0.0, 1.0));
        if cwbvh_depth(&blas.bvh) <= OBVHS_STACK {
            return Group {
                blas,
                moving: MotionBvh::default(),
            };
        }
        // Too deep for obvhs' traversal stack: a motion BVH instead, whose stack grows.
        motion(&all)
    }

    fn is_empty(&self) -> bool {
        self.blas.refs.is_empty() && self.moving.is_empty()
    }

    fn memory_bytes(&self) -> usize {
        self.blas.memory_bytes() + self.moving.memory_bytes()
    }

    /// Closest hit in the group; `seed` is the world ray's alpha seed.
    #[inline]
    fn intersect(
        &self,
        meshes: &[TriangleMesh],
        ray: &Ray,
        time: f32,
        t_max: f32,
        seed: u32,
    ) -> Option<(f32, u32, u32, f32, f32)> {
        let mut best = self.blas.intersect(meshes, ray, time, t_max, seed);
        if !self.moving.is_empty() {
            let limit = best.map_or(t_max, |h| h.0);
            if let Some(h) = self.moving.intersect(meshes, ray, time, limit, seed) {
                best = Some(h);
            }
        }
        best
    }

    /// Whether anything in the group blocks the ray; `seed` as for `intersect`.
    #[inline]
    fn occluded(
        &self,
        meshes: &[TriangleMesh],
        ray: &Ray,
        time: f32,
        t_max: f32,
        seed: u32,
    ) -> bool {
        self.blas.occluded(meshes, ray, time, t_max, seed)
            || (!self.moving.is_empty() && self.moving.occluded(meshes, ray, time, t_max, seed))
    }
}

/// How the top level finds the instances a ray may reach.
enum TopSearch {
    /// No instance (of a non-empty prototype).
    None,
    /// An obvhs BVH over the instances' world boxes over the whole shutter (fixed
    /// instances), with the instance index per BVH primitive (in BVH order).
    Obvhs(CwBvh, Vec<u32>),
    /// At most [`LINEAR_INSTANCES`] instances: their boxes over the whole shutter, tested
    /// one after the other.
    Linear(Vec<(u32, Aabb)>),
    /// A motion BVH over the instances' linear bounds ([`MotionBvh::build_instances`]):
    /// when some instance moves, or when the obvhs BVH is deeper than its traversal stack
    /// ([`OBVHS_STACK`]; the motion BVH's stack grows).
    Motion(MotionBvh),
}

/// The top level over instances, each an instance of a prototype's [`Group`] (shared by
/// all its instances, so memory grows with the instances, not with their triangles).
struct TopLevel {
    search: TopSearch,
    /// Per instance: its inverse transform when it does not change over the shutter.
    fixed_inverse: Vec<Option<Affine3A>>,
}

impl TopLevel {
    fn build(geometry: &SceneGeometry, prototypes: &[Group], opts: MotionBuildOptions) -> TopLevel {
        // Instances of empty prototypes are left out.
        let placed: Vec<u32> = (0..geometry.instances.len() as u32)
            .filter(|&i| {
                let p = geometry.instances[i as usize].prototype as usize;
                !prototypes[p].is_empty()
            })
            .collect();
        let fixed_inverse = geometry
            .instances
            .iter()
            .map(|inst| (!inst.is_moving()).then(|| inst.keys[0].matrix().inverse()))
            .collect();
        let moving = placed
            .iter()
            .any(|&i| geometry.instances[i as usize].is_moving());
        let search = Self::search(geometry, &placed, moving, opts);
        TopLevel {
            search,
            fixed_inverse,
        }
    }

    fn search(
        geometry: &SceneGeometry,
        placed: &[u32],
        moving: bool,
        opts: MotionBuildOptions,
    ) -> TopSearch {
        if placed.is_empty() {
            return TopSearch::None;
        }
        let all = || geometry.instance_bounds();
        // Why few instances are tested linearly: a handful of boxes (rigidly moving
        // shapes) cost less than setting up a traversal (callgrind on motion-rigid.toml's
        // two instances: 9.6 % more instructions through an obvhs tree).
        if placed.len() <= LINEAR_INSTANCES {
            let all = all();
            return TopSearch::Linear(
                placed
                    .iter()
                    .map(|&i| (i, padded(all[i as usize])))
                    .collect(),
            );
        }
        if moving && opts.top_linear_bounds {
            return TopSearch::Motion(MotionBvh::build_instances(geometry, placed, opts));
        }
        let all = all();
        let bounds: Vec<PrimBounds> = placed
            .iter()
            .map(|&i| PrimBounds(to_obvhs(padded(all[i as usize]))))
            .collect();
        let bvh = obvhs::cwbvh::builder::build_cwbvh(
            &bounds,
            BvhBuildParams::medium_build(),
            &mut Duration::default(),
        );
        if cwbvh_depth(&bvh) > OBVHS_STACK {
            return TopSearch::Motion(MotionBvh::build_instances(geometry, placed, opts));
        }
        let order = bvh
            .primitive_indices
            .iter()
            .map(|&k| placed[k as usize])
            .collect();
        TopSearch::Obvhs(bvh, order)
    }

    fn is_empty(&self) -> bool {
        matches!(self.search, TopSearch::None)
    }

    fn memory_bytes(&self) -> usize {
        let search = match &self.search {
            TopSearch::None => 0,
            TopSearch::Obvhs(bvh, order) => {
                bvh.nodes.len() * std::mem::size_of::<obvhs::cwbvh::node::CwBvhNode>()
                    + bvh.primitive_indices.len() * 4
                    + order.len() * 4
            }
            TopSearch::Linear(boxes) => boxes.len() * std::mem::size_of::<(u32, Aabb)>(),
            TopSearch::Motion(bvh) => bvh.memory_bytes(),
        };
        search + self.fixed_inverse.len() * std::mem::size_of::<Option<Affine3A>>()
    }

    /// Visits the instances whose bounds `ray` may enter at `time` before the current
    /// limit (`t_max` at first); `visit(i, limit)` returns the `t` of a closer hit in
    /// instance `i` (which becomes the limit; `t` in units of `|ray.d|`), `Some(limit)`
    /// for none, or `None` to end the search (an any-hit query, `ANY_HIT`).
    #[inline]
    fn traverse<const ANY_HIT: bool>(
        &self,
        ray: &Ray,
        time: f32,
        t_max: f32,
        mut visit: impl FnMut(u32, f32) -> Option<f32>,
    ) {
        match &self.search {
            TopSearch::None => {}
            TopSearch::Obvhs(bvh, order) => {
                let (traverse, len) = traversal_ray(ray, t_max);
                let mut limit = t_max;
                let mut done = false;
                let mut hit = obvhs::ray::RayHit::none();
                bvh.ray_traverse(traverse, &mut hit, |_, k| {
                    // obvhs still visits the rest of a leaf after the search ended.
                    if done {
                        return 0.0;
                    }
                    match visit(order[k], limit) {
                        // 0 ends the search: obvhs then culls every remaining node, whose
                        // entry distances are at least 1e-4.
                        None => {
                            done = true;
                            0.0
                        }
                        Some(t) if t < limit => {
                            limit = t;
                            t * len + ORIGIN_SHIFT
                        }
                        Some(_) => f32::INFINITY,
                    }
                });
            }
            TopSearch::Linear(boxes) => {
                let mut limit = t_max;
                for (i, b) in boxes {
                    if hits_box(b, ray, limit) {
                        match visit(*i, limit) {
                            None => return,
                            Some(t) => limit = t,
                        }
                    }
                }
            }
            TopSearch::Motion(bvh) => bvh.visit_instances::<ANY_HIT>(ray, time, t_max, visit),
        }
    }

    /// `ray` in the object space of instance `i` at `time`.
    #[inline]
    fn to_object(&self, geometry: &SceneGeometry, i: u32, ray: &Ray, time: f32) -> Ray {
        let inv = self.fixed_inverse[i as usize].unwrap_or_else(|| {
            geometry.instances[i as usize]
                .transform_at(time)
                .matrix()
                .inverse()
        });
        Ray::new(
            inv.transform_point3(ray.o),
            inv.transform_vector3(ray.d),
            time,
        )
    }
}

/// The pure-Rust accelerator.
///
/// World-space triangles go into one obvhs BVH when none moves, else all of them into one
/// motion BVH ([`MotionBvh`]: linear bounds lerped at the ray's time, temporal splits,
/// 8-wide nodes; static triangles have one key). Bounds over the whole shutter in one
/// static BVH made a fast-moving triangle's box cover its whole path and the BVH degrade
/// to a near-linear search (the killeroo pair traced 45× slower than Embree that way). Each prototype is
/// built the same way once, in object space, and a top level over the instances
/// ([`TopLevel`]) reaches it.
pub struct BvhAccel {
    geometry: SceneGeometry,
    /// Whether any mesh has an alpha cut-out (else rays need no seed).
    has_alpha: bool,
    world: Group,
    prototypes: Vec<Group>,
    top: TopLevel,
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
        let world_meshes: Vec<u32> = (0..geometry.meshes.len() as u32)
            .filter(|&m| !instanced[m as usize])
            .collect();
        let (world, prototypes) = rayon::join(
            || Group::build(geometry, &world_meshes, opts),
            || {
                use rayon::prelude::*;
                geometry
                    .prototypes
                    .par_iter()
                    .map(|p| Group::build(geometry, &p.meshes, opts))
                    .collect::<Vec<_>>()
            },
        );
        let top = TopLevel::build(geometry, &prototypes, opts);
        BvhAccel {
            has_alpha: geometry.meshes.iter().any(|m| m.alpha.is_some()),
            geometry: geometry.clone(),
            world,
            prototypes,
            top,
        }
    }

    /// Bytes used by the BVH nodes, primitive data and instance records (not the meshes).
    pub fn memory_bytes(&self) -> usize {
        self.world.memory_bytes()
            + self
                .prototypes
                .iter()
                .map(Group::memory_bytes)
                .sum::<usize>()
            + self.top.memory_bytes()
    }

    /// The motion BVH of the world's moving triangles.
    pub fn motion_bvh(&self) -> &MotionBvh {
        &self.world.moving
    }

    /// The top level's motion BVH over instances, when it is one (some instance moves,
    /// more than [`LINEAR_INSTANCES`] are placed and the options allow it, or an obvhs
    /// top level would be too deep).
    pub fn top_motion_bvh(&self) -> Option<&MotionBvh> {
        match &self.top.search {
            TopSearch::Motion(bvh) => Some(bvh),
            _ => None,
        }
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
}

impl Accel for BvhAccel {
    fn intersect(&self, ray: &Ray, t_max: f32) -> Option<Hit> {
        if !ray.is_valid() || !(t_max > 0.0) {
            return None;
        }
        let time = ray.clamped_time();
        let meshes = &self.geometry.meshes;
        let seed = self.seed(ray);
        let to_hit = |(t, m, p, b1, b2): (f32, u32, u32, f32, f32), instance| Hit {
            t,
            mesh: m,
            prim: p,
            b1,
            b2,
            instance,
        };
        let best = self
            .world
            .intersect(meshes, ray, time, t_max, seed)
            .map(|h| to_hit(h, None));
        if self.top.is_empty() {
            return best;
        }
        let mut best = best;
        let limit = best.map_or(t_max, |h| h.t);
        self.top.traverse::<false>(ray, time, limit, |i, limit| {
            let local = self.top.to_object(&self.geometry, i, ray, time);
            let p = self.geometry.instances[i as usize].prototype as usize;
            Some(
                match self.prototypes[p].intersect(meshes, &local, time, limit, seed) {
                    Some(h) => {
                        best = Some(to_hit(h, Some(i)));
                        h.0
                    }
                    None => limit,
                },
            )
        });
        best
    }

    fn occluded(&self, ray: &Ray, t_max: f32) -> bool {
        if !ray.is_valid() || !(t_max > 0.0) {
            return false;
        }
        let time = ray.clamped_time();
        let meshes = &self.geometry.meshes;
        let seed = self.seed(ray);
        if self.world.occluded(meshes, ray, time, t_max, seed) {
            return true;
        }
        if self.top.is_empty() {
            return false;
        }
        let mut hit = false;
        self.top.traverse::<true>(ray, time, t_max, |i, limit| {
            let local = self.top.to_object(&self.geometry, i, ray, time);
            let p = self.geometry.instances[i as usize].prototype as usize;
            hit = self.prototypes[p].occluded(meshes, &local, time, limit, seed);
            // Any hit ends the search.
            (!hit).then_some(limit)
        });
        hit
    }
}

/// Whether `ray` may enter box `b` before `t_max` (slab test; conservative for NaN).
fn hits_box(b: &Aabb, ray: &Ray, t_max: f32) -> bool {
    let inv = Vec3::ONE / ray.d;
    let t0 = (b.min - ray.o) * inv;
    let t1 = (b.max - ray.o) * inv;
    let near = t0.min(t1).max_element().max(0.0);
    let far = t0.max(t1).min_element().min(t_max);
    // NaN (0·inf on a slab boundary) counts as a hit: conservative.
    !(near > far)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::brute::BruteForce;
    use crate::motion::{Instance, Trs};

    /// Triangles standing in the planes x = 0.8^k (k < n), each 0.8 times the size of the
    /// previous one, all touching the x axis: a geometric progression that obvhs builds
    /// into a tree far deeper than its traversal stack.
    fn progression(n: usize) -> TriangleMesh {
        let mut v = Vec::new();
        for k in 0..n {
            let s = 0.8f32.powi(k as i32);
            v.extend([
                Vec3::new(s, 0.0, 0.0),
                Vec3::new(s, 0.2 * s, 0.0),
                Vec3::new(s, 0.0, 0.2 * s),
            ]);
        }
        TriangleMesh {
            indices: (0..n as u32)
                .map(|i| [3 * i, 3 * i + 1, 3 * i + 2])
                .collect(),
            keys: vec![v],
            time_range: (0.0, 1.0),
            alpha: None,
        }
    }

    /// Rays through the progression at every scale: from both sides of it along the x
    /// axis, and from random points, towards each triangle.
    fn check_against_brute_force(g: &SceneGeometry, accel: &BvhAccel) {
        let brute = BruteForce::new(g);
        let mut rng = crate::sampler::PixelSampler::new(
            crate::sampler::SamplerKind::Independent,
            7,
            (0, 0),
            0,
            1,
        );
        let mut rays = Vec::new();
        for k in 0..300 {
            let s = 0.8f32.powi(k);
            // Why not along ±x: obvhs' node test treats a direction component below
            // f32::EPSILON as EPSILON, which misses boxes the ray grazes (docs/robustness.md).
            let target = Vec3::new(s, 0.05 * s, 0.05 * s);
            for o in [Vec3::new(-1.0, -0.1, -0.1), Vec3::new(2.0, 0.1, 0.1)] {
                rays.push(Ray::new(o, target - o, 0.5));
            }
            let o = Vec3::new(rng.next_1d(), rng.next_1d(), rng.next_1d()) * 2.0 * s;
            rays.push(Ray::new(o, Vec3::new(s, 0.05 * s, 0.05 * s) - o, 0.5));
        }
        for ray in &rays {
            let (a, b) = (
                accel.intersect(ray, f32::INFINITY),
                brute.intersect(ray, f32::INFINITY),
            );
            assert_eq!(a.map(|h| h.prim), b.map(|h| h.prim), "{ray:?}");
            assert_eq!(accel.occluded(ray, f32::INFINITY), b.is_some(), "{ray:?}");
        }
    }

    #[test]
    fn trees_deeper_than_the_obvhs_stack_are_built_as_motion_bvhs() {
        let g = SceneGeometry {
            meshes: vec![progression(300)],
            ..Default::default()
        };
        let prims = (0..300).map(|p| (0, p)).collect();
        let deep = Blas::build(&g.meshes, prims, (0.0, 1.0));
        assert!(
            cwbvh_depth(&deep.bvh) > OBVHS_STACK,
            "{}",
            cwbvh_depth(&deep.bvh)
        );
        let accel = BvhAccel::build(&g);
        assert!(accel.world.blas.refs.is_empty() && !accel.world.moving.is_empty());
        check_against_brute_force(&g, &accel);
        // A shallow tree stays with obvhs.
        let shallow = SceneGeometry {
            meshes: vec![progression(20)],
            ..Default::default()
        };
        assert!(!BvhAccel::build(&shallow).world.blas.refs.is_empty());
    }

    /// A top level too deep for obvhs' stack is built as a motion BVH (its stack grows).
    #[test]
    fn a_top_level_deeper_than_the_obvhs_stack_is_built_as_a_motion_bvh() {
        let tri = progression(1);
        let mut g = SceneGeometry {
            meshes: vec![tri],
            prototypes: vec![crate::accel::Prototype { meshes: vec![0] }],
            ..Default::default()
        };
        for k in 0..300 {
            let s = 0.8f32.powi(k);
            g.instances.push(Instance {
                prototype: 0,
                keys: vec![Trs {
                    scale: Vec3::splat(s),
                    ..Trs::IDENTITY
                }],
            });
        }
        let accel = BvhAccel::build(&g);
        assert!(matches!(accel.top.search, TopSearch::Motion(_)));
        check_against_brute_force(&g, &accel);
    }
}
