//! Image error metrics against a reference, for speed-against-error studies.
//!
//! All metrics work on the channel average `(R+G+B)/3` of each pixel. When the reference
//! carries its own variance image (a rendered reference is noisy too), its expected
//! contribution is removed from the squared errors: `E[(x − r)²] = (x − μ)² + Var(r)`.
//!
//! - `rmse`: sqrt(mean (x − r)²).
//! - `relmse`: mean of (x − r)² / (r² + ε), ε = [`REL_EPSILON`], after dropping the largest
//!   [`TRIM_FRACTION`] of the per-pixel values (a few fireflies would otherwise dominate).
//! - `mape`: mean |x − r| / (r + ε).

use crate::film::RgbImage;

/// ε of the relative metrics (avoids dividing by zero in black pixels).
pub const REL_EPSILON: f64 = 1e-2;
/// Fraction of the largest per-pixel relative errors dropped from relMSE.
pub const TRIM_FRACTION: f64 = 0.001;

/// Errors of an image against a reference.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct ErrorMetrics {
    /// Mean of the image.
    pub mean: f64,
    /// Mean of the reference.
    pub reference_mean: f64,
    /// 100·(mean − reference mean)/reference mean.
    pub mean_difference_percent: f64,
    /// Root mean squared error.
    pub rmse: f64,
    /// Relative mean squared error (trimmed).
    pub relmse: f64,
    /// Mean absolute percentage error (as a fraction).
    pub mape: f64,
}

fn grey(c: glam::Vec3) -> f64 {
    c.element_sum() as f64 / 3.0
}

/// Why two images cannot be compared.
#[derive(Debug, thiserror::Error)]
#[error("images differ in size: {0}x{1} vs {2}x{3}")]
pub struct SizeMismatch(pub u32, pub u32, pub u32, pub u32);

/// The metrics of `image` against `reference` (whose variance image, if any, is used).
pub fn compare(image: &RgbImage, reference: &RgbImage) -> Result<ErrorMetrics, SizeMismatch> {
    compare_pixels(&image.pixels, reference, (image.width, image.height))
}

/// As [`compare`], for raw pixels of size `(w, h)`.
pub fn compare_pixels(
    pixels: &[glam::Vec3],
    reference: &RgbImage,
    (w, h): (u32, u32),
) -> Result<ErrorMetrics, SizeMismatch> {
    if (w, h) != (reference.width, reference.height) {
        return Err(SizeMismatch(w, h, reference.width, reference.height));
    }
    let n = pixels.len().max(1) as f64;
    let var = |i: usize| reference.variance.as_ref().map_or(0.0, |v| grey(v[i]));
    let (mut se, mut ae, mut rel) = (0.0, 0.0, Vec::with_capacity(pixels.len()));
    let (mut m, mut mr) = (0.0, 0.0);
    for (i, (x, r)) in pixels.iter().zip(&reference.pixels).enumerate() {
        let (x, r) = (grey(*x), grey(*r));
        m += x;
        mr += r;
        let d2 = (x - r) * (x - r) - var(i);
        se += d2;
        ae += (x - r).abs() / (r.abs() + REL_EPSILON);
        rel.push(d2 / (r * r + REL_EPSILON));
    }
    rel.sort_by(|a, b| a.total_cmp(b));
    let keep = ((rel.len() as f64) * (1.0 - TRIM_FRACTION)).ceil() as usize;
    let kept = &rel[..keep.min(rel.len())];
    let (m, mr) = (m / n, mr / n);
    Ok(ErrorMetrics {
        mean: m,
        reference_mean: mr,
        mean_difference_percent: 100.0 * (m - mr) / mr.abs().max(1e-30),
        rmse: (se / n).max(0.0).sqrt(),
        relmse: (kept.iter().sum::<f64>() / kept.len().max(1) as f64).max(0.0),
        mape: ae / n,
    })
}

/// A least-squares line `y = a + b·x` with the standard error of the slope.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct LineFit {
    /// Intercept.
    pub intercept: f64,
    /// Slope.
    pub slope: f64,
    /// Standard error of the slope.
    pub slope_se: f64,
    /// Half-width of the 95 % confidence interval of the slope (Student t).
    pub slope_ci95: f64,
    /// Points used.
    pub points: usize,
}

/// Fits `y = a + b·x` by ordinary least squares.
pub fn fit_line(x: &[f64], y: &[f64]) -> Option<LineFit> {
    let n = x.len();
    if n < 3 || y.len() != n {
        return None;
    }
    let nf = n as f64;
    let (mx, my) = (x.iter().sum::<f64>() / nf, y.iter().sum::<f64>() / nf);
    let sxx: f64 = x.iter().map(|v| (v - mx).powi(2)).sum();
    let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    if sxx <= 0.0 {
        return None;
    }
    let slope = sxy / sxx;
    let intercept = my - slope * mx;
    let resid: f64 = x
        .iter()
        .zip(y)
        .map(|(a, b)| (b - intercept - slope * a).powi(2))
        .sum();
    let slope_se = (resid / (nf - 2.0) / sxx).sqrt();
    Some(LineFit {
        intercept,
        slope,
        slope_se,
        slope_ci95: student_t_975(n - 2) * slope_se,
        points: n,
    })
}

/// The 97.5 % quantile of Student's t with `dof` degrees of freedom (table, then normal).
fn student_t_975(dof: usize) -> f64 {
    const T: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
        2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
        2.052, 2.048, 2.045, 2.042,
    ];
    match dof {
        0 => f64::INFINITY,
        d if d <= 30 => T[d - 1],
        _ => 1.96,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    fn img(v: &[f32]) -> RgbImage {
        RgbImage {
            width: v.len() as u32,
            height: 1,
            pixels: v.iter().map(|&x| Vec3::splat(x)).collect(),
            variance: None,
            metadata: vec![],
        }
    }

    #[test]
    fn metrics_of_known_images() {
        let r = img(&[1.0, 1.0, 1.0, 1.0]);
        let x = img(&[1.0, 1.0, 1.0, 3.0]);
        let m = compare(&x, &r).unwrap();
        assert!((m.mean - 1.5).abs() < 1e-12 && (m.mean_difference_percent - 50.0).abs() < 1e-9);
        assert!((m.rmse - 1.0).abs() < 1e-12);
        assert!((m.mape - 2.0 / 1.01 / 4.0).abs() < 1e-12);
        // The trim drops the single worst pixel of four (ceil(4·0.999) = 4 keeps all).
        assert!((m.relmse - 4.0 / 1.01 / 4.0).abs() < 1e-12);
        assert!(compare(&img(&[1.0]), &r).is_err());
    }

    #[test]
    fn reference_noise_is_subtracted() {
        let mut r = img(&[1.0, 1.0]);
        r.variance = Some(vec![Vec3::splat(0.25); 2]);
        let x = img(&[1.5, 0.5]);
        assert!(compare(&x, &r).unwrap().rmse.abs() < 1e-12);
    }

    #[test]
    fn line_fit_recovers_a_slope() {
        let x: Vec<f64> = (0..10).map(|i| i as f64).collect();
        let y: Vec<f64> = x
            .iter()
            .map(|v| 2.0 - 0.5 * v + if (*v as i32) % 2 == 0 { 0.01 } else { -0.01 })
            .collect();
        let f = fit_line(&x, &y).unwrap();
        assert!((f.slope + 0.5).abs() < 0.01 && f.slope_ci95 < 0.01);
    }
}
