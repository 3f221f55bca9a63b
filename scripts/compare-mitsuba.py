#!/usr/bin/env python3
"""Ember against Mitsuba 3 on the same scene, side by side in one run.

Both renderers render exactly the same scene: `ember export` writes the scene as Ember
loaded it (every mesh in world space as binary PLY, after MTL mapping and transforms, with
a manifest of materials and lights); the script turns that manifest into a Mitsuba scene
and into an Ember scene file over the same PLY files, with the camera of the original
scene file (look_from/look_at/up, vertical fov), the same resolution, spp, maximum depth
(path segments including the camera ray), box filter, Russian roulette depth and
thread count; the samplers are chosen (`--ember-sampler`, default independent;
`--mitsuba-sampler`, default independent). Materials: diffuse, mirror and dielectric map exactly (the reflective ones wrapped in
Mitsuba's `twosided`, as Ember shades them from either side);
Ember's glossy (Lambert + Schlick GGX) has no Mitsuba equivalent and is rendered as its
diffuse part in both (said in the output); rough conductors are refused. Shading normals
are left out (`--face-normals`): the two renderers reconcile them with geometric normals
differently. Textures become Mitsuba `bitmap`s (bilinear, the same wrap mode, raw=False
for sRGB colour maps and raw=True for data, the lookup's v flipped by `to_uv`: Ember's v
runs up the image, Mitsuba's down; scalars read from a colour image, scaled textures and
DirectX-convention normal maps are baked into float EXR files first), alpha cut-outs a
`mask` (opacity: Ember's alpha; Mitsuba blends where Ember tests stochastically, the same
in expectation), normal maps a `normalmap` and bump maps a `bumpmap`, wrapped outside
`twosided`. Then:

1. the images must agree before anything is timed: each renderer's image against a
   high-spp Ember reference, image means within the noise (a z-test: Ember's per-pixel
   variances; for Mitsuba, which reports none, the spread of the means of 16 independent
   renders), block by block (a block-RMSE check over 8x8-pixel blocks: the mean square of
   each block's difference over its standard error must stay within 4 standard deviations
   of its expectation, which a flipped texture or a misread normal map fails even when the
   image mean agrees), and relMSE of the same size (`--check-only` stops there);
2. the renderers are alternated over several runs: median camera samples per second and
   their ratio per thread count and Mitsuba variant, and the efficiency 1/(relMSE x time)
   (relMSE against the reference at the timed spp), whose ratio is the inverse ratio of
   equal-time relMSE; also each renderer's end-to-end wall time (process start to image
   written: for Mitsuba a fresh Python process with imports, scene load and JIT);
3. Embree's traversal ceiling: `ember bench --ceiling` on the same scene and settings
   times the render's own ray mix through Embree in its fastest query mode per kind of ray
   (single rays, packets of the native width, packets sorted for coherence) on the faster of Embree's
   medium and high build qualities; with everything else free,
   that bounds the samples/s, and at Ember's relMSE the efficiency, that any renderer
   tracing these rays through Embree with this estimator can reach.

Mitsuba's LLVM variants need an LLVM newer than Debian 12's default 14/15 (drjit emits IR
that LLVM 14 cannot select): `apt-get install libllvm19`; the script points
DRJIT_LIBLLVM_PATH at the newest libLLVM it finds.

Usage (from the repository root; creates target/mitsuba-venv with `pip install mitsuba`):
    scripts/compare-mitsuba.py [--scene scenes/cornell-box.toml] [--res 256x256] [--runs 5]
        [--threads 1,2] [--variants llvm_ad_rgb,scalar_rgb] [--spp 64] [--ref-spp 2048]
        [--check-only] [--block 8] [--save-images DIR] [--json FILE]

Scenes compared (README, Against Mitsuba 3): scenes/cornell-box.toml,
scenes/shared/bunny-in-box.toml, scenes/shared/sponza-sky.toml,
scenes/shared/conference-lights.toml, and scenes/shared/sponza-textured.toml (diffuse maps,
DirectX normal maps, alpha cut-outs; agreement checked with
`--res 160x90 --spp 32 --ref-spp 1024 --check-only`).
"""
import argparse
import functools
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
RR_DEPTH = 4  # roulette depth (segments) of both: Ember's default, Mitsuba's rr_depth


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
    # EMBER_BIN: an ember binary (or a wrapper running one) to time instead of this
    # checkout's release build, e.g. one built against Embree 4 (README, "Embree 4 on
    # Debian 12").
    if os.environ.get("EMBER_BIN"):
        return os.environ["EMBER_BIN"]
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


