//! Lat-long (equirectangular) environment maps: radiance from an HDR or EXR image, and
//! importance sampling of directions by the map's luminance.
//!
//! # Convention (OpenEXR's lat-long map, also Mitsuba 3's `envmap`)
//! - **+y is up.** Pixel row 0 (the top of the image) is the zenith, the last row the
//!   nadir: `v = row / height = θ / π`, θ the angle from +y.
//! - **Columns run with the azimuth** `φ = 2π u`, `u = column / width`, and in the map's
//!   frame the direction of `(u, v)` is `d = (sin θ sin φ, cos θ, −sin θ cos φ)`: the left
//!   edge (`u = 0`) looks along −z, `u = 1/4` along +x, the image centre (`u = 1/2`) along
//!   +z and `u = 3/4` along −x. Seen from inside, the image is not mirrored.
//! - `rotate = α` (degrees) turns the map about +y, right-handed (counter-clockwise seen
//!   from above), like a shape's `rotate = [0, 1, 0, α]`: `d_world = R_y(α) d_map`.
//! - `scale` multiplies every pixel.
//!
//! # Lookups and sampling
//! Radiance is the **nearest pixel** (the map is a piecewise-constant function on the
//! sphere), the same function the sampling density follows. A bilinear lookup would be
//! positive next to black pixels where the piecewise-constant pdf is zero, so NEE alone
//! would miss that light; nearest keeps eval and pdf exactly consistent (and the analytic
//! known answers exact), and at 1k and above the blocks only show where the camera sees
//! the map itself at high zoom.
//!
//! Importance sampling draws `(u, v)` from a [`PiecewiseConstant2D`] over the pixels with
//! weights `luminance × sin θ` (θ at the row's centre: the row's share of solid angle),
//! marginal over rows then conditional within the row, by CDF inversion. Inversion was
//! chosen over an alias table over all pixels: it is monotone, so the Sobol sampler's
//! stratification survives the warp, and the position inside the chosen pixel keeps the
//! input's precision (one 24-bit number split by a 2¹⁹-entry alias table leaves 5 bits
//! for the alias decision and the offset); its cost, two binary searches of ≤ 11 steps,
//! is small beside the shadow ray each sample needs. The solid-angle density is
//! `pdf_uv / (2π² sin θ)` (the Jacobian of `(u, v) ↦ d` is `2π² sin θ`).
//! [`EnvSampling::Uniform`] samples the sphere uniformly instead (for comparisons).

use super::sampler::infinite_power;
use crate::math::{luminance, sample_uniform_sphere, PiecewiseConstant2D, Rgb, BELOW_ONE};
use glam::{Mat3, Vec2, Vec3};
use std::f32::consts::PI;
use std::path::{Path, PathBuf};

/// How directions towards an environment map are sampled for next-event estimation.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EnvSampling {
    /// In proportion to the map's luminance (the default); a constant sky, which has no
    /// luminance to follow, cosine-weighted about the receiver's normal.
    #[default]
    Importance,
    /// Uniformly over the sphere (for comparisons; Mitsuba's `constant` emitter's way).
    Uniform,
}

crate::names::named_enum!(EnvSampling, "environment sampling", {
    Importance => "importance",
    Uniform => "uniform",
});

/// Why a map could not be read.
#[derive(Debug, thiserror::Error)]
pub enum EnvMapError {
    /// Not `.hdr` or `.exr`.
    #[error("unsupported format (expected a .hdr or .exr lat-long image)")]
    Format,
    /// The decoder failed.
    #[error("cannot decode: {0}")]
    Decode(String),
    /// Zero width or height.
    #[error("the image is empty")]
    Empty,
    /// A NaN or infinite pixel.
    #[error("pixel ({x}, {y}) is not finite")]
    NotFinite {
        /// Column.
        x: usize,
        /// Row.
        y: usize,
    },
}

/// A decoded image: linear RGB, row-major, top row first.
#[derive(Clone, Debug)]
pub struct LatLongImage {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// The pixels.
    pub pixels: Vec<Rgb>,
}

