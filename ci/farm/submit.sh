#!/usr/bin/env bash
# Renders FRAMES frames of TILES tiles each on a Slurm cluster: one job array task per
# (frame, tile), then a merge job that runs once all of them succeeded.
#   ci/farm/submit.sh OUT_DIR TILES FRAMES RENDER_ARGS...
#   e.g. ci/farm/submit.sh /shared/out 16 1 scenes/crytek-sponza.toml --size 3840x2160
# Prints the two job ids ("TILES_JOB MERGE_JOB"). Extra sbatch options go in SBATCH_OPTS (e.g.
# "--partition=gpu --cpus-per-task=8"; sbatch also reads its SBATCH_* variables). Re-running
# the same command after a failure renders only the missing tiles. EYERAYS_BIN (default: the
# eyerays on PATH) must be reachable from every node, as must OUT_DIR and the scene files.
set -euo pipefail
if [ $# -lt 4 ]; then
  echo "usage: $0 OUT_DIR TILES FRAMES RENDER_ARGS..." >&2
  exit 2
fi
out=$1 tiles=$2 frames=$3
shift 3
here=$(cd "$(dirname "$0")" && pwd)
bin=${EYERAYS_BIN:-$(command -v eyerays)}
mkdir -p "$out"
export EYERAYS_BIN=$bin EYERAYS_OUT=$(cd "$out" && pwd) EYERAYS_TILES=$tiles EYERAYS_FRAMES=$frames
export EYERAYS_ARGS="$*"
# shellcheck disable=SC2086 # SBATCH_OPTS is a list of options
# Tasks run in this directory (relative scene paths hold); logs go to OUT_DIR.
tiles_job=$(sbatch --parsable ${SBATCH_OPTS:-} --chdir="$PWD" --export=ALL \
  --output="$EYERAYS_OUT/eyerays-tile-%A_%a.log" \
  --array=0-$((tiles * frames - 1)) "$here/render-tile.sbatch")
# shellcheck disable=SC2086
merge_job=$(sbatch --parsable ${SBATCH_OPTS:-} --chdir="$PWD" --export=ALL \
  --output="$EYERAYS_OUT/eyerays-merge-%j.log" \
  --dependency=afterok:"$tiles_job" --kill-on-invalid-dep=yes "$here/merge.sbatch")
echo "$tiles_job $merge_job"
