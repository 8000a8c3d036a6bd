#!/usr/bin/env bash
# One task of the eyerays job array: tile (task mod TILES) of frame (task div TILES).
# Submitted by ci/farm/submit.sh, which sets EYERAYS_BIN, EYERAYS_OUT, EYERAYS_TILES,
# EYERAYS_FRAMES and EYERAYS_ARGS (the render's scene and options, e.g. "scenes/x.toml --size
# 3840x2160"). A tile whose complete EXR of this render exists already is skipped, so re-running
# the array after a failure renders only what is missing.
#SBATCH --job-name=eyerays-tile
#SBATCH --requeue
#SBATCH --cpus-per-task=1
#SBATCH --output=eyerays-tile-%A_%a.log
set -euo pipefail
task=${SLURM_ARRAY_TASK_ID:?run as a Slurm array task}
tile=$((task % EYERAYS_TILES))
frame=$((task / EYERAYS_TILES))
out=$(printf '%s/frame-%04d' "$EYERAYS_OUT" "$frame")
mkdir -p "$out"
frames=()
if [ "$EYERAYS_FRAMES" -gt 1 ]; then frames=(--turntable "$EYERAYS_FRAMES" --frame "$frame"); fi
# shellcheck disable=SC2086 # EYERAYS_ARGS is a list of render options
exec "$EYERAYS_BIN" render $EYERAYS_ARGS "${frames[@]}" --threads "${SLURM_CPUS_PER_TASK:-1}" \
  --tile "$tile/$EYERAYS_TILES" --skip-existing -o "$(printf '%s/tile-%04d.exr' "$out" "$tile")"
