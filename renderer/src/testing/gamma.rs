//! Special functions for the chi-square test: `ln Γ` and the regularised upper
//! incomplete gamma function (the chi-square distribution's tail).

use std::f64::consts::{PI, TAU};

// ---- special functions ----------------------------------------------------------

/// `ln Γ(x)` for `x > 0` by the Lanczos approximation (g = 7, 9 terms),
/// with the reflection formula below 0.5.
pub fn ln_gamma(x: f64) -> f64 {
    const G: f64 = 7.0;
    const COEF: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        // Γ(x) Γ(1 - x) = π / sin(π x)
        (PI / (PI * x).sin()).abs().ln() - ln_gamma(1.0 - x)
    } else {
        let x = x - 1.0;
        let t = x + G + 0.5;
        let a = COEF
            .iter()
            .enumerate()
            .skip(1)
            .fold(COEF[0], |acc, (i, &c)| acc + c / (x + i as f64));
        0.5 * TAU.ln() + (x + 0.5) * t.ln() - t + a.ln()
    }
}

/// Relative accuracy targeted by the incomplete gamma evaluation.
const GAMMA_EPS: f64 = 1e-15;
/// Iteration cap of the series and the continued fraction.
const GAMMA_MAX_ITER: usize = 100_000;

/// Regularised upper incomplete gamma function `Q(a, x) = Γ(a, x) / Γ(a)`
/// for `a > 0`: series for `x < a + 1`, Lentz's continued fraction otherwise.
pub fn gamma_q(a: f64, x: f64) -> f64 {
    if a.is_nan() || x.is_nan() || a <= 0.0 {
        f64::NAN
    } else if x <= 0.0 {
        1.0
    } else if x.is_infinite() {
        0.0
    } else if x < a + 1.0 {
        1.0 - gamma_p_series(a, x)
    } else {
        gamma_q_continued_fraction(a, x)
    }
}

/// `ln(x^a e^-x / Γ(a))`, the common prefactor of both expansions.
fn gamma_prefactor_ln(a: f64, x: f64) -> f64 {
    a * x.ln() - x - ln_gamma(a)
}

/// Lower regularised gamma `P(a, x)` by its power series (for `x < a + 1`).
fn gamma_p_series(a: f64, x: f64) -> f64 {
    let mut ap = a;
    let mut term = 1.0 / a;
    let mut sum = term;
    for _ in 0..GAMMA_MAX_ITER {
        ap += 1.0;
        term *= x / ap;
        sum += term;
        if term.abs() < sum.abs() * GAMMA_EPS {
            break;
        }
    }
    (sum.ln() + gamma_prefactor_ln(a, x)).exp().min(1.0)
}

/// Upper regularised gamma `Q(a, x)` by the modified Lentz evaluation of its
/// continued fraction (for `x >= a + 1`).
fn gamma_q_continued_fraction(a: f64, x: f64) -> f64 {
    let tiny = f64::MIN_POSITIVE / GAMMA_EPS;
    let mut b = x + 1.0 - a;
    let mut c = 1.0 / tiny;
    let mut d = 1.0 / b;
    let mut h = d;
    for i in 1..GAMMA_MAX_ITER {
        let an = -(i as f64) * (i as f64 - a);
        b += 2.0;
        d = an * d + b;
        if d.abs() < tiny {
            d = tiny;
        }
        c = b + an / c;
        if c.abs() < tiny {
            c = tiny;
        }
        d = 1.0 / d;
        let delta = d * c;
        h *= delta;
        if (delta - 1.0).abs() < GAMMA_EPS {
            break;
        }
    }
    (gamma_prefactor_ln(a, x).exp() * h).clamp(0.0, 1.0)
}
