//! Chi-square goodness-of-fit harness for direction sampling routines.
//!
//! This follows the approach of Mitsuba 3's `chi2.py` and pbrt's sampling
//! tests: draw many directions from a sampler, histogram them on the unit
//! sphere, integrate the sampler's claimed solid-angle density over the same
//! cells, and compare the two with Pearson's chi-square test.
//!
//! * The sphere is split into `theta_res x phi_res` equal-area cells, uniform
//!   in `cos(theta)` over `[-1, 1]` (z is "up", `theta` is measured from `+z`)
//!   and uniform in `phi = atan2(y, x)` over `[0, 2 pi)`.
//! * Expected counts come from integrating the pdf over each cell with a
//!   composite Simpson rule in `(cos(theta), phi)`, where the solid-angle
//!   Jacobian is 1.
//! * One extra "absent" cell holds the samples for which the sampler returned
//!   `None`; its expected count is `sample_count * (1 - integral of the pdf)`.
//! * Cells with a small expected count are pooled, the statistic is turned into
//!   a p-value with the regularised upper incomplete gamma function, and the
//!   p-value is compared against a Šidák-corrected significance level.
//!
//! Samples that land in a cell where the pdf integrates to exactly zero, and
//! sampled directions that are NaN or not unit length, fail the test outright.

use super::gamma::gamma_q;
use glam::Vec3;
use std::f64::consts::TAU;
use std::fmt::Write as _;

/// Number of Simpson nodes per cell along each axis (odd, so that the composite
/// rule has an even number of sub-intervals).
const SIMPSON_NODES: usize = 9;

/// Largest accepted deviation of a sampled direction's length from 1.
const UNIT_TOLERANCE: f64 = 1e-3;

/// How many examples of each kind of bad value the report lists.
const MAX_EXAMPLES: usize = 5;

/// Settings of a chi-square test.
///
/// [`Default`] gives `theta_res` 20 (bins uniform in `cos(theta)` over
/// `[-1, 1]`), `phi_res` 40 (bins uniform in `phi` over `[0, 2 pi)`),
/// `sample_count` 500 000, `min_expected` 5.0, `significance` 0.01 and
/// `seed` 1.
#[derive(Debug, Clone, PartialEq)]
pub struct Chi2Config {
    /// Number of bins in `cos(theta)`, uniform over `[-1, 1]`. Must be > 0.
    pub theta_res: usize,
    /// Number of bins in `phi = atan2(y, x)`, uniform over `[0, 2 pi)`.
    /// Must be > 0.
    pub phi_res: usize,
    /// Number of samples drawn from the sampler.
    pub sample_count: usize,
    /// Cells whose expected count is below this are pooled together.
    pub min_expected: f64,
    /// Significance level of the whole test suite, before the Šidák
    /// correction for the number of tests.
    pub significance: f64,
    /// Seed of the deterministic random number generator (PCG32) feeding
    /// the sampler.
    pub seed: u64,
    /// Simpson nodes per cell and axis (odd, ≥ 3; default 9). Pdfs with
    /// discontinuities inside cells (the silhouette of a light) need more: the
    /// quadrature error of a step is of order one node spacing.
    pub integration_nodes: usize,
}

impl Default for Chi2Config {
    fn default() -> Self {
        Self {
            theta_res: 20,
            phi_res: 40,
            sample_count: 500_000,
            min_expected: 5.0,
            significance: 0.01,
            seed: 1,
            integration_nodes: SIMPSON_NODES,
        }
    }
}

/// Result of [`chi2_test_sphere`].
#[derive(Debug, Clone, PartialEq)]
pub struct Chi2Outcome {
    /// Pearson's chi-square statistic over the pooled cells.
    pub chi2: f64,
    /// Degrees of freedom: number of pooled cells minus one.
    pub dof: usize,
    /// Probability of a statistic at least as large as `chi2` if the sampler
    /// matched the pdf: `Q(dof / 2, chi2 / 2)`. NaN when `dof` is 0.
    pub p_value: f64,
    /// Šidák-corrected significance level the p-value must exceed:
    /// `1 - (1 - significance)^(1 / test_count)`.
    pub threshold: f64,
    /// Whether the test passed: `p_value > threshold`, no sample landed where
    /// the pdf integrates to zero, no sampled direction was invalid, the pdf
    /// returned no invalid value and there was at least one degree of freedom.
    pub passed: bool,
    /// Number of samples that landed in cells where the pdf integrates to
    /// exactly zero.
    pub zero_pdf_hits: usize,
    /// Human-readable summary; on failure it also holds the observed,
    /// expected and residual tables (theta rows x phi columns).
    pub report: String,
}