/// Reads a Radiance `.hdr` (with the `image` crate) or an `.exr` (with the `exr` crate).
/// Negative values are clamped to 0; a NaN or infinite pixel is an error.
pub fn read_latlong(path: &Path) -> Result<LatLongImage, EnvMapError> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let (width, height, pixels) = match ext.as_deref() {
        Some("hdr") => {
            let img = image::ImageReader::open(path)
                .map_err(|e| EnvMapError::Decode(e.to_string()))?
                .with_guessed_format()
                .map_err(|e| EnvMapError::Decode(e.to_string()))?
                .decode()
                .map_err(|e| EnvMapError::Decode(e.to_string()))?
                .into_rgb32f();
            let (w, h) = (img.width() as usize, img.height() as usize);
            let px = img.pixels().map(|p| Rgb::from(p.0)).collect();
            (w, h, px)
        }
        Some("exr") => {
            let img = crate::film::read_exr(path).map_err(|e| match e {
                crate::film::ImageError::Io { message, .. } => EnvMapError::Decode(message),
                e => EnvMapError::Decode(e.to_string()),
            })?;
            (img.width as usize, img.height as usize, img.pixels)
        }
        _ => return Err(EnvMapError::Format),
    };
    if width == 0 || height == 0 {
        return Err(EnvMapError::Empty);
    }
    if let Some(i) = pixels.iter().position(|p| !p.is_finite()) {
        return Err(EnvMapError::NotFinite {
            x: i % width,
            y: i / width,
        });
    }
    Ok(LatLongImage {
        width,
        height,
        pixels: pixels.into_iter().map(|p| p.max(Rgb::ZERO)).collect(),
    })
}

/// Where a map came from and how it is placed (for export and summaries).
#[derive(Clone, Debug, PartialEq)]
pub struct EnvMapSource {
    /// The image file.
    pub path: PathBuf,
    /// Rotation about +y, degrees.
    pub rotate_degrees: f32,
    /// Radiance scale.
    pub scale: f32,
}

/// A lat-long environment map placed in the world (see the module header for the
/// convention).
#[derive(Clone, Debug)]
pub struct EnvironmentMap {
    width: usize,
    height: usize,
    /// Scaled radiance, row-major, top row (zenith) first.
    pixels: Vec<Rgb>,
    /// Map frame → world (rotation about +y).
    to_world: Mat3,
    /// World → map frame.
    to_map: Mat3,
    /// The sampling density over `(u, v)`.
    distribution: PiecewiseConstant2D,
    /// Importance or uniform sampling.
    sampling: EnvSampling,
    /// Solid-angle average of the luminance.
    mean_luminance: f32,
    /// Origin and placement.
    source: EnvMapSource,
}

impl EnvironmentMap {
    /// The map of `image`, scaled by `source.scale` and turned by `source.rotate_degrees`.
    pub fn new(image: LatLongImage, source: EnvMapSource, sampling: EnvSampling) -> Self {
        let (width, height) = (image.width, image.height);
        let pixels: Vec<Rgb> = image.pixels.iter().map(|&p| p * source.scale).collect();
        let mut weights = Vec::with_capacity(pixels.len());
        let mut power = 0.0f64;
        for (y, row) in pixels.chunks_exact(width).enumerate() {
            let sin_theta = (PI * (y as f32 + 0.5) / height as f32).sin();
            // The row's exact solid angle, for the power (2π/width per pixel).
            let (t0, t1) = (
                std::f64::consts::PI * y as f64 / height as f64,
                std::f64::consts::PI * (y + 1) as f64 / height as f64,
            );
            let band = (t0.cos() - t1.cos()) / width as f64;
            for &p in row {
                let l = luminance(p);
                weights.push(l * sin_theta);
                power += l as f64 * band;
            }
        }
        let rotation = Mat3::from_rotation_y(source.rotate_degrees.to_radians());
        EnvironmentMap {
            width,
            height,
            pixels,
            to_world: rotation,
            to_map: rotation.transpose(),
            distribution: PiecewiseConstant2D::new(&weights, width, height),
            sampling,
            // Σ L ΔΩ over the sphere (2π/width · band) / 4π.
            mean_luminance: (power * 2.0 * std::f64::consts::PI / (4.0 * std::f64::consts::PI))
                as f32,
            source,
        }
    }

