//! 4-wide nodes for traversal: the binary tree collapsed so that each node tests up to four
//! children's linear bounds at once, one child per SIMD lane (glam's `Vec4`, safe code).
//!
//! Same conventions as the binary children ([`super`]): each lane holds a child's box at
//! `t0` and its change up to `t1` (lerped at the ray's time), its interval `[t0, t1]` (rays
//! at other times skip it) and its link (an index into the wide nodes, or a leaf's range of
//! references). Empty lanes have an empty interval (`t0 = +inf`, `t1 = -inf`).
//!
//! Why: a binary node costs a dependent load and a stack operation per two boxes; four
//! boxes per node halve the node visits (Wald et al., "Getting Rid of Packets: Efficient
//! SIMD Single-Ray Traversal using Multi-branching BVHs", 2008; Embree's BVH4 with motion
//! blur, Wald et al. 2014). The collapse is the usual greedy one (pbrt-v4 and Embree collapse
//! binary builds the same way): a node's children are its binary grandchildren where they
//! are inner nodes, the one with the largest time-averaged box opened first.

use super::{leaf_range, Child, LeafVisitor, MotionBvh, Node, NodeStack, LEAF};
use crate::geometry::Ray;
use glam::{Vec3, Vec3A, Vec4};

/// Four children in SoA form: per axis, the four boxes' minima at `t0`, maxima at `t0`,
/// and their changes to `t1`.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(64))]
pub(super) struct Node4 {
    lo0: [Vec4; 3],
    hi0: [Vec4; 3],
    dlo: [Vec4; 3],
    dhi: [Vec4; 3],
    t0: Vec4,
    t1: Vec4,
    /// `1/(t1 - t0)`, or 0 for a zero-length interval.
    inv_dt: Vec4,
    links: [u32; 4],
}

impl Node4 {
    const EMPTY: Node4 = Node4 {
        lo0: [Vec4::ZERO; 3],
        hi0: [Vec4::ZERO; 3],
        dlo: [Vec4::ZERO; 3],
        dhi: [Vec4::ZERO; 3],
        t0: Vec4::INFINITY,
        t1: Vec4::NEG_INFINITY,
        inv_dt: Vec4::ZERO,
        links: [LEAF; 4],
    };

    /// Sets lane `i` from a binary child (its link replaced by `link`).
    fn set(&mut self, i: usize, c: &Child, link: u32) {
        for a in 0..3 {
            self.lo0[a][i] = c.lo0[a];
            self.hi0[a][i] = c.hi0[a];
            self.dlo[a][i] = c.dlo[a];
            self.dhi[a][i] = c.dhi[a];
        }
        self.t0[i] = c.lo0.w;
        self.t1[i] = c.hi0.w;
        self.inv_dt[i] = c.dlo.w;
        self.links[i] = link;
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

/// Collapses the binary tree `nodes` (node 0 holds the root as its first child) into wide
/// nodes; wide node 0 is the root.
pub(super) fn collapse(nodes: &[Node]) -> Vec<Node4> {
    let mut out = Vec::with_capacity(nodes.len() / 2 + 1);
    collapse_node(nodes, 0, &mut out);
    out
}

fn collapse_node(nodes: &[Node], node: u32, out: &mut Vec<Node4>) -> u32 {
    let mut kids: Vec<Child> = nodes[node as usize]
        .children
        .iter()
        .filter(|c| !is_empty(c))
        .copied()
        .collect();
    // Open the largest inner child until there are four (or only leaves).
    while kids.len() < 4 {
        let Some(k) = (0..kids.len())
            .filter(|&k| kids[k].link() & LEAF == 0)
            .max_by(|&a, &b| area(&kids[a]).total_cmp(&area(&kids[b])))
        else {
            break;
        };
        let inner = kids.swap_remove(k).link();
        let grand = nodes[inner as usize].children;
        // At most three kids are left, so the (at most two) grandchildren fit.
        kids.extend(grand.iter().filter(|c| !is_empty(c)).copied());
    }
    let index = out.len();
    out.push(Node4::EMPTY);
    let mut wide = Node4::EMPTY;
    for (i, c) in kids.iter().enumerate() {
        let l = c.link();
        let link = if l & LEAF != 0 {
            l
        } else {
            collapse_node(nodes, l, out)
        };
        wide.set(i, c, link);
    }
    out[index] = wide;
    index as u32
}

impl MotionBvh {
    /// [`MotionBvh::traverse`] over the wide nodes.
    #[inline(always)]
    pub(super) fn traverse_wide<const ANY_HIT: bool>(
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
        let (ox, oy, oz) = (Vec4::splat(o.x), Vec4::splat(o.y), Vec4::splat(o.z));
        let (ix, iy, iz) = (
            Vec4::splat(inv_d.x),
            Vec4::splat(inv_d.y),
            Vec4::splat(inv_d.z),
        );
        let t = Vec4::splat(time);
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
            let inside = t.cmpge(n.t0) & t.cmple(n.t1);
            let u = (t - n.t0) * n.inv_dt;
            let slab = |a: usize, o: Vec4, inv: Vec4| {
                let lo = n.lo0[a] + n.dlo[a] * u;
                let hi = n.hi0[a] + n.dhi[a] * u;
                let (p, q) = ((lo - o) * inv, (hi - o) * inv);
                (p.min(q), p.max(q))
            };
            let (nx, fx) = slab(0, ox, ix);
            let (ny, fy) = slab(1, oy, iy);
            let (nz, fz) = slab(2, oz, iz);
            // Widened by 4 ulps each way, as the binary test (pbrt-v4 §6.1.2).
            let near = nx.max(ny).max(nz).max(Vec4::ZERO) * (1.0 - 4.0 * f32::EPSILON);
            let far = fx.min(fy).min(fz) * (1.0 + 4.0 * f32::EPSILON);
            let hit = inside & near.cmple(far) & near.cmplt(Vec4::splat(t_max));
            let mut bits = hit.bitmask();
            if ANY_HIT {
                // Why unsorted: any hit ends the search, so the order only matters for how
                // soon one is found, and not sorting saved 12 % of the shadow rays'
                // instructions on bunny-in-box --motion (callgrind); Embree's any-hit
                // traversal does not sort either.
                // Pushed lowest lane first, so the highest is visited next.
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
            // Push the hit children farthest first, so the nearest is popped next
            // (insertion into a list of at most four).
            let mut order = [(0u32, 0.0f32); 4];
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
