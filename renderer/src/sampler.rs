//! Deterministic pixel samplers: every number depends only on (seed, pixel, sample index,
//! dimension), so an image is identical for any thread count, tile order and backend.
//!
//! Numbers are read by dimension ([`PixelSampler::get_1d`], [`PixelSampler::get_2d`]);
//! which dimension serves which use is defined in one place,
//! [`sample_dims`](crate::sample_dims).

use crate::multijitter::{self, Pattern};
use crate::sample_dims;
use crate::sobol::{hash_u64s, mix_word, pad_coords, pad_seed, scramble_seed};
use glam::Vec2;

/// Which sequence a [`PixelSampler`] draws from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SamplerKind {
    /// Independent uniform numbers (a hash of the sample's coordinates): per-pixel sample
    /// variances are unbiased estimates of the error, which the statistical tests use.
    Independent,
    /// Owen-scrambled Sobol points (Burley 2020), scrambled per pixel. The default: it won
    /// the efficiency study on every shipped scene it was run on (1.12–1.71×, geometric
    /// mean 1.41×; README, "Speed against error").
    #[default]
    Sobol,
    /// Correlated multi-jittered patterns (Kensler 2013; Mitsuba 3's `multijitter`), one
    /// per pair of dimensions of each pixel, of the render's sample count
    /// ([`crate::multijitter`]): less variance than Sobol where edges dominate (the Cornell
    /// box, the bunny), more where one number is split between many lights.
    Multijitter,
}

impl std::str::FromStr for SamplerKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "independent" => Ok(SamplerKind::Independent),
            "sobol" => Ok(SamplerKind::Sobol),
            "multijitter" => Ok(SamplerKind::Multijitter),
            _ => Err(format!(
                "unknown sampler `{s}` (expected independent, sobol or multijitter)"
            )),
        }
    }
}

/// The seeds of one pixel sample ([`PixelSampler::seeds`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SampleSeeds {
    /// The independent sampler's seed of the sample (0 for the Sobol and multi-jittered ones).
    pub sample_seed: u64,
    /// The pixel's 32-bit seed of the Sobol and multi-jittered samplers ([`scramble_seed`];
    /// 0 for independent).
    pub scramble_seed: u32,
    /// The sample's index, bit-reversed (Sobol, multi-jittered; 0 for independent).
    pub reversed_index: u32,
}

/// The random numbers of one pixel sample.
#[derive(Clone, Debug)]
pub struct PixelSampler {
    kind: SamplerKind,
    /// Seed of this sample (independent sampler; 0 for the Sobol and multi-jittered ones).
    sample_seed: u64,
    /// The pixel's 32-bit seed ([`scramble_seed`]) and this sample's index bit-reversed
    /// (Sobol and multi-jittered; 0 for the independent sampler): made once per sample,
    /// read at every vertex.
    scramble_seed: u32,
    reversed_index: u32,
    /// The multi-jittered sampler's pattern size (the render's sample count): a count,
    /// not the [`Pattern`], which would double the size of every path's state.
    count: u32,
    /// The next dimension of the stream interface ([`PixelSampler::next_1d`]).
    cursor: u32,
    /// The Sobol pad of the last dimension drawn (dimensions come in runs within a pad),
    /// `u32::MAX` before the first, and its four numbers.
    pad: u32,
    pad_numbers: [f32; 4],
}

impl PixelSampler {
    /// The sampler of sample `index` of pixel `(x, y)` under `seed`, in a render of
    /// `count` samples per pixel (the multi-jittered sampler's pattern size: the render's
    /// `spp`, also for pieces of it; the other kinds do not read it).
    #[inline(always)]
    pub fn new(
        kind: SamplerKind,
        seed: u64,
        (x, y): (u32, u32),
        index: u32,
        count: u32,
    ) -> PixelSampler {
        Self::of_pixel(kind, pixel_seed(seed, x, y), index, count)
    }