    /// Width and height in pixels.
    pub fn resolution(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    /// Where the map came from and how it is placed.
    pub fn source(&self) -> &EnvMapSource {
        &self.source
    }

    /// The sampling strategy.
    pub fn sampling(&self) -> EnvSampling {
        self.sampling
    }

    /// Sets the sampling strategy.
    pub fn set_sampling(&mut self, sampling: EnvSampling) {
        self.sampling = sampling;
    }

    /// Whether every pixel is black.
    pub fn is_black(&self) -> bool {
        !(self.mean_luminance > 0.0)
    }

    /// The map's `(u, v) ∈ [0, 1)²` of the world direction `dir` (unit).
    pub fn uv(&self, dir: Vec3) -> Vec2 {
        let d = self.to_map * dir;
        let mut u = d.x.atan2(-d.z) / (2.0 * PI);
        if u < 0.0 {
            u += 1.0;
        }
        let v = d.y.clamp(-1.0, 1.0).acos() / PI;
        Vec2::new(u.min(BELOW_ONE), v)
    }

    /// The world direction (unit) of `(u, v)`.
    pub fn direction(&self, uv: Vec2) -> Vec3 {
        let (sin_t, cos_t) = (PI * uv.y).sin_cos();
        let (sin_p, cos_p) = (2.0 * PI * uv.x).sin_cos();
        let d = Vec3::new(sin_t * sin_p, cos_t, -sin_t * cos_p);
        self.to_world * d
    }

    fn pixel(&self, uv: Vec2) -> (usize, usize) {
        let x = ((uv.x * self.width as f32) as usize).min(self.width - 1);
        let y = ((uv.y * self.height as f32) as usize).min(self.height - 1);
        (x, y)
    }

    /// Radiance arriving along `-dir` (`dir` unit, pointing away from the scene): the
    /// nearest pixel.
    pub fn radiance(&self, dir: Vec3) -> Rgb {
        let (x, y) = self.pixel(self.uv(dir));
        self.pixels[y * self.width + x]
    }

    /// Power weight for light selection in a scene of bounding radius `radius`: that of
    /// a constant environment of the map's mean luminance over the sphere.
    pub fn power(&self, radius: f32) -> f32 {
        infinite_power(self.mean_luminance, radius)
    }

    /// A direction (unit, world) from `u`, with its radiance and solid-angle density
    /// (without the light choice). The radiance and density are those of the direction
    /// (as [`EnvironmentMap::radiance`] and [`EnvironmentMap::pdf`] give them), so that
    /// MIS sees the same values whichever strategy found it.
    pub fn sample(&self, u: Vec2) -> (Vec3, Rgb, f32) {
        let wi = match self.sampling {
            EnvSampling::Uniform => sample_uniform_sphere(u),
            EnvSampling::Importance => self.direction(self.distribution.sample(u).0),
        };
        (wi, self.radiance(wi), self.pdf(wi))
    }

    /// Solid-angle density of [`EnvironmentMap::sample`] in direction `dir` (unit).
    pub fn pdf(&self, dir: Vec3) -> f32 {
        match self.sampling {
            EnvSampling::Uniform => 1.0 / (4.0 * PI),
            EnvSampling::Importance => {
                let uv = self.uv(dir);
                let sin_theta = (PI * uv.y).sin();
                if !(sin_theta > 0.0) {
                    return 0.0;
                }
                let (x, y) = self.pixel(uv);
                self.distribution.pdf_cell(x, y) / (2.0 * PI * PI * sin_theta)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::chi2::{chi2_test_sphere, Chi2Config};
    use crate::testing::CHI2_TEST_COUNT;

    /// A map with a smooth sky, a dark lower half with black pixels, and a small sun of
    /// radiance `sun` (one pixel at 64 × 32).
    pub(crate) fn sun_sky(width: usize, height: usize, sun: f32) -> LatLongImage {
        let mut pixels = Vec::with_capacity(width * height);
        for y in 0..height {
            for x in 0..width {
                let (u, v) = (
                    (x as f32 + 0.5) / width as f32,
                    (y as f32 + 0.5) / height as f32,
                );
                let sky = if v < 0.5 {
                    Rgb::new(0.3, 0.5, 1.0) * (1.0 + (6.0 * u).sin() * 0.5)
                } else if (x + y).is_multiple_of(3) {
                    Rgb::ZERO
                } else {
                    Rgb::splat(0.1 * v)
                };
                let is_sun = x * 64 / width == 40 && y * 32 / height == 9;
                pixels.push(if is_sun {
                    Rgb::new(4.0, 3.0, 2.0) * sun
                } else {
                    sky
                });
            }
        }
        LatLongImage {
            width,
            height,
            pixels,
        }
    }

    fn map(rotate: f32, sampling: EnvSampling, sun: f32) -> EnvironmentMap {
        EnvironmentMap::new(
            sun_sky(64, 32, sun),
            EnvMapSource {
                path: PathBuf::from("sun.exr"),
                rotate_degrees: rotate,
                scale: 1.5,
            },
            sampling,
        )
    }

    /// The convention of the module header, point by point.
    #[test]
    fn lat_long_convention() {
        let m = map(0.0, EnvSampling::Importance, 100.0);
        let near = |a: Vec2, b: Vec2| (a - b).abs().max_element() < 1e-5;
        assert!(near(m.uv(-Vec3::Z), Vec2::new(0.0, 0.5)));
        assert!(near(m.uv(Vec3::X), Vec2::new(0.25, 0.5)));
        assert!(near(m.uv(Vec3::Z), Vec2::new(0.5, 0.5)));
        assert!(near(m.uv(-Vec3::X), Vec2::new(0.75, 0.5)));
        assert!(m.uv(Vec3::Y).y < 1e-6 && m.uv(-Vec3::Y).y > 1.0 - 1e-6);
        // Rotating by 90° about +y carries the map's +z (u = 1/2) to the world's +x.
        let r = map(90.0, EnvSampling::Importance, 100.0);
        assert!(near(r.uv(Vec3::X), Vec2::new(0.5, 0.5)));
        for i in 0..100 {
            let uv = Vec2::new(
                (i as f32 * 0.618).fract(),
                0.01 + 0.98 * (i as f32 * 0.377).fract(),
            );
            let d = r.direction(uv);
            assert!(near(r.uv(d), uv), "{uv} → {d} → {}", r.uv(d));
        }
    }

    /// The sampled directions follow `pdf`, for importance sampling (rotated and not)
    /// and for uniform sampling.
    #[test]
    fn chi2_environment_map_sampling_matches_its_pdf() {
        for (name, m) in [
            // A dim sun: the pdf's steps at pixel edges are integrated by quadrature,
            // whose error grows with the step's height.
            ("envmap_importance", map(0.0, EnvSampling::Importance, 5.0)),
            (
                "envmap_importance_rotated",
                map(37.0, EnvSampling::Importance, 5.0),
            ),
            ("envmap_uniform", map(0.0, EnvSampling::Uniform, 5.0)),
        ] {
            let out = chi2_test_sphere(
                name,
                &Chi2Config {
                    theta_res: 32,
                    phi_res: 64,
                    sample_count: 1_000_000,
                    // Pixel edges are steps of the pdf inside the cells.
                    integration_nodes: 41,
                    ..Default::default()
                },
                CHI2_TEST_COUNT,
                |_, u| {
                    let (wi, _, pdf) = m.sample(Vec2::from(u));
                    (pdf > 0.0).then_some(wi)
                },
                |wi| m.pdf(wi) as f64,
            );
            assert!(out.passed, "{}", out.report);
        }
    }

    /// sample, radiance and pdf agree: the sample carries the radiance and density of its
    /// direction; the pdf integrates to 1 over the sphere; and the estimator
    /// `radiance / pdf` of the map's integral ∫ L dω has the exact mean (within its
    /// standard error) under both strategies.
    #[test]
    fn environment_map_sample_eval_pdf_agree() {
        // The exact integral of the piecewise-constant map's luminance: Σ L ΔΩ.
        let img = sun_sky(64, 32, 100.0);
        let exact: f64 = img
            .pixels
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let y = (i / 64) as f64;
                let pi = std::f64::consts::PI;
                let band = (pi * y / 32.0).cos() - (pi * (y + 1.0) / 32.0).cos();
                1.5 * luminance(*p) as f64 * band * 2.0 * pi / 64.0
            })
            .sum();
        for sampling in [EnvSampling::Importance, EnvSampling::Uniform] {
            let m = map(23.0, sampling, 100.0);
            let n = 400_000;
            let (mut sum, mut sum_sq) = (0.0f64, 0.0f64);
            let (mut p_sum, mut p_sum_sq) = (0.0f64, 0.0f64);
            let mut state = 0x1234_5678_9abc_def0u64;
            let mut next = || {
                state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (state >> 40) as f32 / (1u64 << 24) as f32
            };
            for _ in 0..n {
                let u = Vec2::new(next(), next());
                let (wi, le, pdf) = m.sample(u);
                assert!((wi.length() - 1.0).abs() < 1e-4);
                assert_eq!(le, m.radiance(wi));
                assert_eq!(pdf, m.pdf(wi));
                if pdf > 0.0 {
                    let f = luminance(le) as f64 / pdf as f64;
                    sum += f;
                    sum_sq += f * f;
                }
                // ∫ pdf dω by uniform directions: mean of pdf · 4π.
                let d = sample_uniform_sphere(Vec2::new(next(), next()));
                let p = m.pdf(d) as f64 * 4.0 * std::f64::consts::PI;
                p_sum += p;
                p_sum_sq += p * p;
            }
            let mean = sum / n as f64;
            let se = ((sum_sq / n as f64 - mean * mean) / n as f64).sqrt();
            assert!(
                (mean - exact).abs() < 4.0 * se + 1e-9 * exact,
                "{sampling}: ∫L dω estimate {mean} ± {se}, exact {exact}"
            );
            let p_mean = p_sum / n as f64;
            let p_se = ((p_sum_sq / n as f64 - p_mean * p_mean).max(0.0) / n as f64).sqrt();
            assert!(
                (p_mean - 1.0).abs() < 4.0 * p_se + 1e-6,
                "{sampling}: the pdf integrates to {p_mean} ± {p_se}"
            );
        }
    }
}
