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

#[test]
fn sample_agrees_with_eval_and_pdf() {
    for (name, bsdf) in bsdfs() {
        for theta in [0.0, 30.0, 60.0, 89.0, 120.0] {
            let wo = wo_at(theta);
            for i in 0..2000 {
                let u = Vec2::new(
                    (i as f32 * 0.754_877_7).fract(),
                    (i as f32 * 0.569_840_3).fract(),
                );
                let Some(s) = bsdf.sample(wo, 0.5, u) else {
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
            }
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
    let mut sampler =
        crate::sampler::PixelSampler::new(crate::sampler::SamplerKind::Independent, 3, 0, 0, 0);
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
