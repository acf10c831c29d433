"""Mitsuba 3 reference of a TOML scene made of the Cornell OBJ and smooth spheres.

    pip install mitsuba==3.9.1 drjit==1.5.0      # llvm_ad_rgb needs libLLVM (Debian: libllvm19)
    python3 mitsuba_ref.py scene.toml OUT.exr --spp 16384 [--width 256 --height 256]

Reads the scene file's camera, film, OBJ meshes (per `usemtl`: Kd diffuse two-sided, Ke an
area emitter on the front face) and `shape = "sphere"` meshes, tessellated as
rayflow's scenes/src/shapes.rs uv_sphere with radial vertex normals; a material table with
`kind = "dielectric"` becomes Mitsuba's smooth `dielectric` (int_ior = ior, ext_ior = 1).
Path tracing to all depths (max_depth -1, Mitsuba's default roulette), box pixel filter of
one pixel, independent sampler. `--no-spheres` renders the plain box (to check the
conversion against ../../../shared/reference/cornell_256_ref.exr).
"""
import argparse
import math
import os
import sys
import tempfile
import time
import tomllib

import mitsuba as mi

mi.set_variant("llvm_ad_rgb")


def read_mtl(path):
    mats, cur = {}, None
    for line in open(path):
        t = line.split()
        if not t or t[0].startswith("#"):
            continue
        if t[0] == "newmtl":
            cur = mats.setdefault(t[1], {"Kd": [0.8, 0.8, 0.8], "Ke": [0.0, 0.0, 0.0]})
        elif t[0] in ("Kd", "Ke") and cur is not None:
            cur[t[0]] = [float(x) for x in t[1:4]]
    return mats


def split_obj(path, out_dir):
    """One OBJ file per material (positions only): {material: file}."""
    verts, faces, mtllib, cur = [], {}, None, None
    for line in open(path):
        t = line.split()
        if not t:
            continue
        if t[0] == "v":
            verts.append(t[1:4])
        elif t[0] == "mtllib":
            mtllib = os.path.join(os.path.dirname(path), t[1])
        elif t[0] == "usemtl":
            cur = t[1]
        elif t[0] == "f":
            faces.setdefault(cur, []).append([int(x.split("/")[0]) for x in t[1:]])
    files = {}
    for m, fs in faces.items():
        used = sorted({i for f in fs for i in f})
        remap = {old: new + 1 for new, old in enumerate(used)}
        fn = os.path.join(out_dir, f"{os.path.basename(path)}.{m}.obj")
        with open(fn, "w") as o:
            for i in used:
                o.write("v " + " ".join(verts[i - 1]) + "\n")
            for f in fs:
                o.write("f " + " ".join(str(remap[i]) for i in f) + "\n")
        files[m] = fn
    return files, read_mtl(mtllib)


def uv_sphere_obj(center, radius, segments, rings, fn):
    """scenes/src/shapes.rs uv_sphere (outward), with radial vertex normals."""
    s, r = segments, rings
    pos = [(0.0, 1.0, 0.0)]
    for i in range(1, r):
        th = math.pi * i / r
        for j in range(s):
            ph = 2.0 * math.pi * j / s
            pos.append((math.sin(th) * math.cos(ph), math.cos(th), math.sin(th) * math.sin(ph)))
    pos.append((0.0, -1.0, 0.0))
    north, south = 0, len(pos) - 1
    ring = lambda i, j: 1 + (i - 1) * s + j % s
    tris = [(north, ring(1, j + 1), ring(1, j)) for j in range(s)]
    for i in range(1, r - 1):
        for j in range(s):
            a0, a1, b0, b1 = ring(i, j), ring(i, j + 1), ring(i + 1, j), ring(i + 1, j + 1)
            tris += [(a0, a1, b1), (a0, b1, b0)]
    tris += [(ring(r - 1, j), ring(r - 1, j + 1), south) for j in range(s)]
    with open(fn, "w") as o:
        for n in pos:
            o.write("v %.9g %.9g %.9g\n" % tuple(c + radius * x for c, x in zip(center, n)))
        for n in pos:
            o.write("vn %.9g %.9g %.9g\n" % n)
        for t in tris:
            o.write("f " + " ".join(f"{i + 1}//{i + 1}" for i in t) + "\n")


def rgb(v):
    return {"type": "rgb", "value": list(v)}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("scene")
    ap.add_argument("out")
    ap.add_argument("--spp", type=int, default=4096)
    ap.add_argument("--width", type=int)
    ap.add_argument("--height", type=int)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-spheres", action="store_true")
    a = ap.parse_args()
    doc = tomllib.load(open(a.scene, "rb"))
    base = os.path.dirname(os.path.abspath(a.scene))
    cam, film = doc["camera"], doc.get("film", {})
    w = a.width or film.get("width", 256)
    h = a.height or film.get("height", 256)
    tmp = tempfile.mkdtemp(prefix="mitsuba-ref-")
    scene = {
        "type": "scene",
        "integrator": {"type": "path", "max_depth": -1},
        "sensor": {
            "type": "perspective",
            "fov": cam.get("vfov", cam.get("vfov_deg", 40.0)),
            "fov_axis": "y",
            "to_world": mi.ScalarTransform4f().look_at(
                origin=cam["eye"], target=cam["target"], up=cam.get("up", [0, 1, 0])
            ),
            "sampler": {"type": "independent", "sample_count": a.spp, "seed": a.seed},
            "film": {
                "type": "hdrfilm",
                "width": w,
                "height": h,
                "rfilter": {"type": "box"},
                "pixel_format": "rgb",
            },
        },
    }
    mats = doc.get("material", {})
    for k, m in enumerate(doc["mesh"]):
        if "file" in m:
            files, mtl = split_obj(os.path.join(base, m["file"]), tmp)
            for name, fn in files.items():
                props = mtl.get(name, {"Kd": [0.8] * 3, "Ke": [0.0] * 3})
                shape = {
                    "type": "obj",
                    "filename": fn,
                    "face_normals": True,
                    "bsdf": {"type": "twosided", "bsdf": {"type": "diffuse", "reflectance": rgb(props["Kd"])}},
                }
                if any(props["Ke"]):
                    shape["emitter"] = {"type": "area", "radiance": rgb(props["Ke"])}
                scene[f"mesh{k}_{name}"] = shape
        elif m.get("shape") == "sphere":
            if a.no_spheres:
                continue
            fn = os.path.join(tmp, f"sphere{k}.obj")
            uv_sphere_obj(m["center"], m["radius"], m.get("segments", 64), m.get("rings", 32), fn)
            mat = mats.get(m.get("material", ""), {})
            if mat.get("kind") == "dielectric":
                bsdf = {"type": "dielectric", "int_ior": mat.get("ior", 1.5), "ext_ior": 1.0}
            else:
                bsdf = {"type": "twosided", "bsdf": {"type": "diffuse", "reflectance": rgb(mat.get("kd", [0.8] * 3))}}
            scene[f"sphere{k}"] = {"type": "obj", "filename": fn, "face_normals": not m.get("smooth", True), "bsdf": bsdf}
        else:
            sys.exit(f"mesh {k}: only file and sphere meshes are converted")
    t0 = time.time()
    img = mi.render(mi.load_dict(scene))
    mi.util.write_bitmap(a.out, img)
    print(f"{a.out}: {w}x{h}, {a.spp} spp, {time.time() - t0:.1f} s")


if __name__ == "__main__":
    main()
