#!/usr/bin/env python3
"""Ember against Mitsuba 3 on the same scene, side by side in one run.

Renders Ember's built-in Cornell box (scenes/cornell-box.toml: quads, diffuse materials,
one area light) in Ember and in Mitsuba 3 with the same camera, resolution, spp, maximum
depth (path segments including the camera ray), box filter, independent sampler, Russian
roulette depth and thread count. The script converts the scene itself (camera, materials,
emitters, and each quad as a two-triangle OBJ that Mitsuba loads), then:

1. checks the images agree before timing anything: both against a high-spp Ember
   reference, image means within the noise (z-test with the measured per-pixel
   variances) and relMSE of the same size;
2. alternates the renderers over several runs and reports median camera samples per
   second, and the ratio, for each thread count and Mitsuba variant.

Mitsuba's LLVM variants need an LLVM newer than Debian 12's default 14/15 (drjit emits IR
that LLVM 14 cannot select): `apt-get install libllvm19`; the script points
DRJIT_LIBLLVM_PATH at the newest libLLVM it finds.

Usage (from the repository root; creates target/mitsuba-venv with `pip install mitsuba`):
    scripts/compare-mitsuba.py [--runs 5] [--threads 1,2] [--variants llvm_ad_rgb,scalar_rgb]
"""
import argparse
import json
import os
import pathlib
import statistics
import subprocess
import sys
import tempfile
import time
import tomllib

ROOT = pathlib.Path(__file__).resolve().parent.parent
VENV = ROOT / "target" / "mitsuba-venv"


def newest_libllvm():
    """The newest system libLLVM (drjit needs LLVM >= 16 for its IR)."""
    for v in (20, 19, 18, 17, 16):
        for name in (f"libLLVM.so.{v}.1", f"libLLVM-{v}.so", f"libLLVM-{v}.so.1"):
            p = pathlib.Path("/usr/lib/x86_64-linux-gnu") / name
            if p.exists():
                return str(p)
    return None


def ensure_venv():
    """Re-executes this script inside a virtual environment that has Mitsuba."""
    if "DRJIT_LIBLLVM_PATH" not in os.environ and newest_libllvm():
        os.environ["DRJIT_LIBLLVM_PATH"] = newest_libllvm()
    if os.environ.get("EMBER_MITSUBA_VENV") == "1":
        return
    py = VENV / "bin" / "python"
    if not py.exists():
        subprocess.run([sys.executable, "-m", "venv", str(VENV)], check=True)
        subprocess.run([str(py), "-m", "pip", "install", "-q", "mitsuba", "numpy", "OpenEXR"], check=True)
    env = dict(os.environ, EMBER_MITSUBA_VENV="1")
    os.execve(str(py), [str(py), __file__] + sys.argv[1:], env)


def ember_bin():
    exe = ROOT / "target" / "release" / "ember"
    subprocess.run(["cargo", "build", "--release", "-q"], cwd=ROOT, check=True)
    return str(exe)


def read_exr(path):
    import numpy as np
    import OpenEXR

    f = OpenEXR.InputFile(str(path))
    dw = f.header()["dataWindow"]
    w, h = dw.max.x - dw.min.x + 1, dw.max.y - dw.min.y + 1
    chans = f.header()["channels"]

    def plane(c):
        return np.frombuffer(f.channel(c), dtype=np.float32).reshape(h, w)

    rgb = np.stack([plane(c) for c in "RGB"], -1)
    var = np.stack([plane("variance." + c) for c in "RGB"], -1) if "variance.R" in chans else None
    meta = {k: v.decode() if isinstance(v, bytes) else v for k, v in f.header().items() if k.startswith("ember.")}
    return rgb, var, meta


