#!/usr/bin/env bash
# Runs `ember bench` on the benchmark scenes (static, and with every mesh deforming) and
# prints the README's tables: Embree against the Rust BVH ("Rust BVH"), and where Embree
# renders spend their time: raw traversal of the render's rays against everything else,
# thread scaling, and the cost of motion blur beyond traversal ("Speed"). Scenes whose
# meshes are not present (../shared, or the generated armadillo) are skipped.
#
# Usage: scripts/bench-all.sh [OUT_DIR]   (JSON per scene in OUT_DIR, default target/bench)
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-target/bench}"
mkdir -p "$out"
cargo build --release -q
if [ ! -f target/generated/armadillo-1m.ply ] && [ -f ../shared/scenes/armadillo/armadillo.obj ]; then
    mkdir -p target/generated
    python3 scripts/subdivide-obj.py ../shared/scenes/armadillo/armadillo.obj target/generated/armadillo-1m.ply >&2
fi
scenes=(
    "cornell-box/cornell-box-original.toml"
    "shared/bunny-in-box.toml"
    "shared/sponza-sky.toml"
    "shared/sponza-textured.toml"
    "shared/conference-lights.toml"
    "shared/armadillo-1m.toml"
    "killeroo-moving/killeroo-frozen.toml"
    "killeroo-moving/killeroo-moving.toml"
    "killeroo-moving/killeroo-deforming.toml"
)
for s in "${scenes[@]}"; do
    if ! ./target/release/ember check "scenes/$s" >/dev/null 2>&1; then
        echo "skipping $s (meshes not present)" >&2
        continue
    fi
    name=$(basename "$s" .toml)
    modes=("" "--motion")
    # The killeroo scenes are the authored static/moving pair (moving: as moving instances,
    # and as deforming meshes): no synthetic motion.
    case "$name" in killeroo-*) modes=("") ;; esac
    for motion in "${modes[@]}"; do
        tag="$name${motion:+-motion}"
        echo "== $tag" >&2
        ./target/release/ember bench "scenes/$s" --res 256x256 --runs "${RUNS:-5}" --render-spp 16 --ceiling $motion --json "$out/$tag.json" > "$out/$tag.md" || echo "failed: $tag" >&2
    done
done
python3 - "$out" <<'PY'
import json, pathlib, sys
rows = []
for f in sorted(pathlib.Path(sys.argv[1]).glob("*.json")):
    r = json.loads(f.read_text())
    b = {x["backend"]: x for x in r["backends"]}
    if "embree" not in b or "bvh" not in b:
        continue
    for e, v in zip(b["embree"]["rates"], b["bvh"]["rates"]):
        ratio = lambda k: e[k] / v[k] if v[k] else float("nan")
        rows.append(f"| {f.stem} | {r['triangles']:,} | {e['threads']} | "
                    f"{b['embree']['build_s']:.3f} / {b['bvh']['build_s']:.3f} | "
                    f"{e['camera_mrays_s']:.1f} / {v['camera_mrays_s']:.1f} ({ratio('camera_mrays_s'):.2f}×) | "
                    f"{e['bounce_mrays_s']:.1f} / {v['bounce_mrays_s']:.1f} ({ratio('bounce_mrays_s'):.2f}×) | "
                    f"{e['shadow_mrays_s']:.1f} / {v['shadow_mrays_s']:.1f} ({ratio('shadow_mrays_s'):.2f}×) | "
                    f"{e['render_msamples_s']:.2f} / {v['render_msamples_s']:.2f} ({ratio('render_msamples_s'):.2f}×) |")
print("| scene | triangles | threads | build s (Embree / BVH) | camera Mrays/s | bounce Mrays/s | shadow Mrays/s | render Msamples/s |")
print("|---|---:|---:|---:|---:|---:|---:|---:|")
print("\n".join(rows))

# Embree only: per camera sample, raw traversal of its rays (the recorded mix) against the
# full render; 2-thread throughput over 1-thread; motion blur's cost beyond traversal.
runs = {}
for f in sorted(pathlib.Path(sys.argv[1]).glob("*.json")):
    r = json.loads(f.read_text())
    e = {x["backend"]: x for x in r["backends"]}.get("embree")
    if e:
        runs[f.stem] = {x["threads"]: x for x in e["rates"]}
print()
print("| scene | threads | render µs/sample | raw traversal µs/sample | rest µs/sample | traversal share | traversal floor µs/sample (fastest mode) | ceiling M samples/s | 2-thread scaling | threads busy |")
print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
for name, by_t in runs.items():
    for t, x in sorted(by_t.items()):
        scale = by_t[t]["render_msamples_s"] / by_t[1]["render_msamples_s"] if t != 1 and 1 in by_t else None
        c = x.get("ceiling") or {}
        floor = f"{c['floor_us_per_sample']:.3f}" if c else ""
        ceiling = f"{c['ceiling_msamples_s']:.2f}" if c else ""
        busy = f"{100 * x['render_busy']:.1f} %" if x.get("render_busy") is not None else ""
        print(f"| {name} | {t} | {x['render_us_per_sample']:.3f} | {x['traversal_us_per_sample']:.3f} | "
              f"{x['render_us_per_sample'] - x['traversal_us_per_sample']:.3f} | {100 * x['traversal_share']:.0f} % | "
              f"{floor} | {ceiling} | " + (f"{scale:.2f}×" if scale else "") + f" | {busy} |")
print()
print("| scene (every mesh deforming) | threads | render slowdown | raw traversal slowdown | rest µs/sample (static → moving) | motion cost beyond traversal |")
print("|---|---:|---:|---:|---:|---:|")
for name, by_t in runs.items():
    still = runs.get(name.removesuffix("-motion")) if name.endswith("-motion") else None
    if not still:
        continue
    for t, m in sorted(by_t.items()):
        s0 = still[t]
        rest0 = s0["render_us_per_sample"] - s0["traversal_us_per_sample"]
        rest1 = m["render_us_per_sample"] - m["traversal_us_per_sample"]
        print(f"| {name.removesuffix('-motion')} | {t} | {m['render_us_per_sample'] / s0['render_us_per_sample']:.2f}× | "
              f"{m['traversal_us_per_sample'] / s0['traversal_us_per_sample']:.2f}× | {rest0:.3f} → {rest1:.3f} | "
              f"{100 * (rest1 - rest0) / m['render_us_per_sample']:+.0f} % of the moving render |")
PY