/// Runs the chi-square test of a direction sampler over the whole unit sphere.
///
/// `sample` receives three independent uniform numbers in `[0, 1)` (a 1D lobe
/// selector `uc` and a 2D `u`) and returns a unit direction or `None` (no
/// sample: counted as "absent", its probability mass `1 - ∫pdf` must then
/// match). `pdf` returns the solid-angle density of the sampler at a unit
/// direction (may integrate to less than 1 if the sampler can fail, e.g. BSDF
/// lobes with albedo < 1 or directions below the horizon returned as `None`).
/// `test_count` is the number of chi2 tests run in the whole suite, for the
/// Šidák correction: `threshold = 1 - (1 - significance)^(1 / test_count)`
/// (0 is treated as 1).
///
/// The pdf is integrated with a composite Simpson rule whose border nodes sit
/// a relative `1e-5` of a cell inside the cell, so a pdf that jumps exactly at
/// a cell border (e.g. at the horizon `cos(theta) = 0` when `theta_res` is
/// even) is integrated correctly whether it tests `z > 0` or `z >= 0`.
/// Support that does not align with cell borders is only resolved to the
/// accuracy of the 9 x 9 sub-samples per cell.
///
/// Cells where the pdf integrates to zero and nothing landed are ignored.
/// The others, the absent cell included, are sorted by expected count; all
/// those below `cfg.min_expected` are merged into one pooled cell, and if the
/// pooled cell is itself still below `cfg.min_expected` it is merged into the
/// smallest remaining cell, so that no samples are dropped. `dof` is the
/// number of cells left minus one.
///
/// On failure the report is also written to `target/chi2/<name>.txt` relative
/// to the current working directory (characters of `name` other than ASCII
/// letters, digits, `-`, `_` and `.` are replaced by `_`); IO errors are
/// ignored.
///
/// # Panics
///
/// Panics if `cfg.theta_res` or `cfg.phi_res` is 0.
pub fn chi2_test_sphere(
    name: &str,
    cfg: &Chi2Config,
    test_count: usize,
    mut sample: impl FnMut(f32, [f32; 2]) -> Option<Vec3>,
    pdf: impl Fn(Vec3) -> f64,
) -> Chi2Outcome {
    assert!(
        cfg.theta_res > 0 && cfg.phi_res > 0,
        "chi2 test '{name}': theta_res and phi_res must be positive"
    );
    let grid = Grid {
        theta_res: cfg.theta_res,
        phi_res: cfg.phi_res,
    };

    let hist = histogram(&grid, cfg, &mut sample);
    let integral = integrate_cells(&grid, cfg.integration_nodes, &pdf);

    let n = cfg.sample_count as f64;
    let expected: Vec<f64> = integral.cells.iter().map(|&v| v * n).collect();
    let total_integral: f64 = integral.cells.iter().sum();
    let absent_expected = (n * (1.0 - total_integral)).max(0.0);

    // Samples in cells where the pdf integrates to exactly zero.
    let mut zero_pdf_hits = 0usize;
    let mut zero_pdf_cells = Vec::new();
    for (i, (&obs, &exp)) in hist.cells.iter().zip(&expected).enumerate() {
        if exp == 0.0 && obs > 0 {
            zero_pdf_hits += obs as usize;
            zero_pdf_cells.push(i);
        }
    }

    // All supported cells plus the absent bin, as (expected, observed).
    let mut cells: Vec<(f64, f64)> = hist
        .cells
        .iter()
        .zip(&expected)
        .filter(|&(_, &exp)| exp > 0.0)
        .map(|(&obs, &exp)| (exp, obs as f64))
        .collect();
    cells.push((absent_expected, hist.absent as f64));
    let stats = pooled_chi2(cells, cfg.min_expected);

    let dof = stats.cell_count.saturating_sub(1);
    let p_value = if dof >= 1 {
        gamma_q(dof as f64 / 2.0, stats.chi2 / 2.0)
    } else {
        f64::NAN
    };
    let threshold = sidak_threshold(cfg.significance, test_count);
    let passed = p_value > threshold
        && zero_pdf_hits == 0
        && hist.invalid == 0
        && integral.invalid == 0
        && dof >= 1;

    // ---- report -------------------------------------------------------------
    let mut report = String::new();
    let verdict = if passed { "passed" } else { "FAILED" };
    let _ = writeln!(report, "chi2 test '{name}': {verdict}");
    let _ = writeln!(
        report,
        "  chi2 = {:.3}, dof = {dof}, p-value = {p_value:.6e}, threshold = {threshold:.6e} \
         (significance {} with Šidák correction over {} tests)",
        stats.chi2,
        cfg.significance,
        test_count.max(1)
    );
    let _ = writeln!(
        report,
        "  samples = {}, grid = {} x {} cells in (cos theta, phi) + 1 absent cell, seed = {}",
        cfg.sample_count, cfg.theta_res, cfg.phi_res, cfg.seed
    );
    let _ = writeln!(
        report,
        "  pdf integral = {total_integral:.6}, absent: observed {} expected {absent_expected:.1}; \
         {} cell(s) with expected < {} pooled together",
        hist.absent, stats.pooled, cfg.min_expected
    );
    if zero_pdf_hits > 0 {
        let list: Vec<String> = zero_pdf_cells
            .iter()
            .take(MAX_EXAMPLES)
            .map(|&i| grid.describe_cell(i))
            .collect();
        let _ = writeln!(
            report,
            "  FAILURE: {zero_pdf_hits} samples landed in {} cells where the pdf integrates to 0, e.g. {}",
            zero_pdf_cells.len(),
            list.join("; ")
        );
    }
    if hist.invalid > 0 {
        let _ = writeln!(
            report,
            "  FAILURE: {} sampled directions were NaN or not unit length (|len - 1| > {UNIT_TOLERANCE}), e.g. {}",
            hist.invalid,
            hist.invalid_examples.join("; ")
        );
    }
    if integral.invalid > 0 {
        let _ = writeln!(
            report,
            "  FAILURE: the pdf returned {} invalid values (NaN, infinite or negative), e.g. {}",
            integral.invalid,
            integral.invalid_examples.join("; ")
        );
    }
    if dof == 0 {
        let _ = writeln!(
            report,
            "  FAILURE: too few degrees of freedom (fewer than 2 cells after pooling)"
        );
    } else if p_value <= threshold {
        let _ = writeln!(
            report,
            "  FAILURE: p-value {p_value:.6e} is not above the threshold {threshold:.6e}"
        );
    }
    if !passed {
        let obs: Vec<f64> = hist.cells.iter().map(|&c| c as f64).collect();
        grid.write_table(&mut report, "observed", &obs, format_count);
        grid.write_table(&mut report, "expected", &expected, format_count);
        let residuals: Vec<String> = obs
            .iter()
            .zip(&expected)
            .map(|(&o, &e)| {
                if e > 0.0 {
                    format!("{:+.1}", (o - e) / e.sqrt())
                } else if o > 0.0 {
                    "!".to_string()
                } else {
                    ".".to_string()
                }
            })
            .collect();
        grid.write_rows(
            &mut report,
            "residuals (obs - exp) / sqrt(exp); '!' = samples where the pdf is 0, '.' = empty and pdf 0",
            &residuals,
        );
        write_failure_file(name, &report);
    }

    Chi2Outcome {
        chi2: stats.chi2,
        dof,
        p_value,
        threshold,
        passed,
        zero_pdf_hits,
        report,
    }
}