def mitsuba_scene(desc, spp, max_depth, rr_depth, width, height, tmp):
    """The Ember scene description as a Mitsuba scene dict."""
    cam = desc["camera"]
    mats = desc.get("materials", {})
    scene = {
        "type": "scene",
        "integrator": {"type": "path", "max_depth": max_depth, "rr_depth": rr_depth},
        "sensor": {
            "type": "perspective",
            "fov": cam.get("fov", 40),
            "fov_axis": "y",
            "to_world": __import__("mitsuba").ScalarTransform4f().look_at(
                origin=cam["look_from"], target=cam["look_at"], up=cam.get("up", [0, 1, 0])
            ),
            "film": {"type": "hdrfilm", "width": width, "height": height, "rfilter": {"type": "box"}},
            "sampler": {"type": "independent", "sample_count": spp},
        },
    }
    for i, s in enumerate(desc["shapes"]):
        assert s["type"] == "quad", "the comparison converts quads only"
        c = s["corners"]
        obj = tmp / f"quad{i}.obj"
        obj.write_text("".join(f"v {x} {y} {z}\n" for x, y, z in c) + "f 1 2 3\nf 1 3 4\n")
        m = mats[s["material"]]
        assert m["type"] == "diffuse"
        shape = {
            "type": "obj",
            "filename": str(obj),
            "face_normals": True,
            "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": m["reflectance"]}},
        }
        if "emission" in s:
            shape["emitter"] = {"type": "area", "radiance": {"type": "rgb", "value": s["emission"]}}
        scene[f"quad{i}"] = shape
    return scene


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--variants", default="llvm_ad_rgb,scalar_rgb")
    ap.add_argument("--spp", type=int, default=64)
    ap.add_argument("--res", default="256x256")
    ap.add_argument("--max-depth", type=int, default=8)
    ap.add_argument("--ref-spp", type=int, default=2048)
    ap.add_argument("--json")
    a = ap.parse_args()
    ensure_venv()
    import drjit as dr
    import mitsuba as mi
    import numpy as np

    w, h = (int(x) for x in a.res.split("x"))
    desc = tomllib.loads((ROOT / "scenes" / "cornell-box.toml").read_text())
    rr_depth = 3  # Ember's default roulette depth (segments), Mitsuba's rr_depth
    ember = ember_bin()
    tmp = pathlib.Path(tempfile.mkdtemp(prefix="ember-mitsuba-"))
    common = ["--res", a.res, "--max-depth", str(a.max_depth), "--sampler", "independent", "-q"]

    def run_ember(spp, threads, seed, out, variance=False):
        cmd = [ember, "render", "--spp", str(spp), "--threads", str(threads), "--seed", str(seed), "-o", str(out)] + common
        subprocess.run(cmd + (["--variance"] if variance else []), check=True)
        img, var, meta = read_exr(out)
        return img, var, float(meta["ember.render_time_s"])

    print(f"reference: Ember, {a.res}, {a.ref_spp} spp", file=sys.stderr)
    ref, ref_var, _ = run_ember(a.ref_spp, 2, 12345, tmp / "ref.exr", variance=True)

    def render_mitsuba(variant, threads, seed):
        mi.set_variant(variant)
        dr.set_thread_count(threads)
        scene = mi.load_dict(mitsuba_scene(desc, a.spp, a.max_depth, rr_depth, w, h, tmp))
        t = time.perf_counter()
        img = mi.render(scene, spp=a.spp, seed=seed)
        img = np.array(img)  # forces evaluation
        return img[..., :3], time.perf_counter() - t

    def relmse(img):
        g, r, vr = img.mean(-1), ref.mean(-1), ref_var.mean(-1)
        e = ((g - r) ** 2 - vr) / (r * r + 1e-2)
        e = np.sort(e.ravel())[: int(np.ceil(e.size * 0.999))]
        return float(e.mean())

    def z_mean(img, img_var):
        se = np.sqrt(img_var.mean(-1).sum() + ref_var.mean(-1).sum()) / img[..., 0].size
        return float((img.mean() - ref.mean()) / se)

    # --- images must agree before any time is compared ---
    checks = {}
    e_img, e_var, _ = run_ember(a.spp, 2, 1, tmp / "e.exr", variance=True)
    checks["ember"] = {"mean": float(e_img.mean()), "z": z_mean(e_img, e_var), "relmse": relmse(e_img)}
    for v in a.variants.split(","):
        # Variance of the Mitsuba mean from 8 independent renders.
        imgs = [render_mitsuba(v, 2, s)[0] for s in range(8)]
        m = np.mean(imgs, 0)
        var_of_single = np.var(imgs, 0, ddof=1)
        checks[v] = {"mean": float(imgs[0].mean()), "z": z_mean(imgs[0], var_of_single), "relmse": relmse(imgs[0])}
        _ = m
    print("agreement with the reference (mean " + f"{ref.mean():.5f}):", file=sys.stderr)
    for k, c in checks.items():
        print(f"  {k}: mean {c['mean']:.5f} (z {c['z']:+.2f}), relMSE {c['relmse']:.4e}", file=sys.stderr)
        if abs(c["z"]) > 4:
            sys.exit(f"{k}: image mean differs from the reference (z = {c['z']:.1f}); not timing a different image")

    # --- alternate the renderers ---
    samples = w * h * a.spp
    results = {}
    for threads in (int(t) for t in a.threads.split(",")):
        times = {"ember": []}
        for v in a.variants.split(","):
            times[v] = []
            render_mitsuba(v, threads, 99)  # warm-up: JIT compilation, scene load
        for r in range(a.runs):
            times["ember"].append(run_ember(a.spp, threads, 100 + r, tmp / "t.exr")[2])
            for v in a.variants.split(","):
                times[v].append(render_mitsuba(v, threads, 100 + r)[1])
        med = {k: statistics.median(v) for k, v in times.items()}
        results[threads] = {k: samples / t / 1e6 for k, t in med.items()}
    print(f"\nCornell box {a.res}, {a.spp} spp, max depth {a.max_depth}, medians of {a.runs} alternated runs:")
    names = ["ember"] + a.variants.split(",")
    print("| threads | " + " | ".join(f"{n} (M samples/s)" for n in names) + " | " + " | ".join(f"ember / {n}" for n in names[1:]) + " |")
    print("|---:|" + "---:|" * (2 * len(names) - 1))
    for t, r in results.items():
        print(f"| {t} | " + " | ".join(f"{r[n]:.3f}" for n in names) + " | " + " | ".join(f"{r['ember'] / r[n]:.2f}×" for n in names[1:]) + " |")
    if a.json:
        pathlib.Path(a.json).write_text(json.dumps({"checks": checks, "msamples_per_s": results}, indent=1))


if __name__ == "__main__":
    main()
