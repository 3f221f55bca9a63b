//! Camera motion and deformation against analytic images: a panning camera over a static
//! strip, a camera yawing about its eye (rotations interpolated as rotations, as the README
//! promises), and a mesh deforming through three key shapes at non-linear offsets, with and
//! without `key_times`.
//!
//! Every scene is an emitter of radiance 1 on black, traced one segment deep, so a sample is
//! 1 or 0: a pixel column's mean is a Bernoulli proportion whose standard error follows from
//! the expected coverage itself, and each column is z-tested against it.

use crate::common;

use common::{AccelKind, EngineKind};
use rstest::rstest;

use common::{render_on, scene};
use renderer::film::Film;
use renderer::scene::{load_scene_str, Scene};
use renderer::testing::ImageStats;

/// Standard errors allowed per column, as a two-sided significance level: a column fails
/// when its count of lit samples is as unlikely under the exact binomial law as a normal
/// deviate beyond 4.5 standard errors (probability 6.8e-6). The binomial law rather than
/// its normal approximation, because columns at the edge of a blur expect only a few lit
/// samples. The file makes at most 512 column tests: a false failure anywhere in it has
/// probability below 0.4 %.
const Z_MAX: f64 = 4.5;
/// erfc(Z_MAX / √2).
const ALPHA: f64 = 6.795e-6;

/// Two-sided p-value of `k` successes in `n` Bernoulli trials of probability `p` ∈ (0, 1):
/// twice the smaller tail, summed exactly (the pmf by its ratio recurrence, in logs).
fn binomial_p_value(k: u64, n: u64, p: f64) -> f64 {
    let ratio = (p / (1.0 - p)).ln();
    let mut log_pmf = n as f64 * (1.0 - p).ln();
    let (mut lower, mut upper) = (0.0, 0.0);
    for j in 0..=n {
        let pmf = log_pmf.exp();
        if j <= k {
            lower += pmf;
        }
        if j >= k {
            upper += pmf;
        }
        log_pmf += ((n - j) as f64 / (j + 1) as f64).ln() + ratio;
    }
    (2.0 * f64::min(lower, upper)).min(1.0)
}

#[test]
fn binomial_p_value_matches_known_tails() {
    // Ten fair coins: P(no heads) = P(all heads) = 1/1024.
    assert!((binomial_p_value(0, 10, 0.5) - 2.0 / 1024.0).abs() < 1e-12);
    assert!((binomial_p_value(10, 10, 0.5) - 2.0 / 1024.0).abs() < 1e-12);
    // P(X ≤ 1) for n = 10, p = 0.5 is 11/1024.
    assert!((binomial_p_value(1, 10, 0.5) - 22.0 / 1024.0).abs() < 1e-12);
    assert_eq!(binomial_p_value(5, 10, 0.5), 1.0);
    // Many trials: close to the normal tail at 4.5 standard errors (within the skew).
    let (n, p) = (1_000_000u64, 0.3);
    let k = (n as f64 * p + Z_MAX * (n as f64 * p * (1.0 - p)).sqrt()).round() as u64;
    let pv = binomial_p_value(k, n, p);
    assert!(pv > 0.5 * ALPHA && pv < 2.0 * ALPHA, "{pv}");
}

/// Checks every pixel column of `film` against `expected(px)`, the expected fraction of the
/// column's samples that see the emitter (the same in every row of the column).
fn assert_columns(film: &Film, spp: u32, what: &str, expected: impl Fn(u32) -> f64) {
    let st = ImageStats::of(film);
    let (w, h) = film.resolution();
    let n = (h * spp) as u64;
    for px in 0..w {
        let e = expected(px);
        let m = (0..h)
            .map(|py| st.pixel_mean[(py * w + px) as usize])
            .sum::<f64>()
            / h as f64;
        // Every sample is 0 or 1: the column holds a whole number of lit samples.
        let lit = (m * n as f64).round();
        assert!(
            (lit - m * n as f64).abs() < 1e-2,
            "{what}: column {px}: {m}"
        );
        if e <= 0.0 || e >= 1.0 {
            // Nothing or everything covered at every time: exact.
            assert_eq!(m, e, "{what}: column {px}");
        } else {
            let se = (e * (1.0 - e) / n as f64).sqrt();
            let p = binomial_p_value(lit as u64, n, e);
            assert!(
                p >= ALPHA,
                "{what}: column {px}: {m:.4} ± {se:.4}, expected {e:.4} (z {:.1}, p {p:.1e}, \
                 limit {ALPHA:.1e} = {Z_MAX} standard errors)",
                (m - e) / se
            );
        }
    }
}

