//! Statistical tests of every BSDF: chi-square goodness of fit of `sample` against `pdf`,
//! sample/eval/pdf consistency, reciprocity and energy conservation.

use super::*;
use crate::testing::chi2::{chi2_test_sphere, Chi2Config};
use crate::testing::CHI2_TEST_COUNT;

fn wo_at(theta_deg: f32) -> Vec3 {
    let t = theta_deg.to_radians();
    Vec3::new(t.sin(), 0.0, t.cos())
}

fn bsdfs() -> Vec<(&'static str, Bsdf)> {
    vec![
        (
            "diffuse",
            Bsdf::Diffuse(Diffuse {
                reflectance: Rgb::splat(0.8),
            }),
        ),
        (
            "conductor_a0.1",
            Bsdf::Conductor(RoughConductor {
                f0: Rgb::splat(0.9),
                alpha: 0.1,
            }),
        ),
        (
            "conductor_a0.3",
            Bsdf::Conductor(RoughConductor {
                f0: Rgb::new(0.95, 0.64, 0.54),
                alpha: 0.3,
            }),
        ),
        (
            "glossy",
            Bsdf::Glossy(Glossy {
                diffuse: Diffuse {
                    reflectance: Rgb::new(0.5, 0.3, 0.2),
                },
                specular: RoughConductor {
                    f0: Rgb::splat(0.3),
                    alpha: 0.2,
                },
            }),
        ),
        (
            "conductor_a0.8",
            Bsdf::Conductor(RoughConductor {
                f0: Rgb::splat(1.0),
                alpha: 0.8,
            }),
        ),
    ]
}

#[test]
fn chi2_sample_matches_pdf() {
    for (name, bsdf) in bsdfs() {
        for theta in [10.0, 50.0, 80.0] {
            let wo = wo_at(theta);
            let cfg = Chi2Config {
                // Narrow lobes need finer cells.
                theta_res: 40,
                phi_res: 80,
                ..Default::default()
            };
            let out = chi2_test_sphere(
                &format!("{name}_theta{theta}"),
                &cfg,
                CHI2_TEST_COUNT,
                |uc, u| bsdf.sample(wo, uc, Vec2::from(u)).map(|s| s.wi),
                |wi| bsdf.pdf(wo, wi) as f64,
            );
            assert!(out.passed, "{}", out.report);
        }
    }
}

/// Independent reference values of the lobes, in f64, written from the textbook formulas
/// in forms other than the implementation's (Walter et al. 2007; Heitz 2014), so that a
/// mistake in the implementation is not repeated here.
mod reference {
    use glam::DVec3;
    use std::f64::consts::PI;

    /// GGX `D(wm) = α² / (π ((α² - 1) cos²θm + 1)²)`.
    pub fn d(alpha: f64, wm: DVec3) -> f64 {
        let a2 = alpha * alpha;
        let c2 = wm.z * wm.z;
        let k = (a2 - 1.0) * c2 + 1.0;
        a2 / (PI * k * k)
    }

    /// Smith's `Λ(w) = (√(1 + α² tan²θ) - 1) / 2`, from the sine and cosine.
    pub fn lambda(alpha: f64, w: DVec3) -> f64 {
        let c = w.z;
        let s2 = w.x * w.x + w.y * w.y;
        ((1.0 + alpha * alpha * s2 / (c * c)).sqrt() - 1.0) / 2.0
    }

    /// Smith's `G1(w) = 2 cos θ / (cos θ + √(α² + (1 - α²) cos²θ))`.
    pub fn g1(alpha: f64, w: DVec3) -> f64 {
        let c = w.z;
        2.0 * c / (c + (alpha * alpha + (1.0 - alpha * alpha) * c * c).sqrt())
    }

    /// Schlick's Fresnel.
    pub fn schlick(f0: f64, cos: f64) -> f64 {
        f0 + (1.0 - f0) * (1.0 - cos).powi(5)
    }

    /// The rough conductor's `f = F·D·G2 / (4 cos θo cos θi)`, height-correlated `G2`.
    pub fn conductor_f(f0: f64, alpha: f64, wo: DVec3, wi: DVec3) -> f64 {
        let wm = (wo + wi).normalize();
        let g2 = 1.0 / (1.0 + lambda(alpha, wo) + lambda(alpha, wi));
        schlick(f0, wo.dot(wm)) * d(alpha, wm) * g2 / (4.0 * wo.z * wi.z)
    }

