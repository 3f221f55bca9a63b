#!/usr/bin/env bash
# The efficiency study of the README ("Speed against error"): for each shipped scene, a
# high-spp reference, then `ember converge` over each choice (estimator, Russian roulette,
# sampler, backend) with an spp ladder and independent seeds; prints the efficiency table
# (1 / (relMSE × time) at the last step, relative to the first configuration of each
# comparison) with the geometric mean over the scenes, and the fitted slopes.
#
# Usage: scripts/efficiency-study.sh [OUT_DIR]     (default target/efficiency)
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-target/efficiency}"
res="${RES:-64x64}"
ref_spp="${REF_SPP:-8192}"
ladder="${LADDER:-1,2,4,8,16,32,64,128}"
runs="${RUNS:-4}"
mkdir -p "$out"
cargo build --release -q
ember=./target/release/ember
scenes=(
    "cornell-box/cornell-box-original.toml"
    "cornell-box/cornell-box-mirror.toml"
    "cornell-box/cornell-box-glossy.toml"
    "small-light.toml"
)
studies=(
    "integrator=bsdf,nee,mis"
    "roulette=off,0.95,0.6,throughput"
    "sampler=independent,sobol"
    "accel=embree,bvh"
)
for s in "${scenes[@]}"; do
    name=$(basename "$s" .toml)
    if [ ! -f "$out/$name-ref.exr" ]; then
        echo "== reference $name ($ref_spp spp)" >&2
        "$ember" render "scenes/$s" --res "$res" --spp "$ref_spp" --sampler independent --variance -q -o "$out/$name-ref.exr"
    fi
    for v in "${studies[@]}"; do
        key=${v%%=*}
        echo "== $name: $v" >&2
        # Slopes are only -0.5 for the independent sampler: use it except when comparing samplers.
        extra=()
        [ "$key" = sampler ] || extra=(--sampler independent)
        "$ember" converge "scenes/$s" --reference "$out/$name-ref.exr" --res "$res" \
            --spp-ladder "$ladder" --runs "$runs" --vary "$v" "${extra[@]}" -o "$out/$name-$key" > "$out/$name-$key.txt"
    done
done
python3 - "$out" <<'PY'
import json, math, pathlib, sys
out = pathlib.Path(sys.argv[1])
fits = {}
for f in sorted(out.glob("*/fit.json")):
    scene, key = f.parent.name.rsplit("-", 1)
    fits.setdefault(key, {})[scene] = json.loads(f.read_text())
for key, per_scene in fits.items():
    configs = [c["config"] for c in next(iter(per_scene.values()))]
    scenes = sorted(per_scene)
    print(f"\n**{key}**: efficiency relative to `{configs[0]}` (higher is better), slope of rel. RMSE vs spp, bias² (relative) ± s.e.\n")
    print("| config | " + " | ".join(scenes) + " | geometric mean |")
    print("|---|" + "---:|" * (len(scenes) + 1))
    for i, c in enumerate(configs):
        rel = []
        cells = []
        for s in scenes:
            rows = per_scene[s]
            e = rows[i]["efficiency_last_step"] / rows[0]["efficiency_last_step"]
            rel.append(e)
            sl = rows[i]["rel_rmse_vs_spp"]
            cells.append(f"{e:.2f} (slope {sl['slope']:.2f}±{sl['slope_ci95']:.2f}, bias² {rows[i]['bias2_rel_last_step']:.1e}±{rows[i]['bias2_rel_se_last_step']:.0e})")
        g = math.exp(sum(math.log(max(x, 1e-300)) for x in rel) / len(rel))
        print(f"| {c} | " + " | ".join(cells) + f" | {g:.2f} |")
PY