    /// The sampler of sample `index` of the pixel whose seed is `pixel_seed`
    /// ([`pixel_seed`]): the same as [`PixelSampler::new`], for callers that take many
    /// samples of one pixel and hash its seed once.
    #[inline(always)]
    pub fn of_pixel(kind: SamplerKind, pixel_seed: u64, index: u32, count: u32) -> PixelSampler {
        // Only the kind's own seeds: the other's hashing is not paid per sample.
        let (sample_seed, scramble_seed, reversed_index) = match kind {
            SamplerKind::Independent => (mix_word(pixel_seed, index as u64), 0, 0),
            SamplerKind::Sobol | SamplerKind::Multijitter => {
                (0, scramble_seed(pixel_seed), index.reverse_bits())
            }
        };
        PixelSampler {
            kind,
            sample_seed,
            scramble_seed,
            reversed_index,
            count,
            cursor: 0,
            pad: u32::MAX,
            pad_numbers: [0.0; 4],
        }
    }

    /// The seeds the sample's numbers are hashed from (zeros in those its kind does not
    /// read), for drawing them across paths ([`independent_vertex`], [`sobol_vertex`]).
    #[inline(always)]
    pub fn seeds(&self) -> SampleSeeds {
        SampleSeeds {
            sample_seed: self.sample_seed,
            scramble_seed: self.scramble_seed,
            reversed_index: self.reversed_index,
        }
    }

    /// The uniform number in [0, 1) of dimension `d`.
    #[inline(always)]
    pub fn get_1d(&mut self, d: u32) -> f32 {
        match self.kind {
            SamplerKind::Sobol => {
                let pad = d / 4;
                if pad != self.pad {
                    // Dimensions come in runs within a pad: keep the last one's numbers.
                    self.pad = pad;
                    self.pad_numbers =
                        pad_coords(self.reversed_index, pad_seed(self.scramble_seed, pad));
                }
                self.pad_numbers[(d % 4) as usize]
            }
            SamplerKind::Multijitter => {
                let pad = d / 4;
                if pad != self.pad {
                    self.pad = pad;
                    self.pad_numbers = self.multijitter_pad(pad);
                }
                self.pad_numbers[(d % 4) as usize]
            }
            SamplerKind::Independent => independent(self.sample_seed, d),
        }
    }

    /// The multi-jittered sampler's four numbers of pad `pad`. Out of line: `get_1d` is
    /// inlined wherever numbers are drawn, six times per vertex, and with this code in
    /// each copy the walking forms made the test build's largest unit 1.43× as long.
    #[inline(never)]
    fn multijitter_pad(&self, pad: u32) -> [f32; 4] {
        let (i, seed) = (
            self.reversed_index.reverse_bits(),
            pad_seed(self.scramble_seed, pad),
        );
        let pattern = Pattern::new(self.count);
        if pad == sample_dims::FILM / 4 {
            multijitter::pad_coords_auto::<4, true>(i, pattern, seed)
        } else {
            multijitter::pad_coords_auto::<4, false>(i, pattern, seed)
        }
    }

