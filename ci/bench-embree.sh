#!/usr/bin/env bash
# eyerays' CPU engine against Intel Embree 4.4 on the same eye rays, side by side in one run:
# Crytek Sponza 1280×720 from the benchmark camera, untextured, 2 threads. Each round runs
# `eyerays bench` (7 renders; eyerays shades, Embree only traces) and then the peer's cast.py
# (7 casts, ../shared/peers/README.md), and prints both medians and their ratio; the last line
# gives the median and range of the per-round ratios. Set up the peer once:
#   python3 -m venv /tmp/peers-venv && /tmp/peers-venv/bin/pip install -r ../shared/peers/requirements.txt
# Usage: ci/bench-embree.sh [ROUNDS]   (PEERS_PY: the venv's python, default /tmp/peers-venv/bin/python)
set -euo pipefail
rounds=${1:-3}
cd "$(dirname "$0")/.."
export EYERAYS_SCENE_PATH=${EYERAYS_SCENE_PATH:-$(cd .. && pwd)/shared/scenes}
B=${EYERAYS_BIN:-target/release/eyerays}
PY=${PEERS_PY:-/tmp/peers-venv/bin/python}
peers=$(cd "$EYERAYS_SCENE_PATH/../peers" && pwd)
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
ratios=()
for r in $(seq "$rounds"); do
  e=$("$B" bench scenes/crytek-sponza.toml --size 1280x720 --no-textures --threads 2 --engine cpu \
    --repeats 7 --json | python3 -c 'import json,sys; d=json.loads(sys.stdin.readline()); assert d["check"]["ok"]; print(d["rays_per_second"]/1e6)')
  p=$("$PY" "$peers/cast.py" "$EYERAYS_SCENE_PATH/sponza-crytek-capsaicin/Sponza.gltf" \
    --eye 15 5 -0.8 --target -20 7 -0.8 --up 0 1 0 --vfov 60 --width 1280 --height 720 \
    --threads 2 --embree-robust 0 --repeat 7 --out "$T/peer" 2>/dev/null | tail -1 |
    python3 -c 'import json,sys; print(json.loads(sys.stdin.read())["mrays_per_s_median"])')
  ratio=$(python3 -c "print(f'{$e / $p:.2f}')")
  ratios+=("$ratio")
  echo "round $r: eyerays $(printf %.2f "$e") Mrays/s, Embree $(printf %.2f "$p") Mrays/s, ratio ${ratio}x"
done
python3 - "${ratios[@]}" <<'PY'
import statistics, sys
r = sorted(float(x) for x in sys.argv[1:])
print(f"eyerays / Embree: median {statistics.median(r):.2f}x (min {r[0]:.2f}x, max {r[-1]:.2f}x) over {len(r)} rounds")
PY