    /// Density of reflecting `wo` about a visible normal: `G1(wo) D(wm) / (4 cos θo)`.
    pub fn conductor_pdf(alpha: f64, wo: DVec3, wi: DVec3) -> f64 {
        let wm = (wo + wi).normalize();
        g1(alpha, wo) * d(alpha, wm) / (4.0 * wo.z)
    }
}

fn dvec(v: Vec3) -> glam::DVec3 {
    glam::DVec3::new(v.x as f64, v.y as f64, v.z as f64)
}

/// `f` and `pdf` of a two-sided reflective BSDF at (wo, wi), from [`reference`] (per
/// channel for `f`); `None` for the delta lobes.
fn reference_f_pdf(bsdf: &Bsdf, wo: Vec3, wi: Vec3) -> Option<([f64; 3], f64)> {
    let (wo, wi) = if wo.z < 0.0 {
        (
            dvec(wo) * glam::DVec3::new(1.0, 1.0, -1.0),
            dvec(wi) * glam::DVec3::new(1.0, 1.0, -1.0),
        )
    } else {
        (dvec(wo), dvec(wi))
    };
    let cosine = wi.z / std::f64::consts::PI;
    let conductor = |c: &RoughConductor| {
        let a = c.alpha as f64;
        (
            c.f0.to_array()
                .map(|f0| reference::conductor_f(f0 as f64, a, wo, wi)),
            reference::conductor_pdf(a, wo, wi),
        )
    };
    match bsdf {
        Bsdf::Diffuse(d) => Some((
            d.reflectance
                .to_array()
                .map(|r| r as f64 / std::f64::consts::PI),
            cosine,
        )),
        Bsdf::Conductor(c) => Some(conductor(c)),
        Bsdf::Glossy(g) => {
            let (fs, ps) = conductor(&g.specular);
            let kd = g.diffuse.reflectance.to_array();
            let p = glossy_specular_probability(g);
            Some((
                [0, 1, 2].map(|c| fs[c] + kd[c] as f64 / std::f64::consts::PI),
                p * ps + (1.0 - p) * cosine,
            ))
        }
        Bsdf::Mirror(_) | Bsdf::Dielectric(_) => None,
    }
}

/// The glossy BSDF's lobe-selection probability as documented: the specular lobe's share
/// of the two albedos' luminance, kept in [0.1, 0.9].
fn glossy_specular_probability(g: &Glossy) -> f64 {
    let lum = |c: Rgb| 0.2126 * c.x as f64 + 0.7152 * c.y as f64 + 0.0722 * c.z as f64;
    let (s, d) = (lum(g.specular.f0), lum(g.diffuse.reflectance));
    (s / (s + d)).clamp(0.1, 0.9)
}

#[test]
fn sample_agrees_with_eval_and_pdf() {
    // The lobe-selection number is drawn at random, so that both lobes of the glossy BSDF
    // are sampled. `sample` builds its f and pdf by calling `eval` and `pdf`, so comparing
    // with those alone would compare them with themselves: both are also checked against
    // the independent lobe formulas of `reference`.
    let mut sampler = crate::sampler::PixelSampler::new(
        crate::sampler::SamplerKind::Independent,
        11,
        (0, 0),
        0,
        1,
    );
    // The implementation evaluates in f32 at directions near grazing (θo = 89°), where
    // 1/cos amplifies rounding: the worst relative difference from the f64 reference is
    // 5e-5 on these samples; 1e-3 (the tolerance of the checks above) leaves a factor 20.
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-3 * a.abs().max(b.abs()).max(1e-3);
    for (name, bsdf) in bsdfs() {
        let mut lobes = [0u32; 2];
        for theta in [0.0, 30.0, 60.0, 89.0, 120.0] {
            let wo = wo_at(theta);
            for _ in 0..2000 {
                let uc = sampler.next_1d();
                let u = sampler.next_2d();
                let Some(s) = bsdf.sample(wo, uc, u) else {
                    continue;
                };
                let pdf = bsdf.pdf(wo, s.wi);
                let f = bsdf.eval(wo, s.wi);
                assert!(
                    (pdf - s.pdf).abs() <= 1e-3 * pdf.max(1.0),
                    "{name}: pdf {pdf} vs {}",
                    s.pdf
                );
                assert!(
                    (f - s.f).abs().max_element() <= 1e-3 * f.max_element().max(1.0),
                    "{name}"
                );
                let w = s.weight();
                let expect = f * s.wi.z.abs() / pdf;
                assert!((w - expect).abs().max_element() <= 1e-3 * expect.max_element().max(1.0));
                let (rf, rpdf) = reference_f_pdf(&bsdf, wo, s.wi).expect("a non-delta BSDF");
                assert!(
                    close(s.pdf as f64, rpdf),
                    "{name} θ={theta} wi {}: pdf {} vs reference {rpdf}",
                    s.wi,
                    s.pdf
                );
                for c in 0..3 {
                    assert!(
                        close(s.f[c] as f64, rf[c]),
                        "{name} θ={theta} wi {}: f {} vs reference {rf:?}",
                        s.wi,
                        s.f
                    );
                }
                // Which lobe the glossy BSDF took: its direction is the one that lobe
                // samples from `u` (in the upper frame).
                if let Bsdf::Glossy(g) = &bsdf {
                    let up = Vec3::new(wo.x, wo.y, wo.z.abs());
                    let wi_up = Vec3::new(s.wi.x, s.wi.y, s.wi.z * wo.z.signum());
                    let specular = (uc as f64) < glossy_specular_probability(g);
                    let lobe = if specular {
                        g.specular.sample(up, u).map(|t| t.wi)
                    } else {
                        g.diffuse.sample(up, u).map(|t| t.wi)
                    };
                    assert_eq!(lobe, Some(wi_up), "{name}: uc {uc} chose the other lobe");
                    lobes[specular as usize] += 1;
                }
            }
        }
        if matches!(bsdf, Bsdf::Glossy(_)) {
            // Both lobes were sampled (the specular one with probability 0.47 here).
            assert!(
                lobes[0] > 1000 && lobes[1] > 1000,
                "{name}: lobes {lobes:?}"
            );
        }
    }
}

