//! A motion BVH for moving and time-limited triangles: binary nodes whose children carry
//! **linear bounds** over their time interval, built with binned SAH over time-averaged
//! bounds and with **temporal splits** (a node may split its time interval instead of
//! space, as Embree's MSMBlur builder does).
//!
//! # Conventions
//! - Times are normalised shutter times (the ray's clamped time, [`crate::motion`]).
//! - A child covers the closed time interval `[t0, t1]`; at a ray time `t` in it, its box is
//!   `lerp(box0, box1, (t - t0) / (t1 - t0))`, where `box0` bounds its triangles at `t0` and
//!   `box1` at `t1` (a zero-length interval uses `box0`). Rays at times outside `[t0, t1]`
//!   skip the child. The root covers `[0, 1]`; the two children of a temporal split cover
//!   `[t0, tm]` and `[tm, t1]` with the same `tm`, so every time reaches some child.
//! - A triangle's bound over `[t0, t1]` is conservative at every time of the interval at
//!   which its mesh exists: with keys strictly inside the interval (piecewise-linear
//!   motion), both ends are grown by the largest violation at those keys; a mesh that
//!   starts or ends inside the interval gets a constant box over its part of it.
//! - Boxes are padded for rounding: the lerp of the box, the lerp of the vertices and the
//!   two different mappings of time onto keys each round by a few ulps of the coordinates
//!   (and of the motion per unit time); see [`pad`].
//! - Traversal uses a growable stack ([`NodeStack`]): no depth can overflow it.
//! - By default the binary tree is collapsed into 8-wide nodes for traversal (`wide`), with
//!   the same per-child conventions.
//! - The same builder makes the top level over rigidly moving instances
//!   ([`MotionBvh::build_instances`]): an instance's linear bounds bound its placed
//!   object-space box over each node's time interval (`instances.rs`: the swept box of a
//!   turning instance between keys is not the lerp of the key boxes).

mod bounds;
mod instances;
mod split;
mod wide;

use crate::geometry::{vertex_at, Ray, TriangleMesh};
use crate::triangle::WatertightRay;
use bounds::{key_time, prim_bounds, prim_pad, LinearBounds};
use glam::{Vec3, Vec3A, Vec4};
use rayon::prelude::*;
use split::{choose_split, Bins};

/// What a motion BVH is built over: triangles of meshes, or rigidly moving instances (the
/// top level over instances, [`MotionBvh::build_instances`]). The builder asks a source for
/// a primitive's linear bounds over any time interval (temporal splits re-bound), whether
/// it moves at all and the times at which its motion bends (split candidates).
trait Source: Sync {
    /// Linear bounds of `r` over `[ta, tb]`, conservative at every time of the interval
    /// and padded for rounding, or `None` when it does not exist then.
    fn bounds(&self, r: &PrimRef, ta: f32, tb: f32) -> Option<LinearBounds>;
    /// Whether `r` moves at all during the shutter.
    fn moves(&self, r: &PrimRef) -> bool;
    /// Calls `f` with each time (normalised shutter time) at which `r`'s motion bends: its
    /// keys, and the ends of its time range.
    fn bend_times(&self, r: &PrimRef, f: &mut dyn FnMut(f32));
    /// The leaf copy of primitive `prim` of `mesh` (triangles: corners at the first and
    /// last key), if any.
    fn leaf_copy(&self, mesh: u32, prim: u32) -> Option<[Vec3; 6]>;
}

/// Triangles: `PrimRef::mesh` and `prim` index the meshes and their triangles.
struct Triangles<'a>(&'a [TriangleMesh]);

impl Source for Triangles<'_> {
    fn bounds(&self, r: &PrimRef, ta: f32, tb: f32) -> Option<LinearBounds> {
        prim_bounds(&self.0[r.mesh as usize], r.prim, ta, tb, r.pad)
    }

    fn moves(&self, r: &PrimRef) -> bool {
        self.0[r.mesh as usize].is_deforming()
    }

    fn bend_times(&self, r: &PrimRef, f: &mut dyn FnMut(f32)) {
        let m = &self.0[r.mesh as usize];
        let n = m.keys.len();
        if n >= 2 {
            (0..n).for_each(|k| f(key_time(k, n, m.time_range)));
        } else {
            f(m.time_range.0);
            f(m.time_range.1);
        }
    }

    fn leaf_copy(&self, mesh: u32, prim: u32) -> Option<[Vec3; 6]> {
        let mesh = &self.0[mesh as usize];
        let idx = mesh.indices[prim as usize];
        let (first, last) = (&mesh.keys[0], mesh.keys.last().unwrap());
        let [a, b, c] = idx.map(|i| first[i as usize]);
        let [d, e, f] = idx.map(|i| last[i as usize]);
        Some([a, b, c, d, e, f])
    }
}