/// Pearson's chi-square test of `observed` counts against `expected` ones (same length,
/// cells with an expected count below 5 pooled), at `significance` Šidák-corrected for
/// `test_count` tests: the p-value, and whether it passed.
pub fn chi2_test_counts(
    expected: &[f64],
    observed: &[u64],
    significance: f64,
    test_count: usize,
) -> (f64, bool) {
    assert_eq!(
        expected.len(),
        observed.len(),
        "one expected count per cell"
    );
    let cells = expected.iter().zip(observed).map(|(&e, &o)| (e, o as f64));
    let stats = pooled_chi2(cells.collect(), 5.0);
    let dof = stats.cell_count.saturating_sub(1);
    if dof == 0 {
        return (f64::NAN, false);
    }
    let p_value = gamma_q(dof as f64 / 2.0, stats.chi2 / 2.0);
    (p_value, p_value > sidak_threshold(significance, test_count))
}

/// Šidák-corrected per-test significance level.
fn sidak_threshold(significance: f64, test_count: usize) -> f64 {
    let count = test_count.max(1) as f64;
    // 1 - (1 - s)^(1/n), computed without cancellation.
    -((-significance).ln_1p() / count).exp_m1()
}

/// Writes a failure report to `target/chi2/<name>.txt`, ignoring IO errors.
fn write_failure_file(name: &str, report: &str) {
    let file_name: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.') {
                c
            } else {
                '_'
            }
        })
        .collect();
    let file_name = if file_name.is_empty() || file_name.chars().all(|c| c == '.') {
        "unnamed".to_string()
    } else {
        file_name
    };
    let dir = std::path::Path::new("target").join("chi2");
    if std::fs::create_dir_all(&dir).is_ok() {
        let _ = std::fs::write(dir.join(format!("{file_name}.txt")), report);
    }
}

/// Formats a count or an expected frequency compactly.
fn format_count(v: f64) -> String {
    if v == 0.0 {
        "0".to_string()
    } else if v < 10.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.0}")
    }
}

// ---- grid ---------------------------------------------------------------------

/// The `(cos theta, phi)` grid; cell `i` is theta row `i / phi_res` and phi
/// column `i % phi_res`.
struct Grid {
    theta_res: usize,
    phi_res: usize,
}

impl Grid {
    /// Index of the cell holding the (non-zero, finite) direction `d`.
    fn cell_of(&self, d: Vec3) -> usize {
        let (x, y, z) = (f64::from(d.x), f64::from(d.y), f64::from(d.z));
        let len = (x * x + y * y + z * z).sqrt();
        let cos_theta = (z / len).clamp(-1.0, 1.0);
        let mut phi = y.atan2(x);
        if phi < 0.0 {
            phi += TAU;
        }
        let t =
            (((cos_theta + 1.0) * 0.5 * self.theta_res as f64) as usize).min(self.theta_res - 1);
        let p = ((phi / TAU * self.phi_res as f64) as usize).min(self.phi_res - 1);
        t * self.phi_res + p
    }

    /// `cos(theta)` range of theta row `t`.
    fn cos_range(&self, t: usize) -> (f64, f64) {
        let r = self.theta_res as f64;
        (2.0 * t as f64 / r - 1.0, 2.0 * (t + 1) as f64 / r - 1.0)
    }

    /// Human-readable position of cell `i`.
    fn describe_cell(&self, i: usize) -> String {
        let (t, p) = (i / self.phi_res, i % self.phi_res);
        let (lo, hi) = self.cos_range(t);
        let step = 360.0 / self.phi_res as f64;
        format!(
            "row {t} (cos theta {lo:+.3}..{hi:+.3}), col {p} (phi {:.1}..{:.1} deg)",
            p as f64 * step,
            (p + 1) as f64 * step
        )
    }

    /// Writes a numeric table (theta rows x phi columns).
    fn write_table(&self, out: &mut String, title: &str, values: &[f64], fmt: fn(f64) -> String) {
        let cells: Vec<String> = values.iter().map(|&v| fmt(v)).collect();
        self.write_rows(out, title, &cells);
    }