#[test]
fn reciprocity() {
    for (name, bsdf) in bsdfs() {
        for i in 0..500 {
            let a = crate::math::sample_uniform_sphere(Vec2::new(
                (i as f32 * 0.618_034).fract(),
                (i as f32 * 0.414_213_6).fract(),
            ));
            let b = crate::math::sample_uniform_sphere(Vec2::new(
                (i as f32 * 0.732_050_8).fract(),
                (i as f32 * 0.236_068).fract(),
            ));
            let (fab, fba) = (bsdf.eval(a, b), bsdf.eval(b, a));
            assert!(
                (fab - fba).abs().max_element() <= 1e-4 * fab.max_element().max(1.0),
                "{name}: {fab} {fba}"
            );
        }
    }
}

/// Mean of `f·cos/pdf` over `n` samples with its standard error.
fn albedo(bsdf: &Bsdf, wo: Vec3, n: u32) -> (f64, f64) {
    let mut sampler = crate::sampler::PixelSampler::new(
        crate::sampler::SamplerKind::Independent,
        3,
        (0, 0),
        0,
        1,
    );
    let (mut s, mut s2) = (0.0f64, 0.0f64);
    for _ in 0..n {
        let uc = sampler.next_1d();
        let u = sampler.next_2d();
        let w = bsdf
            .sample(wo, uc, u)
            .map_or(0.0, |s| s.weight().max_element() as f64);
        s += w;
        s2 += w * w;
    }
    let mean = s / n as f64;
    let var = (s2 / n as f64 - mean * mean).max(0.0);
    (mean, (var / n as f64).sqrt())
}

#[test]
fn energy_is_conserved() {
    let n = 200_000;
    for (name, bsdf) in bsdfs() {
        for theta in [0.0, 45.0, 70.0] {
            let (mean, se) = albedo(&bsdf, wo_at(theta), n);
            assert!(
                mean <= 1.0 + 4.0 * se,
                "{name} θ={theta}: albedo {mean} ± {se}"
            );
        }
    }
    // The Lambertian albedo is exactly its reflectance.
    let (mean, se) = albedo(&bsdfs()[0].1, wo_at(30.0), n);
    assert!((mean - 0.8).abs() < 4.0 * se + 1e-6, "{mean} ± {se}");
}

/// Standard errors allowed in the GGX z-tests below.
const GGX_Z: f64 = 4.5;

/// Relative tolerance of a GGX value evaluated in f32 against the same value in f64: about
/// 40 rounded f32 operations (unit roundoff 6e-8) bound the relative error by ~2.4e-6 (4e-8
/// is measured on the cases below); 1e-5 leaves a factor 4, and is far below the size of any
/// formula error (the Fresnel term alone is 20 % of f off the specular direction).
const GGX_REL: f64 = 1e-5;

fn conductor(f0: f32, alpha: f32) -> RoughConductor {
    RoughConductor {
        f0: Rgb::splat(f0),
        alpha,
    }
}