/// Leaves hold at most this many triangles (the count is stored in 4 bits).
const MAX_LEAF: usize = 8;
/// SAH cost of a node visit relative to one triangle test (which here includes fetching
/// and interpolating the triangle at the ray's time).
const C_TRAV: f32 = 1.0;
/// Nodes shorter in time than this are not split in time again (bounds the duplication of
/// triangle references).
const MIN_TEMPORAL_SPAN: f32 = 1.0 / 64.0;
/// A temporal split is tried where the best spatial split costs more than this fraction of
/// the node's triangle count (in triangle tests, after the node visit).
const TEMPORAL_TRY: f32 = 0.7;
const BINS: usize = 16;
const LEAF: u32 = 1 << 31;

/// The triangle range of a leaf link (`LEAF` set: the first triangle in the bits above
/// the low 4, the count in those).
#[inline]
fn leaf_range(link: u32) -> std::ops::Range<usize> {
    let start = ((link & !LEAF) >> 4) as usize;
    start..start + (link & 0xF) as usize
}
/// Set in the stored bits of every link: with bit 30 set the float in that SIMD lane has
/// a large exponent and is never denormal (arithmetic on denormal lanes is microcoded and
/// made camera rays 1.5–1.7× slower in one noisy A/B run). Links are therefore below 2^30 (leaf starts below 2^26).
const LINK_TAG: u32 = 1 << 30;

/// A child reference in its parent: linear bounds over `[t0, t1]` and a link, packed in
/// four SIMD lanes each (the `w` lanes hold `t0`, `t1`, `1/(t1 - t0)` and the link).
///
/// The link is an inner node's index, or `LEAF | start << 4 | count` (a range of
/// [`MotionBvh::refs`]; a count of 0 is an empty child, whose time interval is empty).
#[derive(Clone, Copy, Debug)]
#[repr(C)]
struct Child {
    /// Box minimum at `t0`; `w`: `t0`.
    lo0: Vec4,
    /// Box maximum at `t0`; `w`: `t1`.
    hi0: Vec4,
    /// Minimum at `t1` minus minimum at `t0` (the box at `u` is `lo0 + dlo·u`); `w`:
    /// `1/(t1 - t0)`, or 0 for a zero-length interval.
    dlo: Vec4,
    /// Same for the maximum; `w`: the link's bits.
    dhi: Vec4,
}

impl Child {
    const EMPTY: Child = Child {
        lo0: Vec4::new(0.0, 0.0, 0.0, 1.0),
        hi0: Vec4::ZERO,
        dlo: Vec4::ZERO,
        dhi: Vec4::new(0.0, 0.0, 0.0, f32::from_bits(LEAF | LINK_TAG)),
    };

    fn new(b: &LinearBounds, t0: f32, t1: f32, link: u32) -> Child {
        let inv_dt = if t1 > t0 { 1.0 / (t1 - t0) } else { 0.0 };
        Child {
            lo0: b.lo0.extend(t0),
            hi0: b.hi0.extend(t1),
            dlo: (b.lo1 - b.lo0).extend(inv_dt),
            dhi: (b.hi1 - b.hi0).extend(f32::from_bits(link | LINK_TAG)),
        }
    }

    #[inline(always)]
    fn link(&self) -> u32 {
        self.dhi.w.to_bits() & !LINK_TAG
    }

    fn relocate(&mut self, nodes: u32, refs: u32) {
        let link = self.link();
        let moved = if link & LEAF == 0 {
            link + nodes
        } else if link & 0xF != 0 {
            LEAF | ((((link & !LEAF) >> 4) + refs) << 4) | (link & 0xF)
        } else {
            link
        };
        self.dhi.w = f32::from_bits(moved | LINK_TAG);
    }

