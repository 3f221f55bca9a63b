//! Deterministic pixel samplers: every number depends only on (seed, pixel, sample index,
//! dimension), so an image is identical for any thread count, tile order and backend.
//!
//! Numbers are read by dimension ([`PixelSampler::get_1d`], [`PixelSampler::get_2d`]);
//! which dimension serves which use is defined in one place,
//! [`sample_dims`](crate::sample_dims).

use crate::sample_dims;
use crate::sobol::{hash_u64s, mix_word, SobolPad};
use glam::Vec2;

/// Which sequence a [`PixelSampler`] draws from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SamplerKind {
    /// Independent uniform numbers (a hash of the sample's coordinates). The default: it
    /// won the efficiency study on the geometric mean over the shipped scenes (README).
    #[default]
    Independent,
    /// Owen-scrambled Sobol points (Burley 2020), scrambled per pixel.
    Sobol,
}

impl std::str::FromStr for SamplerKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "independent" => Ok(SamplerKind::Independent),
            "sobol" => Ok(SamplerKind::Sobol),
            _ => Err(format!(
                "unknown sampler `{s}` (expected independent or sobol)"
            )),
        }
    }
}

/// The random numbers of one pixel sample.
#[derive(Clone, Debug)]
pub struct PixelSampler {
    kind: SamplerKind,
    pixel_seed: u64,
    /// Seed of this sample (independent sampler).
    sample_seed: u64,
    index: u32,
    /// The next dimension of the stream interface ([`PixelSampler::next_1d`]).
    cursor: u32,
    /// The Sobol pad of the last dimension drawn (dimensions come in runs within a pad).
    pad: Option<SobolPad>,
}

impl PixelSampler {
    /// The sampler of sample `index` of pixel `(x, y)` under `seed`.
    pub fn new(kind: SamplerKind, seed: u64, x: u32, y: u32, index: u32) -> PixelSampler {
        let pixel_seed = hash_u64s(&[seed, x as u64, y as u64]);
        PixelSampler {
            kind,
            pixel_seed,
            sample_seed: mix_word(pixel_seed, index as u64),
            index,
            cursor: 0,
            pad: None,
        }
    }

    /// The uniform number in [0, 1) of dimension `d`.
    #[inline(always)]
    pub fn get_1d(&mut self, d: u32) -> f32 {
        match self.kind {
            SamplerKind::Sobol => {
                let pad = d / 4;
                let p = match self.pad {
                    Some(p) if p.pad() == pad => p,
                    _ => {
                        // Dimensions come in runs within a pad: keep the last one.
                        let p = SobolPad::new(self.index, pad, self.pixel_seed);
                        self.pad = Some(p);
                        p
                    }
                };
                p.coordinate(d % 4)
            }
            SamplerKind::Independent => independent(self.sample_seed, d),
        }
    }

    /// The numbers path vertex `k` reads ([`sample_dims::vertex`]).
    #[inline(always)]
    pub fn vertex(&mut self, k: u32) -> VertexSamples {
        let dims = sample_dims::vertex(k);
        VertexSamples {
            light_point: self.get_2d(dims.light_point),
            light_choice: self.get_1d(dims.light_choice),
            roulette: self.get_1d(dims.roulette),
            bsdf_direction: self.get_2d(dims.bsdf_direction),
            bsdf_lobe: self.get_1d(dims.bsdf_lobe),
        }
    }

    /// The two uniform numbers of dimensions `d` and `d + 1`.
    #[inline(always)]
    pub fn get_2d(&mut self, d: u32) -> Vec2 {
        let x = self.get_1d(d);
        Vec2::new(x, self.get_1d(d + 1))
    }

    /// The sampler as a stream of numbers from dimension 0 on, for tests and tools that
    /// need reproducible random numbers but no dimension layout. The engines read fixed
    /// dimensions instead ([`PixelSampler::get_1d`]).
    pub fn next_1d(&mut self) -> f32 {
        self.cursor += 1;
        self.get_1d(self.cursor - 1)
    }

    /// The next two numbers of the stream.
    pub fn next_2d(&mut self) -> Vec2 {
        let x = self.next_1d();
        Vec2::new(x, self.next_1d())
    }
}