#[test]
fn ggx_at_normal_incidence_is_f0_over_four_pi_alpha_squared() {
    // ωo = ωi = n: the half vector is n, D(n) = 1/(π α²), Λ(n) = 0 so G(n, n) = 1, and
    // F(cos 0) = F0: f = F0·D·G / (4 cos θo cos θi) = F0 / (4π α²).
    let n = Vec3::Z;
    for alpha in [0.05f32, 0.2, 0.5, 1.0] {
        let f0 = Rgb::new(0.95, 0.64, 0.54);
        let c = RoughConductor { f0, alpha };
        let f = c.eval(n, n);
        for ch in 0..3 {
            let expected = f0[ch] as f64 / (4.0 * std::f64::consts::PI * (alpha as f64).powi(2));
            let got = f[ch] as f64;
            assert!(
                (got - expected).abs() <= GGX_REL * expected,
                "α {alpha} channel {ch}: f {got} vs F0/(4π α²) = {expected}"
            );
        }
    }
}

#[test]
fn ggx_off_specular_matches_values_computed_by_hand() {
    // α = 0.4, F0 = 0.2; ωo at θ 70°, φ 0°; ωi at θ 60°, φ 160° (not in one plane with n).
    let (alpha, f0) = (0.4f64, 0.2f64);
    let dir = |theta: f64, phi: f64| {
        let (t, p) = (theta.to_radians(), phi.to_radians());
        glam::DVec3::new(t.sin() * p.cos(), t.sin() * p.sin(), t.cos())
    };
    let (wo, wi) = (dir(70.0, 0.0), dir(60.0, 160.0));
    let wm = (wo + wi).normalize();
    // D in the implementation's tan² form here (the reference module uses the other).
    let cos2m = wm.z * wm.z;
    let tan2m = (1.0 - cos2m) / cos2m;
    let d = 1.0
        / (std::f64::consts::PI
            * alpha
            * alpha
            * cos2m
            * cos2m
            * (1.0 + tan2m / (alpha * alpha)).powi(2));
    let lambda =
        |theta: f64| ((1.0 + (alpha * theta.to_radians().tan()).powi(2)).sqrt() - 1.0) / 2.0;
    let (lo, li) = (lambda(70.0), lambda(60.0));
    let g = 1.0 / (1.0 + lo + li);
    let cos_d = wo.dot(wm);
    let fresnel = f0 + (1.0 - f0) * (1.0 - cos_d).powi(5);
    let f = fresnel * d * g / (4.0 * wo.z * wi.z);
    // The same numbers from an independent Python evaluation of these formulas.
    let python = [
        (d, 0.713_992_321_140_943),
        (lo, 0.242_930_203_193_086_67),
        (li, 0.108_276_253_029_821_91),
        (fresnel, 0.240_001_242_359_674_35),
        (f, 0.185_397_399_807_589_35),
    ];
    for (i, (mine, theirs)) in python.iter().enumerate() {
        assert!(
            (mine - theirs).abs() < 1e-12,
            "term {i}: {mine} vs {theirs}"
        );
    }
    // And the two D and Λ forms agree.
    assert!((reference::d(alpha, wm) - d).abs() < 1e-12 * d);
    assert!((reference::lambda(alpha, wo) - lo).abs() < 1e-12);
    let c = conductor(f0 as f32, alpha as f32);
    let got = c.eval(wo.as_vec3(), wi.as_vec3()).x as f64;
    assert!(
        (got - f).abs() <= GGX_REL * f,
        "f {got} vs {f} (D {d}, Λo {lo}, Λi {li}, F {fresnel})"
    );
    // Reciprocal, and the implementation's density is the visible-normal one.
    let back = c.eval(wi.as_vec3(), wo.as_vec3()).x as f64;
    assert!((back - f).abs() <= GGX_REL * f);
    let pdf = c.pdf(wo.as_vec3(), wi.as_vec3()) as f64;
    let expected_pdf = reference::conductor_pdf(alpha, wo, wi);
    assert!(
        (pdf - expected_pdf).abs() <= GGX_REL * expected_pdf,
        "{pdf} vs {expected_pdf}"
    );
}