    /// The entry distance of the ray into the box at `time`, if it enters before `t_max`.
    #[inline(always)]
    fn hit(&self, time: f32, o: Vec3A, inv_d: Vec3A, t_max: f32) -> Option<f32> {
        if !(time >= self.lo0.w && time <= self.hi0.w) {
            return None;
        }
        let u = (time - self.lo0.w) * self.dlo.w;
        // The w lanes carry garbage from here on; only x, y and z are read.
        let lo = Vec3A::from_vec4(self.lo0 + self.dlo * u);
        let hi = Vec3A::from_vec4(self.hi0 + self.dhi * u);
        let a = (lo - o) * inv_d;
        let b = (hi - o) * inv_d;
        // Why the factors: each slab distance is one subtraction and one product (of a
        // rounded reciprocal) away from exact, within 2 ulps of itself; widening both ends
        // by 4 ulps keeps the interval conservative (pbrt-v4 §6.1.2). Rounding of the box
        // corners themselves is covered by the padding of the bounds.
        let near = a.min(b).max_element().max(0.0) * (1.0 - 4.0 * f32::EPSILON);
        let far = a.max(b).min_element() * (1.0 + 4.0 * f32::EPSILON);
        (near <= far && near < t_max).then_some(near)
    }
}

/// A binary node: two children with their bounds.
#[derive(Clone, Copy, Debug)]
#[repr(align(64))]
struct Node {
    children: [Child; 2],
}

/// A traversal stack of (child link, entry distance): 64 entries inline, then a `Vec` (the stack cannot overflow; the
/// inline part covers every tree of depth ≤ 64, and deeper ones spill to the heap).
pub struct NodeStack {
    inline: [(u32, f32); 64],
    len: usize,
    spill: Vec<(u32, f32)>,
}

impl Default for NodeStack {
    fn default() -> Self {
        NodeStack {
            inline: [(0, 0.0); 64],
            len: 0,
            spill: Vec::new(),
        }
    }
}

impl NodeStack {
    /// Pushes a child link with its entry distance.
    #[inline(always)]
    pub fn push(&mut self, v: (u32, f32)) {
        if self.len < self.inline.len() {
            self.inline[self.len] = v;
        } else {
            self.spill.push(v);
        }
        self.len += 1;
    }

    /// Pops the last pushed entry.
    #[inline(always)]
    pub fn pop(&mut self) -> Option<(u32, f32)> {
        if self.len == 0 {
            return None;
        }
        self.len -= 1;
        if self.len < self.inline.len() {
            Some(self.inline[self.len])
        } else {
            self.spill.pop()
        }
    }
}

/// One primitive reference during the build: a triangle (`mesh`, `prim`), or an instance
/// (`mesh` is its index, `prim` 0).
#[derive(Clone, Copy)]
struct PrimRef {
    mesh: u32,
    prim: u32,
    bounds: LinearBounds,
    pad: Vec3,
}

/// The motion BVH over a set of `(mesh, triangle)` references.
#[derive(Default)]
pub struct MotionBvh {
    /// The binary tree (empty once collapsed into `wide`).
    nodes: Vec<Node>,
    /// The 8-wide tree traversed when built with [`MotionBuildOptions::wide`].
    wide: Vec<wide::WideNode>,
    /// Per wide node, its children's time intervals (empty when the builder made no
    /// temporal split: every child then covers the whole shutter).
    wide_times: Vec<wide::WideTimes>,
    /// Triangle references `(mesh, triangle)` in leaf order (duplicated across temporal
    /// splits).
    refs: Vec<(u32, u32)>,
    /// Per reference: its triangle's corners at the first and the last key, copied in leaf
    /// order so that a leaf's triangles are read from one place (for meshes of one or two
    /// keys; unused otherwise). Empty in a tree over instances.
    tris: Vec<[Vec3; 6]>,
    /// Deepest node level (the root's children are at depth 1).
    depth: usize,
    /// Temporal splits made by the builder.
    temporal_splits: usize,
}

/// What the builder chose for a node.
enum Split {
    Leaf,
    /// The partition of references (left part first, this many), and each part's bounds.
    Space(usize, LinearBounds, LinearBounds),
    /// The split time, with the references of each half and their bounds.
    Time(
        f32,
        (Vec<PrimRef>, LinearBounds),
        (Vec<PrimRef>, LinearBounds),
    ),
}

/// A subtree to build: its references, their bounds and its time interval.
type Task<'a> = (&'a mut [PrimRef], LinearBounds, f32, f32);

/// Builder settings (for ablations).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MotionBuildOptions {
    /// Allow temporal splits.
    pub temporal_splits: bool,
    /// Collapse the binary tree into 8-wide nodes for traversal.
    pub wide: bool,
    /// Find moving instances through a motion BVH over their linear bounds (else: an
    /// obvhs BVH over their boxes over the whole shutter).
    pub top_linear_bounds: bool,
}

impl Default for MotionBuildOptions {
    fn default() -> Self {
        MotionBuildOptions {
            temporal_splits: true,
            wide: true,
            top_linear_bounds: true,
        }
    }
}

