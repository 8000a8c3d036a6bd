#!/usr/bin/env bash
# Alternating A/B timing of two or more eyerays binaries on lavapipe: each round runs
# `eyerays bench` (untextured Crytek Sponza, Vulkan engine, 7 renders) once per binary, in turn,
# and keeps that run's fastest frame; the last lines give each binary's per-round minima, their
# minimum and median. Alternating rounds and minima because this machine's run-to-run noise
# (10-20 %) is larger than many of the differences measured with it.
# Usage: ci/compare-builds.sh ROUNDS SIZE BIN... (e.g. ci/compare-builds.sh 3 1280x720 /tmp/a /tmp/b)
# TEXTURES=1 times the textured scene instead; ENGINE=cpu times the CPU engine on 2 threads
# (THREADS=1: one thread, the steadiest on a shared machine); REPEATS sets the renders a round
# (default 7).
set -euo pipefail
rounds=$1 size=$2
shift 2
cd "$(dirname "$0")/.."
export EYERAYS_SCENE_PATH=${EYERAYS_SCENE_PATH:-$(cd .. && pwd)/shared/scenes}
flags=(--engine "${ENGINE:-vulkan}" --threads "${THREADS:-2}" --repeats "${REPEATS:-7}" --size "$size")
[ "${TEXTURES:-0}" = 1 ] || flags+=(--no-textures)
declare -A runs
for _ in $(seq "$rounds"); do
  for b in "$@"; do
    # The bench table's last row is the Vulkan run; column 6 is its fastest render.
    m=$("$b" bench scenes/crytek-sponza.toml "${flags[@]}" 2>&1 | tail -1 | cut -d'|' -f6 | tr -d ' ' || true)
    # A bench that refused its image (or failed) has no time to report.
    [[ $m =~ ^[0-9.]+$ ]] || { echo "$b: bench failed or refused its image" >&2; exit 1; }
    runs[$b]="${runs[$b]:-} $m"
  done
done
for b in "$@"; do
  sorted=$(tr ' ' '\n' <<<"${runs[$b]}" | grep . | sort -n)
  n=$(wc -l <<<"$sorted")
  echo "$b:${runs[$b]} s | min $(head -1 <<<"$sorted") median $(sed -n "$(((n + 1) / 2))p" <<<"$sorted")"
done