def write_exr(path, img, channels="RGB"):
    """Writes a float image as EXR (channels `RGB`, or `Y` for one)."""
    import Imath
    import numpy as np
    import OpenEXR

    h, w = img.shape[:2]
    header = OpenEXR.Header(w, h)
    header["channels"] = {c: Imath.Channel(Imath.PixelType(Imath.PixelType.FLOAT)) for c in channels}
    f = OpenEXR.OutputFile(str(path), header)
    f.writePixels({c: np.ascontiguousarray(img[..., i], dtype=np.float32).tobytes() for i, c in enumerate(channels)})
    f.close()


def export_scene(ember, scene_path, tmp):
    """`ember export` of the scene: the manifest and its folder."""
    out = tmp / "export"
    subprocess.run([ember, "export", str(scene_path), "-o", str(out), "--face-normals"], check=True)
    return json.loads((out / "manifest.json").read_text()), out


def has_texture(m):
    return any(isinstance(v, dict) for v in m.values())


def material_of(m, notes):
    """The material both renderers use for an exported Ember material."""
    if m["type"] == "glossy":
        notes.add("glossy materials (Lambert + Schlick GGX) rendered as their diffuse part in both renderers")
        return {"type": "diffuse", "reflectance": m["diffuse"]}
    if m["type"] == "conductor":
        sys.exit("rough conductors (Schlick GGX) have no exact Mitsuba equivalent; not comparing")
    return m


def toml_value(v):
    """A manifest parameter as TOML: a constant, or an inline texture table."""
    if isinstance(v, dict):
        keys = {"texture": v["file"], "srgb": v["srgb"], "scale": v["scale"], "wrap": v["wrap"]}
        for k in ("channel", "convention"):
            if k in v:
                keys[k] = v[k]
        return "{ " + ", ".join(f"{k} = {json.dumps(x)}" for k, x in keys.items()) + " }"
    return json.dumps(v)


def ember_toml(desc, manifest, folder, notes, width, height, max_depth):
    """An Ember scene over the exported meshes, with the original camera and environment
    and the compared render settings (so that `ember bench` records the same ray mix)."""
    cam = desc["camera"]
    # Mitsuba 3's bitmap textures filter bilinearly (no MIP levels): equal settings.
    # The roulette depth written out, so both renderers get `RR_DEPTH` whatever Ember's
    # default.
    lines = ["version = 1", "[render]", f"resolution = [{width}, {height}]", f"max_depth = {max_depth}",
             f"roulette_depth = {RR_DEPTH}", 'sampler = "independent"', 'texture_filter = "bilinear"',
             "[camera]"]
    for k in ("look_from", "look_at", "up", "fov"):
        if k in cam:
            lines.append(f"{k} = {json.dumps(cam[k])}")
    if manifest["environment"]:
        lines += ["[environment]", f"radiance = {json.dumps(manifest['environment'])}"]
    env_map = manifest.get("environment_map")
    if env_map:
        lines += ["[environment]", f"map = {json.dumps(env_map['file'])}",
                  f"rotate = {env_map['rotate']}", f"scale = {env_map['scale']}"]
    for i, mesh in enumerate(manifest["meshes"]):
        m = material_of(mesh["material"], notes)
        lines.append(f"[materials.m{i}]")
        lines += [f"{k} = {toml_value(v)}" for k, v in m.items()]
        for key in ("alpha", "normal_map", "bump_map"):
            if key in mesh:
                lines.append(f"{key} = {toml_value(mesh[key])}")
    for i, mesh in enumerate(manifest["meshes"]):
        lines += ["[[shapes]]", 'type = "mesh"', f'file = {json.dumps(str(folder / mesh["file"]))}', f'material = "m{i}"']
        if mesh["emission"]:
            lines.append(f"emission = {json.dumps(mesh['emission'])}")
            if mesh["two_sided"]:
                lines.append("two_sided = true")
    return "\n".join(lines) + "\n"