/// Mean of `f` over [a, b] by the midpoint rule on `n` points.
fn average(a: f64, b: f64, n: usize, f: impl Fn(f64) -> f64) -> f64 {
    (0..n)
        .map(|i| f(a + (b - a) * (i as f64 + 0.5) / n as f64))
        .sum::<f64>()
        / n as f64
}

// --- a camera looking straight down at the plane z = 0 ---

/// Vertical field of view of the top views, degrees; the camera is 10 units above the plane.
const TOP_FOV: f64 = 5.0;
const TOP_RES: (u32, u32) = (64, 8);

/// Half the image width on the plane z = 0.
fn top_half_width() -> f64 {
    10.0 * (0.5 * TOP_FOV).to_radians().tan() * TOP_RES.0 as f64 / TOP_RES.1 as f64
}

/// The plane interval [a, b] (relative to the camera's axis) that pixel column `px` sees.
fn top_column(px: u32) -> (f64, f64) {
    let hw = top_half_width();
    let a = -hw + 2.0 * hw * px as f64 / TOP_RES.0 as f64;
    (a, a + 2.0 * hw / TOP_RES.0 as f64)
}

/// The render settings and a camera 10 units above z = 0 looking down (image right = +x);
/// `camera_extra` adds camera keys.
fn top_view(spp: u32, camera_extra: &str) -> String {
    format!(
        r#"
        version = 1
        [render]
        resolution = [{w}, {h}]
        spp = {spp}
        max_depth = 1
        sampler = "independent"
        [camera]
        look_from = [0, 0, 10]
        look_at = [0, 0, 0]
        up = [0, 1, 0]
        fov = {TOP_FOV}
        {camera_extra}
        "#,
        w = TOP_RES.0,
        h = TOP_RES.1,
    )
}

/// Fraction of t ∈ [t0, t1] for which `lo + (o0 + (o1 - o0)·s) ≤ x ≤ hi + (o0 + (o1 - o0)·s)`,
/// s = (t - t0)/(t1 - t0): the time a point x is inside an interval [lo, hi] that moves by a
/// linearly varying offset, as a length of time (not a fraction).
fn covered_time(x: f64, (lo, hi): (f64, f64), (t0, t1): (f64, f64), (o0, o1): (f64, f64)) -> f64 {
    // Inside while x - hi ≤ offset(t) ≤ x - lo.
    let (omin, omax) = (x - hi, x - lo);
    if o1 == o0 {
        return if (omin..=omax).contains(&o0) {
            t1 - t0
        } else {
            0.0
        };
    }
    // offset(t) = o0 + (o1 - o0)(t - t0)/(t1 - t0): solve for both bounds.
    let at = |o: f64| t0 + (o - o0) / (o1 - o0) * (t1 - t0);
    let (ta, tb) = if o1 > o0 {
        (at(omin), at(omax))
    } else {
        (at(omax), at(omin))
    };
    (tb.min(t1) - ta.max(t0)).max(0.0)
}

/// Fraction of the shutter [0, 1] in which x is inside [lo, hi] moved by the piecewise-linear
/// offset through `(times[k], offsets[k])`.
fn piecewise_coverage(x: f64, strip: (f64, f64), times: &[f64], offsets: &[f64]) -> f64 {
    (0..times.len() - 1)
        .map(|k| {
            covered_time(
                x,
                strip,
                (times[k], times[k + 1]),
                (offsets[k], offsets[k + 1]),
            )
        })
        .sum()
}

