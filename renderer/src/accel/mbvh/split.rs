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
    (ta, tb): (f32, f32),
    opts: MotionBuildOptions,
    bins: &mut Bins,
) -> Split {
    let n = refs.len();
    let leaf_cost = n as f32;
    if n == 1 {
        return Split::Leaf;
    }
    let parent_area = bounds.expected_half_area().max(f32::MIN_POSITIVE);
    let spatial = bins.best_spatial_split(refs, parent_area);
    let spatial_cost = spatial.as_ref().map_or(f32::INFINITY, |s| s.cost);
    // Temporal: only where something moves, the interval is long enough and some motion
    // bends inside it. Why the cost condition: a temporal split re-bounds every
    // reference, so it is tried only where the best spatial split leaves the children
    // overlapping heavily (cost near that of the whole node), which is where motion is
    // large relative to the node.
    let temporal = (opts.temporal_splits
        && tb - ta >= 2.0 * MIN_TEMPORAL_SPAN
        && spatial_cost - C_TRAV > TEMPORAL_TRY * n as f32
        && refs.iter().any(|r| source.moves(r)))
    .then(|| split_time(source, refs, ta, tb))
    .flatten()
    .map(|tm| temporal_split(source, refs, (ta, tm, tb), parent_area));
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
    // Why not `f as usize`: a saturating float-to-u64 conversion is a dozen instructions
    // per lane without AVX-512 (10 % of the build's instructions on killeroo-moving).
    // `f` is in [0, BINS - 1]: adding and subtracting 2^23 rounds it to the nearest
    // integer, which is lowered by one where it rounded up, so `k` is exactly
    // `floor(f)` (what `f as usize` gave), and `k + 2^23` holds it in its low mantissa bits.
    const MAGIC: f32 = 8_388_608.0;
    let f = ((c - cmin) * scale)
        .min(Vec3A::splat((BINS - 1) as f32))
        .max(Vec3A::ZERO);
    let r = (f + Vec3A::splat(MAGIC)) - Vec3A::splat(MAGIC);
    let k = r - Vec3A::select(r.cmpgt(f), Vec3A::ONE, Vec3A::ZERO);
    let bits = (k + Vec3A::splat(MAGIC)).to_array();
    bits.map(|b| (b.to_bits() & 0xFF) as usize)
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

/// The builder's binning scratch, reused from node to node of one subtree: `BINS` bins per
/// axis with their bounds and counts. Between uses every bin is empty (bounds
/// [`LinearBounds::EMPTY`], count 0); a use resets only the bins it filled.
// Why reused: initialising 48 empty bins (3 KiB) per node was 4 % of the build's
// instructions, most nodes being small.
pub(super) struct Bins {
    bounds: [[LinearBounds; BINS]; 3],
    counts: [[u32; BINS]; 3],
}

impl Bins {
    /// Empty bins (boxed: 3 KiB).
    pub(super) fn new() -> Box<Bins> {
        Box::new(Bins {
            bounds: [[LinearBounds::EMPTY; BINS]; 3],
            counts: [[0; BINS]; 3],
        })
    }

    /// Binned SAH over the centroids (`BINS` bins per axis, all three binned in one pass
    /// over the references); None when all centroids coincide.
    fn best_spatial_split(&mut self, refs: &[PrimRef], parent_area: f32) -> Option<SpatialSplit> {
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
        // Which bins of each axis hold references (bit i: bin i).
        let mut used = [0u32; 3];
        for r in refs {
            let b = bins_of(r.bounds.centroid(), cmin, scale);
            for axis in 0..3 {
                self.bounds[axis][b[axis]] = self.bounds[axis][b[axis]].union(r.bounds);
                self.counts[axis][b[axis]] += 1;
                used[axis] |= 1 << b[axis];
            }
        }
        let mut best: Option<(f32, usize, usize)> = None;
        for axis in 0..3 {
            if !(extent[axis] > 0.0) {
                continue;
            }
            let (bins, counts) = (&self.bounds[axis], &self.counts[axis]);
            // Why only the non-empty bins: a boundary after an empty bin has the same cost
            // as the one before it (same sides), so only boundaries after non-empty bins
            // are evaluated; small nodes have few (a third of the build's instructions went
            // to these areas before).
            let mut order = [0u8; BINS];
            let mut len = 0;
            let mut m = used[axis];
            while m != 0 {
                order[len] = m.trailing_zeros() as u8;
                m &= m - 1;
                len += 1;
            }
            // The cost term of everything from the k-th non-empty bin up.
            let mut right_area = [0.0f32; BINS];
            let mut acc = (LinearBounds::EMPTY, 0u32);
            for k in (1..len).rev() {
                let i = order[k] as usize;
                acc = (acc.0.union(bins[i]), acc.1 + counts[i]);
                right_area[k] = acc.0.expected_half_area() * acc.1 as f32;
            }
            let mut left = (LinearBounds::EMPTY, 0u32);
            for k in 0..len.saturating_sub(1) {
                let i = order[k] as usize;
                left = (left.0.union(bins[i]), left.1 + counts[i]);
                let cost = C_TRAV
                    + (left.0.expected_half_area() * left.1 as f32 + right_area[k + 1])
                        / parent_area;
                if best.is_none_or(|b| cost < b.0) {
                    best = Some((cost, axis, i + 1));
                }
            }
        }
        let result = best.map(|(cost, axis, boundary)| {
            let side = |r: std::ops::Range<usize>| {
                self.bounds[axis][r]
                    .iter()
                    .fold(LinearBounds::EMPTY, |a, b| a.union(*b))
            };
            SpatialSplit {
                cost,
                axis,
                boundary,
                cmin,
                scale,
                left: side(0..boundary),
                right: side(boundary..BINS),
            }
        });
        // Empty again for the next node.
        for (axis, mut m) in used.into_iter().enumerate() {
            while m != 0 {
                let i = m.trailing_zeros() as usize;
                m &= m - 1;
                self.bounds[axis][i] = LinearBounds::EMPTY;
                self.counts[axis][i] = 0;
            }
        }
        result
    }
}

/// A temporal split: its cost, the split time and the references of both halves (with
/// their bounds).
pub(super) struct TemporalSplit {
    cost: f32,
    tm: f32,
    left: (Vec<PrimRef>, LinearBounds),
    right: (Vec<PrimRef>, LinearBounds),
}

/// The temporal split of `[ta, tb]` at `tm` ([`split_time`]): its cost and the references
/// of both halves, re-bounded over their halves.
fn temporal_split(
    source: &impl Source,
    refs: &[PrimRef],
    (ta, tm, tb): (f32, f32, f32),
    parent_area: f32,
) -> TemporalSplit {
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
/// primitives referenced) strictly inside it that is nearest the middle, or `None` when
/// no motion bends inside the interval.
///
/// Why only at bends, as Embree's MSMBlur builder (which splits time only at the
/// geometry's time-segment boundaries): where no referenced motion bends, a
/// reference's bounds over each half are about the lerp of its bounds over the whole, so
/// a split there can only undo overlap between references. On the benchmark scenes (two
/// keys) such splits were tried at thousands of nodes and never chosen, and re-bounding
/// for them was a sixth of the build's instructions.
fn split_time(source: &impl Source, refs: &[PrimRef], ta: f32, tb: f32) -> Option<f32> {
    let mid = 0.5 * (ta + tb);
    let mut best = None;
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
            if tk > ta && tk < tb && d < best_d {
                best = Some(tk);
                best_d = d;
            }
        });
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    /// A reproducible stream of floats in [0, 1) (a 64-bit LCG's high bits).
    fn uniform(state: &mut u64) -> f32 {
        *state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (*state >> 40) as f32 / (1u64 << 24) as f32
    }

    /// `n` references with random linear bounds (moving boxes) in a box of size `size`.
    fn refs(n: usize, size: f32, state: &mut u64) -> Vec<PrimRef> {
        let mut v = || Vec3A::new(uniform(state), uniform(state), uniform(state));
        (0..n)
            .map(|i| {
                let (p0, p1) = (v() * size, v() * size);
                let (e0, e1) = (v() * 0.1 * size, v() * 0.1 * size);
                PrimRef {
                    mesh: 0,
                    prim: i as u32,
                    bounds: LinearBounds {
                        lo0: p0,
                        hi0: p0 + e0,
                        lo1: p1,
                        hi1: p1 + e1,
                    },
                    pad: Vec3::ZERO,
                }
            })
            .collect()
    }

    /// The bin arithmetic is exactly `floor` (what `as usize` gave before it), at bin
    /// boundaries, just below them and at the clamped ends.
    #[test]
    fn bins_of_is_the_floor_of_the_scaled_centroid() {
        let (cmin, scale) = (Vec3A::splat(-3.0), Vec3A::new(0.5, 3.0, 1.25));
        let mut state = 7;
        let mut checked = 0;
        for k in 0..=BINS {
            for f in [
                k as f32,
                f32::from_bits((k as f32).to_bits().saturating_sub(1)),
                k as f32 + 0.5,
                k as f32 + uniform(&mut state),
            ] {
                // Centroids whose scaled offset is `f` on every axis (up to rounding of
                // the division, which `expected` repeats).
                let c = cmin + Vec3A::splat(f) / scale;
                let scaled = ((c - cmin) * scale).min(Vec3A::splat((BINS - 1) as f32));
                let expected = scaled.to_array().map(|x| x.max(0.0) as usize);
                assert_eq!(bins_of(c, cmin, scale), expected, "f = {f}");
                checked += 1;
            }
        }
        assert_eq!(checked, 4 * (BINS + 1));
    }

    /// Reused scratch bins give exactly the split fresh bins give: a use leaves every bin
    /// empty again, whatever the previous node filled.
    #[test]
    fn reused_bins_give_the_split_of_fresh_bins() {
        let mut state = 11;
        let mut reused = Bins::new();
        for (n, size) in [(40, 10.0), (3, 1.0), (500, 100.0), (9, 0.01), (17, 5.0)] {
            let r = refs(n, size, &mut state);
            let area = union_of(&r).expected_half_area();
            let a = reused.best_spatial_split(&r, area).expect("a split");
            let b = Bins::new().best_spatial_split(&r, area).expect("a split");
            assert_eq!(
                (a.cost, a.axis, a.boundary),
                (b.cost, b.axis, b.boundary),
                "{n} references"
            );
            for (x, y) in [(a.left, b.left), (a.right, b.right)] {
                assert_eq!(
                    [x.lo0, x.hi0, x.lo1, x.hi1],
                    [y.lo0, y.hi0, y.lo1, y.hi1],
                    "{n} references"
                );
            }
        }
    }
}