    /// Writes preformatted cells as a table, top row (cos theta = +1) first.
    fn write_rows(&self, out: &mut String, title: &str, cells: &[String]) {
        let width = cells.iter().map(String::len).max().unwrap_or(1);
        let _ = writeln!(
            out,
            "{title} (rows: cos theta from +1 down to -1; columns: phi from 0 to 2 pi):"
        );
        for t in (0..self.theta_res).rev() {
            let (lo, hi) = self.cos_range(t);
            let _ = write!(out, "  {lo:+.2}..{hi:+.2} |");
            for cell in &cells[t * self.phi_res..(t + 1) * self.phi_res] {
                let _ = write!(out, " {cell:>width$}");
            }
            out.push('\n');
        }
    }
}

/// Observed counts.
struct Histogram {
    cells: Vec<u64>,
    absent: u64,
    invalid: usize,
    invalid_examples: Vec<String>,
}

/// Draws `cfg.sample_count` samples and bins them.
fn histogram(
    grid: &Grid,
    cfg: &Chi2Config,
    sample: &mut impl FnMut(f32, [f32; 2]) -> Option<Vec3>,
) -> Histogram {
    let mut hist = Histogram {
        cells: vec![0; grid.theta_res * grid.phi_res],
        absent: 0,
        invalid: 0,
        invalid_examples: Vec::new(),
    };
    let mut rng = Pcg32::new(cfg.seed);
    for _ in 0..cfg.sample_count {
        let uc = rng.next_f32();
        let u = [rng.next_f32(), rng.next_f32()];
        match sample(uc, u) {
            None => hist.absent += 1,
            Some(d) => {
                let (x, y, z) = (f64::from(d.x), f64::from(d.y), f64::from(d.z));
                let len = (x * x + y * y + z * z).sqrt();
                // Written so that NaN and infinities count as invalid.
                if (len - 1.0).abs() <= UNIT_TOLERANCE {
                    hist.cells[grid.cell_of(d)] += 1;
                } else {
                    hist.invalid += 1;
                    if hist.invalid_examples.len() < MAX_EXAMPLES {
                        hist.invalid_examples
                            .push(format!("uc = {uc}, u = {u:?} -> {d} (len {len})"));
                    }
                }
            }
        }
    }
    hist
}

/// Integrals of the pdf over the cells.
struct CellIntegrals {
    cells: Vec<f64>,
    invalid: usize,
    invalid_examples: Vec<String>,
}

/// Relative inward offset of the Simpson nodes that lie on cell borders.
///
/// A pdf that jumps exactly at a cell border (the horizon `cos theta = 0`, a
/// pole, `phi = 0`) is then integrated with the value of the cell's own side
/// instead of mixing in the neighbour's value at the border. The quadrature
/// error this introduces is of order `BORDER_NUDGE` times the variation of the
/// pdf across the cell, far below the statistical resolution of the test.
const BORDER_NUDGE: f64 = 1e-5;

/// Simpson nodes of `cells` equal cells over `[lo, lo + cells * width]`,
/// `SIMPSON_NODES` per cell, with the border nodes nudged inwards. The cell
/// borders are computed from integer indices so that e.g. the horizon is
/// exactly `cos theta = 0`.
fn cell_nodes(cells: usize, n: usize, border: impl Fn(usize) -> f64) -> Vec<f64> {
    let m = n - 1;
    let mut nodes = Vec::with_capacity(cells * n);
    for c in 0..cells {
        let (lo, hi) = (border(c), border(c + 1));
        let delta = BORDER_NUDGE * (hi - lo);
        nodes.extend((0..n).map(|k| {
            if k == 0 {
                lo + delta
            } else if k == m {
                hi - delta
            } else {
                lo + (hi - lo) * k as f64 / m as f64
            }
        }));
    }
    nodes
}

/// Integrates `pdf` over every cell with a composite Simpson rule in
/// `(cos theta, phi)` using `SIMPSON_NODES` nodes per axis and cell.
fn integrate_cells(grid: &Grid, n: usize, pdf: &impl Fn(Vec3) -> f64) -> CellIntegrals {
    // Odd node count: an even number of sub-intervals per cell and axis.
    let n = (n.max(3) - 1) / 2 * 2 + 1;
    let m = n - 1;
    let (nt, np) = (grid.theta_res, grid.phi_res);
    let z_nodes: Vec<(f64, f64)> = cell_nodes(nt, n, |t| ((2 * t) as f64 - nt as f64) / nt as f64)
        .into_iter()
        .map(|z| (z, (1.0 - z * z).max(0.0).sqrt()))
        .collect();
    let phi_nodes: Vec<(f64, f64)> = cell_nodes(np, n, |p| TAU * p as f64 / np as f64)
        .into_iter()
        .map(|phi| (phi.cos(), phi.sin()))
        .collect();
    // Simpson weights 1, 4, 2, 4, ..., 4, 1 times h / 3.
    let weights: Vec<f64> = (0..n)
        .map(|k| {
            if k == 0 || k == m {
                1.0
            } else if k % 2 == 1 {
                4.0
            } else {
                2.0
            }
        })
        .collect();
    let h_z = 2.0 / (nt * m) as f64;
    let h_phi = TAU / (np * m) as f64;
    let scale = (h_z / 3.0) * (h_phi / 3.0);

    let mut out = CellIntegrals {
        cells: Vec::with_capacity(nt * np),
        invalid: 0,
        invalid_examples: Vec::new(),
    };
    let mut values = vec![0.0; n * n];
    for row_nodes in z_nodes.chunks_exact(n) {
        for col_nodes in phi_nodes.chunks_exact(n) {
            for (row, &(z, sin_theta)) in values.chunks_exact_mut(n).zip(row_nodes) {
                for (v, &(cos_phi, sin_phi)) in row.iter_mut().zip(col_nodes) {
                    let d = Vec3::new(
                        (sin_theta * cos_phi) as f32,
                        (sin_theta * sin_phi) as f32,
                        z as f32,
                    );
                    let f = pdf(d);
                    *v = if f.is_finite() && f >= 0.0 {
                        f
                    } else {
                        out.invalid += 1;
                        if out.invalid_examples.len() < MAX_EXAMPLES {
                            out.invalid_examples.push(format!("pdf({d}) = {f}"));
                        }
                        0.0
                    };
                }
            }
            let mut sum = 0.0;
            for (row, &wz) in values.chunks_exact(n).zip(&weights) {
                let row_sum: f64 = row.iter().zip(&weights).map(|(&v, &w)| v * w).sum();
                sum += wz * row_sum;
            }
            out.cells.push(sum * scale);
        }
    }
    out
}

