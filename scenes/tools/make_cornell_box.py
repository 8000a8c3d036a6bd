#!/usr/bin/env python3
"""Writes scenes/cornell-box.gltf from the published Cornell box data.

Geometry: the Cornell Program of Computer Graphics "Cornell Box Data" page
(floor, ceiling, walls, short and tall block, camera), in millimetres there,
metres here. The published frame works as-is in glTF's right-handed frame:
the camera sits at z = -0.8 looking along +z, so the red wall (x = 0.55) is
on the left. Reflectances are the usual RGB fits of the measured spectra.
The area light is replaced by a KHR_lights_punctual point light 1 cm below
the centre of the published light opening.

Run: python3 scenes/tools/make_cornell_box.py > scenes/cornell-box.gltf
"""
import base64, json, math, struct

MM = 0.001
quads = {
    "white": [
        # floor, ceiling, back wall
        [(552.8, 0, 0), (0, 0, 0), (0, 0, 559.2), (549.6, 0, 559.2)],
        [(556.0, 548.8, 0), (556.0, 548.8, 559.2), (0, 548.8, 559.2), (0, 548.8, 0)],
        [(549.6, 0, 559.2), (0, 0, 559.2), (0, 548.8, 559.2), (556.0, 548.8, 559.2)],
        # short block
        [(130, 165, 65), (82, 165, 225), (240, 165, 272), (290, 165, 114)],
        [(290, 0, 114), (290, 165, 114), (240, 165, 272), (240, 0, 272)],
        [(130, 0, 65), (130, 165, 65), (290, 165, 114), (290, 0, 114)],
        [(82, 0, 225), (82, 165, 225), (130, 165, 65), (130, 0, 65)],
        [(240, 0, 272), (240, 165, 272), (82, 165, 225), (82, 0, 225)],
        # tall block
        [(423, 330, 247), (265, 330, 296), (314, 330, 456), (472, 330, 406)],
        [(423, 0, 247), (423, 330, 247), (472, 330, 406), (472, 0, 406)],
        [(472, 0, 406), (472, 330, 406), (314, 330, 456), (314, 0, 456)],
        [(314, 0, 456), (314, 330, 456), (265, 330, 296), (265, 0, 296)],
        [(265, 0, 296), (265, 330, 296), (423, 330, 247), (423, 0, 247)],
    ],
    "red": [[(552.8, 0, 0), (549.6, 0, 559.2), (556.0, 548.8, 559.2), (556.0, 548.8, 0)]],
    "green": [[(0, 0, 559.2), (0, 0, 0), (0, 548.8, 0), (0, 548.8, 559.2)]],
}
colours = {"white": [0.73, 0.73, 0.73], "red": [0.63, 0.065, 0.05], "green": [0.14, 0.45, 0.091]}


def sub(a, b):
    return [a[i] - b[i] for i in range(3)]


def cross(a, b):
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def normalize(a):
    n = math.sqrt(sum(x * x for x in a))
    return [x / n for x in a]


blob = bytearray()
views, accessors, meshes, nodes = [], [], [], []
for name, qs in quads.items():
    pos, nrm, idx = [], [], []
    for q in qs:
        p = [[c * MM for c in v] for v in q]
        n = normalize(cross(sub(p[1], p[0]), sub(p[2], p[0])))
        base = len(pos)
        pos += p
        nrm += [n] * 4
        idx += [base, base + 1, base + 2, base, base + 2, base + 3]
    prim = {"attributes": {}, "material": list(quads).index(name)}
    for key, data, fmt in (("POSITION", pos, "3f"), ("NORMAL", nrm, "3f"), (None, idx, "I")):
        off = len(blob)
        for item in data:
            blob += struct.pack("<" + fmt, *(item if isinstance(item, list) else [item]))
        views.append({"buffer": 0, "byteOffset": off, "byteLength": len(blob) - off})
        acc = {"bufferView": len(views) - 1, "count": len(data)}
        if key is None:
            acc.update(componentType=5125, type="SCALAR")
            prim["indices"] = len(accessors)
        else:
            acc.update(componentType=5126, type="VEC3")
            if key == "POSITION":
                acc["min"] = [min(v[i] for v in data) for i in range(3)]
                acc["max"] = [max(v[i] for v in data) for i in range(3)]
            prim["attributes"][key] = len(accessors)
        accessors.append(acc)
    meshes.append({"name": name, "primitives": [prim]})
    nodes.append({"name": name, "mesh": len(meshes) - 1})

nodes.append({"name": "camera", "camera": 0, "translation": [0.278, 0.273, -0.8],
              "rotation": [0.0, 1.0, 0.0, 0.0]})
nodes.append({"name": "light", "translation": [0.278, 0.5388, 0.2795],
              "extensions": {"KHR_lights_punctual": {"light": 0}}})
gltf = {
    "asset": {"version": "2.0", "generator": "eyerays scenes/tools/make_cornell_box.py"},
    "extensionsUsed": ["KHR_lights_punctual"],
    "extensions": {"KHR_lights_punctual": {"lights": [
        {"name": "ceiling", "type": "point", "color": [1.0, 1.0, 1.0], "intensity": 1.0}]}},
    "scene": 0,
    "scenes": [{"name": "cornell-box", "nodes": list(range(len(nodes)))}],
    "nodes": nodes,
    "meshes": meshes,
    # 35 mm focal length on a 25 mm film: vertical FOV 2*atan(12.5/35).
    "cameras": [{"type": "perspective", "perspective": {
        "yfov": 2 * math.atan(12.5 / 35.0), "znear": 0.01, "aspectRatio": 1.0}}],
    "materials": [{"name": n, "pbrMetallicRoughness": {"baseColorFactor": colours[n] + [1.0],
                   "metallicFactor": 0.0, "roughnessFactor": 1.0}} for n in quads],
    "buffers": [{"byteLength": len(blob),
                 "uri": "data:application/octet-stream;base64," + base64.b64encode(blob).decode()}],
    "bufferViews": views,
    "accessors": accessors,
}
print(json.dumps(gltf, indent=1))
