//! The builder's choice for a node: a leaf, a binned-SAH spatial split, or a temporal
//! split of the node's time interval.

use super::bounds::{key_time, prim_bounds, LinearBounds};
use super::{
    MotionBuildOptions, PrimRef, Split, BINS, C_TRAV, MAX_LEAF, MIN_TEMPORAL_SPAN, TEMPORAL_TRY,
};
use crate::geometry::TriangleMesh;
use glam::Vec3;

/// Binned SAH over centroids of the time-averaged boxes, and (where allowed) a temporal
/// split at a key time near the middle of the interval (or the middle), whichever is
/// cheaper; a leaf when that is cheaper still and small enough.
pub(super) fn choose_split(
    meshes: &[TriangleMesh],
    refs: &mut [PrimRef],
    bounds: &LinearBounds,
    ta: f32,
    tb: f32,
    opts: MotionBuildOptions,
) -> Split {
    let n = refs.len();
    let leaf_cost = n as f32;
    if n == 1 {
        return Split::Leaf;
    }
    let parent_area = bounds.expected_half_area().max(f32::MIN_POSITIVE);
    let spatial = best_spatial_split(refs, parent_area);
    let spatial_cost = spatial.as_ref().map_or(f32::INFINITY, |s| s.cost);
    // Temporal: only where something moves and the interval is long enough. Why the
    // cost condition: a temporal split re-bounds every reference, so it is tried only
    // where the best spatial split leaves the children overlapping heavily (cost near
    // that of the whole node), which is where motion is large relative to the node.
    let moving = refs.iter().any(|r| meshes[r.mesh as usize].is_deforming());
    let temporal = (opts.temporal_splits
        && moving
        && tb - ta >= 2.0 * MIN_TEMPORAL_SPAN
        && spatial_cost - C_TRAV > TEMPORAL_TRY * n as f32)
        .then(|| temporal_split(meshes, refs, ta, tb, parent_area));
    let temporal_cost = temporal.as_ref().map_or(f32::INFINITY, |t| t.0);
    if n <= MAX_LEAF && leaf_cost <= spatial_cost.min(temporal_cost) {
        return Split::Leaf;
    }
    if let Some((cost, tm, l, r)) = temporal {
        if cost < spatial_cost {
            return Split::Time(tm, l, r);
        }
    }
    match spatial {
        Some(s) => Split::Space(s.partition(refs)),
        // All centroids coincide: split the list in half (a leaf is only allowed up to
        // MAX_LEAF references).
        None if n <= MAX_LEAF => Split::Leaf,
        None => Split::Space(n / 2),
    }
}

/// The best binned-SAH split of the references by centroid.
struct SpatialSplit {
    cost: f32,
    axis: usize,
    /// References in bins below this one go left.
    boundary: usize,
    cmin: Vec3,
    scale: f32,
}

impl SpatialSplit {
    fn bin(&self, r: &PrimRef) -> usize {
        (((r.bounds.centroid()[self.axis] - self.cmin[self.axis]) * self.scale) as usize)
            .min(BINS - 1)
    }

    /// Moves the left references to the front; returns how many there are.
    fn partition(&self, refs: &mut [PrimRef]) -> usize {
        let mut i = 0;
        for j in 0..refs.len() {
            if self.bin(&refs[j]) < self.boundary {
                refs.swap(i, j);
                i += 1;
            }
        }
        i
    }
}