/// Chi-square statistic after pooling.
struct PooledStats {
    chi2: f64,
    cell_count: usize,
    pooled: usize,
}

/// Pools the cells (given as `(expected, observed)`) whose expected count is
/// below `min_expected` and computes Pearson's statistic.
///
/// Cells with both counts zero carry no information and are dropped. The
/// remaining cells are sorted by expected count; all those below
/// `min_expected` are merged into one pooled cell, and if that pooled cell is
/// still below `min_expected` it is merged into the smallest regular cell, so
/// that no mass is discarded and no cell has a tiny expected count.
fn pooled_chi2(mut cells: Vec<(f64, f64)>, min_expected: f64) -> PooledStats {
    cells.retain(|&(e, o)| e > 0.0 || o > 0.0);
    cells.sort_by(|a, b| a.0.total_cmp(&b.0));
    let split = cells.partition_point(|&(e, _)| e < min_expected);
    let (small, regular) = cells.split_at(split);
    let mut merged: Vec<(f64, f64)> = regular.to_vec();
    if !small.is_empty() {
        let pool = small
            .iter()
            .fold((0.0, 0.0), |acc, &(e, o)| (acc.0 + e, acc.1 + o));
        match merged.first_mut() {
            Some(first) if pool.0 < min_expected => {
                first.0 += pool.0;
                first.1 += pool.1;
            }
            _ => merged.push(pool),
        }
    }
    let chi2 = merged
        .iter()
        .map(|&(e, o)| {
            let diff = o - e;
            if e > 0.0 {
                diff * diff / e
            } else {
                f64::INFINITY
            }
        })
        .sum();
    PooledStats {
        chi2,
        cell_count: merged.len(),
        pooled: small.len(),
    }
}

// ---- random numbers -------------------------------------------------------------

/// Minimal PCG32 (XSH RR 64/32) generator, initialised as in pbrt / pcg-c.
struct Pcg32 {
    state: u64,
    inc: u64,
}

impl Pcg32 {
    const MULT: u64 = 0x5851_f42d_4c95_7f2d;
    const DEFAULT_STREAM: u64 = 0xda3e_39cb_94b9_5bdb;

    /// Generator on the default stream.
    fn new(seed: u64) -> Self {
        Self::with_stream(seed, Self::DEFAULT_STREAM)
    }

    /// Generator seeded like pcg-c's `pcg32_srandom(seed, stream)`.
    fn with_stream(seed: u64, stream: u64) -> Self {
        let mut rng = Self {
            state: 0,
            inc: (stream << 1) | 1,
        };
        rng.next_u32();
        rng.state = rng.state.wrapping_add(seed);
        rng.next_u32();
        rng
    }

    fn next_u32(&mut self) -> u32 {
        let old = self.state;
        self.state = old.wrapping_mul(Self::MULT).wrapping_add(self.inc);
        let xorshifted = (((old >> 18) ^ old) >> 27) as u32;
        let rot = (old >> 59) as u32;
        xorshifted.rotate_right(rot)
    }

    /// Uniform float in `[0, 1)` from the top 24 bits.
    fn next_f32(&mut self) -> f32 {
        (self.next_u32() >> 8) as f32 * (1.0 / (1u32 << 24) as f32)
    }
}

#[cfg(test)]
mod tests {
    use super::super::gamma::*;
    use super::*;
    use std::f32::consts::{FRAC_PI_2, FRAC_PI_4};
    use std::f64::consts::PI;

    /// Number of chi2 tests in this suite, for the Šidák correction.
    const TEST_COUNT: usize = 16;

    fn run(
        name: &str,
        sample: impl FnMut(f32, [f32; 2]) -> Option<Vec3>,
        pdf: impl Fn(Vec3) -> f64,
    ) -> Chi2Outcome {
        run_with(name, &Chi2Config::default(), sample, pdf)
    }

