//! A batch of rays for the batched queries ([`super::Accel::intersect_batch`],
//! [`super::Accel::occluded_batch`]), in blocks of [`RAY_BLOCK`] rays held one list per
//! coordinate, as SIMD packets (Embree's `RTCRay8`, `RTCRay16`) hold them: a backend fills
//! a packet with a copy per coordinate instead of a transposition per ray, and appending a
//! ray is one store per coordinate into a fixed-size block.

use crate::geometry::Ray;
use glam::Vec3;

/// Rays per [`RayBlock`]: an AVX2 register of `f32` (half an AVX-512 one).
pub const RAY_BLOCK: usize = 8;

/// [`RAY_BLOCK`] rays, one array per coordinate: ray `k` is `o + t·d` for `t` in `(0,
/// t_max[k])`, with `o` = (`o[0][k]`, `o[1][k]`, `o[2][k]`), `d` likewise, at shutter time
/// `time[k]` (as given: backends clamp it, as [`Ray::clamped_time`]).
// Aligned to cache lines, so that no coordinate's lanes straddle two (a vector load across
// a line boundary is split in two).
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C, align(64))]
pub struct RayBlock {
    /// Origins, per coordinate (x, y, z).
    pub o: [[f32; RAY_BLOCK]; 3],
    /// Directions, per coordinate (not necessarily unit length).
    pub d: [[f32; RAY_BLOCK]; 3],
    /// Shutter times.
    pub time: [f32; RAY_BLOCK],
    /// Extents (`f32::INFINITY`: unbounded).
    pub t_max: [f32; RAY_BLOCK],
}

impl RayBlock {
    /// Lane `k`'s ray and extent.
    #[inline(always)]
    pub fn get(&self, k: usize) -> (Ray, f32) {
        let at = |v: &[[f32; RAY_BLOCK]; 3]| Vec3::new(v[0][k], v[1][k], v[2][k]);
        (
            Ray::new(at(&self.o), at(&self.d), self.time[k]),
            self.t_max[k],
        )
    }

    /// A block of unused lanes: zero direction and extent, rays no backend traces
    /// ([`Ray::is_valid`]), which the lanes past a batch's last ray keep.
    pub const UNUSED: RayBlock = RayBlock {
        o: [[0.0; RAY_BLOCK]; 3],
        d: [[0.0; RAY_BLOCK]; 3],
        time: [0.0; RAY_BLOCK],
        t_max: [0.0; RAY_BLOCK],
    };
}

/// Rays with their extents, in order, in blocks ([`RayBlock`]); the lanes of the last
/// block past [`RayBatch::len`] are [`RayBlock::UNUSED`]'s.
#[derive(Clone, Debug, Default)]
pub struct RayBatch {
    blocks: Vec<RayBlock>,
    len: usize,
}

impl RayBatch {
    /// Bytes per ray.
    pub const BYTES_PER_RAY: usize = std::mem::size_of::<RayBlock>() / RAY_BLOCK;

    /// Rays in the batch.
    #[inline(always)]
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether the batch has no ray.
    #[inline(always)]
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Empties the batch, keeping its storage.
    pub fn clear(&mut self) {
        self.blocks.clear();
        self.len = 0;
    }

    /// Makes room for `n` more rays (none where the batch has it already).
    pub fn reserve(&mut self, n: usize) {
        let blocks = (self.len + n).div_ceil(RAY_BLOCK);
        self.blocks
            .reserve(blocks.saturating_sub(self.blocks.len()));
    }

    /// The blocks: rays `RAY_BLOCK·b ..` in block `b`.
    #[inline(always)]
    pub fn blocks(&self) -> &[RayBlock] {
        &self.blocks
    }

    /// Appends `ray` with extent `t_max`.
    #[inline(always)]
    pub fn push(&mut self, ray: &Ray, t_max: f32) {
        let k = self.len % RAY_BLOCK;
        if k == 0 {
            self.blocks.push(RayBlock::UNUSED);
        }
        self.len += 1;
        let Some(block) = self.blocks.last_mut() else {
            unreachable!("a block was pushed for the first ray of each block")
        };
        for c in 0..3 {
            block.o[c][k] = ray.o[c];
            block.d[c][k] = ray.d[c];
        }
        block.time[k] = ray.time;
        block.t_max[k] = t_max;
    }

    /// Ray `i` and its extent.
    #[inline(always)]
    pub fn get(&self, i: usize) -> (Ray, f32) {
        assert!(i < self.len, "ray {i} of a batch of {}", self.len);
        self.blocks[i / RAY_BLOCK].get(i % RAY_BLOCK)
    }

    /// The rays in order, with their extents.
    pub fn iter(&self) -> impl Iterator<Item = (Ray, f32)> + '_ {
        let lanes = |block| (0..RAY_BLOCK).map(move |k| RayBlock::get(block, k));
        self.blocks.iter().flat_map(lanes).take(self.len)
    }
}

impl FromIterator<(Ray, f32)> for RayBatch {
    fn from_iter<I: IntoIterator<Item = (Ray, f32)>>(rays: I) -> RayBatch {
        let mut batch = RayBatch::default();
        for (ray, t_max) in rays {
            batch.push(&ray, t_max);
        }
        batch
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_batch_gives_back_each_ray_it_was_given() {
        let rays: Vec<(Ray, f32)> = (0..5)
            .map(|i| {
                let f = i as f32;
                let ray = Ray::new(Vec3::new(f, -f, 2.0 * f), Vec3::new(1.0, f, -3.0), 0.1 * f);
                (ray, 10.0 + f)
            })
            .collect();
        let mut batch: RayBatch = rays.iter().copied().collect();
        assert_eq!(batch.len(), 5);
        assert_eq!(batch.iter().collect::<Vec<_>>(), rays);
        // Lanes past the last ray are refused by every backend.
        let (last, k) = (&batch.blocks()[0], 5);
        let unused = Ray::new(
            Vec3::ZERO,
            Vec3::new(last.d[0][k], last.d[1][k], last.d[2][k]),
            0.0,
        );
        assert!(!unused.is_valid() && last.t_max[k] == 0.0);
        batch.clear();
        assert!(batch.is_empty());
        batch.push(&rays[3].0, rays[3].1);
        assert_eq!(batch.get(0), rays[3]);
    }
}
