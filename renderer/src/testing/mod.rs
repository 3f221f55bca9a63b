//! Support for statistical tests (used by the unit tests, the integration tests and the
//! benchmarks): the chi-square harness, and z-tests on rendered images.

pub mod chi2;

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

    /// z-score of the difference of two images' means.
    pub fn z_against(&self, other: &ImageStats) -> f64 {
        let se = (self.standard_error().powi(2) + other.standard_error().powi(2)).sqrt();
        (self.mean() - other.mean()) / se.max(1e-30)
    }
}