    fn run_with(
        name: &str,
        cfg: &Chi2Config,
        sample: impl FnMut(f32, [f32; 2]) -> Option<Vec3>,
        pdf: impl Fn(Vec3) -> f64,
    ) -> Chi2Outcome {
        let out = chi2_test_sphere(name, cfg, TEST_COUNT, sample, pdf);
        println!(
            "{name}: chi2 = {:.2}, dof = {}, p = {:.6e}, threshold = {:.4e}, zero_pdf_hits = {}, passed = {}",
            out.chi2, out.dof, out.p_value, out.threshold, out.zero_pdf_hits, out.passed
        );
        out
    }

    fn uniform_sphere(u: [f32; 2]) -> Vec3 {
        let z = 1.0 - 2.0 * u[0];
        let r = (1.0 - z * z).max(0.0).sqrt();
        let phi = std::f32::consts::TAU * u[1];
        Vec3::new(r * phi.cos(), r * phi.sin(), z)
    }

    fn uniform_hemisphere(u: [f32; 2]) -> Vec3 {
        let z = u[0];
        let r = (1.0 - z * z).max(0.0).sqrt();
        let phi = std::f32::consts::TAU * u[1];
        Vec3::new(r * phi.cos(), r * phi.sin(), z)
    }

    /// Shirley-Chiu concentric mapping of the unit square to the unit disk.
    fn concentric_disk(u: [f32; 2]) -> (f32, f32) {
        let (x, y) = (2.0 * u[0] - 1.0, 2.0 * u[1] - 1.0);
        if x == 0.0 && y == 0.0 {
            return (0.0, 0.0);
        }
        let (r, theta) = if x.abs() > y.abs() {
            (x, FRAC_PI_4 * (y / x))
        } else {
            (y, FRAC_PI_2 - FRAC_PI_4 * (x / y))
        };
        (r * theta.cos(), r * theta.sin())
    }

    /// Malley's method: cosine-weighted hemisphere around +z.
    fn cosine_hemisphere(u: [f32; 2]) -> Vec3 {
        let (x, y) = concentric_disk(u);
        let z = (1.0 - x * x - y * y).max(0.0).sqrt();
        Vec3::new(x, y, z)
    }

    fn cosine_pdf(d: Vec3) -> f64 {
        if d.z > 0.0 {
            f64::from(d.z) / PI
        } else {
            0.0
        }
    }

    fn assert_close(actual: f64, expected: f64, rel: f64) {
        let err = (actual - expected).abs();
        assert!(
            err <= rel * expected.abs().max(1e-300),
            "got {actual:e}, expected {expected:e} (relative error {:e})",
            err / expected.abs()
        );
    }

    // (1)
    #[test]
    fn uniform_sphere_passes() {
        let out = run(
            "uniform_sphere",
            |_, u| Some(uniform_sphere(u)),
            |_| 1.0 / (4.0 * PI),
        );
        assert!(out.passed, "{}", out.report);
        assert_eq!(out.dof, 20 * 40 - 1);
        assert_eq!(out.zero_pdf_hits, 0);
        assert!(out.report.contains("uniform_sphere"));
    }

    // (2)
    #[test]
    fn cosine_hemisphere_passes() {
        let out = run(
            "cosine_hemisphere",
            |_, u| Some(cosine_hemisphere(u)),
            cosine_pdf,
        );
        assert!(out.passed, "{}", out.report);
        assert_eq!(out.dof, 20 * 40 / 2 - 1);
    }

    #[test]
    fn uniform_hemisphere_step_at_horizon_passes() {
        // The pdf jumps at the horizon, which is a cell border; both ways of
        // writing the test must integrate correctly.
        let strict = run(
            "uniform_hemisphere_z_gt_0",
            |_, u| Some(uniform_hemisphere(u)),
            |d| if d.z > 0.0 { 0.5 / PI } else { 0.0 },
        );
        assert!(strict.passed, "{}", strict.report);
        let inclusive = run(
            "uniform_hemisphere_z_ge_0",
            |_, u| Some(uniform_hemisphere(u)),
            |d| if d.z >= 0.0 { 0.5 / PI } else { 0.0 },
        );
        assert!(inclusive.passed, "{}", inclusive.report);
        assert_eq!(strict.dof, 20 * 40 / 2 - 1);
        assert_eq!(inclusive.dof, 20 * 40 / 2 - 1);
    }

    // (3)
    #[test]
    fn wrong_pdf_fails() {
        let name = "wrong_uniform_hemisphere_as_cosine";
        let path = std::path::Path::new("target/chi2").join(format!("{name}.txt"));
        let _ = std::fs::remove_file(&path);
        let out = run(name, |_, u| Some(uniform_hemisphere(u)), cosine_pdf);
        assert!(!out.passed);
        assert_eq!(out.zero_pdf_hits, 0);
        assert!(out.p_value < 1e-100, "p = {}", out.p_value);
        assert!(out.report.contains("observed") && out.report.contains("expected"));
        let written = std::fs::read_to_string(&path).expect("failure report written");
        assert_eq!(written, out.report);
    }

    // (4)
    #[test]
    fn sample_below_horizon_fails() {
        let out = run(
            "below_horizon",
            |uc, u| {
                let d = cosine_hemisphere(u);
                // 1% of the samples are mirrored below the horizon.
                Some(if uc < 0.01 {
                    Vec3::new(d.x, d.y, -d.z)
                } else {
                    d
                })
            },
            cosine_pdf,
        );
        assert!(!out.passed);
        assert!(out.zero_pdf_hits > 4000, "hits = {}", out.zero_pdf_hits);
        assert!(out.report.contains("pdf integrates to 0"));
    }

