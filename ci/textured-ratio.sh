#!/usr/bin/env bash
# What textures cost the CPU engine, paired: each round runs `eyerays bench` (7 checked renders)
# on Crytek Sponza 1280×720 from the benchmark camera textured (trilinear, the default), then
# untextured (`--no-textures`), and prints the ratio of their throughputs (textured / untextured,
# each from its fastest render: a burst of load on this shared machine slows several renders in
# a row, which moves even a median of 7); the last line gives the median and range of the
# rounds' ratios. Paired in one run, because the load drifts more between separate runs than
# the textures cost.
# Usage: ci/textured-ratio.sh [ROUNDS] [THREADS]   (EYERAYS_BIN: the binary, default target/release/eyerays)
set -euo pipefail
rounds=${1:-5} threads=${2:-2}
cd "$(dirname "$0")/.."
export EYERAYS_SCENE_PATH=${EYERAYS_SCENE_PATH:-$(cd .. && pwd)/shared/scenes}
B=${EYERAYS_BIN:-target/release/eyerays}
mrays() {
  "$B" bench scenes/crytek-sponza.toml --size 1280x720 --threads "$threads" --engine cpu --repeats 7 \
    --json "$@" | python3 -c 'import json,sys; d=json.loads(sys.stdin.readline()); assert d["check"]["ok"]; print(d["width"]*d["height"]*d["spp"]/d["render_seconds"]["min"]/1e6)'
}
ratios=()
for r in $(seq "$rounds"); do
  t=$(mrays)
  u=$(mrays --no-textures)
  ratio=$(python3 -c "print(f'{$t / $u:.3f}')")
  ratios+=("$ratio")
  echo "round $r: textured $(printf %.2f "$t") Mrays/s, untextured $(printf %.2f "$u") Mrays/s, ratio ${ratio}x"
done
python3 - "$threads" "${ratios[@]}" <<'PY'
import statistics, sys
r = sorted(float(x) for x in sys.argv[2:])
print(f"textured / untextured, {sys.argv[1]} thread(s): median {statistics.median(r):.3f}x (min {r[0]:.3f}x, max {r[-1]:.3f}x) over {len(r)} rounds")
PY
