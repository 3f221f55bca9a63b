//! The builder's choice for a node: a leaf, a binned-SAH spatial split, or a temporal
//! split of the node's time interval.

use super::bounds::LinearBounds;
use super::{
    MotionBuildOptions, PrimRef, Source, Split, BINS, C_TRAV, MAX_LEAF, MIN_TEMPORAL_SPAN,
    TEMPORAL_TRY,
};
use glam::Vec3A;

/// Binned SAH over centroids of the time-averaged boxes, and (where allowed) a temporal
/// split at a key time near the middle of the interval (or the middle), whichever is
/// cheaper; a leaf when that is cheaper still and small enough.
pub(super) fn choose_split(
    source: &impl Source,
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
    let moving = refs.iter().any(|r| source.moves(r));
    let temporal = (opts.temporal_splits
        && moving
        && tb - ta >= 2.0 * MIN_TEMPORAL_SPAN
        && spatial_cost - C_TRAV > TEMPORAL_TRY * n as f32)
        .then(|| temporal_split(source, refs, ta, tb, parent_area));
    let temporal_cost = temporal.as_ref().map_or(f32::INFINITY, |t| t.cost);
    if n <= MAX_LEAF && leaf_cost <= spatial_cost.min(temporal_cost) {
        return Split::Leaf;
    }
    if let Some(t) = temporal {
        if t.cost < spatial_cost {
            return Split::Time(t.tm, t.left, t.right);
        }
    }
    match spatial {
        Some(s) => Split::Space(s.partition(refs), s.left, s.right),
        // All centroids coincide: split the list in half (a leaf is only allowed up to
        // MAX_LEAF references).
        None if n <= MAX_LEAF => Split::Leaf,
        None => {
            let (l, r) = refs.split_at(n / 2);
            Split::Space(n / 2, union_of(l), union_of(r))
        }
    }
}

/// The union of the references' bounds.
pub(super) fn union_of(refs: &[PrimRef]) -> LinearBounds {
    refs.iter()
        .fold(LinearBounds::EMPTY, |b, r| b.union(r.bounds))
}

/// The best binned-SAH split of the references by centroid.
struct SpatialSplit {
    cost: f32,
    axis: usize,
    /// References in bins below this one go left.
    boundary: usize,
    cmin: Vec3A,
    scale: Vec3A,
    /// The bounds of each side.
    left: LinearBounds,
    right: LinearBounds,
}

/// The bin of a centroid on each axis (the same arithmetic in binning and partitioning, so
/// both put a reference in the same bin).
#[inline(always)]
fn bins_of(c: Vec3A, cmin: Vec3A, scale: Vec3A) -> [usize; 3] {
    let f = ((c - cmin) * scale).min(Vec3A::splat((BINS - 1) as f32));
    [f.x as usize, f.y as usize, f.z as usize]
}

impl SpatialSplit {
    /// Moves the left references to the front; returns how many there are.
    fn partition(&self, refs: &mut [PrimRef]) -> usize {
        let mut i = 0;
        for j in 0..refs.len() {
            if bins_of(refs[j].bounds.centroid(), self.cmin, self.scale)[self.axis] < self.boundary
            {
                refs.swap(i, j);
                i += 1;
            }
        }
        i
    }
}