impl MotionBvh {
    /// Builds over `prims` (`(mesh, triangle)` indices into `meshes`).
    pub fn build(
        meshes: &[TriangleMesh],
        prims: &[(u32, u32)],
        opts: MotionBuildOptions,
    ) -> MotionBvh {
        // In parallel: bounding every triangle over the shutter is a tenth of the build.
        let refs: Vec<PrimRef> = prims
            .par_iter()
            .filter_map(|&(m, p)| {
                let mesh = &meshes[m as usize];
                let pad = prim_pad(mesh, p);
                prim_bounds(mesh, p, 0.0, 1.0, pad).map(|bounds| PrimRef {
                    mesh: m,
                    prim: p,
                    bounds,
                    pad,
                })
            })
            .collect();
        Self::build_over(&Triangles(meshes), refs, opts)
    }

    /// Builds a top level over `instances` (indices into `geometry.instances`; instances
    /// of empty prototypes are left out), each bounded linearly over each node's time
    /// interval (see `instances.rs`). Traverse it with
    /// [`MotionBvh::visit_instances`].
    pub fn build_instances(
        geometry: &crate::accel::SceneGeometry,
        instances: &[u32],
        opts: MotionBuildOptions,
    ) -> MotionBvh {
        let source = instances::Instances::new(geometry);
        let refs: Vec<PrimRef> = instances
            .iter()
            .filter_map(|&i| {
                let r = PrimRef {
                    mesh: i,
                    prim: 0,
                    bounds: LinearBounds::EMPTY,
                    pad: Vec3::ZERO,
                };
                source
                    .bounds(&r, 0.0, 1.0)
                    .map(|bounds| PrimRef { bounds, ..r })
            })
            .collect();
        Self::build_over(&source, refs, opts)
    }

    fn build_over(
        source: &impl Source,
        mut refs: Vec<PrimRef>,
        opts: MotionBuildOptions,
    ) -> MotionBvh {
        let mut bvh = MotionBvh::with_capacity(refs.len());
        if refs.is_empty() {
            return bvh;
        }
        bvh.nodes.push(Node {
            children: [Child::EMPTY; 2],
        });
        let bounds = split::union_of(&refs);
        let root = bvh.build_child(
            source,
            (&mut refs, bounds, 0.0, 1.0),
            1,
            opts,
            &mut Bins::new(),
        );
        bvh.nodes[0].children[0] = root;
        // The leaves' copies, in leaf order, once the order is final (copied during the
        // build they were moved again at every parallel level).
        // A source has copies of every primitive or of none (instances).
        if bvh
            .refs
            .first()
            .is_some_and(|&(m, p)| source.leaf_copy(m, p).is_some())
        {
            bvh.tris = bvh
                .refs
                .par_iter()
                .map(|&(m, p)| source.leaf_copy(m, p).unwrap_or([Vec3::ZERO; 6]))
                .collect();
        }
        if opts.wide {
            (bvh.wide, bvh.wide_times) = wide::collapse(&bvh.nodes, bvh.temporal_splits > 0);
            bvh.nodes = Vec::new();
        }
        bvh
    }

    /// Empty, with room for a tree over about `n` references (growing the arrays cost 6 %
    /// of the build's instructions in copies): a binary tree over `n` references has at
    /// most `n - 1` inner nodes (temporal splits duplicate references and may add more).
    fn with_capacity(n: usize) -> MotionBvh {
        MotionBvh {
            nodes: Vec::with_capacity(n),
            refs: Vec::with_capacity(n),
            ..MotionBvh::default()
        }
    }

    /// Bytes of nodes and references.
    pub fn memory_bytes(&self) -> usize {
        self.nodes.len() * std::mem::size_of::<Node>()
            + self.wide.len() * std::mem::size_of::<wide::WideNode>()
            + self.wide_times.len() * std::mem::size_of::<wide::WideTimes>()
            + self.refs.len() * 8
            + self.tris.len() * std::mem::size_of::<[Vec3; 6]>()
    }

    /// (nodes, references, depth, temporal splits), for reports and tests.
    pub fn stats(&self) -> (usize, usize, usize, usize) {
        (
            self.nodes.len() + self.wide.len(),
            self.refs.len(),
            self.depth,
            self.temporal_splits,
        )
    }

