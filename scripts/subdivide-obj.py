#!/usr/bin/env python3
"""1:4 midpoint subdivision of a triangle OBJ (positions only), for the >=1M-triangle
benchmark mesh: the Stanford armadillo (345,944 triangles) subdivided once gives 1,383,776.

Usage: scripts/subdivide-obj.py IN.obj OUT.{obj,ply}
OUT.ply is binary little-endian PLY (float positions, int indices): the format to use for
large meshes, which Ember reads without parsing text. The output is generated, never
committed."""
import os
import struct
import sys


def main(src, dst):
    verts, faces = [], []
    with open(src) as f:
        for line in f:
            if line.startswith("v "):
                verts.append(tuple(float(x) for x in line.split()[1:4]))
            elif line.startswith("f "):
                idx = [int(w.split("/")[0]) for w in line.split()[1:]]
                idx = [i - 1 if i > 0 else len(verts) + i for i in idx]
                for k in range(1, len(idx) - 1):
                    faces.append((idx[0], idx[k], idx[k + 1]))
    mid = {}

    def midpoint(a, b):
        key = (a, b) if a < b else (b, a)
        if key not in mid:
            pa, pb = verts[a], verts[b]
            verts.append(tuple((x + y) * 0.5 for x, y in zip(pa, pb)))
            mid[key] = len(verts) - 1
        return mid[key]

    out = []
    for a, b, c in faces:
        ab, bc, ca = midpoint(a, b), midpoint(b, c), midpoint(c, a)
        out += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
    tmp = dst + ".tmp"
    if dst.endswith(".ply"):
        with open(tmp, "wb") as f:
            f.write(
                (
                    "ply\nformat binary_little_endian 1.0\n"
                    f"comment {src} subdivided 1:4 by scripts/subdivide-obj.py\n"
                    f"element vertex {len(verts)}\n"
                    "property float x\nproperty float y\nproperty float z\n"
                    f"element face {len(out)}\n"
                    "property list uchar int vertex_indices\nend_header\n"
                ).encode()
            )
            f.write(b"".join(struct.pack("<3f", *v) for v in verts))
            f.write(b"".join(struct.pack("<B3i", 3, *t) for t in out))
    else:
        with open(tmp, "w") as f:
            f.write(f"# {src} subdivided 1:4 ({len(out)} triangles) by scripts/subdivide-obj.py\n")
            f.write("".join(f"v {x:.6g} {y:.6g} {z:.6g}\n" for x, y, z in verts))
            f.write("".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in out))
    os.replace(tmp, dst)
    print(f"{dst}: {len(verts)} vertices, {len(out)} triangles")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
