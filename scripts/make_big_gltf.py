#!/usr/bin/env python3
"""Writes a large textured glTF 2.0 binary (.glb) for load-time and memory measurements.

    python3 scripts/make_big_gltf.py --triangles 10000000 --texture-size 4096 --out target/big.glb
    /usr/bin/time -f "%e s, %M KB peak" rayflow render target/big.glb --backend cpu --size 64x64 --spp 1

The scene: a terrain of `--tiles` × `--tiles` height-field meshes holding the triangles
(each placed once), a small rock mesh placed by 64 nodes (the two-level accel's instances),
one metallic-roughness material with a base-colour, a normal, a metallic-roughness and an
emissive texture of `--texture-size`² texels (PNG, embedded in the binary chunk), a
perspective camera and a point light. numpy and Pillow make the arrays and the PNGs.
"""
import argparse
import io
import json
import math
import struct

import numpy as np
from PIL import Image


def grid(n, x0, z0, size):
    """An n × n quad height field over [x0, x0 + size] × [z0, z0 + size]: 2n² triangles."""
    u = np.linspace(0.0, 1.0, n + 1, dtype=np.float32)
    gx, gz = np.meshgrid(x0 + u * size, z0 + u * size)
    h = 0.6 * np.sin(gx * 0.9) * np.cos(gz * 0.7) + 0.15 * np.sin(gx * 5.1 + gz * 3.3)
    pos = np.stack([gx, h.astype(np.float32), gz], axis=-1).reshape(-1, 3)
    # Normals of the height field from its analytic slope.
    dhdx = 0.6 * 0.9 * np.cos(gx * 0.9) * np.cos(gz * 0.7) + 0.15 * 5.1 * np.cos(gx * 5.1 + gz * 3.3)
    dhdz = -0.6 * 0.7 * np.sin(gx * 0.9) * np.sin(gz * 0.7) + 0.15 * 3.3 * np.cos(gx * 5.1 + gz * 3.3)
    nrm = np.stack([-dhdx, np.ones_like(dhdx), -dhdz], axis=-1).reshape(-1, 3)
    nrm = (nrm / np.linalg.norm(nrm, axis=1, keepdims=True)).astype(np.float32)
    uv = np.stack(np.meshgrid(u * 4.0, u * 4.0), axis=-1).reshape(-1, 2).astype(np.float32)
    i = np.arange(n, dtype=np.uint32)
    a = (i[None, :] + i[:, None] * (n + 1)).reshape(-1)
    b, c, d = a + 1, a + (n + 1), a + (n + 2)
    idx = np.stack([a, c, b, b, c, d], axis=-1).reshape(-1).astype(np.uint32)
    return pos.astype(np.float32), nrm, uv, idx


def rock():
    """A low-poly octahedron-ish rock: 8 triangles, flat normals."""
    v = np.array([[1, 0, 0], [-1, 0, 0], [0, 1.3, 0], [0, -0.2, 0], [0, 0, 1], [0, 0, -1]], np.float32)
    faces = [(0, 2, 4), (4, 2, 1), (1, 2, 5), (5, 2, 0), (4, 3, 0), (1, 3, 4), (5, 3, 1), (0, 3, 5)]
    pos = np.array([v[k] for f in faces for k in f], np.float32) * 0.3
    nrm = []
    for t in range(len(faces)):
        p0, p1, p2 = pos[3 * t : 3 * t + 3]
        n = np.cross(p1 - p0, p2 - p0)
        nrm += [n / np.linalg.norm(n)] * 3
    uv = np.tile(np.array([[0, 0], [1, 0], [0, 1]], np.float32), (len(faces), 1))
    return pos, np.array(nrm, np.float32), uv, np.arange(len(pos), dtype=np.uint32)


def png(arr):
    buf = io.BytesIO()
    Image.fromarray(arr).save(buf, format="PNG", compress_level=1)
    return buf.getvalue()