/// `∫ eval(ωo, ωi) cos θi dωi` over the hemisphere by the midpoint rule on an `n` × `2n`
/// grid in (cos θi, φi), where dω = d(cos θ) dφ.
fn ggx_albedo_quadrature(c: &RoughConductor, wo: Vec3, n: usize) -> f64 {
    let mut sum = 0.0f64;
    for i in 0..n {
        let mu = (i as f64 + 0.5) / n as f64;
        let s = (1.0 - mu * mu).sqrt();
        for j in 0..2 * n {
            let phi = std::f64::consts::PI * (j as f64 + 0.5) / n as f64;
            let wi = Vec3::new((s * phi.cos()) as f32, (s * phi.sin()) as f32, mu as f32);
            sum += c.eval(wo, wi).x as f64 * mu;
        }
    }
    sum * (1.0 / n as f64) * (std::f64::consts::PI / n as f64)
}

#[test]
fn ggx_albedo_quadrature_matches_the_sampled_albedo() {
    for (f0, alpha, theta) in [
        (0.9f32, 0.3f32, 40.0f32),
        (0.5, 0.6, 70.0),
        (1.0, 0.15, 10.0),
    ] {
        let c = conductor(f0, alpha);
        let wo = wo_at(theta);
        // The quadrature's error, estimated from the grid halved (midpoint rule: the
        // finer grid's error is about a third of the difference).
        let fine = ggx_albedo_quadrature(&c, wo, 1024);
        let coarse = ggx_albedo_quadrature(&c, wo, 512);
        let quad_err = (fine - coarse).abs();
        let (mc, se) = albedo(&Bsdf::Conductor(c), wo, 400_000);
        assert!(
            (fine - mc).abs() <= GGX_Z * se + quad_err,
            "F0 {f0} α {alpha} θ {theta}: quadrature {fine} (± {quad_err:.1e}) vs sampled {mc} ± {se:.1e}"
        );
        // The test has power: the albedo is well inside (0, 1) and resolved.
        assert!(se < 1e-2 * mc && fine > 0.3, "{fine} {mc} {se}");
    }
}

#[test]
fn smooth_white_ggx_reflects_nearly_everything_at_normal_incidence() {
    // F0 = 1: only masking and shadowing lose energy, and at α = 0.05 they barely do.
    let (mean, se) = albedo(&Bsdf::Conductor(conductor(1.0, 0.05)), Vec3::Z, 100_000);
    assert!(
        mean + GGX_Z * se >= 0.98,
        "albedo {mean} ± {se} is below 0.98 by more than {GGX_Z} standard errors"
    );
}

#[test]
fn mirror_reflects_exactly() {
    let m = Bsdf::Mirror(Rgb::splat(0.9));
    let wo = Vec3::new(0.3, -0.2, 0.9).normalize();
    let s = m.sample(wo, 0.3, Vec2::new(0.1, 0.2)).unwrap();
    assert!(s.specular && (s.wi - Vec3::new(-wo.x, -wo.y, wo.z)).length() < 1e-6);
    assert!((s.weight() - Rgb::splat(0.9)).abs().max_element() < 1e-6);
    assert_eq!(m.pdf(wo, s.wi), 0.0);
    assert_eq!(m.eval(wo, s.wi), Rgb::ZERO);
}

#[test]
fn dielectric_splits_by_fresnel_and_obeys_snell() {
    let eta = 1.5;
    let g = Bsdf::Dielectric(SmoothDielectric { eta });
    for theta in [0.0f32, 30.0, 60.0, 85.0] {
        for side in [1.0f32, -1.0] {
            let t = theta.to_radians();
            let wo = Vec3::new(t.sin(), 0.0, side * t.cos());
            let fr = fresnel::dielectric(wo.z, eta);
            let refl = g.sample(wo, fr * 0.5, Vec2::ZERO).unwrap();
            assert!(!refl.transmission && (refl.pdf - fr).abs() < 1e-6);
            assert!((refl.weight() - Rgb::ONE).abs().max_element() < 1e-5);
            if fr < 1.0 {
                let tr = g.sample(wo, fr + (1.0 - fr) * 0.5, Vec2::ZERO).unwrap();
                assert!(tr.transmission && tr.wi.z * wo.z < 0.0);
                // Snell: n_o sin θo = n_i sin θi.
                let (n_o, n_i) = if side > 0.0 { (1.0, eta) } else { (eta, 1.0) };
                let sin_o = (1.0 - wo.z * wo.z).sqrt();
                let sin_i = (1.0 - tr.wi.z * tr.wi.z).sqrt();
                assert!((n_o * sin_o - n_i * sin_i).abs() < 1e-5, "θ={theta}");
                // Radiance throughput 1/η² with η the ratio entered.
                let rel = n_i / n_o;
                assert!((tr.weight().x - 1.0 / (rel * rel)).abs() < 1e-5);
            }
        }
    }
}