    fn build_child(
        &mut self,
        source: &impl Source,
        (refs, bounds, ta, tb): Task,
        depth: usize,
        opts: MotionBuildOptions,
        bins: &mut Bins,
    ) -> Child {
        self.depth = self.depth.max(depth);
        match choose_split(source, refs, &bounds, (ta, tb), opts, bins) {
            Split::Leaf => {
                let start = self.refs.len();
                assert!(
                    start < (1 << 26),
                    "motion BVH: more than 2^26 triangle references"
                );
                self.refs.extend(refs.iter().map(|r| (r.mesh, r.prim)));
                Child::new(
                    &bounds,
                    ta,
                    tb,
                    LEAF | (start as u32) << 4 | refs.len() as u32,
                )
            }
            Split::Space(mid, lb, rb) => {
                let (left, right) = refs.split_at_mut(mid);
                let node = self.nodes.len();
                self.nodes.push(Node {
                    children: [Child::EMPTY; 2],
                });
                self.nodes[node].children = self.build_pair(
                    source,
                    (left, lb, ta, tb),
                    (right, rb, ta, tb),
                    depth + 1,
                    opts,
                    bins,
                );
                Child::new(&bounds, ta, tb, node as u32)
            }
            Split::Time(tm, (mut left, lb), (mut right, rb)) => {
                self.temporal_splits += 1;
                let node = self.nodes.len();
                self.nodes.push(Node {
                    children: [Child::EMPTY; 2],
                });
                self.nodes[node].children = self.build_pair(
                    source,
                    (&mut left, lb, ta, tm),
                    (&mut right, rb, tm, tb),
                    depth + 1,
                    opts,
                    bins,
                );
                Child::new(&bounds, ta, tb, node as u32)
            }
        }
    }

    /// Builds two subtrees (an empty reference list gives an empty child); large ones in
    /// parallel, each into its own arrays, appended and relocated afterwards.
    fn build_pair(
        &mut self,
        source: &impl Source,
        l: Task,
        r: Task,
        depth: usize,
        opts: MotionBuildOptions,
        bins: &mut Bins,
    ) -> [Child; 2] {
        const PARALLEL: usize = 4096;
        let one = |bvh: &mut MotionBvh, task: Task, bins: &mut Bins| {
            if task.0.is_empty() {
                Child::EMPTY
            } else {
                bvh.build_child(source, task, depth, opts, bins)
            }
        };
        if l.0.len() + r.0.len() < PARALLEL {
            let lc = one(self, l, bins);
            let rc = one(self, r, bins);
            return [lc, rc];
        }
        let ((mut ls, lc), (mut rs, rc)) = rayon::join(
            || {
                let mut sub = MotionBvh::with_capacity(l.0.len());
                let c = one(&mut sub, l, bins);
                (sub, c)
            },
            || {
                let mut sub = MotionBvh::with_capacity(r.0.len());
                let c = one(&mut sub, r, &mut Bins::new());
                (sub, c)
            },
        );
        [self.append(&mut ls, lc), self.append(&mut rs, rc)]
    }

    /// Moves `sub`'s nodes and references to the end of ours; returns its root child with
    /// the link relocated.
    fn append(&mut self, sub: &mut MotionBvh, mut root: Child) -> Child {
        let (nodes, refs) = (self.nodes.len() as u32, self.refs.len() as u32);
        self.nodes.reserve(sub.nodes.len());
        self.refs.reserve(sub.refs.len());
        assert!(
            self.refs.len() + sub.refs.len() < (1 << 26),
            "motion BVH: more than 2^26 triangle references"
        );
        for n in &mut sub.nodes {
            for c in &mut n.children {
                c.relocate(nodes, refs);
            }
        }
        root.relocate(nodes, refs);
        self.nodes.append(&mut sub.nodes);
        self.refs.append(&mut sub.refs);
        self.depth = self.depth.max(sub.depth);
        self.temporal_splits += sub.temporal_splits;
        root
    }

