#!/usr/bin/env python3
"""Writes scenes/texture-showcase.gltf: our own procedural texture test scene.

Three panels show one orientation texture (red top-left, green top-right, blue bottom-left,
white bottom-right corner, an arrow pointing to +u) with uv in [-0.5, 1.5] under the three wrap
modes: repeat, mirrored repeat, clamp to edge. Below them, a 4x4 texture magnified with nearest
and with bilinear filtering. In front, a cut-out panel (alphaMode MASK) with round holes through
which the back wall shows. A checker floor repeats 8 times. All textures are generated here.

Run: python3 scenes/tools/make_texture_showcase.py > scenes/texture-showcase.gltf
"""
import base64, json, math, struct, zlib


def png(w, h, pixel):
    raw = b"".join(b"\0" + b"".join(bytes(pixel(x, y)) for x in range(w)) for y in range(h))
    def chunk(t, d):
        return struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d) & 0xffffffff)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 6, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(raw, 9)) + chunk(b"IEND", b""))


def orientation(x, y, n=64):
    # Corners: red TL, green TR, blue BL, white BR; an arrow along +u in the middle.
    c = n // 4
    if x < c and y < c: return (230, 30, 30, 255)
    if x >= n - c and y < c: return (30, 200, 30, 255)
    if x < c and y >= n - c: return (30, 60, 230, 255)
    if x >= n - c and y >= n - c: return (250, 250, 250, 255)
    cy = n // 2
    if abs(y - cy) <= 3 and c <= x < n - c - 6: return (20, 20, 20, 255)
    if n - c - 14 <= x < n - c and abs(y - cy) <= (n - c - x): return (20, 20, 20, 255)
    return (200, 180, 120, 255)


def holes(x, y, n=64):
    a = 0 if ((x % 16 - 8) ** 2 + (y % 16 - 8) ** 2) < 25 else 255
    return (90, 140, 200, a)