#[rstest]
fn panning_camera_blurs_a_static_strip_into_its_coverage(
    #[values(EngineKind::Path, EngineKind::Wavefront)] engine: EngineKind,
    #[values(AccelKind::Embree, AccelKind::Bvh)] accel: AccelKind,
) {
    // The camera slides by `pan` along +x over the shutter; the strip [x0, x0 + width] stays.
    // Seen from the camera, the strip moves by -pan: column px, which sees the plane interval
    // [a, b] + pan·t at time t, is lit while the strip holds that point.
    let (x0, width, pan) = (-0.6, 0.5, 1.3);
    let spp = 256;
    let s = scene(&format!(
        r#"
        {view}
        [[shapes]]
        type = "quad"
        corners = [[{x0}, -3, 0], [{x1}, -3, 0], [{x1}, 3, 0], [{x0}, 3, 0]]
        emission = [1, 1, 1]
        "#,
        view = top_view(
            spp,
            &format!(
                "motion = [{{ look_from = [0, 0, 10], look_at = [0, 0, 0] }}, \
                 {{ look_from = [{pan}, 0, 10], look_at = [{pan}, 0, 0] }}]"
            )
        ),
        x1 = x0 + width,
    ));
    assert!(s.camera.is_moving());
    let (film, stats) = render_on(&s, engine, accel);
    assert_eq!(stats.discarded, 0);
    assert_columns(&film, spp, "panning camera", |px| {
        let (a, b) = top_column(px);
        // The strip relative to the camera moves from offset 0 to -pan.
        average(a, b, 2000, |x| {
            piecewise_coverage(x, (x0, x0 + width), &[0.0, 1.0], &[0.0, -pan])
        })
    });
}

// --- a camera turning about its eye ---

/// Yaw of the camera's two keys, degrees: forward = (sin θ, 0, -cos θ), so that a positive
/// yaw turns towards image right.
const YAW: (f64, f64) = (0.0, 120.0);
/// Azimuth range of the thin marker (degrees, same convention).
const MARKER: (f64, f64) = (28.0, 32.0);
const YAW_FOV: f64 = 20.0;
const YAW_RES: (u32, u32) = (64, 16);

fn yaw_dir(deg: f64) -> [f64; 3] {
    let r = deg.to_radians();
    [r.sin(), 0.0, -r.cos()]
}

/// The eye at the origin turning from yaw 0 to 120° about +y (two camera keys), a thin
/// vertical emissive marker between azimuths 28° and 32°, tall enough to fill the image's
/// height whenever it is in view.
fn yaw_scene(spp: u32, shutter: (f64, f64)) -> Scene {
    let dist = 10.0;
    // A vertical quad facing the eye, its vertical edges at exactly the marker's azimuths.
    let corner = |deg: f64, y: f64| {
        let d = yaw_dir(deg);
        let r = dist / (0.5 * (MARKER.1 - MARKER.0)).to_radians().cos();
        format!("[{}, {y}, {}]", d[0] * r, d[2] * r)
    };
    let key = |deg: f64| {
        let d = yaw_dir(deg);
        format!(
            "{{ look_from = [0, 0, 0], look_at = [{}, 0, {}] }}",
            5.0 * d[0],
            5.0 * d[2]
        )
    };
    scene(&format!(
        r#"
        version = 1
        [render]
        resolution = [{w}, {h}]
        spp = {spp}
        max_depth = 1
        sampler = "independent"
        [camera]
        look_from = [0, 0, 0]
        look_at = [0, 0, -1]
        up = [0, 1, 0]
        fov = {YAW_FOV}
        shutter = [{s0}, {s1}]
        motion = [{k0}, {k1}]
        [[shapes]]
        type = "quad"
        corners = [{c0}, {c1}, {c2}, {c3}]
        emission = [1, 1, 1]
        two_sided = true
        "#,
        w = YAW_RES.0,
        h = YAW_RES.1,
        s0 = shutter.0,
        s1 = shutter.1,
        k0 = key(YAW.0),
        k1 = key(YAW.1),
        c0 = corner(MARKER.0, -100.0),
        c1 = corner(MARKER.1, -100.0),
        c2 = corner(MARKER.1, 100.0),
        c3 = corner(MARKER.0, 100.0),
    ))
}

/// Fraction of pixel column `px` covered by the marker when the camera's yaw is `yaw`
/// (degrees). A vertical line at azimuth ψ projects to the image-plane abscissa tan(ψ - θ),
/// whatever its distance and height, so the marker covers [tan(ψ0 - θ), tan(ψ1 - θ)] there.
fn marker_coverage(px: u32, yaw: f64) -> f64 {
    let (d0, d1) = (MARKER.0 - yaw, MARKER.1 - yaw);
    if d0 <= -89.0 || d1 >= 89.0 {
        // Beside or behind the eye: the image (±35° wide) cannot see it.
        return 0.0;
    }
    let half = (0.5 * YAW_FOV).to_radians().tan() * YAW_RES.0 as f64 / YAW_RES.1 as f64;
    let a = -half + 2.0 * half * px as f64 / YAW_RES.0 as f64;
    let b = a + 2.0 * half / YAW_RES.0 as f64;
    let (u0, u1) = (d0.to_radians().tan(), d1.to_radians().tan());
    (b.min(u1) - a.max(u0)).max(0.0) / (b - a)
}