    /// Visits the leaves the ray reaches at `time`, nearest child first (in the wide tree
    /// only for closest hits: `ANY_HIT` visits them in node order); `leaf(refs, t_max)`
    /// tests a leaf's references and returns the new `t_max` (closest hit) or `None` to stop
    /// (any hit).
    #[inline(always)]
    fn traverse<const ANY_HIT: bool>(
        &self,
        ray: &Ray,
        time: f32,
        mut t_max: f32,
        leaf: &mut impl LeafVisitor,
    ) {
        if !self.wide.is_empty() {
            return if self.wide_times.is_empty() {
                self.traverse_wide::<ANY_HIT, false>(ray, time, t_max, leaf)
            } else {
                self.traverse_wide::<ANY_HIT, true>(ray, time, t_max, leaf)
            };
        }
        if self.nodes.is_empty() {
            return;
        }
        let o = Vec3A::from(ray.o);
        // A zero component gives ±inf, clamped to ±MAX so that 0·inv is 0, not NaN: a ray
        // in a slab's plane then counts as inside it (conservative).
        let inv_d = (Vec3A::ONE / Vec3A::from(ray.d))
            .clamp(Vec3A::splat(-f32::MAX), Vec3A::splat(f32::MAX));
        let mut stack = NodeStack::default();
        // The root holds one child (the other is empty).
        let root = &self.nodes[0].children[0];
        match root.hit(time, o, inv_d, t_max) {
            Some(t) => stack.push((root.link(), t)),
            None => return,
        }
        while let Some((link, near)) = stack.pop() {
            // Entries whose box is entered beyond the current closest hit are skipped.
            if near >= t_max {
                continue;
            }
            if link & LEAF != 0 {
                let range = leaf_range(link);
                let tris = self.tris.get(range.clone()).unwrap_or(&[]);
                match leaf.visit(&self.refs[range], tris, t_max) {
                    Some(t) => t_max = t,
                    None => return,
                }
                continue;
            }
            let [a, b] = &self.nodes[link as usize].children;
            match (a.hit(time, o, inv_d, t_max), b.hit(time, o, inv_d, t_max)) {
                (Some(ta), Some(tb)) => {
                    // Nearer child on top: visited first.
                    if ta <= tb {
                        stack.push((b.link(), tb));
                        stack.push((a.link(), ta));
                    } else {
                        stack.push((a.link(), ta));
                        stack.push((b.link(), tb));
                    }
                }
                (Some(ta), None) => stack.push((a.link(), ta)),
                (None, Some(tb)) => stack.push((b.link(), tb)),
                (None, None) => {}
            }
        }
    }

    /// Visits the instances of a tree built by [`MotionBvh::build_instances`] whose linear
    /// bounds `ray` enters at `time` before the current limit (`t_max` at first), nearest
    /// node first for closest hits (`ANY_HIT` false); `visit(instance, limit)` returns
    /// the new limit (`t` of a closer hit, in units of `|ray.d|`, else `limit`) or `None`
    /// to end the search.
    #[inline]
    pub fn visit_instances<const ANY_HIT: bool>(
        &self,
        ray: &Ray,
        time: f32,
        t_max: f32,
        visit: impl FnMut(u32, f32) -> Option<f32>,
    ) {
        self.traverse::<ANY_HIT>(ray, time, t_max, &mut InstanceLeaf(visit));
    }

    /// Whether the BVH holds no triangle.
    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty() && self.wide.is_empty()
    }

    /// Closest hit with `t < t_max`: `(t, mesh, triangle, b1, b2)`; `seed` is the world
    /// ray's [`crate::alpha::ray_seed`] (for alpha cut-outs).
    // Why not inlined: inlined into the backend's per-ray function it slowed the static
    // path (obvhs) by 8 % on the Cornell box.
    #[inline(never)]
    pub fn intersect(
        &self,
        meshes: &[TriangleMesh],
        ray: &Ray,
        time: f32,
        t_max: f32,
        seed: u32,
    ) -> Option<(f32, u32, u32, f32, f32)> {
        // Why first: static scenes have an empty motion BVH and trace every ray through it.
        if self.is_empty() {
            return None;
        }
        intersect_per_isa(self, meshes, ray, time, t_max, seed)
    }

    /// The body of [`MotionBvh::intersect`], in whatever instruction set its caller has.
    #[inline(always)]
    fn intersect_body(
        &self,
        meshes: &[TriangleMesh],
        ray: &Ray,
        time: f32,
        t_max: f32,
        seed: u32,
    ) -> Option<(f32, u32, u32, f32, f32)> {
        let mut leaf = TriangleLeaf::<false>::new(meshes, ray, time, seed);
        self.traverse::<false>(ray, time, t_max, &mut leaf);
        leaf.best
    }

    /// Whether anything is hit with `t < t_max` (`seed`: as for [`MotionBvh::intersect`]).
    #[inline(never)]
    pub fn occluded(
        &self,
        meshes: &[TriangleMesh],
        ray: &Ray,
        time: f32,
        t_max: f32,
        seed: u32,
    ) -> bool {
        if self.is_empty() {
            return false;
        }
        occluded_per_isa(self, meshes, ray, time, t_max, seed)
    }

    /// The body of [`MotionBvh::occluded`], in whatever instruction set its caller has.
    #[inline(always)]
    fn occluded_body(
        &self,
        meshes: &[TriangleMesh],
        ray: &Ray,
        time: f32,
        t_max: f32,
        seed: u32,
    ) -> bool {
        let mut leaf = TriangleLeaf::<true>::new(meshes, ray, time, seed);
        self.traverse::<true>(ray, time, t_max, &mut leaf);
        leaf.best.is_some()
    }
}

