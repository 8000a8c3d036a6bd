#!/usr/bin/env bash
# Where lavapipe spends the Vulkan engine's time: samples the untextured Crytek Sponza benchmark
# with `perf record`, dumps llvmpipe's JIT code (anonymous executable mappings) from the same
# process with gdb, and splits the JIT samples by function. Needs perf (linux-perf), gdb,
# binutils and a release build. Usage: ci/profile-lavapipe.sh [scene.toml]; PROFILE_FLAGS=" "
# times the textured scene (default --no-textures).
set -euo pipefail
scene=${1:-scenes/crytek-sponza.toml}
export EYERAYS_SCENE_PATH=${EYERAYS_SCENE_PATH:-../shared/scenes}
out=$(mktemp -d)
bin=target/release/eyerays
setarch -R perf record -F 2000 -o "$out/perf.data" \
  "$bin" bench "$scene" --engine vulkan ${PROFILE_FLAGS:---no-textures} --repeats 8 >"$out/bench.txt" 2>&1 &
sleep 1
pid=$(pgrep -n -f "$bin bench")
# Wait until the kernel runs (JIT code exists), then dump every anonymous r-xp mapping.
for _ in $(seq 60); do
  maps=$(awk '$2 == "r-xp" && NF == 5 {print $1}' "/proc/$pid/maps" 2>/dev/null || true)
  [ -n "$maps" ] && grep -q "vulkan device" "$out/bench.txt" && break
  sleep 0.5
done
args=()
for m in $maps; do args+=(-ex "dump binary memory $out/jit-${m%-*}.bin 0x${m%-*} 0x${m#*-}"); done
gdb -p "$pid" -batch "${args[@]}" >/dev/null 2>&1
wait
perf script -i "$out/perf.data" -F ip,dso 2>/dev/null | awk '{print $1, $2}' >"$out/ips.txt"
for f in "$out"/jit-*.bin; do
  base=${f##*jit-}; base=${base%.bin}
  objdump -D -b binary -m i386:x86-64 --adjust-vma="0x$base" "$f" >>"$out/jit.asm"
done
python3 - "$out" <<'PY'
import collections, re, sys
out = sys.argv[1]
ips = collections.Counter()
dsos = collections.Counter()
for line in open(f"{out}/ips.txt"):
    ip, dso = line.split(maxsplit=1)
    dsos["JIT" if "unknown" in dso or "perf-" in dso else dso.strip()] += 1
    ips[int(ip, 16)] += 1
total = sum(dsos.values())
print("samples by object:")
for d, n in dsos.most_common(6):
    print(f"  {100 * n / total:5.1f} %  {d}")
funcs, body, start, s = [], [], None, 0
for line in open(f"{out}/jit.asm"):
    m = re.match(r"\s*([0-9a-f]+):\s+(?:[0-9a-f]{2} )+\s*(.*)", line)
    if not m:
        continue
    a, ins = int(m.group(1), 16), m.group(2).strip()
    start = a if start is None else start
    s += ips.get(a, 0); body.append((a, ins))
    if ins == "ret":
        funcs.append((s, start, body)); start, s, body = None, 0, []
jit = sum(f[0] for f in funcs) or 1
print("JIT functions (share of JIT samples, start, instructions):")
for s, a, b in sorted(funcs, key=lambda f: -f[0])[:5]:
    print(f"  {100 * s / jit:5.1f} %  {a:#x}  {len(b)}")
# Inside the biggest function (the kernel body): moves, and the hottest 100-instruction stretches.
s, a, b = max(funcs, key=lambda f: f[0])
s = s or 1
moves = sum(ips.get(x, 0) for x, i in b if i.split()[:1] and i.split()[0].lstrip("v").startswith("mov"))
print(f"kernel body: {100 * moves / s:.1f} % of its samples on mov instructions")
# Loops: each backward jump in the body closes one; innermost first by size. The shares say
# where the walk's time goes (node loop, leaf loop, alpha-retrace loop around them).
loops = []
for x, i in b:
    m = re.match(r"j\w+\s+0x([0-9a-f]+)", i)
    if m and a <= int(m.group(1), 16) < x:
        lo = int(m.group(1), 16)
        inside = [(y, j) for y, j in b if lo <= y <= x]
        loops.append((sum(ips.get(y, 0) for y, _ in inside), len(inside), lo))
print("loops in the kernel body (share of its samples, instructions per iteration, start):")
for w, n, lo in sorted(loops, reverse=True)[:6]:
    print(f"  {100 * w / s:5.1f} %  {n:6d}  {lo:#x}")
windows = sorted(((sum(ips.get(x, 0) for x, _ in b[k:k + 100]), k) for k in range(0, len(b), 100)), reverse=True)
for w, k in windows[:3]:
    print(f"  {100 * w / s:5.1f} %  stretch at {b[k][0]:#x} (disassembly in jit.asm)")
PY
grep "| vulkan" "$out/bench.txt" || true
echo "perf data, dumps and disassembly: $out"
