#!/usr/bin/env bash
# Joins each frame's tiles into EYERAYS_OUT/frame-NNNN.exr (and .png); submitted by
# ci/farm/submit.sh to run after every tile task succeeded (--dependency=afterok).
#SBATCH --job-name=eyerays-merge
#SBATCH --output=eyerays-merge-%j.log
set -euo pipefail
for ((f = 0; f < EYERAYS_FRAMES; f++)); do
  dir=$(printf '%s/frame-%04d' "$EYERAYS_OUT" "$f")
  for ext in exr png; do
    "$EYERAYS_BIN" merge "$dir"/tile-*.exr -o "$dir.$ext"
  done
done