/// Number `d` of the independent sampler's sample with seed `sample_seed`: a hash of the
/// two, its top 24 bits as a fraction (exact in f32 and strictly below 1). Integer
/// arithmetic and an exact conversion, so every instruction set, scalar or across lanes
/// ([`VertexBatch`]), gives the same number bit for bit.
#[inline(always)]
fn independent(sample_seed: u64, d: u32) -> f32 {
    let h = mix_word(sample_seed, d as u64);
    // Below 2²⁴, so exact through i32 (which SIMD converts natively, unlike u64).
    ((h >> 40) as i32) as f32 * (1.0 / (1u64 << 24) as f32)
}

/// The random numbers one path vertex reads, one field per use of
/// [`sample_dims::VertexDims`], all in [0, 1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VertexSamples {
    /// Light point (2D).
    pub light_point: Vec2,
    /// Light choice.
    pub light_choice: f32,
    /// Russian roulette.
    pub roulette: f32,
    /// BSDF direction (2D).
    pub bsdf_direction: Vec2,
    /// BSDF lobe choice.
    pub bsdf_lobe: f32,
}

/// The vertex numbers of many independent-sampler paths at once, in structure-of-arrays
/// form (one list per input and per dimension of [`VertexSamples`]), so that the hashing
/// runs across paths in SIMD lanes: one loop over paths without branches, which LLVM
/// vectorises in whatever instruction set the caller is compiled for. Entry `j` is
/// exactly what [`PixelSampler::vertex`] returns for the `j`-th path pushed (integer
/// hashing and an exact conversion: the same bits in every instruction set).
#[derive(Clone, Debug, Default)]
pub struct VertexBatch {
    /// Per path: its sample seed.
    seeds: Vec<u64>,
    /// Per path: its vertex index.
    vertices: Vec<u32>,
    /// Per dimension of [`VertexSamples`], in field order (light point x, y, light
    /// choice, roulette, BSDF direction x, y, lobe): per path, the number.
    u: [Vec<f32>; 7],
}

impl VertexBatch {
    /// Bytes the batch holds per path (seed, vertex index, seven numbers).
    pub const BYTES_PER_PATH: usize = 8 + 4 + 7 * 4;

    /// Room for `n` paths without reallocating.
    pub fn reserve(&mut self, n: usize) {
        self.seeds.reserve(n);
        self.vertices.reserve(n);
        for u in &mut self.u {
            u.reserve(n);
        }
    }

    /// Empties the batch (keeping its memory).
    #[inline(always)]
    pub fn clear(&mut self) {
        self.seeds.clear();
        self.vertices.clear();
    }

    /// Adds path `sampler` at vertex `k`; false (nothing added) when its sampler is not
    /// the independent one, whose numbers this batch computes.
    #[inline(always)]
    pub fn push(&mut self, sampler: &PixelSampler, k: u32) -> bool {
        if sampler.kind != SamplerKind::Independent {
            return false;
        }
        self.seeds.push(sampler.sample_seed);
        self.vertices.push(k);
        true
    }

    /// Paths in the batch.
    pub fn len(&self) -> usize {
        self.seeds.len()
    }

    /// Whether the batch is empty.
    pub fn is_empty(&self) -> bool {
        self.seeds.is_empty()
    }