/// Binned SAH over the centroids (`BINS` bins per axis, all three binned in one pass over
/// the references); None when all centroids coincide.
fn best_spatial_split(refs: &[PrimRef], parent_area: f32) -> Option<SpatialSplit> {
    let n = refs.len();
    let (cmin, cmax) = refs.iter().fold(
        (Vec3A::splat(f32::INFINITY), Vec3A::splat(f32::NEG_INFINITY)),
        |(lo, hi), r| {
            let c = r.bounds.centroid();
            (lo.min(c), hi.max(c))
        },
    );
    let extent = cmax - cmin;
    let scale = Vec3A::select(
        extent.cmpgt(Vec3A::ZERO),
        Vec3A::splat(BINS as f32) / extent,
        Vec3A::ZERO,
    );
    let mut bins = [[LinearBounds::EMPTY; BINS]; 3];
    let mut counts = [[0usize; BINS]; 3];
    for r in refs {
        let b = bins_of(r.bounds.centroid(), cmin, scale);
        for axis in 0..3 {
            bins[axis][b[axis]] = bins[axis][b[axis]].union(r.bounds);
            counts[axis][b[axis]] += 1;
        }
    }
    let mut best: Option<(f32, usize, usize)> = None;
    for axis in 0..3 {
        if !(extent[axis] > 0.0) {
            continue;
        }
        let (bins, counts) = (&bins[axis], &counts[axis]);
        let mut right_area = [0.0f32; BINS];
        let mut acc = (LinearBounds::EMPTY, 0usize);
        // Why empty bins are skipped: a boundary after an empty bin has the same cost as
        // the one before it (same sides), so only boundaries after non-empty bins are
        // evaluated; small nodes have few (a third of the build's instructions went to
        // these areas before).
        let mut area = 0.0;
        for i in (1..BINS).rev() {
            if counts[i] != 0 {
                acc = (acc.0.union(bins[i]), acc.1 + counts[i]);
                area = acc.0.expected_half_area() * acc.1 as f32;
            }
            right_area[i] = area;
        }
        let mut left = (LinearBounds::EMPTY, 0usize);
        for i in 1..BINS {
            if counts[i - 1] == 0 {
                continue;
            }
            left = (left.0.union(bins[i - 1]), left.1 + counts[i - 1]);
            if left.1 == n {
                break;
            }
            let cost = C_TRAV
                + (left.0.expected_half_area() * left.1 as f32 + right_area[i]) / parent_area;
            if best.is_none_or(|b| cost < b.0) {
                best = Some((cost, axis, i));
            }
        }
    }
    let (cost, axis, boundary) = best?;
    let side = |r: std::ops::Range<usize>| {
        bins[axis][r]
            .iter()
            .fold(LinearBounds::EMPTY, |a, b| a.union(*b))
    };
    Some(SpatialSplit {
        cost,
        axis,
        boundary,
        cmin,
        scale,
        left: side(0..boundary),
        right: side(boundary..BINS),
    })
}

/// A temporal split: its cost, the split time and the references of both halves (with
/// their bounds).
pub(super) struct TemporalSplit {
    cost: f32,
    tm: f32,
    left: (Vec<PrimRef>, LinearBounds),
    right: (Vec<PrimRef>, LinearBounds),
}

/// The temporal split of `[ta, tb]` at [`split_time`]: its cost and the references of
/// both halves, re-bounded over their halves.
fn temporal_split(
    source: &impl Source,
    refs: &[PrimRef],
    ta: f32,
    tb: f32,
    parent_area: f32,
) -> TemporalSplit {
    let tm = split_time(source, refs, ta, tb);
    let half = |a: f32, b: f32| -> ((Vec<PrimRef>, LinearBounds), f32) {
        let v: Vec<PrimRef> = refs
            .iter()
            .filter_map(|r| {
                source
                    .bounds(r, a, b)
                    .map(|bounds| PrimRef { bounds, ..*r })
            })
            .collect();
        let bounds = union_of(&v);
        let cost = bounds.expected_half_area() * v.len() as f32;
        ((v, bounds), cost)
    };
    let (left, cl) = half(ta, tm);
    let (right, cr) = half(tm, tb);
    let dt = tb - ta;
    let cost = C_TRAV + ((tm - ta) / dt * cl + (tb - tm) / dt * cr) / parent_area;
    TemporalSplit {
        cost,
        tm,
        left,
        right,
    }
}

/// The split time of `[ta, tb]`: the bend time (a key, or the end of a time range, of the
/// primitives referenced) nearest the middle if one lies in its middle half (splitting
/// there makes both halves linear), otherwise the middle.
fn split_time(source: &impl Source, refs: &[PrimRef], ta: f32, tb: f32) -> f32 {
    let mid = 0.5 * (ta + tb);
    let mut best = mid;
    let mut best_d = f32::INFINITY;
    let mut last = u32::MAX;
    for r in refs {
        // Consecutive references of one mesh share its bend times.
        if r.mesh == last {
            continue;
        }
        last = r.mesh;
        source.bend_times(r, &mut |tk| {
            let d = (tk - mid).abs();
            if tk > ta + 0.25 * (tb - ta) && tk < tb - 0.25 * (tb - ta) && d < best_d {
                best = tk;
                best_d = d;
            }
        });
    }
    best
}