/// Binned SAH over the centroids (`BINS` bins per axis); None when all centroids coincide.
fn best_spatial_split(refs: &[PrimRef], parent_area: f32) -> Option<SpatialSplit> {
    let n = refs.len();
    let (cmin, cmax) = refs.iter().fold(
        (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
        |(lo, hi), r| {
            let c = r.bounds.centroid();
            (lo.min(c), hi.max(c))
        },
    );
    let extent = cmax - cmin;
    let mut best: Option<SpatialSplit> = None;
    for axis in 0..3 {
        if !(extent[axis] > 0.0) {
            continue;
        }
        let mut candidate = SpatialSplit {
            cost: f32::INFINITY,
            axis,
            boundary: 0,
            cmin,
            scale: BINS as f32 / extent[axis],
        };
        let mut bins = [(LinearBounds::EMPTY, 0usize); BINS];
        for r in refs {
            let b = &mut bins[candidate.bin(r)];
            b.0 = b.0.union(r.bounds);
            b.1 += 1;
        }
        let mut right_area = [0.0f32; BINS];
        let mut acc = (LinearBounds::EMPTY, 0usize);
        for i in (1..BINS).rev() {
            acc = (acc.0.union(bins[i].0), acc.1 + bins[i].1);
            right_area[i] = acc.0.expected_half_area() * acc.1 as f32;
        }
        let mut left = (LinearBounds::EMPTY, 0usize);
        for i in 1..BINS {
            left = (left.0.union(bins[i - 1].0), left.1 + bins[i - 1].1);
            if left.1 == 0 || left.1 == n {
                continue;
            }
            let cost = C_TRAV
                + (left.0.expected_half_area() * left.1 as f32 + right_area[i]) / parent_area;
            if cost < candidate.cost {
                candidate.cost = cost;
                candidate.boundary = i;
            }
        }
        if candidate.boundary > 0 && best.as_ref().is_none_or(|b| candidate.cost < b.cost) {
            best = Some(candidate);
        }
    }
    best
}

/// The temporal split of `[ta, tb]` at [`split_time`]: its cost and the references of
/// both halves, re-bounded over their halves.
fn temporal_split(
    meshes: &[TriangleMesh],
    refs: &[PrimRef],
    ta: f32,
    tb: f32,
    parent_area: f32,
) -> (f32, f32, Vec<PrimRef>, Vec<PrimRef>) {
    let tm = split_time(meshes, refs, ta, tb);
    let half = |a: f32, b: f32| -> (Vec<PrimRef>, f32) {
        let v: Vec<PrimRef> = refs
            .iter()
            .filter_map(|r| {
                prim_bounds(&meshes[r.mesh as usize], r.prim, a, b, r.pad)
                    .map(|bounds| PrimRef { bounds, ..*r })
            })
            .collect();
        let area = v
            .iter()
            .fold(LinearBounds::EMPTY, |b, r| b.union(r.bounds))
            .expected_half_area();
        let len = v.len() as f32;
        (v, area * len)
    };
    let (l, cl) = half(ta, tm);
    let (r, cr) = half(tm, tb);
    let dt = tb - ta;
    let cost = C_TRAV + ((tm - ta) / dt * cl + (tb - tm) / dt * cr) / parent_area;
    (cost, tm, l, r)
}

/// The split time of `[ta, tb]`: the key time (of the meshes referenced) nearest the middle
/// if one lies in its middle half (splitting there makes both halves linear), otherwise
/// the middle.
fn split_time(meshes: &[TriangleMesh], refs: &[PrimRef], ta: f32, tb: f32) -> f32 {
    let mid = 0.5 * (ta + tb);
    let mut best = mid;
    let mut best_d = f32::INFINITY;
    let mut last = u32::MAX;
    for r in refs {
        if r.mesh == last {
            continue;
        }
        last = r.mesh;
        let m = &meshes[r.mesh as usize];
        let n = m.keys.len();
        for k in 0..n.max(2) {
            // Key times, and the ends of the mesh's time range.
            let tk = if n >= 2 {
                key_time(k, n, m.time_range)
            } else if k == 0 {
                m.time_range.0
            } else {
                m.time_range.1
            };
            let d = (tk - mid).abs();
            if tk > ta + 0.25 * (tb - ta) && tk < tb - 0.25 * (tb - ta) && d < best_d {
                best = tk;
                best_d = d;
            }
        }
    }
    best
}
