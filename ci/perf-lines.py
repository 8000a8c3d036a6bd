#!/usr/bin/env python3
"""Per-source-line shares of one function's `perf` samples, inlined frames included.

Reads `perf script -F ip,sym,symoff` lines on stdin (samples of every function; those of
`SYM` are kept), maps each sample to its address in BIN through `nm`, asks `addr2line -i` for
its chain of inlined frames, and counts the samples by the outermost DEPTH frames under the
function (the function's own line first, then the line it inlined, …). PREFIX keeps only the
chains that start with it, to look inside one line: `… 2 'src/cpu/packet_shade.rs:167'`.
Usage: perf script … | ci/perf-lines.py BIN SYM DEPTH [PREFIX]   (ci/perf-cpu.sh runs it)
"""
import collections
import os
import subprocess
import sys

binary, sym, depth = sys.argv[1], sys.argv[2], int(sys.argv[3])
prefix = sys.argv[4] if len(sys.argv) > 4 else ""

counts = collections.Counter()
for line in sys.stdin:
    fields = line.split()
    if len(fields) >= 2 and fields[-1].startswith(sym + "+0x"):
        counts[fields[-1]] += 1
if not counts:
    sys.exit(f"no samples of {sym}")

# perf prints the demangled name without its hash; `nm -C` gives the same name and its address.
base = {}
for line in subprocess.run(["nm", "-C", binary], capture_output=True, text=True, check=True).stdout.splitlines():
    parts = line.split(" ", 2)
    if len(parts) == 3 and parts[0]:
        base.setdefault(parts[2], int(parts[0], 16))
addresses, samples = [], []
for where, n in counts.items():
    name, offset = where.rsplit("+", 1)
    if name not in base:
        sys.exit(f"{name} is not a symbol of {binary}")
    addresses.append(hex(base[name] + int(offset, 16)))
    samples.append(n)

out = subprocess.run(["addr2line", "-a", "-i", "-e", binary] + addresses,
                     capture_output=True, text=True, check=True).stdout.splitlines()
chains = []
for line in out:
    if line.startswith("0x"):
        chains.append([])
    else:
        # "file:line (discriminator n)" → "file:line", paths relative to the checkout or the std library.
        frame = line.split(" (")[0]
        for root in (os.getcwd() + "/", "/library/"):
            if root in frame:
                frame = frame.split(root, 1)[1]
        chains[-1].append(frame)

total = sum(samples)
by_chain = collections.Counter()
for chain, n in zip(chains, samples):
    # addr2line lists the innermost frame first; the function's own frame is the last. Frames
    # of the simd_variants wrapper (the function's outermost lines) are kept: they name the body.
    key = " > ".join(chain[::-1][:depth])
    if key.startswith(prefix):
        by_chain[key] += n
print(f"{total} samples of {sym}; by the outermost {depth} inlined frames:")
for key, n in by_chain.most_common(40):
    print(f"{n:8d} {100 * n / total:5.1f} %  {key}")
