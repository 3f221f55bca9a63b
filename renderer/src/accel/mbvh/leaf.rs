//! Leaf tests: a leaf's triangles (at most [`super::MAX_LEAF`]) are interpolated at the
//! ray's time and tested four at a time, one triangle per SIMD lane
//! ([`WatertightRay::intersect4`], glam's `Vec4`, safe code).
//!
//! # Conventions
//! - The result is bit for bit that of the scalar loop (each reference in leaf order:
//!   [`MeshCache::triangle`], then [`WatertightRay::intersect`] with the current limit,
//!   then the alpha cut-out): the lanes run the scalar float operations in the scalar
//!   order, the key blend per lane is the scalar lerp, and the lanes' hits are taken in
//!   leaf order, each re-checked against the limit left by the earlier ones
//!   ([`crate::triangle::Hits4::hit`]).
//! - A leaf's triangles are stored in groups of four in lanes ([`Keys4`], built with the
//!   tree); a partial group (a leaf of 1–3 triangles, or the last 1–3 of a larger one)
//!   repeats its last triangle in the unused lanes, which are masked out; lanes of meshes
//!   that do not exist at the ray's time are masked out too.
//!
//! Why: the scalar test was about 30 % of the authored killeroo's shadow-ray instructions
//! (callgrind), one triangle at a time; Embree tests a leaf's triangles in lanes too
//! (its `Triangle4` leaves, Wald et al., "Embree: A Kernel Framework for Efficient CPU
//! Ray Tracing", SIGGRAPH 2014).

use super::{alpha_keeps, MeshCache};
use crate::geometry::{vertex_at, TriangleMesh};
use crate::triangle::{Triangles4, WatertightRay};
use glam::{Vec3, Vec4};

/// Four triangles' corners at their mesh's first and last key, in lanes (lane `i`: the
/// `i`-th triangle of the group; a group of fewer repeats its last triangle).
#[derive(Clone, Copy, Debug)]
#[repr(C, align(64))]
pub(super) struct Keys4 {
    /// By corner, then axis.
    first: [[Vec4; 3]; 3],
    last: [[Vec4; 3]; 3],
}

impl Keys4 {
    /// From 1–4 leaf copies (corners at the first key, then at the last).
    pub(super) fn new(copies: &[[Vec3; 6]]) -> Keys4 {
        let lane = |i: usize| &copies[i.min(copies.len() - 1)];
        let axes =
            |v: usize| [0, 1, 2].map(|ax| Vec4::from_array([0, 1, 2, 3].map(|i| lane(i)[v][ax])));
        Keys4 {
            first: [axes(0), axes(1), axes(2)],
            last: [axes(3), axes(4), axes(5)],
        }
    }
}

/// A group of 1–4 references `refs` (their corners `keys`) at `time`, in lanes: the
/// triangles, and the mask of lanes that hold a triangle that exists then.
#[inline(always)]
fn gather(
    cache: &mut MeshCache,
    meshes: &[TriangleMesh],
    refs: &[(u32, u32)],
    keys: &Keys4,
    time: f32,
) -> (Triangles4, u32) {
    // The blend weight per lane (0: the first corners as they are, as `vertex_at` does);
    // lanes of meshes with more than two keys are blended from the mesh afterwards.
    let mut w = [0.0f32; 4];
    let mut valid = 0;
    let mut many_keys = 0u32;
    for (i, &(m, _)) in refs.iter().enumerate().take(4) {
        cache.select(meshes, m, time);
        if cache.exists {
            valid |= 1 << i;
            if cache.direct {
                w[i] = cache.key.1;
            } else {
                many_keys |= 1 << i;
            }
        }
    }
    let w = Vec4::from_array(w);
    let keep = w.cmpeq(Vec4::ZERO);
    let one_minus_w = Vec4::ONE - w;
    // `Vec3::lerp`'s operations per lane: `a·(1 - w) + b·w`.
    let corner = |v: usize| {
        [0, 1, 2].map(|ax| {
            let (a, b) = (keys.first[v][ax], keys.last[v][ax]);
            Vec4::select(keep, a, a * one_minus_w + b * w)
        })
    };
    let mut tri = Triangles4 {
        p: [corner(0), corner(1), corner(2)],
    };
    while many_keys != 0 {
        let i = many_keys.trailing_zeros() as usize;
        many_keys &= many_keys - 1;
        let (m, p) = refs[i];
        let mesh = &meshes[m as usize];
        cache.select(meshes, m, time);
        for (v, &k) in mesh.indices[p as usize].iter().enumerate() {
            let q = vertex_at(&mesh.keys, cache.key, k);
            for ax in 0..3 {
                tri.p[v][ax][i] = q[ax];
            }
        }
    }
    (tri, valid)
}

/// The closest hit before `limit` among a leaf's references `refs` (their groups `groups`) at
/// `time` that survives the alpha cut-outs (`seed`); updates `best` with
/// `(t, mesh, triangle, b1, b2)` and returns the new limit.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(super) fn closest(
    wt: &WatertightRay,
    cache: &mut MeshCache,
    meshes: &[TriangleMesh],
    refs: &[(u32, u32)],
    groups: &[Keys4],
    time: f32,
    mut limit: f32,
    seed: u32,
    best: &mut Option<(f32, u32, u32, f32, f32)>,
) -> f32 {
    for (refs, keys) in refs.chunks(4).zip(groups) {
        let (tri, valid) = gather(cache, meshes, refs, keys, time);
        let hits = wt.intersect4(&tri, limit);
        let mut bits = hits.mask & valid;
        while bits != 0 {
            let i = bits.trailing_zeros() as usize;
            bits &= bits - 1;
            let Some(h) = hits.hit(i, limit) else {
                continue;
            };
            let (m, p) = refs[i];
            if !alpha_keeps(meshes, m, p, h.b1, h.b2, seed) {
                continue;
            }
            limit = h.t;
            *best = Some((h.t, m, p, h.b1, h.b2));
        }
    }
    limit
}

/// Whether any of a leaf's references is hit before `limit` at `time` (and survives the
/// alpha cut-outs); arguments as for [`closest`].
#[inline(always)]
pub(super) fn any(
    wt: &WatertightRay,
    cache: &mut MeshCache,
    meshes: &[TriangleMesh],
    refs: &[(u32, u32)],
    groups: &[Keys4],
    time: f32,
    limit: f32,
    seed: u32,
) -> bool {
    for (refs, keys) in refs.chunks(4).zip(groups) {
        let (tri, valid) = gather(cache, meshes, refs, keys, time);
        let hits = wt.intersect4(&tri, limit);
        let mut bits = hits.mask & valid;
        while bits != 0 {
            let i = bits.trailing_zeros() as usize;
            bits &= bits - 1;
            let Some(h) = hits.hit(i, limit) else {
                continue;
            };
            let (m, p) = refs[i];
            if alpha_keeps(meshes, m, p, h.b1, h.b2, seed) {
                return true;
            }
        }
    }
    false
}