def checker(x, y):
    return (200, 200, 200, 255) if (x // 8 + y // 8) % 2 == 0 else (60, 60, 60, 255)


def small(x, y):
    return [(220, 40, 40, 255), (40, 220, 40, 255), (40, 40, 220, 255), (230, 230, 40, 255)][(x + 2 * y) % 4]


images = [png(64, 64, orientation), png(64, 64, holes), png(16, 16, checker), png(4, 4, small)]
REPEAT, MIRROR, CLAMP, NEAREST, LINEAR = 10497, 33648, 33071, 9728, 9729
samplers = [
    {"wrapS": REPEAT, "wrapT": REPEAT, "magFilter": LINEAR},
    {"wrapS": MIRROR, "wrapT": MIRROR, "magFilter": LINEAR},
    {"wrapS": CLAMP, "wrapT": CLAMP, "magFilter": LINEAR},
    {"wrapS": REPEAT, "wrapT": REPEAT, "magFilter": NEAREST},
]
textures = [{"source": 0, "sampler": 0}, {"source": 0, "sampler": 1}, {"source": 0, "sampler": 2},
            {"source": 1, "sampler": 3}, {"source": 2, "sampler": 3}, {"source": 3, "sampler": 3},
            {"source": 3, "sampler": 0}]
materials = [
    {"name": "repeat", "pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}},
    {"name": "mirrored-repeat", "pbrMetallicRoughness": {"baseColorTexture": {"index": 1}}},
    {"name": "clamp-to-edge", "pbrMetallicRoughness": {"baseColorTexture": {"index": 2}}},
    {"name": "cut-out", "alphaMode": "MASK", "alphaCutoff": 0.5, "doubleSided": True,
     "pbrMetallicRoughness": {"baseColorTexture": {"index": 3}}},
    {"name": "floor", "pbrMetallicRoughness": {"baseColorTexture": {"index": 4}}},
    {"name": "nearest", "pbrMetallicRoughness": {"baseColorTexture": {"index": 5}}},
    {"name": "bilinear", "pbrMetallicRoughness": {"baseColorTexture": {"index": 6}}},
    {"name": "wall", "pbrMetallicRoughness": {"baseColorFactor": [0.8, 0.75, 0.6, 1.0]}},
]

blob = bytearray()
views, accessors, meshes, nodes = [], [], [], []


def add(data, fmt, typ, comp=5126, minmax=False):
    off = len(blob)
    for item in data:
        blob.extend(struct.pack("<" + fmt, *item) if isinstance(item, (list, tuple)) else struct.pack("<" + fmt, item))
    while len(blob) % 4: blob.append(0)
    views.append({"buffer": 0, "byteOffset": off, "byteLength": len(blob) - off})
    a = {"bufferView": len(views) - 1, "componentType": comp, "count": len(data), "type": typ}
    if minmax:
        a["min"] = [min(v[i] for v in data) for i in range(3)]
        a["max"] = [max(v[i] for v in data) for i in range(3)]
    accessors.append(a)
    return len(accessors) - 1


def quad(name, corners, uv, material):
    # corners: top-left, top-right, bottom-right, bottom-left; uv likewise.
    a, b, c = corners[0], corners[1], corners[3]
    e1 = [b[i] - a[i] for i in range(3)]; e2 = [c[i] - a[i] for i in range(3)]
    n = [e2[1] * e1[2] - e2[2] * e1[1], e2[2] * e1[0] - e2[0] * e1[2], e2[0] * e1[1] - e2[1] * e1[0]]
    l = math.sqrt(sum(x * x for x in n)); n = [x / l for x in n]
    p = add(corners, "3f", "VEC3", minmax=True)
    nn = add([n] * 4, "3f", "VEC3")
    t = add(uv, "2f", "VEC2")
    i = add([0, 3, 2, 0, 2, 1], "I", "SCALAR", comp=5125)
    meshes.append({"name": name, "primitives": [{"attributes": {"POSITION": p, "NORMAL": nn, "TEXCOORD_0": t},
                                                  "indices": i, "material": material}]})
    nodes.append({"name": name, "mesh": len(meshes) - 1})


def panel(x0, y0, w, h, z, uv0, uv1):
    return ([[x0, y0 + h, z], [x0 + w, y0 + h, z], [x0 + w, y0, z], [x0, y0, z]],
            [[uv0, uv0], [uv1, uv0], [uv1, uv1], [uv0, uv1]])


for k, name in enumerate(["repeat", "mirrored-repeat", "clamp-to-edge"]):
    c, uv = panel(-3.3 + 2.2 * k, 1.2, 2.0, 2.0, 0.0, -0.5, 1.5)
    quad(name, c, uv, k)
c, uv = panel(-3.3, 0.1, 1.0, 1.0, 0.0, 0.0, 1.0); quad("nearest", c, uv, 5)
c, uv = panel(2.3, 0.1, 1.0, 1.0, 0.0, 0.0, 1.0); quad("bilinear", c, uv, 6)
c, uv = panel(-4.0, -0.2, 8.0, 4.0, -0.5, 0.0, 1.0); quad("wall", c, uv, 7)
c, uv = panel(-0.9, 0.0, 1.8, 1.1, 1.2, 0.0, 2.0); quad("cut-out", c, uv, 3)
quad("floor", [[-4, -0.2, -0.5], [4, -0.2, -0.5], [4, -0.2, 4], [-4, -0.2, 4]],
     [[0, 0], [8, 0], [8, 4], [0, 4]], 4)

nodes.append({"name": "camera", "camera": 0, "translation": [0.0, 1.6, 7.0]})
nodes.append({"name": "light", "translation": [0.5, 3.5, 4.0], "extensions": {"KHR_lights_punctual": {"light": 0}}})
gltf = {
    "asset": {"version": "2.0", "generator": "eyerays scenes/tools/make_texture_showcase.py"},
    "extensionsUsed": ["KHR_lights_punctual"],
    "extensions": {"KHR_lights_punctual": {"lights": [{"name": "key", "type": "point", "intensity": 30.0}]}},
    "scene": 0, "scenes": [{"name": "texture-showcase", "nodes": list(range(len(nodes)))}],
    "nodes": nodes, "meshes": meshes, "materials": materials, "textures": textures, "samplers": samplers,
    "images": [{"uri": "data:image/png;base64," + base64.b64encode(p).decode()} for p in images],
    "cameras": [{"type": "perspective", "perspective": {"yfov": 0.75, "znear": 0.1}}],
    "buffers": [{"byteLength": len(blob), "uri": "data:application/octet-stream;base64," + base64.b64encode(blob).decode()}],
    "bufferViews": views, "accessors": accessors,
}
print(json.dumps(gltf, indent=1))
