//! 8-wide nodes for traversal: the binary tree collapsed so that each node tests up to
//! eight children's linear bounds at once, one child per SIMD lane.
//!
//! Same conventions as the binary children ([`super`]): each lane holds a child's box at
//! `t0` and its change up to `t1` (lerped at the ray's time) and its link (an index into
//! the wide nodes, or a leaf's range of references; [`LEAF`] alone in an unused lane).
//! Time intervals are stored only for trees with temporal splits ([`WideTimes`], beside
//! the nodes): without them every child covers the whole shutter `[0, 1]`, where the lerp
//! parameter is the ray's time itself.
//!
//! Why eight: a node visit costs a dependent load and a stack operation however many
//! boxes it tests; eight boxes per node (one 256-bit register per coordinate in the
//! kernels compiled for AVX2 and AVX-512) make fewer visits than four (Wald et al.,
//! "Getting Rid of Packets: Efficient SIMD Single-Ray Traversal using Multi-branching
//! BVHs", 2008; Embree's BVH8). On the authored killeroo's rays, against the 4-wide
//! nodes (glam `Vec4`) before: shadow rays 2.46–2.49× → 2.36–2.39× Embree's time, camera
//! rays 1.61× → 1.36× (README, "Rust BVH"). The collapse is the
//! usual greedy one (pbrt-v4 and Embree collapse binary builds the same way): a node's
//! children are its binary grandchildren where they are inner nodes, the one with the
//! largest time-averaged box opened first.

use super::{leaf_range, Child, LeafVisitor, MotionBvh, Node, NodeStack, LEAF};
use crate::geometry::Ray;
use glam::{Vec3, Vec3A};

/// Children per wide node.
pub(super) const WIDTH: usize = 8;

/// Eight children in SoA form: per axis, the boxes' minima at `t0`, maxima at `t0`, and
/// their changes to `t1`, and the links. Plain arrays, so that the per-lane loop of the
/// box test compiles to one SIMD operation per step.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(32))]
pub(super) struct WideNode {
    lo0: [[f32; WIDTH]; 3],
    hi0: [[f32; WIDTH]; 3],
    dlo: [[f32; WIDTH]; 3],
    dhi: [[f32; WIDTH]; 3],
    links: [u32; WIDTH],
}

/// The children's time intervals `[t0, t1]` of a wide node (trees with temporal splits
/// only): rays at other times skip a child. Unused lanes have an empty interval.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(32))]
pub(super) struct WideTimes {
    t0: [f32; WIDTH],
    t1: [f32; WIDTH],
    /// `1/(t1 - t0)`, or 0 for a zero-length interval.
    inv_dt: [f32; WIDTH],
}

impl WideNode {
    const EMPTY: WideNode = WideNode {
        lo0: [[0.0; WIDTH]; 3],
        hi0: [[0.0; WIDTH]; 3],
        dlo: [[0.0; WIDTH]; 3],
        dhi: [[0.0; WIDTH]; 3],
        links: [LEAF; WIDTH],
    };

    /// Sets lane `i` from a binary child (its link replaced by `link`).
    fn set(&mut self, i: usize, c: &Child, link: u32) {
        for a in 0..3 {
            self.lo0[a][i] = c.lo0[a];
            self.hi0[a][i] = c.hi0[a];
            self.dlo[a][i] = c.dlo[a];
            self.dhi[a][i] = c.dhi[a];
        }
        self.links[i] = link;
    }