# Ember's texture coordinates run up the image (OBJ's convention, (0, 0) at the bottom-left
# corner); Mitsuba's bitmap puts (0, 0) at the top-left (its OBJ loader flips v on reading;
# its PLY loader does not): the lookup is flipped, so that the meshes keep Ember's
# coordinates and both derive the same dp/du and dp/dv from them.
def uv_flip():
    import mitsuba as mi
    return mi.ScalarTransform4f().translate([0, 1, 0]).scale([1, -1, 1])


def srgb_to_linear(c):
    import numpy as np
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def texels(file):
    """An image as Ember decodes it: float RGBA in [0, 1] as stored (not sRGB-decoded),
    a grey image repeated in r, g and b, a missing alpha 1."""
    import mitsuba as mi
    import numpy as np

    a = np.array(mi.Bitmap(file))
    if a.dtype == np.uint8:
        a = a.astype(np.float32) / 255.0
    elif a.dtype == np.uint16:
        a = a.astype(np.float32) / 65535.0
    else:
        a = a.astype(np.float32)
    if a.ndim == 2:
        a = a[..., None]
    c = a.shape[-1]
    if c in (1, 2):
        rgb = np.repeat(a[..., :1], 3, -1)
    else:
        rgb = a[..., :3]
    alpha = a[..., c - 1 : c] if c in (2, 4) else np.ones_like(a[..., :1])
    return np.concatenate([rgb, alpha], -1)


@functools.cache
def is_grey(file):
    """Whether the image has one channel (decoded once per file: scenes are rebuilt per run)."""
    import mitsuba as mi
    return mi.Bitmap(file).pixel_format() == mi.Bitmap.PixelFormat.Y


def mitsuba_texture(t, folder, notes, colour):
    """A Mitsuba `bitmap` that reads what Ember reads for manifest texture `t`: bilinear,
    the same wrap mode, raw (linear) unless sRGB, v flipped. A scalar reads one channel
    (Mitsuba's eval_1 of a colour image would give its luminance), so a colour image read
    as a scalar, or any scaled texture, is baked into a float EXR first (value · scale,
    clamped to Ember's bound; Ember clamps after filtering, the bake before: the same
    where nothing is clamped)."""
    import mitsuba as mi

    tex = {"type": "bitmap", "filter_type": "bilinear", "wrap_mode": t["wrap"], "to_uv": uv_flip()}
    grey_source = is_grey(t["file"])
    # A DirectX-convention normal map (green towards -v) is baked with green flipped: Mitsuba's
    # normal maps have green towards +v.
    directx = t.get("convention") == "directx"
    direct = t["scale"] == 1.0 and not directx and (colour or (grey_source and t["channel"] in ("r", "g", "b")))
    if direct:
        tex.update(filename=t["file"], raw=not t["srgb"])
        return tex
    import numpy as np

    out = folder / "mitsuba-textures"
    out.mkdir(exist_ok=True)
    key = (f"{pathlib.Path(t['file']).stem}-{t.get('channel', 'rgb')}-{int(t['srgb'])}-{t['scale']}-{t.get('max')}"
           f"{'-directx' if directx else ''}")
    path = out / (key + ".exr")
    if not path.exists():
        a = texels(t["file"])
        if t["srgb"]:
            a[..., :3] = srgb_to_linear(a[..., :3])
        v = a[..., :3] if colour else a[..., "rgba".index(t["channel"])][..., None]
        v = np.clip(v * t["scale"], 0.0, t.get("max", np.inf))
        if directx:
            v[..., 1] = 1.0 - v[..., 1]
        write_exr(path, v, "RGB" if colour else "Y")
    notes.add("textures read as one channel or scaled were baked into float EXR files for Mitsuba")
    tex.update(filename=str(path), raw=True)
    return tex


def mitsuba_param(v, folder, notes, colour):
    """A manifest parameter as a Mitsuba texture or value."""
    if isinstance(v, dict):
        return mitsuba_texture(v, folder, notes, colour)
    return {"type": "rgb", "value": v} if colour else v


