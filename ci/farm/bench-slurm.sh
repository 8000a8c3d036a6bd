#!/usr/bin/env bash
# Wall time of one 3840×2160 Crytek Sponza frame as 1, 4 and 16 tiles through the one-node
# Slurm cluster (each task given both cores: one task at a time), beside a plain render of the
# same frame, each task's own wall time (from a timing wrapper) and the merge's, for the
# per-task overhead and the projection to K machines in docs/benchmarks.md. As root; needs target/release/eyerays.
#   ci/farm/bench-slurm.sh [SIZE] [TILE_COUNTS...]   (default 3840x2160 1 4 16)
set -euo pipefail
cd "$(dirname "$0")/../.."
export EYERAYS_SCENE_PATH=${EYERAYS_SCENE_PATH:-$(cd .. && pwd)/shared/scenes}
size=${1:-3840x2160}
shift || true
counts=("$@")
[ ${#counts[@]} -gt 0 ] || counts=(1 4 16)
B=$PWD/target/release/eyerays
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
cat >"$T/timed" <<W
#!/usr/bin/env bash
s=\$(date +%s.%N); "$B" "\$@"; rc=\$?
echo "\$(date +%s.%N) \$s" >>"$T/tasks-\$SLURM_ARRAY_JOB_ID"
exit \$rc
W
chmod +x "$T/timed"
bash ci/farm/cluster.sh start >/dev/null
args=(scenes/crytek-sponza.toml --size "$size")
s=$(date +%s.%N)
"$B" render "${args[@]}" --threads 2 -o "$T/plain.exr" 2>/dev/null
plain=$(echo "$(date +%s.%N) - $s" | bc)
echo "plain render (no Slurm), 2 threads: $plain s"
for n in "${counts[@]}"; do
  s=$(date +%s.%N)
  read -r tiles merge < <(EYERAYS_BIN=$T/timed SBATCH_OPTS=--cpus-per-task=2 \
    bash ci/farm/submit.sh "$T/out-$n" "$n" 1 "${args[@]}")
  while [ -n "$(squeue -h -j "$tiles,$merge")" ]; do sleep 0.1; done
  wall=$(echo "$(date +%s.%N) - $s" | bc)
  "$B" diff "$T/plain.exr" "$T/out-$n/frame-0000.exr" | grep -q " 0 of .* pixels differ"
  tasks=$(awk '{printf "%.2f ", $1 - $2}' "$T/tasks-$tiles")
  echo "$n tiles: submit to merged frame $wall s; task wall times (s): $tasks"
  for ext in exr png; do
    s=$(date +%s.%N)
    "$B" merge "$T/out-$n"/frame-0000/tile-*.exr -o "$T/remerge.$ext" 2>/dev/null
    echo "$n tiles: eyerays merge to .$ext alone $(echo "$(date +%s.%N) - $s" | bc) s"
  done
done
bash ci/farm/cluster.sh stop
