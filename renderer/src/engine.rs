//! What an engine is: the interface between the render scheduler ([`crate::render`]) and
//! the engines that render a tile's samples ([`crate::integrator`]), and the per-tile
//! sums they add their samples to.

use crate::accel::Accel;
use crate::film::Film;
use crate::math::Rgb;
use crate::scene::Scene;
use std::ops::Range;

/// Rays traced by one thread (kept per tile, summed at the end: no shared counters).
#[derive(Clone, Copy, Debug, Default)]
pub struct RayCounts {
    /// Camera and bounce rays (closest hit).
    pub intersect: u64,
    /// Shadow rays (occlusion).
    pub shadow: u64,
}

impl std::ops::AddAssign for RayCounts {
    fn add_assign(&mut self, o: RayCounts) {
        self.intersect += o.intersect;
        self.shadow += o.shadow;
    }
}

/// How a path ended, when it ended for a reason other than its estimator.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PathFault {
    /// Its throughput became NaN or infinite (a BSDF or pdf bug, or a numerical
    /// breakdown): the sample is discarded and counted.
    NonFiniteThroughput,
}

/// Samples discarded, by reason.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Discards {
    /// The sample's value was NaN or infinite.
    pub non_finite_value: u64,
    /// The sample's value had a negative channel.
    pub negative_value: u64,
    /// The path's throughput became NaN or infinite.
    pub non_finite_throughput: u64,
    /// The sample's value was finite but at or above [`crate::film::MAX_SAMPLE_VALUE`],
    /// beyond the film's exact sums.
    pub too_large: u64,
}

impl Discards {
    /// All discarded samples.
    pub fn total(&self) -> u64 {
        self.non_finite_value + self.negative_value + self.non_finite_throughput + self.too_large
    }

    pub(crate) fn add(&mut self, o: &Discards) {
        self.non_finite_value += o.non_finite_value;
        self.negative_value += o.negative_value;
        self.non_finite_throughput += o.non_finite_throughput;
        self.too_large += o.too_large;
    }
}

/// What one camera sample gave.
#[derive(Clone, Copy, Debug)]
pub enum SampleResult {
    /// A radiance estimate (still checked for NaN, infinities and negative values).
    Value(Rgb),
    /// The path broke down: the sample is discarded.
    Fault(PathFault),
}

/// A rectangle of pixels, half-open: `[x0, x1) × [y0, y1)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Tile {
    /// Left column.
    pub x0: u32,
    /// Top row.
    pub y0: u32,
    /// One past the right column.
    pub x1: u32,
    /// One past the bottom row.
    pub y1: u32,
}

impl Tile {
    /// The whole image of `width` × `height` pixels.
    pub fn full(width: u32, height: u32) -> Tile {
        Tile {
            x0: 0,
            y0: 0,
            x1: width,
            y1: height,
        }
    }

    /// The pixels in both, if any.
    pub fn intersect(&self, o: &Tile) -> Option<Tile> {
        let t = Tile {
            x0: self.x0.max(o.x0),
            y0: self.y0.max(o.y0),
            x1: self.x1.min(o.x1),
            y1: self.y1.min(o.y1),
        };
        (t.x0 < t.x1 && t.y0 < t.y1).then_some(t)
    }

    /// Whether pixel `(x, y)` is inside.
    pub fn contains(&self, x: u32, y: u32) -> bool {
        (self.x0..self.x1).contains(&x) && (self.y0..self.y1).contains(&y)
    }

    /// Number of pixels.
    pub fn pixels(&self) -> usize {
        ((self.x1 - self.x0) * (self.y1 - self.y0)) as usize
    }
}

/// A tile's running sums during a pass: what an [`Engine`] adds its samples to.
pub struct TileSamples {
    tile: Tile,
    samples: Range<u32>,
    pub(crate) sum: Vec<crate::film::FixedSum>,
    pub(crate) sum_sq: Vec<[f64; 3]>,
    /// Rays traced for the tile.
    pub rays: RayCounts,
    pub(crate) discards: Discards,
}

impl TileSamples {
    pub(crate) fn new(film: &Film, tile: Tile, samples: Range<u32>) -> TileSamples {
        let w = film.resolution().0;
        let (mut sum, mut sum_sq) = (
            Vec::with_capacity(tile.pixels()),
            Vec::with_capacity(tile.pixels()),
        );
        for y in tile.y0..tile.y1 {
            for x in tile.x0..tile.x1 {
                let p = (y * w + x) as usize;
                sum.push(film.sum[p]);
                sum_sq.push(film.sum_sq[p]);
            }
        }
        TileSamples {
            tile,
            samples,
            sum,
            sum_sq,
            rays: RayCounts::default(),
            discards: Discards::default(),
        }
    }

    /// The sample indices to render in every pixel of the tile.
    pub fn samples(&self) -> Range<u32> {
        self.samples.clone()
    }

    /// Adds a sample of pixel `(x, y)` (inside the tile). The sums are exact, so the mean
    /// does not depend on the order; each pixel's samples are still added in sample order
    /// for the sums of squares (f64) to be the same for every engine schedule.
    // Inlined, so that the wavefront kernel adds its samples in its own instruction set.
    #[inline(always)]
    pub fn add(&mut self, x: u32, y: u32, r: SampleResult) {
        let l = match r {
            SampleResult::Fault(PathFault::NonFiniteThroughput) => {
                self.discards.non_finite_throughput += 1;
                return;
            }
            SampleResult::Value(l) if !l.is_finite() => {
                self.discards.non_finite_value += 1;
                return;
            }
            SampleResult::Value(l) if l.min_element() < 0.0 => {
                self.discards.negative_value += 1;
                return;
            }
            SampleResult::Value(l) if l.max_element() >= crate::film::MAX_SAMPLE_VALUE => {
                self.discards.too_large += 1;
                return;
            }
            SampleResult::Value(l) => l,
        };
        let t = &self.tile;
        let k = ((y - t.y0) * (t.x1 - t.x0) + (x - t.x0)) as usize;
        let (s, q) = (&mut self.sum[k], &mut self.sum_sq[k]);
        for c in 0..3 {
            s[c] += crate::film::to_fixed(l[c]);
            let v = l[c] as f64;
            q[c] += v * v;
        }
    }
}

/// Renders the samples of a tile: one path at a time ([`PathEngine`]), or many at once.
/// Every engine draws its numbers from the same dimensions ([`crate::sample_dims`]) and
/// runs the same estimator, so engines differ only in speed (and in the last bits of the
/// f64 sums of squares where they finish a pixel's samples out of order; the sums
/// themselves are exact).
pub trait Engine: Sync {
    /// What a worker keeps from tile to tile: made once per worker and pass, so that the
    /// engine's lists are not allocated, paged in and returned to the system per tile.
    /// It carries no result from one tile to the next.
    type Scratch: Default + Send;

    /// Renders samples `out.samples()` of every pixel of `tile`, adding them to `out`;
    /// `scratch` is the worker's, in whatever state its previous tile left it.
    fn render_tile<A: Accel>(
        &self,
        scene: &Scene,
        accel: &A,
        tile: &Tile,
        out: &mut TileSamples,
        scratch: &mut Self::Scratch,
    );
}