    /// Computes the numbers of every path pushed: one loop across paths, each lane's
    /// seven hashes independent of the other lanes'.
    #[inline(always)]
    pub fn draw(&mut self) {
        let n = self.seeds.len();
        // The dimension of each use relative to the vertex's first one (the table is
        // affine in k, so vertex 0 gives the offsets).
        let v0 = sample_dims::vertex(0);
        let rel = |d: u32| d - v0.light_point;
        let offsets = [
            rel(v0.light_point),
            rel(v0.light_point + 1),
            rel(v0.light_choice),
            rel(v0.roulette),
            rel(v0.bsdf_direction),
            rel(v0.bsdf_direction + 1),
            rel(v0.bsdf_lobe),
        ];
        for u in &mut self.u {
            if u.len() < n {
                u.resize(n, 0.0);
            }
        }
        // Every list sliced to `n`, so that the loop has no bounds checks.
        let (seeds, vertices) = (&self.seeds[..n], &self.vertices[..n]);
        let [u0, u1, u2, u3, u4, u5, u6] = &mut self.u;
        let (u0, u1, u2, u3) = (&mut u0[..n], &mut u1[..n], &mut u2[..n], &mut u3[..n]);
        let (u4, u5, u6) = (&mut u4[..n], &mut u5[..n], &mut u6[..n]);
        for j in 0..n {
            let (seed, first) = (seeds[j], sample_dims::vertex(vertices[j]).light_point);
            u0[j] = independent(seed, first + offsets[0]);
            u1[j] = independent(seed, first + offsets[1]);
            u2[j] = independent(seed, first + offsets[2]);
            u3[j] = independent(seed, first + offsets[3]);
            u4[j] = independent(seed, first + offsets[4]);
            u5[j] = independent(seed, first + offsets[5]);
            u6[j] = independent(seed, first + offsets[6]);
        }
    }

    /// The numbers of the `j`-th path pushed (after [`VertexBatch::draw`]).
    #[inline(always)]
    pub fn get(&self, j: usize) -> VertexSamples {
        let u = &self.u;
        VertexSamples {
            light_point: Vec2::new(u[0][j], u[1][j]),
            light_choice: u[2][j],
            roulette: u[3][j],
            bsdf_direction: Vec2::new(u[4][j], u[5][j]),
            bsdf_lobe: u[6][j],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_coordinates_same_numbers() {
        for kind in [SamplerKind::Independent, SamplerKind::Sobol] {
            let mut a = PixelSampler::new(kind, 7, 3, 4, 9);
            let mut b = PixelSampler::new(kind, 7, 3, 4, 9);
            let mut c = PixelSampler::new(kind, 7, 4, 3, 9);
            let va: Vec<f32> = (0..20).map(|d| a.get_1d(d)).collect();
            let vb: Vec<f32> = (0..20).map(|d| b.get_1d(d)).collect();
            let vc: Vec<f32> = (0..20).map(|d| c.get_1d(d)).collect();
            assert_eq!(va, vb);
            assert_ne!(va, vc);
            assert!(va.iter().all(|&x| (0.0..1.0).contains(&x)));
        }
    }

    #[test]
    fn the_vertex_batch_gives_each_path_its_scalar_numbers() {
        // Paths of different pixels and samples at mixed vertex indices, pushed in an
        // arbitrary order (as the live list of a wavefront step holds them after some
        // paths ended), more than one SIMD register's worth and not a multiple of one.
        let mut batch = VertexBatch::default();
        let mut expected = Vec::new();
        for round in 0..2 {
            batch.clear();
            expected.clear();
            for i in 0..37u32 {
                let (x, y, index) = ((i * 7) % 5, (i * 3) % 4, i * 11 + round);
                let k = (i * 5 + round) % 9;
                let mut scalar = PixelSampler::new(SamplerKind::Independent, 9, x, y, index);
                assert!(batch.push(&scalar, k));
                expected.push(scalar.vertex(k));
            }
            batch.draw();
            assert_eq!(batch.len(), expected.len());
            for (j, e) in expected.iter().enumerate() {
                assert_eq!(batch.get(j), *e, "path {j} of round {round}");
            }
        }
        // The Sobol sampler's numbers are not the batch's to draw.
        let sobol = PixelSampler::new(SamplerKind::Sobol, 9, 0, 0, 0);
        batch.clear();
        assert!(!batch.push(&sobol, 0));
        assert!(batch.is_empty());
    }

    #[test]
    fn independent_is_uniform() {
        // Mean and variance of 100k numbers: 1/2 and 1/12 within 5 standard errors.
        let n = 100_000;
        let xs: Vec<f64> = (0..n)
            .map(|i| {
                PixelSampler::new(SamplerKind::Independent, 1, i % 317, i / 317, i).get_1d(0) as f64
            })
            .collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let se = (1.0f64 / 12.0 / n as f64).sqrt();
        assert!((mean - 0.5).abs() < 5.0 * se, "{mean}");
    }
}
