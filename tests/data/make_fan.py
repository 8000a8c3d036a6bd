#!/usr/bin/env python3
"""Writes fan.gltf: a disc of 48 unindexed triangles around the origin in the plane y = 0
under a point light. Only every other triangle's centre vertex has a NORMAL (+y); the others
are (0, 0, 0), where eyerays takes the geometric normal. With five elements in six zero,
`gltf-transform sparse` stores NORMAL as a sparse accessor.
Usage: python3 make_fan.py > fan.gltf (see make_test_files.sh)."""
import base64, json, math, struct

n = 48
pos, nrm = [], []
for i in range(n):
    a, b = 2 * math.pi * i / n, 2 * math.pi * (i + 1) / n
    r = 0.5 if i % 2 == 0 else 0.35
    pos += [0.0, 0.0, 0.0, r * math.cos(b), 0.0, r * math.sin(b), r * math.cos(a), 0.0, r * math.sin(a)]
    nrm += ([0.0, 1.0, 0.0] if i % 2 == 0 else [0.0, 0.0, 0.0]) + [0.0, 0.0, 0.0] * 2
idx = []
blob = struct.pack(f"<{len(pos)}f", *pos) + struct.pack(f"<{len(nrm)}f", *nrm)
v = 3 * n
print(json.dumps({
    "asset": {"version": "2.0", "generator": "eyerays tests/data/make_fan.py"},
    "scene": 0,
    "scenes": [{"nodes": [0, 1, 2]}],
    "nodes": [
        {"mesh": 0},
        {"translation": [0.2, 0.6, 0.1], "extensions": {"KHR_lights_punctual": {"light": 0}}},
        {"translation": [0.0, 1.2, 0.9], "rotation": [-0.3826834, 0.0, 0.0, 0.9238795], "camera": 0},
    ],
    "cameras": [{"type": "perspective", "perspective": {"yfov": 0.9, "znear": 0.01}}],
    "extensionsUsed": ["KHR_lights_punctual"],
    "extensions": {"KHR_lights_punctual": {"lights": [{"type": "point", "intensity": 1.0}]}},
    "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "NORMAL": 1}}]}],
    "buffers": [{"byteLength": len(blob),
                 "uri": "data:application/octet-stream;base64," + base64.b64encode(blob).decode()}],
    "bufferViews": [
        {"buffer": 0, "byteOffset": 0, "byteLength": 12 * v},
        {"buffer": 0, "byteOffset": 12 * v, "byteLength": 12 * v},
    ],
    "accessors": [
        {"bufferView": 0, "componentType": 5126, "count": v, "type": "VEC3",
         "min": [-0.5, 0.0, -0.5], "max": [0.5, 0.0, 0.5]},
        {"bufferView": 1, "componentType": 5126, "count": v, "type": "VEC3"},
    ],
}, indent=1))