    #[test]
    fn single_stray_sample_fails() {
        // One single sample where the pdf is 0 is enough to fail.
        let mut first = true;
        let out = run(
            "single_stray_sample",
            |_, u| {
                let d = cosine_hemisphere(u);
                if std::mem::take(&mut first) {
                    Some(Vec3::new(d.x, d.y, -d.z.max(0.5)).normalize())
                } else {
                    Some(d)
                }
            },
            cosine_pdf,
        );
        assert!(!out.passed);
        assert_eq!(out.zero_pdf_hits, 1);
        assert!(out.p_value > out.threshold);
    }

    // (5)
    #[test]
    fn absent_samples_with_scaled_pdf_pass() {
        let out = run(
            "half_absent_scaled_pdf",
            |uc, u| (uc >= 0.5).then(|| cosine_hemisphere(u)),
            |d| 0.5 * cosine_pdf(d),
        );
        assert!(out.passed, "{}", out.report);
        assert_eq!(out.dof, 20 * 40 / 2);
    }

    // (5)
    #[test]
    fn absent_samples_with_full_pdf_fail() {
        let out = run(
            "half_absent_full_pdf",
            |uc, u| (uc >= 0.5).then(|| cosine_hemisphere(u)),
            cosine_pdf,
        );
        assert!(!out.passed);
        assert_eq!(out.zero_pdf_hits, 0);
        assert!(out.p_value < 1e-100, "p = {}", out.p_value);
    }

    #[test]
    fn invalid_samples_fail() {
        let out = run(
            "invalid_samples",
            |uc, u| {
                let d = uniform_sphere(u);
                if uc < 1e-4 {
                    Some(d * 1.01)
                } else if uc > 1.0 - 1e-4 {
                    Some(Vec3::NAN)
                } else {
                    Some(d)
                }
            },
            |_| 1.0 / (4.0 * PI),
        );
        assert!(!out.passed);
        assert!(out.p_value > out.threshold);
        assert!(out.report.contains("not unit length"), "{}", out.report);
    }

    #[test]
    fn sharp_phong_lobe_with_pooling_passes() {
        // cos^n lobe: most cells of the sphere have tiny expected counts and
        // get pooled.
        let n = 30.0f32;
        let out = run(
            "phong_lobe_n30",
            |_, u| {
                let z = u[0].powf(1.0 / (n + 1.0));
                let r = (1.0 - z * z).max(0.0).sqrt();
                let phi = std::f32::consts::TAU * u[1];
                Some(Vec3::new(r * phi.cos(), r * phi.sin(), z))
            },
            |d| {
                if d.z > 0.0 {
                    f64::from(n + 1.0) / TAU * f64::from(d.z).powf(f64::from(n))
                } else {
                    0.0
                }
            },
        );
        assert!(out.passed, "{}", out.report);
        assert!(out.report.contains("pooled"));
    }

    #[test]
    fn slightly_wrong_exponent_fails() {
        // The sampler draws a cos^1 lobe but the pdf claims a normalised
        // cos^1.1 lobe.
        let n = 1.1f64;
        let out = run(
            "cosine_as_cos_1.1",
            |_, u| Some(cosine_hemisphere(u)),
            |d| {
                if d.z > 0.0 {
                    (n + 1.0) / TAU * f64::from(d.z).powf(n)
                } else {
                    0.0
                }
            },
        );
        assert!(!out.passed);
        assert_eq!(out.zero_pdf_hits, 0);
    }

    #[test]
    fn deterministic_and_seeded() {
        let cfg = Chi2Config {
            sample_count: 20_000,
            ..Chi2Config::default()
        };
        let a = run_with(
            "seed_a",
            &cfg,
            |_, u| Some(uniform_sphere(u)),
            |_| 0.25 / PI,
        );
        let b = run_with(
            "seed_b",
            &cfg,
            |_, u| Some(uniform_sphere(u)),
            |_| 0.25 / PI,
        );
        assert_eq!(a.chi2, b.chi2);
        let other = Chi2Config { seed: 7, ..cfg };
        let c = run_with(
            "seed_c",
            &other,
            |_, u| Some(uniform_sphere(u)),
            |_| 0.25 / PI,
        );
        assert_ne!(a.chi2, c.chi2);
    }

    #[test]
    fn invalid_pdf_fails() {
        let cfg = Chi2Config {
            sample_count: 20_000,
            ..Chi2Config::default()
        };
        let out = run_with(
            "negative_pdf",
            &cfg,
            |_, u| Some(uniform_sphere(u)),
            |d| if d.z < -0.95 { -1.0 } else { 0.25 / PI },
        );
        assert!(!out.passed);
        assert!(out.report.contains("invalid values"));
    }

    #[test]
    fn sidak_threshold_values() {
        assert_close(sidak_threshold(0.01, 1), 0.01, 1e-12);
        assert_close(sidak_threshold(0.01, 0), 0.01, 1e-12);
        assert_close(sidak_threshold(0.01, 10), 1.0 - 0.99f64.powf(0.1), 1e-12);
    }

