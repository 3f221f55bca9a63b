//! Support for statistical tests (used by the unit tests, the integration tests and the
//! benchmarks): the chi-square harness, and z-tests on rendered images.

pub mod chi2;
mod gamma;

/// A deterministic stream of uniform numbers in [0, 1) (splitmix64, top 24 bits), for
/// tests that want random inputs without a dependency; the field is the state (the seed).
pub struct Uniform(pub u64);

impl Uniform {
    /// The next number.
    #[allow(clippy::should_implement_trait)]
    pub fn next(&mut self) -> f32 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        ((z ^ (z >> 31)) >> 40) as f32 / (1u64 << 24) as f32
    }
}

/// Number of chi-square tests in the whole suite, for the Šidák correction of each test's
/// significance level: keep it at least the number of `chi2_test_sphere` calls.
pub const CHI2_TEST_COUNT: usize = 24;

/// Mean, standard error and per-pixel data of a rendered image, for tests whose pass
/// criterion is derived from the measured variance.
#[derive(Clone, Debug)]
pub struct ImageStats {
    /// Per-pixel mean luminance-free channel average `(R+G+B)/3`.
    pub pixel_mean: Vec<f64>,
    /// Per-pixel variance of that mean.
    pub pixel_var: Vec<f64>,
}

impl ImageStats {
    /// Channel-averaged statistics of a film.
    pub fn of(film: &crate::film::Film) -> ImageStats {
        let mean = film.mean();
        let var = film.variance_of_mean();
        ImageStats {
            pixel_mean: mean.iter().map(|c| c.element_sum() as f64 / 3.0).collect(),
            // Var((R+G+B)/3) ≤ (var R + var G + var B)/3 (equality for perfect correlation,
            // which is the conservative bound).
            pixel_var: var.iter().map(|c| c.element_sum() as f64 / 3.0).collect(),
        }
    }

    /// Mean over all pixels.
    pub fn mean(&self) -> f64 {
        self.pixel_mean.iter().sum::<f64>() / self.pixel_mean.len() as f64
    }

    /// Standard error of [`ImageStats::mean`] (pixels are independent).
    pub fn standard_error(&self) -> f64 {
        let n = self.pixel_var.len() as f64;
        (self.pixel_var.iter().sum::<f64>()).sqrt() / n
    }

    /// Mean over the pixels `(x, y)` of an image `width` wide for which `inside` holds,
    /// and the variance of that mean.
    pub fn region(&self, width: u32, inside: impl Fn(u32, u32) -> bool) -> (f64, f64) {
        let (mut m, mut v, mut n) = (0.0, 0.0, 0usize);
        for (i, (pm, pv)) in self.pixel_mean.iter().zip(&self.pixel_var).enumerate() {
            let (x, y) = (i as u32 % width, i as u32 / width);
            if inside(x, y) {
                m += pm;
                v += pv;
                n += 1;
            }
        }
        let n = n.max(1) as f64;
        (m / n, v / (n * n))
    }

    /// z-score of the difference of two images' means.
    pub fn z_against(&self, other: &ImageStats) -> f64 {
        let se = (self.standard_error().powi(2) + other.standard_error().powi(2)).sqrt();
        (self.mean() - other.mean()) / se.max(1e-30)
    }
}

/// Irradiance at the point straight below the centre of a square Lambertian emitter of
/// half-side `half`, radiance `le`, at height `h`, parallel to the receiver:
/// E = π·Le·F, F the form factor of four corner rectangles (Howell's catalogue, C-11).
pub fn square_light_irradiance(half: f64, h: f64, le: f64) -> f64 {
    let (x, y) = (half / h, half / h);
    let (sx, sy) = ((1.0 + x * x).sqrt(), (1.0 + y * y).sqrt());
    let corner =
        (x / sx * (y / sx).atan() + y / sy * (x / sy).atan()) / (2.0 * std::f64::consts::PI);
    std::f64::consts::PI * le * 4.0 * corner
}

/// The scene text of a diffuse floor (albedo `rho`) under a square emitter (half-side
/// `half`, height `h`, radiance `le`), seen straight down through a narrow camera: the
/// pixels show radiance ρ·E/π (see [`square_light_irradiance`]).
pub fn square_light_scene(half: f64, h: f64, le: f64, rho: f64, spp: u32) -> String {
    format!(
        r#"
        version = 1
        [render]
        resolution = [8, 8]
        spp = {spp}
        max_depth = 2
        sampler = "independent"
        [camera]
        look_from = [0, {cam}, 0]
        look_at = [0, 0, 0]
        up = [0, 0, -1]
        fov = 0.2
        [materials.floor]
        type = "diffuse"
        reflectance = {rho}
        [materials.black]
        type = "diffuse"
        reflectance = 0
        [[shapes]]
        type = "quad"
        corners = [[-10, 0, 10], [10, 0, 10], [10, 0, -10], [-10, 0, -10]]
        material = "floor"
        [[shapes]]
        type = "quad"
        corners = [[-{half}, {h}, -{half}], [{half}, {h}, -{half}], [{half}, {h}, {half}], [-{half}, {h}, {half}]]
        material = "black"
        emission = [{le}, {le}, {le}]
        "#,
        cam = 0.5 * h
    )
}