    /// The lanes whose box the ray (origin `o`, clamped inverse direction `inv_d`) enters
    /// before `t_max` (bit `i`: lane `i`), with each lane's entry distance, at the lerp
    /// parameters `u` of the ray's time, among the lanes of `live` (those whose interval
    /// holds the ray's time).
    ///
    /// Per lane, the same operations in the same order as the binary test
    /// ([`Child::hit`]: x86's `minps`/`maxps` operand order, the same products and sums),
    /// so both visit the same boxes.
    #[inline(always)]
    fn hits(
        &self,
        o: [f32; 3],
        inv_d: [f32; 3],
        u: [f32; WIDTH],
        live: [bool; WIDTH],
        t_max: f32,
    ) -> (u32, [f32; WIDTH]) {
        let min = |a: f32, b: f32| if a < b { a } else { b };
        let max = |a: f32, b: f32| if a > b { a } else { b };
        let mut near = [0.0f32; WIDTH];
        let mut hit = [false; WIDTH];
        for i in 0..WIDTH {
            let mut slab = [(0.0f32, 0.0f32); 3];
            for a in 0..3 {
                let lo = self.lo0[a][i] + self.dlo[a][i] * u[i];
                let hi = self.hi0[a][i] + self.dhi[a][i] * u[i];
                let (p, q) = ((lo - o[a]) * inv_d[a], (hi - o[a]) * inv_d[a]);
                slab[a] = (min(p, q), max(p, q));
            }
            // Widened by 4 ulps each way, as the binary test (pbrt-v4 §6.1.2).
            let n =
                max(max(max(slab[0].0, slab[1].0), slab[2].0), 0.0) * (1.0 - 4.0 * f32::EPSILON);
            let f = min(min(slab[0].1, slab[1].1), slab[2].1) * (1.0 + 4.0 * f32::EPSILON);
            near[i] = n;
            hit[i] = live[i] & (n <= f) & (n < t_max);
        }
        let mut bits = 0u32;
        for (i, &h) in hit.iter().enumerate() {
            bits |= (h as u32) << i;
        }
        (bits, near)
    }
}

impl WideTimes {
    const EMPTY: WideTimes = WideTimes {
        t0: [f32::INFINITY; WIDTH],
        t1: [f32::NEG_INFINITY; WIDTH],
        inv_dt: [0.0; WIDTH],
    };

    /// Which lanes' intervals hold `time`, and the lerp parameter of each.
    #[inline(always)]
    fn at(&self, time: f32) -> ([bool; WIDTH], [f32; WIDTH]) {
        (
            std::array::from_fn(|i| time >= self.t0[i] && time <= self.t1[i]),
            std::array::from_fn(|i| (time - self.t0[i]) * self.inv_dt[i]),
        )
    }
}

/// The time-averaged half area of a binary child's box (the collapse opens the largest).
fn area(c: &Child) -> f32 {
    let d = (c.hi0 - c.lo0 + 0.5 * (c.dhi - c.dlo))
        .truncate()
        .max(Vec3::ZERO);
    d.x * d.y + d.y * d.z + d.z * d.x
}

/// Whether a binary child is an empty leaf (no references).
fn is_empty(c: &Child) -> bool {
    let l = c.link();
    l & LEAF != 0 && l & 0xF == 0
}

/// Collapses the binary tree `nodes` (node 0 holds the root as its first child) into
/// wide nodes (wide node 0 is the root), with their children's time intervals when
/// `timed` (else every child covers `[0, 1]`).
pub(super) fn collapse(nodes: &[Node], timed: bool) -> (Vec<WideNode>, Vec<WideTimes>) {
    let mut out = (
        Vec::with_capacity(nodes.len() / (WIDTH - 1) + 1),
        Vec::new(),
    );
    collapse_node(nodes, 0, timed, &mut out);
    out
}

