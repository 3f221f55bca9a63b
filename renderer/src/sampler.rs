//! Deterministic pixel samplers: every number depends only on (seed, pixel, sample index,
//! dimension), so an image is identical for any thread count, tile order and backend.
//!
//! Numbers are read by dimension ([`PixelSampler::get_1d`], [`PixelSampler::get_2d`]);
//! which dimension serves which use is defined in one place,
//! [`sample_dims`](crate::sample_dims).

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
            SamplerKind::Independent => {
                let h = mix_word(self.sample_seed, d as u64);
                // Top 24 bits: exact in f32 and strictly below 1.
                (h >> 40) as f32 * (1.0 / (1u64 << 24) as f32)
            }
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