    #[test]
    fn pooling_keeps_all_mass() {
        let cells = vec![
            (100.0, 100.0),
            (1.0, 3.0),
            (2.0, 0.0),
            (0.0, 0.0),
            (50.0, 45.0),
        ];
        let stats = pooled_chi2(cells, 5.0);
        // The pool (3, 3) is below 5 and is merged into (50, 45) -> (53, 48).
        assert_eq!(stats.cell_count, 2);
        assert_eq!(stats.pooled, 2);
        assert_close(stats.chi2, 25.0 / 53.0, 1e-12);

        let cells = vec![(100.0, 100.0), (3.0, 3.0), (4.0, 9.0)];
        let stats = pooled_chi2(cells, 5.0);
        // The pool (7, 12) is big enough to stand alone.
        assert_eq!(stats.cell_count, 2);
        assert_close(stats.chi2, 25.0 / 7.0, 1e-12);
    }

    #[test]
    fn pcg32_reference_sequence() {
        // pcg-c's pcg32-demo with pcg32_srandom(42, 54).
        let mut rng = Pcg32::with_stream(42, 54);
        let expected = [
            0xa15c_02b7u32,
            0x7b47_f409,
            0xba1d_3330,
            0x83d2_f293,
            0xbfa4_784b,
            0xcbed_606e,
        ];
        for e in expected {
            assert_eq!(rng.next_u32(), e);
        }
        let mut rng = Pcg32::new(1);
        for _ in 0..10_000 {
            let v = rng.next_f32();
            assert!((0.0..1.0).contains(&v));
        }
    }

    // (6)
    #[test]
    fn ln_gamma_values() {
        assert!(ln_gamma(1.0).abs() < 1e-14);
        assert!(ln_gamma(2.0).abs() < 1e-14);
        assert_close(ln_gamma(0.5), 0.5 * PI.ln(), 1e-13);
        assert_close(ln_gamma(10.0), 362_880f64.ln(), 1e-13);
        assert_close(ln_gamma(100.0), 359.134_205_369_575_4, 1e-13);
        assert_close(ln_gamma(3.7), 1.428_072_326_665_388_3, 1e-13);
        assert_close(ln_gamma(0.1), 2.252_712_651_734_205_5, 1e-13);
    }

    // (6)
    #[test]
    fn gamma_q_exponential_case() {
        // Q(1, x) = exp(-x): series for x < 2, continued fraction above.
        for x in [1e-3, 0.1, 0.5, 1.0, 1.9, 2.0, 5.0, 10.0, 30.0, 100.0] {
            assert_close(gamma_q(1.0, x), (-x).exp(), 1e-12);
        }
        // Q(2, x) = (1 + x) exp(-x).
        for x in [0.3, 2.9, 3.1, 20.0] {
            assert_close(gamma_q(2.0, x), (1.0 + x) * (-x).exp(), 1e-12);
        }
        assert_eq!(gamma_q(3.0, 0.0), 1.0);
        assert_eq!(gamma_q(3.0, f64::INFINITY), 0.0);
        assert!(gamma_q(0.0, 1.0).is_nan());
    }

    // (6)
    #[test]
    fn gamma_q_erfc_case() {
        // Q(1/2, x) = erfc(sqrt(x)).
        let cases = [
            (0.01, 0.887_537_083_981_715_2),
            (0.25, 0.479_500_122_186_953_5),
            (1.0, 0.157_299_207_050_285_13),
            (4.0, 0.004_677_734_981_047_265),
            (9.0, 2.209_049_699_858_543_8e-5),
        ];
        for (x, erfc) in cases {
            assert_close(gamma_q(0.5, x), erfc, 1e-11);
        }
    }

    // (6)
    #[test]
    fn gamma_q_integer_order_matches_poisson_sum() {
        // Q(n, x) = exp(-x) * sum_{k < n} x^k / k!.
        for n in [3usize, 7, 50] {
            for x in [0.5f64, 2.0, 6.0, 10.0, 45.0, 60.0] {
                let mut term = (-x).exp();
                let mut sum = 0.0;
                for k in 0..n {
                    sum += term;
                    term *= x / (k + 1) as f64;
                }
                assert_close(gamma_q(n as f64, x), sum, 1e-10);
            }
        }
    }

    // (6)
    #[test]
    fn chi2_table_values() {
        // (dof, chi2, upper tail probability); the tail values are exact for
        // the rounded table quantiles.
        let cases = [
            (1, 3.841, 0.050_013_683_763_956_71),
            (1, 6.635, 0.009_999_419_574_042_519),
            (2, 5.991, 0.050_011_615_026_579_09),
            (3, 1.0, 0.801_251_956_901_200_9),
            (5, 0.5, 0.992_123_293_232_629_7),
            (7, 30.0, 9.495_972_508_134_202e-5),
            (10, 18.307, 0.050_000_589_091_398_12),
            (10, 23.209, 0.010_000_865_814_740_757),
            (20, 31.41, 0.050_005_239_202_315_165),
            (100, 124.342, 0.050_000_715_769_971_775),
            (799, 799.0, 0.493_346_710_440_547_45),
            (799, 900.0, 0.007_265_752_289_389_533_5),
            (1000, 1074.679, 0.050_000_986_595_392_385),
        ];
        for (dof, chi2, p) in cases {
            assert_close(gamma_q(f64::from(dof) / 2.0, chi2 / 2.0), p, 1e-9);
        }
        // Rounded textbook value.
        assert!((gamma_q(5.0, 18.307 / 2.0) - 0.05).abs() < 1e-5);
    }
}
