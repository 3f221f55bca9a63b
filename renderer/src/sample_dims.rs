//! The sample-dimension table: which sampler dimensions each use of random numbers reads.
//! Every engine draws its numbers through this table, so a pixel sample's numbers are the
//! same in every engine, and the path engine and a batched engine give the same image.
//!
//! | dimensions            | use                                   | drawn when            |
//! |-----------------------|---------------------------------------|-----------------------|
//! | 0, 1                  | position in the pixel (film)          | always                |
//! | 2, 3                  | point on the lens                     | lens radius > 0       |
//! | 4                     | ray time within the shutter           | always                |
//! | 5 – 7                 | unused                                |                       |
//! | 8 + 8k, 9 + 8k        | light choice and point, at vertex `k` | at every vertex       |
//! | 10 + 8k               | Russian roulette                      | at every vertex       |
//! | 11 + 8k               | unused                                |                       |
//! | 12 + 8k, 13 + 8k      | BSDF direction                        | at every vertex       |
//! | 14 + 8k               | BSDF lobe choice                      | at every vertex       |
//! | 15 + 8k               | unused                                |                       |
//!
//! The light choice reuses the light point's first number (its part of [0, 1) that picks
//! the light, stretched back to [0, 1): [`crate::math::AliasTable::sample_remapped`], or
//! [`crate::math::remap_into`] for the spatial choice), as
//! Mitsuba 3 and pbrt-v4 do: the points sampled on a light made of several triangles (a
//! quad) then keep the 2D stratification of the pair, which a choice of its own breaks.
//!
//! Alpha cut-outs draw no dimension: their random number is a hash of the traced ray
//! (see [`crate::alpha`]), itself a function of the numbers above.
//!
//! Vertex `k` is the surface point that path segment `k + 1` arrives at (the camera ray
//! is segment 1). Each use has a fixed dimension, so a branch that uses fewer numbers
//! does not shift the others. 2D uses start at a multiple of 4: the Sobol sampler
//! stratifies dimensions `4j … 4j+3` jointly (one "pad"), so both coordinates of a 2D
//! sample come from one pad.

/// Film position (2D).
pub const FILM: u32 = 0;
/// Lens position (2D), read only by a thin lens.
pub const LENS: u32 = 2;
/// Ray time (1D).
pub const TIME: u32 = 4;
/// The first dimension of path vertex 0.
const FIRST_VERTEX: u32 = 8;
/// Dimensions reserved per path vertex.
const PER_VERTEX: u32 = 8;

/// The dimensions of one path vertex.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct VertexDims {
    /// Light choice and point (2D): the first number chooses the light and, remapped,
    /// is the point's first coordinate.
    pub light_point: u32,
    /// Russian roulette (1D).
    pub roulette: u32,
    /// BSDF direction (2D).
    pub bsdf_direction: u32,
    /// BSDF lobe choice (1D).
    pub bsdf_lobe: u32,
}

/// The dimensions of path vertex `k` (0: where the camera ray lands).
pub const fn vertex(k: u32) -> VertexDims {
    let base = FIRST_VERTEX + PER_VERTEX * k;
    VertexDims {
        light_point: base,
        roulette: base + 2,
        bsdf_direction: base + 4,
        bsdf_lobe: base + 6,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_two_uses_share_a_dimension_and_pairs_start_a_pad() {
        let mut used = std::collections::BTreeSet::new();
        let mut take = |d: u32, n: u32| {
            for i in d..d + n {
                assert!(used.insert(i), "dimension {i} used twice");
            }
        };
        take(FILM, 2);
        take(LENS, 2);
        take(TIME, 1);
        for k in 0..64 {
            let v = vertex(k);
            take(v.light_point, 2);
            take(v.roulette, 1);
            take(v.bsdf_direction, 2);
            take(v.bsdf_lobe, 1);
            assert_eq!(v.light_point % 4, 0);
            assert_eq!(v.bsdf_direction % 4, 0);
        }
        assert_eq!(FILM % 4, 0);
        assert_eq!(LENS % 2, 0);
    }
}