def textures(s):
    y, x = np.mgrid[0:s, 0:s].astype(np.float32) / s
    tiles = ((np.floor(x * 16) + np.floor(y * 16)) % 2).astype(np.float32)
    base = np.stack([0.35 + 0.4 * tiles, 0.45 + 0.2 * np.sin(x * 40), 0.3 + 0.3 * y], -1)
    bump_x, bump_y = 0.3 * np.cos(x * 120), 0.3 * np.sin(y * 120)
    normal = np.stack([bump_x, bump_y, np.sqrt(1 - bump_x**2 - bump_y**2)], -1) * 0.5 + 0.5
    mr = np.stack([np.zeros_like(x), 0.3 + 0.6 * tiles, 0.8 * (1 - tiles)], -1)  # G roughness, B metallic
    glow = ((np.hypot(x * 64 % 1 - 0.5, y * 64 % 1 - 0.5) < 0.08) * 1.0).astype(np.float32)
    emissive = np.stack([glow, 0.6 * glow, 0.2 * glow], -1)
    to8 = lambda a: (np.clip(a, 0, 1) * 255 + 0.5).astype(np.uint8)
    return [png(to8(base)), png(to8(normal)), png(to8(mr)), png(to8(emissive))]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--triangles", type=int, default=10_000_000, help="terrain triangles (about)")
    ap.add_argument("--tiles", type=int, default=8, help="terrain meshes per side")
    ap.add_argument("--texture-size", type=int, default=4096)
    ap.add_argument("--no-emission", action="store_true",
                    help="leave out the emissive texture (so no triangle is an emitter)")
    ap.add_argument("--constant-emission", action="store_true",
                    help="emissiveFactor without the emissive texture (every triangle an emitter)")
    ap.add_argument("--out", required=True)
    a = ap.parse_args()

    n = max(1, int(math.sqrt(a.triangles / (2 * a.tiles * a.tiles))))
    blob = bytearray()
    views, accessors, meshes, nodes = [], [], [], []

    def view(data, target=None):
        while len(blob) % 4:
            blob.append(0)
        v = {"buffer": 0, "byteOffset": len(blob), "byteLength": len(data)}
        if target:
            v["target"] = target
        blob.extend(data)
        views.append(v)
        return len(views) - 1

    def accessor(arr, kind, comp, target, minmax=False):
        acc = {"bufferView": view(arr.tobytes(), target), "componentType": comp,
               "count": int(arr.shape[0]), "type": kind}
        if minmax:
            acc["min"] = arr.min(axis=0).tolist()
            acc["max"] = arr.max(axis=0).tolist()
        accessors.append(acc)
        return len(accessors) - 1

    def mesh(name, geo):
        pos, nrm, uv, idx = geo
        prim = {"attributes": {"POSITION": accessor(pos, "VEC3", 5126, 34962, True),
                               "NORMAL": accessor(nrm, "VEC3", 5126, 34962),
                               "TEXCOORD_0": accessor(uv, "VEC2", 5126, 34962)},
                "indices": accessor(idx, "SCALAR", 5125, 34963), "material": 0}
        meshes.append({"name": name, "primitives": [prim]})
        return len(meshes) - 1

    size = 24.0 / a.tiles
    triangles = 0
    for ti in range(a.tiles):
        for tj in range(a.tiles):
            g = grid(n, -12 + ti * size, -12 + tj * size, size)
            triangles += len(g[3]) // 3
            nodes.append({"mesh": mesh(f"terrain_{ti}_{tj}", g)})
    rock_mesh = mesh("rock", rock())
    rng = np.random.default_rng(7)
    for k in range(64):
        x, z = rng.uniform(-10, 10, 2)
        nodes.append({"mesh": rock_mesh, "translation": [float(x), 1.0, float(z)],
                      "rotation": [0, math.sin(k * 0.3), 0, math.cos(k * 0.3)], "scale": [1.5, 1.5, 1.5]})
    images = [{"bufferView": view(p), "mimeType": "image/png"} for p in textures(a.texture_size)]
    nodes.append({"camera": 0, "translation": [0, 6, 16],
                  "rotation": [-math.sin(0.15), 0, 0, math.cos(0.15)]})
    nodes.append({"extensions": {"KHR_lights_punctual": {"light": 0}}, "translation": [2, 8, 4]})
    gltf = {
        "asset": {"version": "2.0", "generator": "rayflow scripts/make_big_gltf.py"},
        "extensionsUsed": ["KHR_lights_punctual"],
        "extensions": {"KHR_lights_punctual": {"lights": [
            {"type": "point", "color": [1, 0.95, 0.9], "intensity": 400.0}]}},
        "scene": 0, "scenes": [{"nodes": list(range(len(nodes)))}], "nodes": nodes,
        "meshes": meshes, "accessors": accessors, "bufferViews": views,
        "buffers": [{"byteLength": len(blob)}],
        "cameras": [{"type": "perspective", "perspective": {"yfov": 0.8, "znear": 0.01}}],
        "images": images, "samplers": [{"wrapS": 10497, "wrapT": 10497}],
        "textures": [{"source": i, "sampler": 0} for i in range(4)],
        "materials": [{"name": "terrain",
                       "pbrMetallicRoughness": {"baseColorTexture": {"index": 0},
                                                "metallicRoughnessTexture": {"index": 2},
                                                "metallicFactor": 1.0, "roughnessFactor": 1.0},
                       "normalTexture": {"index": 1},
                       "emissiveTexture": {"index": 3}, "emissiveFactor": [2.0, 2.0, 2.0]}],
    }
    if a.constant_emission:
        del gltf["materials"][0]["emissiveTexture"]
    if a.no_emission:
        for key in ("emissiveTexture", "emissiveFactor"):
            del gltf["materials"][0][key]
    js = json.dumps(gltf, separators=(",", ":")).encode()
    js += b" " * (-len(js) % 4)
    while len(blob) % 4:
        blob.append(0)
    with open(a.out, "wb") as f:
        f.write(struct.pack("<III", 0x46546C67, 2, 12 + 8 + len(js) + 8 + len(blob)))
        f.write(struct.pack("<II", len(js), 0x4E4F534A) + js)
        f.write(struct.pack("<II", len(blob), 0x004E4942) + bytes(blob))
    print(f"{a.out}: {triangles + 64 * 8:,} triangles ({triangles:,} terrain in {a.tiles * a.tiles} meshes, "
          f"64 rock instances), 4 textures of {a.texture_size}², {len(blob) / 2**20:.0f} MiB binary chunk")


if __name__ == "__main__":
    main()
