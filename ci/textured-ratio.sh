#!/usr/bin/env bash
# What textures cost the CPU engine, paired render by render: each round runs one
# `eyerays bench --against-untextured` on Crytek Sponza 1280×720 from the benchmark camera, which
# renders the scene as it ships (trilinear, the default) and loaded with `--no-textures`, back
# to back (the order swapping every other repeat), REPEATS times (both checked), and prints textured / untextured
# throughput as the median of those pairs. Paired within one process because this shared
# machine's speed shifts by tens of per cent between runs seconds apart, more than textures
# cost; the last line gives the median and range of the rounds' medians.
# Usage: ci/textured-ratio.sh [ROUNDS] [THREADS] [REPEATS]   (EYERAYS_BIN: the binary, default target/release/eyerays)
set -euo pipefail
rounds=${1:-5} threads=${2:-2} repeats=${3:-15}
cd "$(dirname "$0")/.."
export EYERAYS_SCENE_PATH=${EYERAYS_SCENE_PATH:-$(cd .. && pwd)/shared/scenes}
B=${EYERAYS_BIN:-target/release/eyerays}
ratios=()
for r in $(seq "$rounds"); do
  line=$("$B" bench scenes/crytek-sponza.toml --size 1280x720 --threads "$threads" --engine cpu \
    --repeats "$repeats" --build-repeats 1 --against-untextured --json | python3 -c '
import json, sys
runs = [json.loads(l) for l in sys.stdin if l.startswith("{")]
run = next(d for d in runs if "check" in d)
assert run["check"]["ok"]
ratio = next(d for d in runs if d.get("ratio") == "textured_over_untextured_throughput")
print("%.3f %.3f %.3f %d %.2f" % (ratio["median"], ratio["min"], ratio["max"], ratio["pairs"], run["rays_per_second"] / 1e6))')
  read -r med lo hi pairs mrays <<<"$line"
  ratios+=("$med")
  echo "round $r: textured $mrays Mrays/s (median render); textured / untextured ${med}x (median of $pairs pairs, ${lo}-${hi}x)"
done
python3 - "$threads" "${ratios[@]}" <<'PY'
import statistics, sys
r = sorted(float(x) for x in sys.argv[2:])
print(f"textured / untextured, {sys.argv[1]} thread(s): median {statistics.median(r):.3f}x (min {r[0]:.3f}x, max {r[-1]:.3f}x) over {len(r)} rounds")
PY