/// The camera's yaw at time t when its rotation is interpolated as a rotation: the two keys
/// are rotations about the same axis, so slerp turns at constant angular velocity.
fn slerp_yaw(t: f64) -> f64 {
    YAW.0 + (YAW.1 - YAW.0) * t
}

#[rstest]
fn yawing_camera_turns_at_constant_angular_velocity(
    #[values(EngineKind::Path, EngineKind::Wavefront)] engine: EngineKind,
    #[values(AccelKind::Embree, AccelKind::Bvh)] accel: AccelKind,
) {
    // Still images at instants of the shutter. At t = 0.25 slerp looks at 30° (the marker
    // in the middle of the image); interpolating the look-at points (or the forward
    // vectors) would look at atan2(0.25 sin 120°, 0.75 + 0.25 cos 120°) = 19.1°, putting
    // the marker about 9 columns right of the middle. (At t = 0.5 both look at 60°.)
    let spp = 64;
    for t in [0.0, 0.25, 0.5, 0.75] {
        let (film, _) = render_on(&yaw_scene(spp, (t, t)), engine, accel);
        assert_columns(&film, spp, &format!("yaw at t = {t}"), |px| {
            marker_coverage(px, slerp_yaw(t))
        });
        if t == 0.25 {
            // The marker is in view (the test is not passing on an empty image).
            assert!(film.mean().iter().any(|p| p.x > 0.5));
        }
    }

    // The whole shutter: the time average of the coverage at constant angular velocity.
    let spp = 256;
    let (film, _) = render_on(&yaw_scene(spp, (0.0, 1.0)), engine, accel);
    assert_columns(&film, spp, "yaw over the shutter", |px| {
        average(0.0, 1.0, 4000, |t| marker_coverage(px, slerp_yaw(t)))
    });
}

// --- deformation through three key shapes ---

/// A quad strip [x0, x0 + width] × [-3, 3] at z = 0 shifted by `dx`, as an OBJ file.
fn strip_obj(x0: f64, width: f64, dx: f64) -> String {
    let (a, b) = (x0 + dx, x0 + width + dx);
    format!("v {a} -3 0\nv {b} -3 0\nv {b} 3 0\nv {a} 3 0\nf 1 2 3\nf 1 3 4\n")
}

#[rstest]
fn three_key_deformation_follows_the_piecewise_linear_path(
    #[values(EngineKind::Path, EngineKind::Wavefront)] engine: EngineKind,
    #[values(AccelKind::Embree, AccelKind::Bvh)] accel: AccelKind,
) {
    let (x0, width) = (-1.0, 0.4);
    // Non-linear offsets: slow, then fast.
    let offsets = [0.0, 0.25, 1.3];
    let dir = tempfile::tempdir().unwrap();
    for (name, dx) in ["a.obj", "b.obj", "c.obj"].iter().zip(offsets) {
        std::fs::write(dir.path().join(name), strip_obj(x0, width, dx)).unwrap();
    }
    let spp = 256;
    // Without key_times the keys are at 0, 0.5 and 1; with [0, 0.25, 1] the loader resamples
    // them onto equal steps (0, 0.25, ..., 1), on which the path is still exactly piecewise
    // linear with its corner at 0.25.
    for (key_times, times) in [
        ("", [0.0, 0.5, 1.0]),
        ("key_times = [0, 0.25, 1]", [0.0, 0.25, 1.0]),
    ] {
        let text = format!(
            r#"
            {view}
            [[shapes]]
            type = "mesh"
            keys = ["a.obj", "b.obj", "c.obj"]
            {key_times}
            emission = [1, 1, 1]
            two_sided = true
            "#,
            view = top_view(spp, "")
        );
        let s =
            load_scene_str(&text, &dir.path().join("scene.toml")).unwrap_or_else(|e| panic!("{e}"));
        assert!(s.geometry.meshes.iter().any(|m| m.is_deforming()));
        let (film, stats) = render_on(&s, engine, accel);
        assert_eq!(stats.discarded, 0);
        assert_columns(&film, spp, &format!("keys at {times:?}"), |px| {
            let (a, b) = top_column(px);
            average(a, b, 2000, |x| {
                piecewise_coverage(x, (x0, x0 + width), &times, &offsets)
            })
        });
    }
}
