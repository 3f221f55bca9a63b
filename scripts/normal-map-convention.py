#!/usr/bin/env python3
"""Which way the green channel of Crytek Sponza's tangent-space normal maps (`*_ddn.png`)
points, measured: a height field h(u, v) has the tangent-space normal
n ~ normalize(-dh/du, -dh/dv, 1), so red (2r - 1) correlates positively with -dh/du, and
green (2g - 1) with -dh/dv in the map's own v convention: v up the image (OpenGL's, Ember's
default) or v down (DirectX's).

Two height sources: McGuire's `*_bump.png` (which he derived from these normal maps), and,
independent of him, the luminance of each diffuse map (baked occlusion darkens grooves; a
weaker proxy, valid where the red correlation is positive).

Usage: target/mitsuba-venv/bin/python scripts/normal-map-convention.py [TEXTURE_DIR]
(needs numpy and Pillow; the default folder is ../shared/scenes/crytek-sponza-textured/textures)
"""
import pathlib
import sys

import numpy as np
from PIL import Image

ROOT = pathlib.Path(__file__).resolve().parent.parent
DIR = pathlib.Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT.parent / "shared/scenes/crytek-sponza-textured/textures"
DIFFUSE = {"background": "background.png", "chain_texture": "chain_texture.png", "lion": "lion.png",
           "spnza_bricks_a": "spnza_bricks_a_diff.png", "sponza_arch": "sponza_arch_diff.png",
           "sponza_column_a": "sponza_column_a_diff.png", "sponza_column_b": "sponza_column_b_diff.png",
           "sponza_column_c": "sponza_column_c_diff.png", "sponza_thorn": "sponza_thorn_diff.png",
           "vase": "vase_dif.png", "vase_round": "vase_round.png"}


def grey(path, shape):
    img = Image.open(path).convert("L").resize((shape[1], shape[0]), Image.BILINEAR)
    return np.asarray(img, dtype=np.float64) / 255


def correlations(n, h):
    """corr(red, -dh/du), corr(green, -dh/dv) with v up, and with v down (central
    differences, wrapping: the textures tile; image rows run down)."""
    dh_du = (np.roll(h, -1, 1) - np.roll(h, 1, 1)) / 2
    dh_drow = (np.roll(h, -1, 0) - np.roll(h, 1, 0)) / 2
    c = lambda a, b: np.corrcoef(a.ravel(), b.ravel())[0, 1]
    return c(n[..., 0], -dh_du), c(n[..., 1], dh_drow), c(n[..., 1], -dh_drow)


print("| normal map | height | corr(r, -dh/du) | corr(g, -dh/dv), v up (OpenGL) | v down (DirectX) |")
print("|---|---|---:|---:|---:|")
votes = {"OpenGL": 0, "DirectX": 0}
for stem, diffuse in DIFFUSE.items():
    n = np.asarray(Image.open(DIR / f"{stem}_ddn.png").convert("RGB"), dtype=np.float64) / 255 * 2 - 1
    for label, path in (("bump map", DIR / f"{stem}_bump.png"), ("diffuse luminance", DIR / diffuse)):
        if not path.exists():
            continue
        r, up, down = correlations(n, grey(path, n.shape))
        if r > 0:
            votes["OpenGL" if up > down else "DirectX"] += 1
        print(f"| {stem}_ddn.png | {label} | {r:+.3f} | {up:+.3f} | {down:+.3f} |")
print(f"\nconvention with the larger green correlation (where red correlates positively): {votes}")
