#!/usr/bin/env bash
# The farm recipe for real, on a one-node Slurm cluster (ci/farm/cluster.sh): a 4-tile Cornell
# box through ci/farm/submit.sh must equal a single render bit for bit; a job array with one
# task killed leaves no frame, and re-running the same submission renders only the missing
# tile. Then the same tile commands under GNU parallel. Needs target/release/eyerays (the test
# build makes it) and root; fails loudly when Slurm or parallel is missing.
set -euo pipefail
cd "$(dirname "$0")/../.."
B=$PWD/target/release/eyerays
[ -x "$B" ] || { echo "test-slurm.sh: $B not built (cargo build --release)" >&2; exit 1; }
command -v parallel >/dev/null || { echo "test-slurm.sh: GNU parallel missing (ci/install-deps.sh)" >&2; exit 1; }
bash ci/farm/cluster.sh start >/dev/null
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
args=(--size 160x100 --spp 4)
"$B" render "${args[@]}" -o "$T/single.exr" 2>/dev/null
"$B" render "${args[@]}" -o "$T/single.png" 2>/dev/null

wait_for() { # job ids...
  for _ in $(seq 600); do
    [ -z "$(squeue -h -j "$(IFS=,; echo "$*")" 2>/dev/null)" ] && return 0
    sleep 0.2
  done
  echo "test-slurm.sh: jobs $* still queued after 120 s" >&2
  squeue >&2
  exit 1
}
same_as_single() { # dir
  # Printed to stderr by a redirect (opening /dev/stderr would truncate a log file).
  local d
  d=$("$B" diff "$T/single.exr" "$1/frame-0000.exr")
  echo "$d" >&2
  grep -q " 0 of 16000 pixels differ" <<<"$d"
  cmp "$T/single.png" "$1/frame-0000.png"
}

echo "slurm: 4 tiles through a job array and a dependent merge"
read -r tiles merge < <(EYERAYS_BIN=$B bash ci/farm/submit.sh "$T/a" 4 1 "${args[@]}")
wait_for "$tiles" "$merge"
same_as_single "$T/a"

echo "slurm: task 1 killed before it ran, the merge cancelled, the re-run renders tile 1 only"
read -r tiles merge < <(EYERAYS_BIN=$B SBATCH_OPTS=--hold bash ci/farm/submit.sh "$T/b" 4 1 "${args[@]}")
scancel "${tiles}_1"
scontrol release "$tiles"
scontrol release "$merge" 2>/dev/null || true
wait_for "$tiles" "$merge"
[ ! -e "$T/b/frame-0000/tile-0001.exr" ] && [ ! -e "$T/b/frame-0000.exr" ] || {
  echo "test-slurm.sh: the killed task's tile or the merged frame exists" >&2
  exit 1
}
[ -e "$T/b/frame-0000/tile-0000.exr" ] && [ -e "$T/b/frame-0000/tile-0003.exr" ]
read -r tiles merge < <(EYERAYS_BIN=$B bash ci/farm/submit.sh "$T/b" 4 1 "${args[@]}")
wait_for "$tiles" "$merge"
for i in 0 2 3; do grep -q "skipped" "$T/b/eyerays-tile-${tiles}_$i.log"; done
if grep -q "skipped" "$T/b/eyerays-tile-${tiles}_1.log"; then
  echo "test-slurm.sh: tile 1 was not rendered again" >&2
  exit 1
fi
same_as_single "$T/b"

echo "GNU parallel: the same tile commands on this machine"
mkdir -p "$T/c/frame-0000"
parallel "$B" render "${args[@]}" --tile {}/4 --skip-existing -o "$T/c/frame-0000/tile-{}.exr" ::: 0 1 2 3 2>/dev/null
"$B" merge "$T"/c/frame-0000/tile-*.exr -o "$T/c/frame-0000.exr" 2>/dev/null
"$B" merge "$T"/c/frame-0000/tile-*.exr -o "$T/c/frame-0000.png" 2>/dev/null
same_as_single "$T/c"
bash ci/farm/cluster.sh stop
echo "test-slurm.sh: ok"