    /// The numbers path vertex `k` reads ([`sample_dims::vertex`]).
    #[inline(always)]
    pub fn vertex(&mut self, k: u32) -> VertexSamples {
        let dims = sample_dims::vertex(k);
        VertexSamples {
            light_point: self.get_2d(dims.light_point),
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

/// The seed of pixel `(x, y)` under the render's `seed`, from which every sampler draws
/// the pixel's numbers.
#[inline(always)]
pub fn pixel_seed(seed: u64, x: u32, y: u32) -> u64 {
    hash_u64s(&[seed, x as u64, y as u64])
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
    /// Light choice and point (2D; [`crate::light::Lights::sample`]).
    pub light_point: Vec2,
    /// Russian roulette.
    pub roulette: f32,
    /// BSDF direction (2D).
    pub bsdf_direction: Vec2,
    /// BSDF lobe choice.
    pub bsdf_lobe: f32,
}

impl VertexSamples {
    /// The numbers in field order (light point x, y, roulette, BSDF direction x, y,
    /// lobe): the order [`independent_vertex`] and [`sobol_vertex`] return them in.
    #[inline(always)]
    pub fn to_array(&self) -> [f32; 6] {
        [
            self.light_point.x,
            self.light_point.y,
            self.roulette,
            self.bsdf_direction.x,
            self.bsdf_direction.y,
            self.bsdf_lobe,
        ]
    }
}

/// The per-sample inputs of a batch's numbers, structure of arrays: the sampler kind
/// shared by every sample of the batch (the first one pushed), and per sample its sample
/// seed (the independent sampler) or its scramble seed and bit-reversed index (Sobol,
/// multi-jittered), with zeros in the lists its sampler does not read.
#[derive(Clone, Debug, Default)]
struct SampleInputs {
    kind: SamplerKind,
    /// The multi-jittered sampler's pattern size, shared by every sample of a render.
    count: u32,
    /// Per sample: its sample seed (independent; 0 for the others).
    seeds: Vec<u64>,
    /// Per sample: its scramble seed ([`scramble_seed`]; 0 for the independent sampler).
    scramble_seeds: Vec<u32>,
    /// Per sample: its index, bit-reversed (Sobol, multi-jittered; 0 for the independent sampler).
    reversed_indices: Vec<u32>,
}

impl SampleInputs {
    /// Bytes held per sample.
    const BYTES_PER_SAMPLE: usize = 8 + 4 + 4;

    fn reserve(&mut self, n: usize) {
        self.seeds.reserve(n);
        self.scramble_seeds.reserve(n);
        self.reversed_indices.reserve(n);
    }

    #[inline(always)]
    fn clear(&mut self) {
        self.seeds.clear();
        self.scramble_seeds.clear();
        self.reversed_indices.clear();
    }

    fn len(&self) -> usize {
        self.seeds.len()
    }

    /// Adds `sampler`'s inputs; false (nothing added) when the batch holds samples of
    /// another sampler kind or pattern size.
    #[inline(always)]
    fn push(&mut self, sampler: &PixelSampler) -> bool {
        if self.seeds.is_empty() {
            self.kind = sampler.kind;
            self.count = sampler.count;
        } else if sampler.kind != self.kind || sampler.count != self.count {
            return false;
        }
        self.seeds.push(sampler.sample_seed);
        self.scramble_seeds.push(sampler.scramble_seed);
        self.reversed_indices.push(sampler.reversed_index);
        true
    }
}

/// Lengthens each of a batch's number lists to `n` (keeping their memory), and returns
/// `n`.
#[inline(always)]
fn size_lists(lists: &mut [Vec<f32>], n: usize) -> usize {
    for u in lists {
        if u.len() < n {
            u.resize(n, 0.0);
        }
    }
    n
}

/// The random numbers of one camera sample ([`sample_dims`]: film, lens, time).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraSamples {
    /// Position in the pixel, in [0, 1)².
    pub film: Vec2,
    /// Point on the lens, in [0, 1)²; drawn only for a lens with a radius (else 0).
    pub lens: Vec2,
    /// Time within the shutter, in [0, 1).
    pub time: f32,
}

impl PixelSampler {
    /// The camera numbers of this sample; `lens`: whether the lens numbers are drawn.
    #[inline(always)]
    pub fn camera(&mut self, lens: bool) -> CameraSamples {
        CameraSamples {
            film: self.get_2d(sample_dims::FILM),
            lens: if lens {
                self.get_2d(sample_dims::LENS)
            } else {
                Vec2::ZERO
            },
            time: self.get_1d(sample_dims::TIME),
        }
    }
}

/// The layout [`CameraBatch`]'s Sobol draw assumes: film and lens are the four
/// coordinates of pad 0, time the first of pad 1.
const _: () = assert!(
    sample_dims::FILM == 0 && sample_dims::LENS == 2 && sample_dims::TIME == 4,
    "CameraBatch::draw reads the pads of this layout"
);

/// The camera numbers of many samples at once, structure of arrays, as [`VertexBatch`]
/// draws vertex numbers: entry `j` is exactly [`PixelSampler::camera`] of the `j`-th
/// sampler pushed. A batch holds samples of one sampler kind and pattern size: the first one's.
#[derive(Clone, Debug, Default)]
pub struct CameraBatch {
    inputs: SampleInputs,
    /// Per dimension (film x, y, lens x, y, time): per sample, the number.
    u: [Vec<f32>; 5],
}

impl CameraBatch {
    /// Bytes the batch holds per sample (seeds, index, five numbers).
    pub const BYTES_PER_SAMPLE: usize = SampleInputs::BYTES_PER_SAMPLE + 5 * 4;

    /// Empties the batch (keeping its memory).
    pub fn clear(&mut self) {
        self.inputs.clear();
    }

    /// Adds sample `sampler`; false (nothing added) when the batch holds samples of
    /// another sampler kind or pattern size.
    #[inline(always)]
    pub fn push(&mut self, sampler: &PixelSampler) -> bool {
        self.inputs.push(sampler)
    }

    /// Samples in the batch.
    pub fn len(&self) -> usize {
        self.inputs.len()
    }

    /// Whether the batch is empty.
    pub fn is_empty(&self) -> bool {
        self.inputs.len() == 0
    }

    /// Computes the numbers of every sample pushed (the lens numbers only if `lens`), one
    /// loop across samples.
    #[inline(always)]
    pub fn draw(&mut self, lens: bool) {
        let n = size_lists(&mut self.u, self.inputs.len());
        let inputs = &self.inputs;
        let seeds = &inputs.seeds[..n];
        let (scramble_seeds, reversed_indices) =
            (&inputs.scramble_seeds[..n], &inputs.reversed_indices[..n]);
        let [fx, fy, lx, ly, t] = &mut self.u;
        let (fx, fy, lx, ly, t) = (
            &mut fx[..n],
            &mut fy[..n],
            &mut lx[..n],
            &mut ly[..n],
            &mut t[..n],
        );
        use sample_dims::{FILM, LENS, TIME};
        match (inputs.kind, lens) {
            (SamplerKind::Independent, _) => {
                for j in 0..n {
                    fx[j] = independent(seeds[j], FILM);
                    fy[j] = independent(seeds[j], FILM + 1);
                    t[j] = independent(seeds[j], TIME);
                }
                if lens {
                    for j in 0..n {
                        lx[j] = independent(seeds[j], LENS);
                        ly[j] = independent(seeds[j], LENS + 1);
                    }
                }
            }
            (SamplerKind::Sobol, false) => {
                for j in 0..n {
                    let (seed, r) = (scramble_seeds[j], reversed_indices[j]);
                    let [x, y]: [f32; 2] = pad_coords(r, pad_seed(seed, FILM / 4));
                    (fx[j], fy[j]) = (x, y);
                    [t[j]] = pad_coords(r, pad_seed(seed, TIME / 4));
                }
            }
            (SamplerKind::Sobol, true) => {
                for j in 0..n {
                    let (seed, r) = (scramble_seeds[j], reversed_indices[j]);
                    let [x, y, a, b]: [f32; 4] = pad_coords(r, pad_seed(seed, FILM / 4));
                    (fx[j], fy[j], lx[j], ly[j]) = (x, y, a, b);
                    [t[j]] = pad_coords(r, pad_seed(seed, TIME / 4));
                }
            }
            (SamplerKind::Multijitter, _) => {
                let pattern = Pattern::new(inputs.count);
                let seeds = (scramble_seeds, reversed_indices);
                let out = [&mut *fx, &mut *fy, &mut *lx, &mut *ly, &mut *t];
                // The loop-free form where it applies, so that the loop vectorises; the
                // walking one out of line (it is slow anyway).
                match (pattern.is_power_of_two(), lens) {
                    (true, false) => multijitter_camera::<false, false>(pattern, seeds, out),
                    (true, true) => multijitter_camera::<false, true>(pattern, seeds, out),
                    (false, _) => multijitter_camera_walking(pattern, seeds, out, lens),
                }
            }
        }
        if !lens {
            lx.fill(0.0);
            ly.fill(0.0);
        }
    }

    /// The numbers of the `j`-th sample pushed (after [`CameraBatch::draw`]).
    #[inline(always)]
    pub fn get(&self, j: usize) -> CameraSamples {
        let u = &self.u;
        CameraSamples {
            film: Vec2::new(u[0][j], u[1][j]),
            lens: Vec2::new(u[2][j], u[3][j]),
            time: u[4][j],
        }
    }
}

/// The layout [`VertexBatch`]'s Sobol draw assumes: a vertex's light and roulette numbers
/// are the first three coordinates of one Sobol pad and its BSDF numbers the first three
/// of the next, at every vertex (the table's stride is whole pads).
const _: () = {
    let (v0, v1) = (sample_dims::vertex(0), sample_dims::vertex(1));
    let light = v0.light_point;
    assert!(light % 4 == 0 && (v1.light_point - light) % 4 == 0);
    assert!(v0.roulette == light + 2);
    assert!(v0.bsdf_direction == light + 4 && v0.bsdf_lobe == light + 6);
};

/// The independent sampler's numbers of vertex `k` of the sample whose seed is
/// `sample_seed` ([`PixelSampler::seeds`]), in [`VertexSamples`]' field order (light point
/// x, y, roulette, BSDF direction x, y, lobe): exactly [`PixelSampler::vertex`]'s, but the
/// lobe number only where `LOBE` (else 0, for kernels whose BSDFs have one lobe) and the
/// roulette number only where `ROULETTE` (else 0, for vertices that roulette cannot end:
/// [`crate::integrator::RouletteRule::may_end`]). Integer hashing without branches, for
/// loops across paths ([`VertexBatch`], the lane kernel).
#[inline(always)]
pub fn independent_vertex<const LOBE: bool, const ROULETTE: bool>(
    sample_seed: u64,
    k: u32,
) -> [f32; 6] {
    // The dimension of each use relative to the vertex's first one (the table is affine
    // in k, so vertex 0 gives the offsets).
    let v0 = sample_dims::vertex(0);
    let first = sample_dims::vertex(k).light_point;
    let u = |d: u32| independent(sample_seed, first + (d - v0.light_point));
    [
        u(v0.light_point),
        u(v0.light_point + 1),
        if ROULETTE { u(v0.roulette) } else { 0.0 },
        u(v0.bsdf_direction),
        u(v0.bsdf_direction + 1),
        if LOBE { u(v0.bsdf_lobe) } else { 0.0 },
    ]
}

/// The Sobol sampler's numbers of vertex `k` of the sample whose scramble seed and reversed
/// index are `scramble_seed` and `reversed_index` ([`PixelSampler::seeds`]), in
/// [`VertexSamples`]' field order: exactly [`PixelSampler::vertex`]'s (the lobe number
/// only where `LOBE`, the roulette number only where `ROULETTE`), as
/// [`independent_vertex`] for the independent sampler.
#[inline(always)]
pub fn sobol_vertex<const LOBE: bool, const ROULETTE: bool>(
    scramble_seed: u32,
    reversed_index: u32,
    k: u32,
) -> [f32; 6] {
    // The layout is checked at compile time (above).
    let light_pad = sample_dims::vertex(k).light_point / 4;
    let light_seed = pad_seed(scramble_seed, light_pad);
    // A pad's coordinates are computed independently, so its first two are the same
    // without the third (the costly part of each is the Sobol matrix product: the
    // roulette number's is the pad's one 24-step loop).
    let [a, b, c] = if ROULETTE {
        pad_coords(reversed_index, light_seed)
    } else {
        let [a, b]: [f32; 2] = pad_coords(reversed_index, light_seed);
        [a, b, 0.0]
    };
    let bsdf_pad = pad_seed(scramble_seed, light_pad + 1);
    let [d, e, f] = if LOBE {
        pad_coords(reversed_index, bsdf_pad)
    } else {
        let [d, e]: [f32; 2] = pad_coords(reversed_index, bsdf_pad);
        [d, e, 0.0]
    };
    [a, b, c, d, e, f]
}

/// The multi-jittered sampler's film, lens (only where `LENS`) and time numbers of the
/// samples whose scramble seeds and reversed indices are `seeds`, into `out` (film x, y,
/// lens x, y, time: as [`PixelSampler::camera`]; the lens lists are left as they are
/// without `LENS`: the caller zeroes them); `WALK`: the permutations' walking form (see
/// [`multijitter::pad_coords_with`]).
#[inline(always)]
fn multijitter_camera<const WALK: bool, const LENS: bool>(
    pattern: Pattern,
    (scramble_seeds, reversed_indices): (&[u32], &[u32]),
    [fx, fy, lx, ly, t]: [&mut [f32]; 5],
) {
    use sample_dims::{FILM, TIME};
    let n = fx.len().min(fy.len()).min(t.len());
    let n = if LENS {
        n.min(lx.len()).min(ly.len())
    } else {
        n
    };
    for j in 0..n {
        let (seed, i) = (scramble_seeds[j], reversed_indices[j].reverse_bits());
        let film = pad_seed(seed, FILM / 4);
        if LENS {
            // The lens pair is the film pad's second pattern.
            [fx[j], fy[j], lx[j], ly[j]] =
                multijitter::pad_coords_with::<4, true, WALK>(i, pattern, film);
        } else {
            [fx[j], fy[j]] = multijitter::pad_coords_with::<2, true, WALK>(i, pattern, film);
        }
        let time = pad_seed(seed, TIME / 4);
        [t[j]] = multijitter::pad_coords_with::<1, false, WALK>(i, pattern, time);
    }
}

/// [`multijitter_camera`] in the walking form, for patterns whose lengths are not powers
/// of two: out of line, compiled once rather than into every kernel that draws camera
/// numbers.
#[inline(never)]
fn multijitter_camera_walking(
    pattern: Pattern,
    seeds: (&[u32], &[u32]),
    out: [&mut [f32]; 5],
    lens: bool,
) {
    match lens {
        false => multijitter_camera::<true, false>(pattern, seeds, out),
        true => multijitter_camera::<true, true>(pattern, seeds, out),
    }
}

/// The multi-jittered sampler's numbers of vertex `k` of the sample whose scramble seed and
/// reversed index are `seed` ([`PixelSampler::seeds`]: `scramble_seed`, `reversed_index`)
/// in a render whose pattern is `pattern`, in [`VertexSamples`]' field order: exactly
/// [`PixelSampler::vertex`]'s (the lobe number only where `LOBE`, the roulette number
/// only where `ROULETTE`), as [`sobol_vertex`] for the Sobol sampler. `WALK`: the
/// permutations' walking form, needed unless the pattern's lengths are powers of two
/// ([`Pattern::is_power_of_two`]); without it the code vectorises
/// ([`multijitter::pad_coords_with`]).
#[inline(always)]
pub fn multijitter_vertex<const LOBE: bool, const ROULETTE: bool, const WALK: bool>(
    (seed, reversed_index): (u32, u32),
    pattern: Pattern,
    k: u32,
) -> [f32; 6] {
    let index = reversed_index.reverse_bits();
    let light_pad = sample_dims::vertex(k).light_point / 4;
    // As `sobol_vertex`: the third number of a pad only where it is read.
    let [a, b, c] = multijitter_pad_numbers::<ROULETTE, WALK>(index, pattern, seed, light_pad);
    let [d, e, f] = multijitter_pad_numbers::<LOBE, WALK>(index, pattern, seed, light_pad + 1);
    [a, b, c, d, e, f]
}

/// The first two numbers of pad `pad` of the sample with scramble seed `seed` and index
/// `index`, and its third only where `THIRD` (else 0); `WALK` as in
/// [`multijitter_vertex`]. A function, not a closure: a closure is compiled without the
/// kernel's instruction set unless LLVM inlines it.
#[inline(always)]
fn multijitter_pad_numbers<const THIRD: bool, const WALK: bool>(
    index: u32,
    pattern: Pattern,
    seed: u32,
    pad: u32,
) -> [f32; 3] {
    let seed = pad_seed(seed, pad);
    if THIRD {
        multijitter::pad_coords_with::<3, false, WALK>(index, pattern, seed)
    } else {
        let [x, y]: [f32; 2] = multijitter::pad_coords_with::<2, false, WALK>(index, pattern, seed);
        [x, y, 0.0]
    }
}

/// [`multijitter_vertex`] in the walking form with every number (those a caller does not
/// read are harmless), for patterns whose lengths are not powers of two: out of line,
/// compiled once rather than into every kernel that draws vertex numbers across paths.
#[inline(never)]
pub fn multijitter_vertex_walking(seeds: (u32, u32), pattern: Pattern, k: u32) -> [f32; 6] {
    multijitter_vertex::<true, true, true>(seeds, pattern, k)
}

/// The vertex numbers of many paths at once, in structure-of-arrays form (one list per
/// input and per dimension of [`VertexSamples`]), so that the hashing runs across paths in
/// SIMD lanes: one loop over paths without branches, which LLVM vectorises in whatever
/// instruction set the caller is compiled for. Entry `j` is exactly what
/// [`PixelSampler::vertex`] returns for the `j`-th path pushed (integer hashing and an
/// exact conversion: the same bits in every instruction set). A batch holds paths of one
/// sampler kind, the first one pushed.
#[derive(Clone, Debug, Default)]
pub struct VertexBatch {
    inputs: SampleInputs,
    /// Per path: its vertex index.
    vertices: Vec<u32>,
    /// Per dimension of [`VertexSamples`], in field order (light point x, y, roulette,
    /// BSDF direction x, y, lobe): per path, the number.
    u: [Vec<f32>; 6],
}

impl VertexBatch {
    /// Bytes the batch holds per path (seeds, index, vertex index, six numbers).
    pub const BYTES_PER_PATH: usize = SampleInputs::BYTES_PER_SAMPLE + 4 + 6 * 4;

    /// Room for `n` paths without reallocating.
    pub fn reserve(&mut self, n: usize) {
        self.inputs.reserve(n);
        self.vertices.reserve(n);
        for u in &mut self.u {
            u.reserve(n);
        }
    }

    /// Empties the batch (keeping its memory).
    #[inline(always)]
    pub fn clear(&mut self) {
        self.inputs.clear();
        self.vertices.clear();
    }

    /// Adds path `sampler` at vertex `k`; false (nothing added) when the batch holds paths
    /// of another sampler kind or pattern size.
    #[inline(always)]
    pub fn push(&mut self, sampler: &PixelSampler, k: u32) -> bool {
        if !self.inputs.push(sampler) {
            return false;
        }
        self.vertices.push(k);
        true
    }

    /// Paths in the batch.
    pub fn len(&self) -> usize {
        self.inputs.len()
    }

    /// Whether the batch is empty.
    pub fn is_empty(&self) -> bool {
        self.inputs.len() == 0
    }

    /// Computes the numbers of every path pushed: one loop across paths, each lane's
    /// numbers independent of the other lanes'.
    #[inline(always)]
    pub fn draw(&mut self) {
        let n = size_lists(&mut self.u, self.inputs.len());
        let inputs = &self.inputs;
        // Every list sliced to `n`, so that the loops have no bounds checks.
        let (seeds, vertices) = (&inputs.seeds[..n], &self.vertices[..n]);
        let (scramble_seeds, reversed_indices) =
            (&inputs.scramble_seeds[..n], &inputs.reversed_indices[..n]);
        let [u0, u1, u2, u3, u4, u5] = &mut self.u;
        let (u0, u1, u2) = (&mut u0[..n], &mut u1[..n], &mut u2[..n]);
        let (u3, u4, u5) = (&mut u3[..n], &mut u4[..n], &mut u5[..n]);
        match inputs.kind {
            SamplerKind::Independent => {
                for j in 0..n {
                    [u0[j], u1[j], u2[j], u3[j], u4[j], u5[j]] =
                        independent_vertex::<true, true>(seeds[j], vertices[j]);
                }
            }
            SamplerKind::Sobol => {
                for j in 0..n {
                    [u0[j], u1[j], u2[j], u3[j], u4[j], u5[j]] = sobol_vertex::<true, true>(
                        scramble_seeds[j],
                        reversed_indices[j],
                        vertices[j],
                    );
                }
            }
            SamplerKind::Multijitter => {
                let pattern = Pattern::new(inputs.count);
                let seeds = |j: usize| (scramble_seeds[j], reversed_indices[j]);
                if pattern.is_power_of_two() {
                    for j in 0..n {
                        [u0[j], u1[j], u2[j], u3[j], u4[j], u5[j]] =
                            multijitter_vertex::<true, true, false>(seeds(j), pattern, vertices[j]);
                    }
                } else {
                    for j in 0..n {
                        [u0[j], u1[j], u2[j], u3[j], u4[j], u5[j]] =
                            multijitter_vertex_walking(seeds(j), pattern, vertices[j]);
                    }
                }
            }
        }
    }

    /// The numbers of the `j`-th path pushed (after [`VertexBatch::draw`]).
    #[inline(always)]
    pub fn get(&self, j: usize) -> VertexSamples {
        let u = &self.u;
        VertexSamples {
            light_point: Vec2::new(u[0][j], u[1][j]),
            roulette: u[2][j],
            bsdf_direction: Vec2::new(u[3][j], u[4][j]),
            bsdf_lobe: u[5][j],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ALL: [SamplerKind; 3] = [
        SamplerKind::Independent,
        SamplerKind::Sobol,
        SamplerKind::Multijitter,
    ];

    #[test]
    fn same_coordinates_same_numbers() {
        for kind in ALL {
            let mut a = PixelSampler::new(kind, 7, (3, 4), 9, 16);
            let mut b = PixelSampler::new(kind, 7, (3, 4), 9, 16);
            let mut c = PixelSampler::new(kind, 7, (4, 3), 9, 16);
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
        // The multi-jittered sampler at a power-of-two count (its loop-free form) and at
        // another.
        for (round, (kind, count)) in ALL
            .into_iter()
            .map(|k| (k, 16))
            .chain([(SamplerKind::Multijitter, 10)])
            .flat_map(|k| [(0, k), (1, k)])
        {
            batch.clear();
            expected.clear();
            for i in 0..37u32 {
                let (x, y, index) = ((i * 7) % 5, (i * 3) % 4, i * 11 + round);
                let k = (i * 5 + round) % 9;
                let mut scalar = PixelSampler::new(kind, 9, (x, y), index, count);
                assert!(batch.push(&scalar, k));
                expected.push(scalar.vertex(k));
            }
            batch.draw();
            assert_eq!(batch.len(), expected.len());
            for (j, e) in expected.iter().enumerate() {
                assert_eq!(batch.get(j), *e, "path {j} of round {round}, {kind:?}");
            }
        }
        // A batch holds one sampler's paths, of one pattern.
        let sobol = PixelSampler::new(SamplerKind::Sobol, 9, (0, 0), 0, 16);
        let independent = PixelSampler::new(SamplerKind::Independent, 9, (0, 0), 0, 16);
        batch.clear();
        assert!(batch.push(&sobol, 0));
        assert!(!batch.push(&independent, 0));
        assert_eq!(batch.len(), 1);
        let jittered = |count| PixelSampler::new(SamplerKind::Multijitter, 9, (0, 0), 0, count);
        batch.clear();
        assert!(batch.push(&jittered(16), 0));
        assert!(!batch.push(&jittered(15), 0));
    }

    #[test]
    fn the_camera_batch_gives_each_sample_its_scalar_numbers() {
        let mut batch = CameraBatch::default();
        for (kind, count) in ALL
            .map(|k| (k, 16))
            .into_iter()
            .chain([(SamplerKind::Multijitter, 7)])
        {
            for lens in [false, true] {
                batch.clear();
                let mut expected = Vec::new();
                for i in 0..37u32 {
                    let (x, y, index) = ((i * 7) % 5, (i * 3) % 4, i * 11);
                    let mut scalar = PixelSampler::new(kind, 9, (x, y), index, count);
                    assert!(batch.push(&scalar));
                    expected.push(scalar.camera(lens));
                }
                batch.draw(lens);
                assert_eq!(batch.len(), expected.len());
                for (j, e) in expected.iter().enumerate() {
                    assert_eq!(batch.get(j), *e, "sample {j}, {kind:?}, lens {lens}");
                }
            }
        }
    }

    #[test]
    fn independent_is_uniform() {
        // Mean and variance of 100k numbers: 1/2 and 1/12 within 5 standard errors.
        let n = 100_000;
        let xs: Vec<f64> = (0..n)
            .map(|i| {
                PixelSampler::new(SamplerKind::Independent, 1, (i % 317, i / 317), i, 1).get_1d(0)
                    as f64
            })
            .collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let se = (1.0f64 / 12.0 / n as f64).sqrt();
        assert!((mean - 0.5).abs() < 5.0 * se, "{mean}");
    }
}