fn collapse_node(
    nodes: &[Node],
    node: u32,
    timed: bool,
    out: &mut (Vec<WideNode>, Vec<WideTimes>),
) -> u32 {
    let mut kids: Vec<Child> = nodes[node as usize]
        .children
        .iter()
        .filter(|c| !is_empty(c))
        .copied()
        .collect();
    // Open the largest inner child until there are WIDTH (or only leaves).
    while kids.len() < WIDTH {
        let Some(k) = (0..kids.len())
            .filter(|&k| kids[k].link() & LEAF == 0)
            .max_by(|&a, &b| area(&kids[a]).total_cmp(&area(&kids[b])))
        else {
            break;
        };
        let inner = kids.swap_remove(k).link();
        let grand = nodes[inner as usize].children;
        // At most WIDTH - 1 kids are left, so the (at most two) grandchildren fit.
        kids.extend(grand.iter().filter(|c| !is_empty(c)).copied());
    }
    let index = out.0.len();
    out.0.push(WideNode::EMPTY);
    if timed {
        out.1.push(WideTimes::EMPTY);
    }
    let mut wide = WideNode::EMPTY;
    let mut times = WideTimes::EMPTY;
    for (i, c) in kids.iter().enumerate() {
        let l = c.link();
        let link = if l & LEAF != 0 {
            l
        } else {
            collapse_node(nodes, l, timed, out)
        };
        wide.set(i, c, link);
        times.t0[i] = c.lo0.w;
        times.t1[i] = c.hi0.w;
        times.inv_dt[i] = c.dlo.w;
    }
    out.0[index] = wide;
    if timed {
        out.1[index] = times;
    }
    index as u32
}

impl MotionBvh {
    /// [`MotionBvh::traverse`] over the wide nodes, with (`TIMED`) or without their
    /// children's time intervals.
    #[inline(always)]
    pub(super) fn traverse_wide<const ANY_HIT: bool, const TIMED: bool>(
        &self,
        ray: &Ray,
        time: f32,
        mut t_max: f32,
        leaf: &mut impl LeafVisitor,
    ) {
        let o = Vec3A::from(ray.o);
        // As in the binary traversal: ±inf clamped to ±MAX (a ray in a slab's plane counts
        // as inside it).
        let inv_d = (Vec3A::ONE / Vec3A::from(ray.d))
            .clamp(Vec3A::splat(-f32::MAX), Vec3A::splat(f32::MAX));
        let (o, inv_d) = (o.to_array(), inv_d.to_array());
        let mut stack = NodeStack::default();
        // The entry visited next: the child that would be pushed last goes here instead of
        // through the stack (Embree's traversal does the same), which takes a store and a
        // load off the path from one node to the next. The order of visits is unchanged.
        let mut next = Some((0u32, 0.0f32));
        while let Some((link, near)) = next.take().or_else(|| stack.pop()) {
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
            let n = &self.wide[link as usize];
            let (live, u) = if TIMED {
                self.wide_times[link as usize].at(time)
            } else {
                // Every child covers [0, 1], where `(time - 0) · 1` is the time itself.
                (std::array::from_fn(|i| n.links[i] != LEAF), [time; WIDTH])
            };
            let (mut bits, near) = n.hits(o, inv_d, u, live, t_max);
            if ANY_HIT {
                // Why unsorted: any hit ends the search, so the order only matters for how
                // soon one is found, and not sorting saved 12 % of the shadow rays'
                // instructions on bunny-in-box --motion (callgrind); Embree's any-hit
                // traversal does not sort either. Pushed lowest lane first, so the highest
                // is visited next.
                while bits != 0 {
                    let i = bits.trailing_zeros() as usize;
                    bits &= bits - 1;
                    if bits == 0 {
                        next = Some((n.links[i], 0.0));
                    } else {
                        stack.push((n.links[i], 0.0));
                    }
                }
                continue;
            }
            if bits == 0 {
                continue;
            }
            // Push the hit children farthest first, so the nearest is visited next
            // (insertion into a list of at most WIDTH).
            let mut order = [(0u32, 0.0f32); WIDTH];
            let mut len = 0;
            while bits != 0 {
                let i = bits.trailing_zeros() as usize;
                bits &= bits - 1;
                let e = (n.links[i], near[i]);
                let mut j = len;
                while j > 0 && order[j - 1].1 < e.1 {
                    order[j] = order[j - 1];
                    j -= 1;
                }
                order[j] = e;
                len += 1;
            }
            for &e in &order[..len - 1] {
                stack.push(e);
            }
            next = Some(order[len - 1]);
        }
    }
}