/// What a traversal does at a leaf: `visit(refs, copies, t_max)` tests the leaf's
/// references (with their triangles' copies, if any) and returns the new `t_max`, or
/// `None` to end the traversal.
// Why a trait with always-inlined methods rather than closures: LLVM did not inline the
// leaf closures into the traversal (a quarter of the time went to those calls), and
// closures take no `#[inline]` attribute on stable Rust.
trait LeafVisitor {
    fn visit(&mut self, refs: &[(u32, u32)], tris: &[[Vec3; 6]], t_max: f32) -> Option<f32>;
}

/// The instances of a top-level leaf, each handed to the closure with the current limit.
struct InstanceLeaf<F>(F);

impl<F: FnMut(u32, f32) -> Option<f32>> LeafVisitor for InstanceLeaf<F> {
    #[inline(always)]
    fn visit(&mut self, refs: &[(u32, u32)], _: &[[Vec3; 6]], mut limit: f32) -> Option<f32> {
        for &(i, _) in refs {
            limit = (self.0)(i, limit)?;
        }
        Some(limit)
    }
}

/// The watertight triangle test over a leaf's triangles at the ray's time, keeping the
/// closest hit (`ANY_HIT` false) or stopping at the first (`ANY_HIT` true); hits removed by
/// an alpha cut-out do not count.
struct TriangleLeaf<'a, const ANY_HIT: bool> {
    meshes: &'a [TriangleMesh],
    wt: WatertightRay,
    time: f32,
    seed: u32,
    cache: MeshCache,
    /// `(t, mesh, triangle, b1, b2)` of the closest hit so far (any hit: the first).
    best: Option<(f32, u32, u32, f32, f32)>,
}

impl<'a, const ANY_HIT: bool> TriangleLeaf<'a, ANY_HIT> {
    #[inline(always)]
    fn new(meshes: &'a [TriangleMesh], ray: &Ray, time: f32, seed: u32) -> Self {
        TriangleLeaf {
            meshes,
            wt: WatertightRay::new(ray.o, ray.d),
            time,
            seed,
            cache: MeshCache::default(),
            best: None,
        }
    }
}

impl<const ANY_HIT: bool> LeafVisitor for TriangleLeaf<'_, ANY_HIT> {
    #[inline(always)]
    fn visit(&mut self, refs: &[(u32, u32)], tris: &[[Vec3; 6]], mut limit: f32) -> Option<f32> {
        for (&(m, p), copy) in refs.iter().zip(tris) {
            let Some(tri) = self.cache.triangle(self.meshes, m, p, copy, self.time) else {
                continue;
            };
            if let Some(h) = self.wt.intersect_inlined(&tri, limit) {
                if !alpha_keeps(self.meshes, m, p, h.b1, h.b2, self.seed) {
                    continue;
                }
                self.best = Some((h.t, m, p, h.b1, h.b2));
                if ANY_HIT {
                    return None;
                }
                limit = h.t;
            }
        }
        Some(limit)
    }
}

per_kernel_isa! {
    /// [`MotionBvh::intersect`]'s traversal compiled once per instruction set
    /// ([`multiversion`] through `per_kernel_isa!`, the wavefront kernels' targets,
    /// [`crate::integrator::kernel_isa`]): the widest the CPU has is chosen at run time. No
    /// arithmetic is fused or reordered, so every version finds the same hits bit for bit.
    // Why: Embree runs its AVX-512 kernels on such CPUs; baseline code spends more
    // instructions on the same slab and triangle tests (moves, no three-operand forms).
    // Beware: this traversal's code generation shifts with unrelated code of this module
    // (release builds use 4 codegen units and thin LTO). One function generic over `ANY_HIT`
    // behind both entry points (a055cbd, reverted), and separately a tidier leaf-copy
    // interface, each made LLVM reload the ray's permutation and shear for every triangle:
    // 117.6M instead of 116.0M replay instructions and shadow rays about 4 % slower on the
    // killeroo pair (2.37–2.46× Embree's time against 2.29–2.33×, 3 alternated invocations).
    // Check `ember bench`'s replay instructions under callgrind after touching this module.
    fn intersect_per_isa(
        bvh: &MotionBvh,
        meshes: &[TriangleMesh],
        ray: &Ray,
        time: f32,
        t_max: f32,
        seed: u32,
    ) -> Option<(f32, u32, u32, f32, f32)> {
        bvh.intersect_body(meshes, ray, time, t_max, seed)
    }
}