def mitsuba_scene(desc, manifest, folder, spp, max_depth, rr_depth, width, height, notes, sampler="independent"):
    """The exported scene as a Mitsuba scene dict."""
    import mitsuba as mi

    cam = desc["camera"]
    scene = {
        "type": "scene",
        "integrator": {"type": "path", "max_depth": max_depth, "rr_depth": rr_depth},
        "sensor": {
            "type": "perspective",
            "fov": cam.get("fov", 40),
            "fov_axis": "y",
            "to_world": mi.ScalarTransform4f().look_at(
                origin=cam["look_from"], target=cam["look_at"], up=cam.get("up", [0, 1, 0])
            ),
            "film": {"type": "hdrfilm", "width": width, "height": height, "rfilter": {"type": "box"}},
            "sampler": {"type": sampler, "sample_count": spp},
        },
    }
    if manifest["environment"]:
        scene["sky"] = {"type": "constant", "radiance": {"type": "rgb", "value": manifest["environment"]}}
    env_map = manifest.get("environment_map")
    if env_map:
        # Mitsuba 3's envmap uses Ember's lat-long convention (OpenEXR's: +y up, the image
        # centre along +z); Ember's `rotate` is a right-handed turn about +y, as is
        # Mitsuba's rotate. Mitsuba filters the map bilinearly where Ember takes the
        # nearest pixel: the images differ by that blur where the map is seen directly.
        notes.add("environment map: Mitsuba filters it bilinearly, Ember takes the nearest pixel")
        scene["sky"] = {
            "type": "envmap",
            "filename": env_map["file"],
            "scale": env_map["scale"],
            "to_world": mi.ScalarTransform4f().rotate([0, 1, 0], env_map["rotate"]),
        }
    for i, mesh in enumerate(manifest["meshes"]):
        m = material_of(mesh["material"], notes)
        if m["type"] == "diffuse":
            bsdf = {"type": "diffuse", "reflectance": mitsuba_param(m["reflectance"], folder, notes, True)}
        elif m["type"] == "mirror":
            bsdf = {"type": "conductor", "material": "none",
                    "specular_reflectance": mitsuba_param(m["reflectance"], folder, notes, True)}
        elif m["type"] == "dielectric":
            bsdf = {"type": "dielectric", "int_ior": m["eta"], "ext_ior": 1.0}
        else:
            sys.exit(f"material {m['type']} not converted")
        if m["type"] != "dielectric":
            # Ember shades reflective surfaces from whichever side they are seen from;
            # Mitsuba's BSDFs are black from the back unless wrapped.
            bsdf = {"type": "twosided", "bsdf": bsdf}
        if (mesh.get("normal_map") or mesh.get("bump_map") or has_texture(m)) and not mesh.get("uvs"):
            sys.exit(f"mesh {mesh['name']}: textured without texture coordinates (Ember's per-triangle "
                     "barycentric coordinates are not converted)")
        # The maps go outside `twosided`: from the back, Mitsuba then mirrors the direction
        # about the map's tangent plane and shades it with the map's normal, which for these
        # reflective BSDFs is Ember's shading with the flipped map normal (`Bsdf::facing`).
        if mesh.get("normal_map"):
            bsdf = {"type": "normalmap", "normalmap": mitsuba_texture(mesh["normal_map"], folder, notes, True),
                    "bsdf": bsdf}
            notes.add("normal maps: Mitsuba's bitangent is n x dp/du, Ember's follows dp/dv "
                      "(they differ where texture coordinates are mirrored)")
        elif mesh.get("bump_map"):
            b = dict(mesh["bump_map"], scale=1.0)
            bsdf = {"type": "bumpmap", "height": mitsuba_texture(b, folder, notes, False),
                    "scale": mesh["bump_map"]["scale"], "bsdf": bsdf}
            notes.add("bump maps: Mitsuba differentiates the bilinear height exactly, Ember by central "
                      "differences one texel apart")
        if "alpha" in mesh:
            # Mitsuba's mask blends (a null event of probability 1 - alpha), Ember's cut-out is
            # a stochastic test in traversal: the same in expectation.
            bsdf = {"type": "mask", "opacity": mitsuba_param(mesh["alpha"], folder, notes, False), "bsdf": bsdf}
        shape = {"type": "ply", "filename": str(folder / mesh["file"]), "face_normals": True, "bsdf": bsdf}
        if mesh["emission"]:
            if mesh["two_sided"]:
                sys.exit("two-sided emitters are not converted")
            shape["emitter"] = {"type": "area", "radiance": {"type": "rgb", "value": mesh["emission"]}}
        scene[f"mesh{i}"] = shape
    return scene


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--scene", default=str(ROOT / "scenes" / "cornell-box.toml"))
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--variants", default="llvm_ad_rgb,scalar_rgb")
    ap.add_argument("--spp", type=int, default=64)
    ap.add_argument("--res", help="WxH (default: the scene's)")
    ap.add_argument("--max-depth", type=int, default=8)
    ap.add_argument("--ember-sampler", default="independent", choices=["independent", "sobol", "multijitter"],
                    help="Ember's sampler for the checked and timed renders (the reference is always independent)")
    ap.add_argument("--mitsuba-sampler", default="independent",
                    help="Mitsuba's sampler plugin: independent, stratified, multijitter, orthogonal or ldsampler")
    ap.add_argument("--ref-spp", type=int, default=2048)
    ap.add_argument("--check-renders", type=int, default=16,
                    help="independent Mitsuba renders for the agreement check")
    ap.add_argument("--allow-mismatch", action="store_true",
                    help="time renderers whose image mean differs from the reference (reported as such)")
    ap.add_argument("--block", type=int, default=8, help="block size (pixels) of the block-RMSE check")
    ap.add_argument("--check-only", action="store_true", help="only the agreement checks, no timing")
    ap.add_argument("--save-images", help="folder to write the check images into (reference, ember, per variant)")
    ap.add_argument("--json")
    ap.add_argument("--child", nargs=4, metavar=("VARIANT", "THREADS", "SEED", "OUT"),
                    help=argparse.SUPPRESS)  # one Mitsuba render in this process (end-to-end timing)
    ap.add_argument("--export", help=argparse.SUPPRESS)  # the parent's export (with --child)
    a = ap.parse_args()
    if a.save_images:
        # Made before the renders, not found missing after them.
        pathlib.Path(a.save_images).mkdir(parents=True, exist_ok=True)
    ensure_venv()
    import drjit as dr
    import mitsuba as mi
    import numpy as np

    if a.child:
        variant, threads, seed, out = a.child
        mi.set_variant(variant)
        dr.set_thread_count(int(threads))
        desc = tomllib.loads(pathlib.Path(a.scene).read_text())
        folder = pathlib.Path(a.export)
        manifest = json.loads((folder / "manifest.json").read_text())
        w, h = (int(x) for x in a.res.split("x"))
        scene = mi.load_dict(mitsuba_scene(desc, manifest, folder, a.spp, a.max_depth, RR_DEPTH, w, h, set(),
                                           a.mitsuba_sampler))
        img = np.array(mi.render(scene, spp=a.spp, seed=int(seed)))  # forces evaluation
        # (mi.util.write_bitmap hangs in a fresh process here, leaving an empty file.)
        write_exr(out, img[..., :3])
        return

    scene_path = pathlib.Path(a.scene).resolve()
    desc = tomllib.loads(scene_path.read_text())
    res = a.res or "x".join(str(v) for v in desc.get("render", {}).get("resolution", [512, 512]))
    w, h = (int(x) for x in res.split("x"))
    rr_depth = RR_DEPTH
    ember = ember_bin()
    tmp = pathlib.Path(tempfile.mkdtemp(prefix="ember-mitsuba-"))
    manifest, folder = export_scene(ember, scene_path, tmp)
    notes = set()
    ember_scene = tmp / "ember.toml"
    ember_scene.write_text(ember_toml(desc, manifest, folder, notes, w, h, a.max_depth))
    mitsuba_dict = lambda: mitsuba_scene(desc, manifest, folder, a.spp, a.max_depth, rr_depth, w, h, notes,
                                         a.mitsuba_sampler)
    common = ["--res", res, "--max-depth", str(a.max_depth), "-q"]
    triangles = sum(m["triangles"] for m in manifest["meshes"])
    label = (f"{scene_path.name} ({triangles} triangles) {res}, {a.spp} spp, max depth {a.max_depth}, "
             f"samplers: Ember {a.ember_sampler}, Mitsuba {a.mitsuba_sampler}")

    def run_ember(spp, threads, seed, out, variance=False, wall=None, sampler=None):
        cmd = [ember, "render", str(ember_scene), "--spp", str(spp), "--threads", str(threads),
               "--seed", str(seed), "--sampler", sampler or a.ember_sampler, "-o", str(out)] + common
        t = time.perf_counter()
        subprocess.run(cmd + (["--variance"] if variance else []), check=True)
        if wall is not None:
            wall.append(time.perf_counter() - t)
        img, var, meta = read_exr(out)
        return img, var, float(meta["ember.render_time_s"])

    def ember_floor(threads):
        """Embree's traversal time per camera sample of this render's ray mix, each kind of
        ray in its fastest query mode (`ember bench --ceiling`), with the faster of Embree's
        medium and high build qualities (high, which Mitsuba uses, is faster on some
        scenes), in µs."""
        out = tmp / "ceiling.json"
        floors = []
        for quality in ("medium", "high"):
            subprocess.run([ember, "bench", str(ember_scene), "--accel", "embree", "--ceiling", "--runs", "1",
                            "--render-spp", "0", "--threads", str(threads), "--build-quality", quality,
                            "--json", str(out)], check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            floors.append(json.loads(out.read_text())["backends"][0]["rates"][0]["ceiling"]["floor_us_per_sample"])
        return min(floors)

    def mitsuba_process(variant, threads, seed):
        """Wall time of a fresh process that imports Mitsuba, loads the scene, renders it and
        writes the EXR: what a user waits for (includes imports and JIT compilation, with
        Dr.Jit's on-disk kernel cache as earlier runs left it)."""
        child = [sys.executable, __file__, "--child", variant, str(threads), str(seed), str(tmp / "m.exr"),
                 "--scene", a.scene, "--spp", str(a.spp), "--res", res, "--max-depth", str(a.max_depth),
                 "--mitsuba-sampler", a.mitsuba_sampler, "--export", str(folder)]
        t = time.perf_counter()
        subprocess.run(child, check=True)
        return time.perf_counter() - t

    print(f"reference: Ember, {res}, {a.ref_spp} spp", file=sys.stderr)
    # The reference: independent samples, whose per-pixel variances are unbiased.
    ref, ref_var, _ = run_ember(a.ref_spp, 2, 12345, tmp / "ref.exr", variance=True, sampler="independent")

    def render_mitsuba(variant, threads, seed, scene=None):
        """One render (and its time); `scene`: a scene already loaded in this variant."""
        mi.set_variant(variant)
        dr.set_thread_count(threads)
        if scene is None:
            scene = mi.load_dict(mitsuba_dict())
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
    # Two checks: the image mean (a z-test), and block by block (a block-RMSE check), which
    # a flipped texture, a wrong normal-map convention or a misplaced shadow fails even
    # when the image mean happens to agree. Blocks of BxB pixels: each block mean's
    # difference from the reference over its standard error; without a structural
    # difference the mean square of these is about 1 (a chi-square per degree of freedom;
    # with Mitsuba's variance estimated from n renders each term is F(1, n - 1), mean
    # (n - 1)/(n - 3)). It must stay below that mean plus 4 standard deviations of the
    # mean over the blocks.
    bs = a.block

    def blocks(g):
        h, w = (g.shape[0] // bs) * bs, (g.shape[1] // bs) * bs
        return g[:h, :w].reshape(h // bs, bs, w // bs, bs).mean((1, 3))

    ref_b = blocks(ref.mean(-1))
    ref_b_var = blocks(ref_var.mean(-1)) / bs**2

    def block_check(d, var, nu=None):
        """d: block differences, var: their variances; nu: degrees of freedom of the
        variance estimate (None: known)."""
        # Differences at the level of f32 rounding are not structural: a directly seen
        # constant sky has no noise, and the two renderers' values for it differ by an
        # ulp or two (Sponza's sky: 2.2e-7 relative). So each block's variance gets a
        # floor of the rounding bound of a sum of spp f32 values (Higham: spp·2⁻²⁴,
        # relative), squared.
        var = var + (a.spp * 2.0**-24 * np.abs(ref_b)) ** 2
        # A block with no variance even so (black in every render and in the reference,
        # such as a view into an unlit corner) tells nothing and is left out; one that
        # has none and still differs fails the check.
        informative = var > 0
        if np.any(~informative & (d != 0)):
            chi = float("inf")
        else:
            chi = float((d[informative] ** 2 / var[informative]).mean())
        mean, sd = (1.0, 2**0.5) if nu is None else (nu / (nu - 2), (2 * nu**2 * (nu - 1) / ((nu - 2) ** 2 * (nu - 4))) ** 0.5)
        limit = mean + 4 * sd / max(1, int(informative.sum())) ** 0.5
        scale = float(ref.mean())
        return {"block_chi2": chi, "block_limit": limit, "blocks": int(informative.sum()),
                "block_rmse": float(np.sqrt((d**2).mean())) / scale,
                "block_noise": float(np.sqrt(var.mean())) / scale,
                "block_excess": float(np.sqrt(max(0.0, (d**2).mean() - var.mean()))) / scale}

    checks = {}
    ref_se = np.sqrt(ref_var.mean(-1).sum()) / ref[..., 0].size

    def spread_check(imgs):
        """The checks of independent renders' mean, its variance from their spread."""
        means = np.array([i.mean() for i in imgs])
        se = np.sqrt(means.var(ddof=1) / len(means) + ref_se**2)
        c = {"mean": float(means.mean()), "z": float((means.mean() - ref.mean()) / se),
             "relmse": relmse(imgs[0]), "renders": len(imgs)}
        b = np.stack([blocks(i.mean(-1)) for i in imgs])
        c.update(block_check(b.mean(0) - ref_b, b.var(0, ddof=1) / len(imgs) + ref_b_var, len(imgs) - 1))
        return c

    if a.ember_sampler == "independent":
        e_img, e_var, _ = run_ember(a.spp, 2, 1, tmp / "e.exr", variance=True)
        checks["ember"] = {"mean": float(e_img.mean()), "z": z_mean(e_img, e_var), "relmse": relmse(e_img)}
        checks["ember"].update(block_check(blocks(e_img.mean(-1)) - ref_b, blocks(e_var.mean(-1)) / bs**2 + ref_b_var))
    else:
        # A low-discrepancy sampler's per-pixel sample variance overstates the error of
        # its mean: the variance comes from the spread of independent renders instead.
        e_imgs = [run_ember(a.spp, 2, 1 + s, tmp / "e.exr")[0] for s in range(a.check_renders)]
        checks["ember"] = spread_check(e_imgs)
        e_img = e_imgs[0]
    for v in a.variants.split(","):
        # Mitsuba gives no per-pixel variance: the variance of its image mean comes from
        # the means of independent renders (per-pixel variances from a few renders would
        # underestimate it where fireflies are rare, and overstate the significance).
        mi.set_variant(v)
        scene = mi.load_dict(mitsuba_dict())  # once: loading dominates on large scenes
        imgs = [render_mitsuba(v, 2, s, scene)[0] for s in range(a.check_renders)]
        checks[v] = spread_check(imgs)
        if a.save_images:
            write_exr(pathlib.Path(a.save_images) / f"{v}.exr", np.mean(imgs, 0))
    if a.save_images:
        write_exr(pathlib.Path(a.save_images) / "reference.exr", ref)
        write_exr(pathlib.Path(a.save_images) / "ember.exr", e_img)
    print(f"{label}: agreement with the reference (mean {ref.mean():.5f}):", file=sys.stderr)
    for n in sorted(notes):
        print(f"  note: {n}", file=sys.stderr)
    for k, c in checks.items():
        print(f"  {k}: mean {c['mean']:.5f} (z {c['z']:+.2f}), relMSE {c['relmse']:.4e}; {bs}x{bs} blocks: "
              f"chi2/block {c['block_chi2']:.2f} (limit {c['block_limit']:.2f}, {c['blocks']} blocks), "
              f"block RMSE {c['block_rmse']:.2%} of the mean (noise {c['block_noise']:.2%}, excess "
              f"{c['block_excess']:.2%})", file=sys.stderr)
        c["agrees"] = abs(c["z"]) <= 4 and c["block_chi2"] <= c["block_limit"]
        if not c["agrees"]:
            what = (f"image mean differs from the reference (z = {c['z']:.1f})" if abs(c["z"]) > 4 else
                    f"blocks differ from the reference (chi2/block {c['block_chi2']:.2f} > {c['block_limit']:.2f})")
            if not a.allow_mismatch:
                sys.exit(f"{k}: {what}; not timing a different image")
            print(f"  {k}: {what}: timed anyway (--allow-mismatch), no speed claim on this scene", file=sys.stderr)

    if a.check_only:
        if a.json:
            pathlib.Path(a.json).write_text(json.dumps({"scene": str(scene_path), "notes": sorted(notes),
                                                        "checks": checks}, indent=1))
        return

    # --- alternate the renderers ---
    samples = w * h * a.spp
    results = {}
    for threads in (int(t) for t in a.threads.split(",")):
        times = {"ember": []}
        errors = {"ember": []}
        walls = {"ember": []}
        floors = []
        for v in a.variants.split(","):
            times[v], errors[v], walls[v] = [], [], []
            render_mitsuba(v, threads, 99)  # warm-up: JIT compilation, scene load
        for r in range(a.runs):
            img, _, t = run_ember(a.spp, threads, 100 + r, tmp / "t.exr", wall=walls["ember"])
            times["ember"].append(t)
            errors["ember"].append(relmse(img))
            floors.append(ember_floor(threads))
            for v in a.variants.split(","):
                img, t = render_mitsuba(v, threads, 100 + r)
                times[v].append(t)
                errors[v].append(relmse(img))
                walls[v].append(mitsuba_process(v, threads, 100 + r))
        results[threads] = {}
        for k in times:
            t, e = statistics.median(times[k]), statistics.median(errors[k])
            results[threads][k] = {"msamples_s": samples / t / 1e6, "time_s": t, "relmse": e,
                                   "efficiency": 1.0 / (e * t), "wall_s": statistics.median(walls[k])}
        # Embree's traversal alone, at Ember's relMSE: the most any renderer tracing these
        # rays through Embree (with this estimator) can reach, whatever its shading costs.
        floor_s = statistics.median(floors) * 1e-6 * samples
        e = results[threads]["ember"]
        results[threads]["ceiling"] = {"msamples_s": samples / floor_s / 1e6, "time_s": floor_s,
                                       "relmse": e["relmse"], "efficiency": 1.0 / (e["relmse"] * floor_s)}
    print(f"\n{label}, medians of {a.runs} alternated runs:")
    names = ["ember"] + a.variants.split(",")
    print("| threads | renderer | mean (z against the reference) | M samples/s | time (s) | relMSE | efficiency 1/(relMSE·s) | Ember's speed ratio | Ember's efficiency ratio | end to end (s) | Ember's end-to-end ratio |")
    print("|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for t, r in results.items():
        for n in names:
            x = r[n]
            ratio = "" if n == "ember" else f"{r['ember']['msamples_s'] / x['msamples_s']:.2f}×"
            eff = "" if n == "ember" else f"{r['ember']['efficiency'] / x['efficiency']:.2f}×"
            wall = "" if n == "ember" else f"{x['wall_s'] / r['ember']['wall_s']:.2f}×"
            c = checks[n]
            agree = f"{c['mean']:.5f} (z {c['z']:+.1f}{'' if c['agrees'] else ', differs'})"
            print(f"| {t} | {n} | {agree} | {x['msamples_s']:.3f} | {x['time_s']:.3f} | {x['relmse']:.3e} | {x['efficiency']:.1f} | {ratio} | {eff} | {x['wall_s']:.2f} | {wall} |")
    print("\nEmbree's traversal ceiling: the render's own rays traced by Embree in their fastest query mode "
          "(single rays, packets of the native width, or packets sorted for coherence; `ember bench --ceiling`; the faster of "
          "Embree's medium and high build qualities) with shading, "
          "sampling and film free, at Ember's relMSE; a ratio below 2× means no renderer tracing these rays "
          "through Embree with this estimator reaches 2× the peer:")
    print("| threads | ceiling M samples/s | ceiling efficiency | Ember now (share of the ceiling) | " +
          " | ".join(f"ceiling / {v} (speed, efficiency)" for v in a.variants.split(",")) + " |")
    print("|---:|---:|---:|---:|" + "---:|" * len(a.variants.split(",")))
    for t, r in results.items():
        c, e = r["ceiling"], r["ember"]
        cells = [f"{c['msamples_s'] / r[v]['msamples_s']:.2f}×, {c['efficiency'] / r[v]['efficiency']:.2f}×"
                 for v in a.variants.split(",")]
        print(f"| {t} | {c['msamples_s']:.3f} | {c['efficiency']:.1f} | {e['msamples_s'] / c['msamples_s']:.0%} | " +
              " | ".join(cells) + " |")
    if a.json:
        pathlib.Path(a.json).write_text(json.dumps(
            {"scene": str(scene_path), "notes": sorted(notes), "checks": checks, "results": results}, indent=1))


if __name__ == "__main__":
    main()