per_kernel_isa! {
    /// [`MotionBvh::occluded`]'s traversal compiled once per instruction set, as
    /// [`intersect_per_isa`].
    fn occluded_per_isa(
        bvh: &MotionBvh,
        meshes: &[TriangleMesh],
        ray: &Ray,
        time: f32,
        t_max: f32,
        seed: u32,
    ) -> bool {
        bvh.occluded_body(meshes, ray, time, t_max, seed)
    }
}

/// Whether a hit on triangle `p` of mesh `m` survives the mesh's alpha cut-out, if any.
#[inline]
fn alpha_keeps(meshes: &[TriangleMesh], m: u32, p: u32, b1: f32, b2: f32, seed: u32) -> bool {
    meshes[m as usize]
        .alpha
        .as_ref()
        .is_none_or(|a| a.keeps(p, b1, b2, seed))
}

/// The last mesh's existence and key blend at the ray's time: most leaves reference one
/// mesh, so the blend is computed once per mesh change rather than per triangle.
struct MeshCache {
    mesh: u32,
    exists: bool,
    /// Whether the mesh has at most two keys (its triangles' copies are valid).
    direct: bool,
    key: (usize, f32),
}

impl Default for MeshCache {
    fn default() -> Self {
        MeshCache {
            mesh: u32::MAX,
            exists: false,
            direct: false,
            key: (0, 0.0),
        }
    }
}

impl MeshCache {
    /// Triangle `p` of mesh `m` at `time` (exactly [`TriangleMesh::triangle_at`]: the same
    /// key blend and the same lerp, from `copy` when the mesh has at most two keys), or
    /// `None` when the mesh does not exist then.
    #[inline(always)]
    fn triangle(
        &mut self,
        meshes: &[TriangleMesh],
        m: u32,
        p: u32,
        copy: &[Vec3; 6],
        time: f32,
    ) -> Option<[Vec3; 3]> {
        let mesh = &meshes[m as usize];
        if m != self.mesh {
            self.mesh = m;
            self.exists = mesh.exists_at(time);
            self.direct = mesh.keys.len() <= 2;
            self.key = mesh.key_at(time);
        }
        if !self.exists {
            return None;
        }
        if self.direct {
            // One key: (0, 0) always; two keys: k = 0. As `vertex_at`.
            let w = self.key.1;
            return Some(if w == 0.0 {
                [copy[0], copy[1], copy[2]]
            } else {
                [
                    copy[0].lerp(copy[3], w),
                    copy[1].lerp(copy[4], w),
                    copy[2].lerp(copy[5], w),
                ]
            });
        }
        let idx = mesh.indices[p as usize];
        Some(idx.map(|i| vertex_at(&mesh.keys, self.key, i)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn node_stack_spills_past_its_inline_part() {
        let mut s = NodeStack::default();
        for i in 0..1000 {
            s.push((i, i as f32));
        }
        for i in (0..1000).rev() {
            assert_eq!(s.pop(), Some((i, i as f32)));
        }
        assert_eq!(s.pop(), None);
    }

    /// A vertex that goes out and comes back (3 keys): the bound over the whole shutter
    /// must contain the middle key, which the lerp of the end boxes alone would miss.
    #[test]
    fn bounds_contain_interior_keys() {
        let k0 = vec![Vec3::ZERO, Vec3::X, Vec3::Y];
        let k1: Vec<Vec3> = k0.iter().map(|p| *p + Vec3::new(0.0, 0.0, 5.0)).collect();
        let mesh = TriangleMesh {
            indices: vec![[0, 1, 2]],
            keys: vec![k0.clone(), k1, k0],
            time_range: (0.0, 1.0),
            alpha: None,
        };
        let b = prim_bounds(&mesh, 0, 0.0, 1.0, prim_pad(&mesh, 0)).unwrap();
        for s in 0..=100 {
            let t = s as f32 / 100.0;
            let lo = Vec3::from(b.lo0.lerp(b.lo1, t));
            let hi = Vec3::from(b.hi0.lerp(b.hi1, t));
            for p in mesh.triangle_at(0, t) {
                assert!(
                    p.cmpge(lo).all() && p.cmple(hi).all(),
                    "t={t}: {p} not in {lo}..{hi}"
                );
            }
        }
    }
}
