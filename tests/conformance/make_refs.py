"""Mitsuba 3 references of the conformance scenes (tests/data/conformance, tests/conformance.rs).

    pip install mitsuba==3.9.1 drjit==1.5.0      # llvm_ad_rgb needs libLLVM (Debian: libllvm19)
    python3 tests/conformance/make_refs.py                      # every scene of suite.toml
    python3 tests/conformance/make_refs.py --scenes mirror,ggx_030 --ref-spp 4096
    python3 tests/conformance/make_refs.py --check-bsdfs        # Mitsuba's BSDFs against rayflow's formulas
    python3 tests/conformance/make_refs.py --scene-file scenes/data/cornell_glass/scene.toml \\
        --out target/glass_ref.exr --ref-spp 16384 --peer-spp 1024     # any scene file, one image

Each scene of tests/data/conformance/suite.toml is converted from rayflow's TOML scene file
(the subset the suite uses: box and sphere shapes, OBJ/MTL files, transforms, prototype meshes
and their instances, TOML materials and MTL overrides, point, spot, directional and quad
lights, pinhole or thin
lens camera, shutter) into a Mitsuba scene that means the same:

- camera: `perspective` (or `thinlens` with `aperture_radius` = rayflow's lens radius
  `aperture` and its `focus_distance`, a plane along the view axis in both), the full vertical
  field of view (`fov_axis = "y"`), look-at with rayflow's up; box pixel filter of one pixel
  (rayflow jitters uniformly inside the pixel), linear RGB throughout (no sRGB anywhere);
- geometry: the very triangles rayflow builds (scenes/src/shapes.rs uv_sphere and box_mesh,
  the same vertex order and winding), radial vertex normals on smooth spheres, face normals
  elsewhere (`face_normals`; without it Mitsuba would invent smooth normals);
- materials (scenes/src/lib.rs, kernels/src/bsdf.rs), every reflection two-sided (`twosided`):
  Lambert `diffuse`; glossy Kd/pi + Ks*D*G/(4 cos cos) with GGX D of alpha = sqrt(2/(Ns+2))
  (alpha itself, not its square, in D = a^2/(pi (cos^2 (a^2-1) + 1)^2)), separable Smith G,
  no Fresnel: `roughconductor` with `material = "none"` (Fresnel 1) and
  `specular_reflectance` Ks, plus Lambert through `blendbsdf` (weight 1/2 of 2 Kd and 2 Ks);
  mirror: `conductor`, `material = "none"`, `specular_reflectance` Ks; glass: `dielectric`
  (`int_ior` = ior, `ext_ior` = 1);
- lights: `Ke` and quad lights are `area` emitters of radiance Ke on the front
  (counter-clockwise) face only, their BSDF black unless the material has Kd; point lights
  are `point` emitters of intensity (W/sr) as given; a spot light is a `spot` of that
  intensity on the axis, `to_world` turning +z onto its direction, and only a hard-edged
  cone converts (inner within 1e-4 rad of outer, `beam_width` = `cutoff_angle` = outer):
  Mitsuba's falloff is linear in the angle between the cones, glTF's (rayflow's) the square
  of a ramp in cos θ, and both are the step only where the cones meet; a directional light
  is a `directional` of that `irradiance` (W/m²) travelling along `direction`;
- textures: an OBJ's `vt` and its MTL's `map_Kd` (with Kd 1) become a `bitmap` reflectance
  (sRGB decoded, bilinear, repeat), the OBJ written with its `vt` as read (both renderers turn
  OBJ's v-up into v-down); a `map_Ke` becomes the `area` emitter's `bitmap` radiance, Ke times
  the sRGB-decoded texels written as a linear EXR (bilinear, repeat);
- environment: `[environment]` becomes a `constant` emitter of radiance `radiance` × `scale`,
  or an `envmap` of the map times that, turned about +y by `rotation` degrees (`to_world`;
  both use u = atan2(x, -z)/2pi, v = acos(y)/pi in the environment's frame). rayflow holds a
  texel's radiance over its whole cell where Mitsuba's `envmap` filters bilinearly, so
  Mitsuba gets the map upsampled by nearest neighbour (x16): bilinear between equal texels is
  the texel, but for seams one fine texel wide;
- motion: a scene with moving instances is rendered as `frames` static frames at the
  instances' poses at the frame times (i + 1/2)/frames across the shutter (translation and
  scale linear, rotation by slerp along the shorter arc, as rayflow interpolates), each with
  spp/frames samples, and averaged: Mitsuba 3 has no moving shapes.

Path tracing to all depths (`max_depth = -1`; rayflow's limit is 1,024 bounces), Mitsuba's
own roulette (from depth 5), independent sampler. The reference of a scene is `ref_spp`
samples (chunks of `chunk` spp, each with its own seed), written as a half-float EXR with its
settings in a JSON file beside it: the reference's own relMSE (from its two halves), its mean
luminance and that mean's standard error, and `peers` Mitsuba renders at the test's spp with
other seeds, their relMSE against the reference and their mean luminance. relMSE is
rayflow's (src/metrics/mod.rs): the mean over pixels and channels of (x - y)^2 / (y^2 + 0.01).
"""
import argparse
import json
import math
import os
import sys
import tempfile
import time
import tomllib

import numpy as np

import mitsuba as mi

mi.set_variant("llvm_ad_rgb")

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
DATA = os.path.join(ROOT, "tests", "data", "conformance")
REL_MSE_EPS = 0.01
LUM = np.array([0.2126, 0.7152, 0.0722])


# ---------------------------------------------------------------------------------------------
# Geometry: the triangles rayflow builds.


def uv_sphere(center, radius, segments, rings, inward):
    """scenes/src/shapes.rs uv_sphere: positions and triangles."""
    s, r = max(3, segments), max(2, rings)
    pos = [(0.0, 1.0, 0.0)]
    for i in range(1, r):
        th = math.pi * i / r
        for j in range(s):
            ph = 2.0 * math.pi * j / s
            pos.append((math.sin(th) * math.cos(ph), math.cos(th), math.sin(th) * math.sin(ph)))
    pos.append((0.0, -1.0, 0.0))
    north, south = 0, len(pos) - 1

    def ring(i, j):
        return 1 + (i - 1) * s + j % s

    tris = [(north, ring(1, j + 1), ring(1, j)) for j in range(s)]
    for i in range(1, r - 1):
        for j in range(s):
            a0, a1, b0, b1 = ring(i, j), ring(i, j + 1), ring(i + 1, j), ring(i + 1, j + 1)
            tris += [(a0, a1, b1), (a0, b1, b0)]
    tris += [(ring(r - 1, j), ring(r - 1, j + 1), south) for j in range(s)]
    if inward:
        tris = [(a, c, b) for a, b, c in tris]
    p = np.asarray(center, float) + radius * np.asarray(pos, float)
    return p, np.asarray(tris, np.int64)


def box_mesh(lo, hi):
    """scenes/src/shapes.rs box_mesh: 8 corners, 12 triangles facing outward."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)

    def corner(i):
        return np.array([hi[0] if i & 1 else lo[0], hi[1] if i & 2 else lo[1], hi[2] if i & 4 else lo[2]])

    pos = np.array([corner(i) for i in range(8)])
    faces = [
        ([0, 4, 6, 2], [-1, 0, 0]),
        ([1, 3, 7, 5], [1, 0, 0]),
        ([0, 1, 5, 4], [0, -1, 0]),
        ([2, 6, 7, 3], [0, 1, 0]),
        ([0, 2, 3, 1], [0, 0, -1]),
        ([4, 5, 7, 6], [0, 0, 1]),
    ]
    tris = []
    for q, out in faces:
        n = np.cross(pos[q[1]] - pos[q[0]], pos[q[2]] - pos[q[0]])
        if np.dot(n, np.asarray(out) * np.sign(hi - lo)) < 0:
            q = [q[0], q[3], q[2], q[1]]
        tris += [(q[0], q[1], q[2]), (q[0], q[2], q[3])]
    return pos, np.asarray(tris, np.int64)


def rot_x(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rot_z(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def rotation_matrix(spec):
    """`rotate = [ax, ay, az]` (x first, then y, then z) or `rotate_y_deg`."""
    if "rotate" in spec:
        ax, ay, az = (math.radians(v) for v in spec["rotate"])
        return rot_z(az) @ rot_y(ay) @ rot_x(ax)
    if "rotate_y_deg" in spec:
        return rot_y(math.radians(spec["rotate_y_deg"]))
    return np.eye(3)


def scale_of(spec, default=(1.0, 1.0, 1.0)):
    s = spec.get("scale")
    if s is None:
        return np.asarray(default, float)
    return np.full(3, float(s)) if isinstance(s, (int, float)) else np.asarray(s, float)


def quat_from_matrix(m):
    """Unit quaternion (w, x, y, z) of a rotation matrix."""
    t = np.trace(m)
    if t > 0:
        s = math.sqrt(t + 1.0) * 2
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2
        q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif m[1, 1] > m[2, 2]:
        s = math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
    else:
        s = math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    q = np.asarray(q)
    return q / np.linalg.norm(q)


def matrix_from_quat(q):
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def slerp(a, b, s):
    """glam's Quat::slerp: along the shorter arc."""
    d = float(np.dot(a, b))
    if d < 0:
        b, d = -b, -d
    if d > 0.9995:
        q = a + (b - a) * s
        return q / np.linalg.norm(q)
    th = math.acos(d)
    q = (math.sin((1 - s) * th) * a + math.sin(s * th) * b) / math.sin(th)
    return q / np.linalg.norm(q)


class Mesh:
    """World-space triangles of one material: positions, optional vertex normals, indices."""

    def __init__(self, pos, tris, normals, material, uvs=None):
        self.pos, self.tris, self.normals, self.material = pos, tris, normals, material
        self.uvs = uvs

    def transformed(self, linear, translate):
        pos = self.pos @ linear.T + translate
        normals = None
        if self.normals is not None:
            n = self.normals @ np.linalg.inv(linear)  # (L^-T n) for row vectors
            normals = n / np.linalg.norm(n, axis=1, keepdims=True)
        tris = self.tris
        if np.linalg.det(linear) < 0:
            tris = tris[:, [0, 2, 1]]
        return Mesh(pos, tris, normals, self.material, self.uvs)


# ---------------------------------------------------------------------------------------------
# Materials: rayflow's (scenes/src/material.rs, scenes/src/toml_scene.rs).

DEFAULT_NS, DEFAULT_IOR, DEFAULT_GREY = 1.0, 1.5, 0.8


def material(name, kind, kd, ks, ns, ke, ior):
    ks = list(ks)
    if kind == "mirror" and max(ks) <= 0:
        ks = [1.0, 1.0, 1.0]
    return {
        "name": name,
        "kind": kind,
        "kd": list(kd),
        "ks": ks,
        "ns": ns,
        "alpha": math.sqrt(2.0 / (max(ns, 0.0) + 2.0)),
        "ke": list(ke),
        "ior": ior,
    }


def derive_kind(illum, ks):
    if illum == 7:
        return "dielectric"
    if illum in (3, 5):
        return "mirror"
    return "glossy" if max(ks) > 0 else "diffuse"


def default_kd(has_ks, has_ke):
    return [0.0] * 3 if has_ks or has_ke else [DEFAULT_GREY] * 3


def toml_material(name, m):
    ks = m.get("ks", [0.0] * 3)
    kd = m.get("kd", default_kd("ks" in m, "ke" in m))
    kind = m.get("kind", derive_kind(None, ks))
    return material(name, kind, kd, ks, m.get("ns", DEFAULT_NS), m.get("ke", [0.0] * 3), m.get("ior", DEFAULT_IOR))


def override_material(orig, m):
    ks = m.get("ks", orig["ks"])
    illum = {"dielectric": 7, "mirror": 3}.get(orig["kind"])
    kind = m.get("kind", derive_kind(illum, ks))
    ns = m.get("ns", orig["ns"])
    return material(orig["name"], kind, m.get("kd", orig["kd"]), ks, ns, m.get("ke", orig["ke"]), m.get("ior", orig["ior"]))


def read_mtl(path):
    mats, cur = {}, None
    for line in open(path):
        t = line.split()
        if not t or t[0].startswith("#"):
            continue
        if t[0] == "newmtl":
            cur = mats.setdefault(t[1], {})
        elif cur is not None and t[0] in ("Kd", "Ks", "Ke"):
            cur[t[0]] = [float(x) for x in t[1:4]]
        elif cur is not None and t[0] in ("Ns", "Ni"):
            cur[t[0]] = float(t[1])
        elif cur is not None and t[0] == "illum":
            cur["illum"] = int(t[1])
        elif cur is not None and t[0] in ("map_Kd", "map_Ke"):
            cur[t[0]] = os.path.join(os.path.dirname(path), t[-1])
    out = {}
    for name, m in mats.items():
        ks = m.get("Ks", [0.0] * 3)
        kd = m.get("Kd", default_kd("Ks" in m, "Ke" in m))
        ns = m.get("Ns", DEFAULT_NS)
        out[name] = material(name, derive_kind(m.get("illum"), ks), kd, ks, ns, m.get("Ke", [0.0] * 3), m.get("Ni", DEFAULT_IOR))
        if "map_Kd" in m:
            out[name]["map_kd"] = m["map_Kd"]
        if "map_Ke" in m:
            out[name]["map_ke"] = m["map_Ke"]
    return out


def read_obj(path, smooth=True):
    """Triangles per `usemtl` material: [(material name or None, positions, normals, tris)]."""
    verts, norms, texs, groups, mtllib, cur = [], [], [], {}, None, None
    for line in open(path):
        t = line.split()
        if not t or t[0].startswith("#"):
            continue
        if t[0] == "v":
            verts.append([float(x) for x in t[1:4]])
        elif t[0] == "vn":
            norms.append([float(x) for x in t[1:4]])
        elif t[0] == "vt":
            texs.append([float(x) for x in t[1:3]])
        elif t[0] == "mtllib":
            mtllib = os.path.join(os.path.dirname(path), t[1])
        elif t[0] == "usemtl":
            cur = t[1]
        elif t[0] == "f":
            idx = []
            for c in t[1:]:
                parts = c.split("/")
                v = int(parts[0])
                v = v - 1 if v > 0 else len(verts) + v
                n = None
                if len(parts) > 2 and parts[2]:
                    n = int(parts[2])
                    n = n - 1 if n > 0 else len(norms) + n
                vt = None
                if len(parts) > 1 and parts[1]:
                    vt = int(parts[1])
                    vt = vt - 1 if vt > 0 else len(texs) + vt
                idx.append((v, n, vt))
            for k in range(1, len(idx) - 1):
                groups.setdefault(cur, []).append((idx[0], idx[k], idx[k + 1]))
    mats = read_mtl(mtllib) if mtllib else {}
    out = []
    for name, faces in groups.items():
        has_n = smooth and all(n is not None for f in faces for _, n, _ in f)
        has_t = all(vt is not None for f in faces for _, _, vt in f)
        keys, pos, nor, uv, tris = {}, [], [], [], []
        for f in faces:
            tri = []
            for v, n, vt in f:
                key = (v, n if has_n else None, vt if has_t else None)
                if key not in keys:
                    keys[key] = len(pos)
                    pos.append(verts[v])
                    nor.append(norms[n] if has_n else [0, 0, 0])
                    uv.append(texs[vt] if has_t else [0, 0])
                tri.append(keys[key])
            tris.append(tri)
        normals = np.asarray(nor, float) if has_n else None
        if normals is not None:
            normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        out.append((name, np.asarray(pos, float), normals, np.asarray(tris, np.int64), np.asarray(uv, float) if has_t else None))
    return out, mats


# ---------------------------------------------------------------------------------------------
# The scene file.


class Scene:
    """A rayflow TOML scene: static meshes, moving instances, lights, camera, film."""

    def __init__(self, path):
        self.path = path
        doc = tomllib.load(open(path, "rb"))
        base = os.path.dirname(os.path.abspath(path))
        self.doc = doc
        self.camera = doc["camera"]
        film = doc.get("film", {})
        self.width, self.height = film.get("width", 512), film.get("height", 512)
        tmats = doc.get("material", {})
        self.static, prototypes, self.instances = [], {}, []
        mtl_meshes = []
        for k, m in enumerate(doc.get("mesh", [])):
            pieces = []  # (material dict, Mesh)
            if "shape" in m and m["shape"] == "sphere":
                c = m.get("center", [0.0, 0.0, 0.0])
                pos, tris = uv_sphere(c, m["radius"], m.get("segments", 64), m.get("rings", 32), m.get("inward", False))
                normals = None
                if m.get("smooth", True):
                    sign = -1.0 if m.get("inward", False) else 1.0
                    d = pos - np.asarray(c)
                    normals = sign * d / np.linalg.norm(d, axis=1, keepdims=True)
                pieces.append(Mesh(pos, tris, normals, None))
            elif "shape" in m and m["shape"] == "box":
                pos, tris = box_mesh(m["min"], m["max"])
                pieces.append(Mesh(pos, tris, None, None))
            elif "file" in m:
                groups, mats = read_obj(os.path.join(base, m["file"]), m.get("smooth", True))
                for name, pos, normals, tris, uvs in groups:
                    mat = mats.get(name) or material(name or "default", "diffuse", [DEFAULT_GREY] * 3, [0] * 3, DEFAULT_NS, [0] * 3, DEFAULT_IOR)
                    mesh = Mesh(pos, tris, normals, mat, uvs)
                    pieces.append(mesh)
                    if "material" not in m:
                        mtl_meshes.append(mesh)
            else:
                sys.exit(f"{path}: mesh {k}: only box and sphere shapes and OBJ files are converted")
            if "material" in m:
                for p in pieces:
                    p.material = toml_material(m["material"], tmats[m["material"]])
            for p in pieces:
                if p.material is None:
                    p.material = material("default", "diffuse", [DEFAULT_GREY] * 3, [0] * 3, DEFAULT_NS, [0] * 3, DEFAULT_IOR)
            if any(key in m for key in ("translate", "rotate", "rotate_y_deg", "scale")):
                lin = rotation_matrix(m) @ np.diag(scale_of(m))
                t = np.asarray(m.get("translate", [0.0, 0.0, 0.0]))
                pieces = [p.transformed(lin, t) for p in pieces]
            if m.get("prototype", False):
                prototypes[m["name"]] = pieces
            else:
                self.static += pieces
        # MTL materials overridden by name.
        for mesh in mtl_meshes:
            if mesh.material["name"] in tmats:
                mesh.material = override_material(mesh.material, tmats[mesh.material["name"]])
        for inst in doc.get("instance", []):
            open_pose = self.pose(inst, None)
            close_pose = self.pose(inst.get("close", {}), open_pose) if "close" in inst else open_pose
            self.instances.append((prototypes[inst["mesh"]], open_pose, close_pose))
        self.lights = doc.get("light", [])
        self.environment = doc.get("environment")
        if self.environment and "map" in self.environment:
            self.environment = dict(self.environment, map=os.path.join(base, self.environment["map"]))
        self.shutter = self.camera.get("shutter", [0.0, 0.0])

    @staticmethod
    def pose(spec, base):
        t = np.asarray(spec["translate"], float) if "translate" in spec else (base[0] if base else np.zeros(3))
        if "rotate" in spec or "rotate_y_deg" in spec:
            q = quat_from_matrix(rotation_matrix(spec))
        else:
            q = base[1] if base else np.array([1.0, 0, 0, 0])
        s = scale_of(spec, base[2] if base else (1.0, 1.0, 1.0))
        return (t, q, s)

    def moving(self):
        return any(not (np.allclose(o[0], c[0]) and np.allclose(o[1], c[1]) and np.allclose(o[2], c[2])) for _, o, c in self.instances)

    def meshes_at(self, fraction):
        """Every mesh in world space, moving instances at `fraction` of the shutter."""
        out = list(self.static)
        for pieces, o, c in self.instances:
            t = o[0] + (c[0] - o[0]) * fraction
            q = slerp(o[1], c[1], fraction)
            s = o[2] + (c[2] - o[2]) * fraction
            lin = matrix_from_quat(q) @ np.diag(s)
            out += [p.transformed(lin, t) for p in pieces]
        return out


# ---------------------------------------------------------------------------------------------
# The Mitsuba scene.


def rgb(v):
    return {"type": "rgb", "value": [float(x) for x in v]}


def ggx(alpha, ks):
    return {"type": "roughconductor", "distribution": "ggx", "alpha": float(alpha), "material": "none", "specular_reflectance": rgb(ks)}


def mitsuba_bsdf(m):
    kind = m["kind"]
    if kind == "dielectric":
        return {"type": "dielectric", "int_ior": float(m["ior"]), "ext_ior": 1.0}
    if kind == "mirror":
        inner = {"type": "conductor", "material": "none", "specular_reflectance": rgb(m["ks"])}
    elif kind == "glossy" and max(m["ks"]) > 0:
        if max(m["kd"]) > 0:
            # Kd/pi + Ks*GGX = (1 - w) (Kd/(1 - w))/pi + w (Ks/w)*GGX, w = max Ks/(max Kd + max Ks):
            # Mitsuba refuses reflectances above 1, and these stay below max Kd + max Ks.
            dmax, smax = max(m["kd"]), max(m["ks"])
            if dmax + smax > 1.0:
                sys.exit(f"material {m['name']}: max Kd + max Ks = {dmax + smax} > 1 has no blendbsdf form")
            w = smax / (dmax + smax)
            inner = {
                "type": "blendbsdf",
                "weight": w,
                "a": {"type": "diffuse", "reflectance": rgb([x / (1 - w) for x in m["kd"]])},
                "b": ggx(m["alpha"], [x / w for x in m["ks"]]),
            }
        else:
            inner = ggx(m["alpha"], m["ks"])
    elif "map_kd" in m:
        # rayflow: Kd times the sRGB-decoded texel, bilinear, repeat; Mitsuba's bitmap decodes
        # sRGB itself (raw = false) and filters bilinearly. Kd must be 1 (no product here).
        if min(m["kd"]) < 1.0 or max(m["kd"]) > 1.0:
            sys.exit(f"material {m['name']}: map_Kd is converted with Kd 1 only")
        inner = {"type": "diffuse", "reflectance": {"type": "bitmap", "filename": m["map_kd"], "filter_type": "bilinear", "wrap_mode": "repeat"}}
    else:
        inner = {"type": "diffuse", "reflectance": rgb(m["kd"])}
    return {"type": "twosided", "bsdf": inner}


def write_obj(fn, mesh):
    with open(fn, "w") as o:
        for p in mesh.pos:
            o.write("v %.9g %.9g %.9g\n" % tuple(p))
        if mesh.uvs is not None:
            # OBJ's v, as read (rayflow and Mitsuba both turn it to v down).
            for t in mesh.uvs:
                o.write("vt %.9g %.9g\n" % tuple(t))
            if mesh.normals is not None:
                for n in mesh.normals:
                    o.write("vn %.9g %.9g %.9g\n" % tuple(n))
                for t in mesh.tris:
                    o.write("f " + " ".join(f"{i + 1}/{i + 1}/{i + 1}" for i in t) + "\n")
            else:
                for t in mesh.tris:
                    o.write("f " + " ".join(f"{i + 1}/{i + 1}" for i in t) + "\n")
            return
        if mesh.normals is not None:
            for n in mesh.normals:
                o.write("vn %.9g %.9g %.9g\n" % tuple(n))
            for t in mesh.tris:
                o.write("f " + " ".join(f"{i + 1}//{i + 1}" for i in t) + "\n")
        else:
            for t in mesh.tris:
                o.write("f " + " ".join(str(i + 1) for i in t) + "\n")


ENV_UPSAMPLE = 16


def write_sky_map(path, width=32, height=16):
    """The conformance suite's sky (env_map.toml): a smooth blue-to-white gradient, a warm
    ground below the horizon, and a broad warm sun blob; linear RGB, float EXR."""
    img = np.zeros((height, width, 3), np.float32)
    sun = np.array([math.sin(0.9) * math.sin(2.4), math.cos(0.9), -math.sin(0.9) * math.cos(2.4)])
    for y in range(height):
        th = math.pi * (y + 0.5) / height
        for x in range(width):
            ph = 2.0 * math.pi * (x + 0.5) / width
            d = np.array([math.sin(th) * math.sin(ph), math.cos(th), -math.sin(th) * math.cos(ph)])
            up = max(d[1], 0.0)
            sky = np.array([0.35, 0.5, 0.9]) * (0.4 + 0.6 * up) + np.array([0.6, 0.6, 0.55]) * (1 - up) ** 3
            if d[1] < 0:
                sky = np.array([0.25, 0.2, 0.15]) * (1 + d[1] * 0.5)
            blob = 6.0 * math.exp((np.dot(d, sun) - 1.0) / 0.08)
            img[y, x] = sky + blob * np.array([1.0, 0.85, 0.6])
    mi.Bitmap(img).write(path)


def write_tiles_png(path, n=8):
    """The suite's texture (textured.toml): n×n tiles of saturated colours, 8-bit sRGB PNG
    (written by hand: zlib and the PNG chunks, so no imaging package is needed)."""
    import struct
    import zlib

    rows = []
    for y in range(n):
        row = bytearray([0])
        for x in range(n):
            h = (x * 3 + y * 5) % 6
            c = [(230, 60, 40), (240, 200, 40), (60, 180, 70), (40, 150, 220), (120, 60, 200), (235, 235, 235)][h]
            row += bytes(c)
        rows.append(bytes(row))

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", n, n, 8, 2, 0, 0, 0))
    png += chunk(b"IDAT", zlib.compress(b"".join(rows))) + chunk(b"IEND", b"")
    open(path, "wb").write(png)


def emitter_radiance(m, tmp, k):
    """An `area` emitter's radiance: Ke, or with a `map_Ke` Ke times the sRGB-decoded texels
    (rayflow's emission), written as a linear EXR of the image's size and filtered bilinearly
    with repeat as rayflow filters it."""
    if "map_ke" not in m:
        return rgb(m["ke"])
    img = mi.Bitmap(m["map_ke"]).convert(mi.Bitmap.PixelFormat.RGB, mi.Struct.Type.Float32, srgb_gamma=False)
    img = np.array(img, dtype=np.float32) * np.asarray(m["ke"], np.float32)
    fn = os.path.join(tmp, f"emission{k}.exr")
    mi.Bitmap(img).write(fn)
    return {"type": "bitmap", "filename": fn, "filter_type": "bilinear", "wrap_mode": "repeat", "raw": True}


def mitsuba_scene(scene, fraction, tmp):
    cam = scene.camera
    eye, target = cam["eye"], cam["target"]
    aperture = cam.get("aperture", 0.0)
    sensor = {
        "type": "thinlens" if aperture > 0 else "perspective",
        "fov": float(cam.get("vfov", cam.get("vfov_deg", 40.0))),
        "fov_axis": "y",
        "to_world": mi.ScalarTransform4f().look_at(origin=eye, target=target, up=cam.get("up", [0, 1, 0])),
        "film": {"type": "hdrfilm", "width": scene.width, "height": scene.height, "rfilter": {"type": "box"}, "pixel_format": "rgb"},
        "sampler": {"type": "independent", "sample_count": 1},
    }
    if aperture > 0:
        sensor["aperture_radius"] = float(aperture)
        sensor["focus_distance"] = float(cam.get("focus_distance", np.linalg.norm(np.subtract(target, eye))))
    d = {"type": "scene", "integrator": {"type": "path", "max_depth": -1}, "sensor": sensor}
    meshes = scene.meshes_at(fraction)
    for light in scene.lights:
        if light["type"] == "point":
            d[f"light{len(d)}"] = {"type": "point", "position": [float(x) for x in light["position"]], "intensity": rgb(light["intensity"])}
        elif light["type"] == "spot":
            pos = np.asarray(light["position"], float)
            axis = np.asarray(light["direction"], float)
            axis = axis / np.linalg.norm(axis)
            inner, outer = float(light.get("inner_angle", 0.0)), float(light.get("outer_angle", 45.0))
            if abs(math.radians(outer - inner)) > 1e-4:
                sys.exit(f"spot light: inner_angle {inner} and outer_angle {outer} differ: only a hard-edged cone converts (Mitsuba's falloff is not glTF's)")
            up = [0.0, 1.0, 0.0] if abs(axis[1]) < 0.99 else [1.0, 0.0, 0.0]
            d[f"light{len(d)}"] = {
                "type": "spot",
                "to_world": mi.ScalarTransform4f().look_at(origin=pos.tolist(), target=(pos + axis).tolist(), up=up),
                "intensity": rgb(light["intensity"]),
                "cutoff_angle": outer,
                "beam_width": outer,
            }
        elif light["type"] == "directional":
            axis = np.asarray(light["direction"], float)
            d[f"light{len(d)}"] = {"type": "directional", "direction": (axis / np.linalg.norm(axis)).tolist(), "irradiance": rgb(light["irradiance"])}
        elif light["type"] == "quad":
            c, e1, e2 = (np.asarray(light[k], float) for k in ("corner", "edge1", "edge2"))
            pos = np.array([c, c + e1, c + e1 + e2, c + e2])
            m = material("quad", "diffuse", [0.0] * 3, [0.0] * 3, DEFAULT_NS, light["radiance"], DEFAULT_IOR)
            meshes.append(Mesh(pos, np.array([[0, 1, 2], [0, 2, 3]]), None, m))
        else:
            sys.exit(f"light type {light['type']} is not converted")
    env = scene.environment
    if env:
        rad = np.asarray(env.get("radiance", [1.0, 1.0, 1.0]), float) * float(env.get("scale", 1.0))
        if "map" in env:
            img = np.array(mi.Bitmap(env["map"]).convert(mi.Bitmap.PixelFormat.RGB, mi.Struct.Type.Float32), dtype=np.float32)
            img = np.repeat(np.repeat(img * rad.astype(np.float32), ENV_UPSAMPLE, axis=0), ENV_UPSAMPLE, axis=1)
            fn = os.path.join(tmp, "environment.exr")
            mi.Bitmap(img).write(fn)
            d["environment"] = {
                "type": "envmap",
                "filename": fn,
                "to_world": mi.ScalarTransform4f().rotate([0, 1, 0], float(env.get("rotation", 0.0))),
            }
        else:
            d["environment"] = {"type": "constant", "radiance": rgb(rad)}
    for k, mesh in enumerate(meshes):
        fn = os.path.join(tmp, f"mesh{k}.obj")
        write_obj(fn, mesh)
        shape = {"type": "obj", "filename": fn, "face_normals": mesh.normals is None, "bsdf": mitsuba_bsdf(mesh.material)}
        if max(mesh.material["ke"]) > 0:
            shape["emitter"] = {"type": "area", "radiance": emitter_radiance(mesh.material, tmp, k)}
        d[f"mesh{k}"] = shape
    return mi.load_dict(d)


class Renderer:
    """Renders a scene file with Mitsuba: static, or as `frames` frames across the shutter."""

    def __init__(self, path, frames):
        self.scene = Scene(path)
        self.tmp = tempfile.mkdtemp(prefix="conformance-mitsuba-")
        self.frames = frames if self.scene.moving() else 1
        self._loaded = {}

    def frame(self, i):
        if i not in self._loaded:
            d = os.path.join(self.tmp, f"frame{i}")
            os.makedirs(d, exist_ok=True)
            self._loaded[i] = mitsuba_scene(self.scene, (i + 0.5) / self.frames, d)
        return self._loaded[i]

    def render(self, spp, seed, chunk):
        """Mean of `spp` samples (float64, H x W x 3); seeds seed, seed + 1, ... per chunk."""
        acc = np.zeros((self.scene.height, self.scene.width, 3))
        per_frame = max(1, spp // self.frames)
        n = 0
        for f in range(self.frames):
            left, s = per_frame, 0
            while left > 0:
                c = min(chunk, left)
                img = mi.render(self.frame(f), spp=c, seed=(seed * 1_000_003 + f * 10_007 + s) % (2**31))
                acc += np.asarray(img, dtype=np.float64)[:, :, :3] * c
                n += c
                left -= c
                s += 1
        return acc / n, n


# ---------------------------------------------------------------------------------------------
# Metrics: rayflow's (src/metrics/mod.rs, tests/common/mod.rs).


def rel_mse(x, y):
    return float(np.mean((x - y) ** 2 / (y**2 + REL_MSE_EPS)))


def mean_lum(x):
    return float(np.mean(x @ LUM))


def mean_lum_stderr(a, b):
    """Standard error of the mean luminance of (a + b)/2 from its two independent halves."""
    la, lb = a @ LUM, b @ LUM
    return float(math.sqrt(np.sum((la - lb) ** 2 / 4.0)) / la.size)


def write_exr(path, img):
    bmp = mi.Bitmap(img.astype(np.float32), pixel_format=mi.Bitmap.PixelFormat.RGB)
    bmp.convert(component_format=mi.Struct.Type.Float16).write(path)


def read_exr(path):
    return np.asarray(mi.Bitmap(path), dtype=np.float64)[:, :, :3]


def make_reference(path, frames, ref_spp, test_spp, peers, chunk, out_exr, out_json, extra, peers_only=False):
    r = Renderer(path, frames)
    if peers_only:
        # Keep the reference and its figures; render the peers again (a new test spp).
        old = json.load(open(out_json))
        ref = read_exr(out_exr)
        ref_s, ref_rel, ref_se, na, nb = old["ref_seconds"], old["ref_rel_mse_self"], old["ref_mean_luminance_stderr"], old["ref_spp"], 0
    else:
        t0 = time.time()
        half = ref_spp // 2
        a, na = r.render(half, seed=1, chunk=chunk)
        b, nb = r.render(ref_spp - half, seed=2, chunk=chunk)
        ref_s = time.time() - t0
        ref = (a * na + b * nb) / (na + nb)
        # relMSE(a, b) ~ 2 var(half) / (y^2 + eps) = 4 var(ref) / (y^2 + eps).
        ref_rel = rel_mse(a, b) / 4.0
        ref_se = mean_lum_stderr(a, b)
        write_exr(out_exr, ref)
        ref = read_exr(out_exr)  # the stored half floats, as the test reads them
    peer = []
    for k in range(peers):
        t1 = time.time()
        img, n = r.render(test_spp, seed=1000 + k, chunk=chunk)
        peer.append({"seed": 1000 + k, "spp": n, "rel_mse": rel_mse(img, ref), "mean_luminance": mean_lum(img), "seconds": round(time.time() - t1, 3)})
    info = {
        "scene": os.path.relpath(os.path.abspath(path), ROOT),
        "renderer": f"Mitsuba {mi.__version__}",
        "variant": mi.variant(),
        "integrator": "path, max_depth -1 (Mitsuba's roulette from depth 5), independent sampler, box filter",
        "width": r.scene.width,
        "height": r.scene.height,
        "frames": r.frames,
        "ref_spp": na + nb,
        "ref_seeds": [1, 2],
        "ref_seconds": round(ref_s, 2),
        "ref_rel_mse_self": ref_rel,
        "ref_mean_luminance": mean_lum(ref),
        "ref_mean_luminance_stderr": ref_se,
        "test_spp": test_spp,
        "peer_rel_mse": float(np.mean([p["rel_mse"] for p in peer])) if peer else None,
        "peer_mean_luminance": float(np.mean([p["mean_luminance"] for p in peer])) if peer else None,
        "peers": peer,
    }
    info.update(extra)
    with open(out_json, "w") as o:
        json.dump(info, o, indent=2)
        o.write("\n")
    print(
        f"{os.path.basename(out_exr)}: {r.scene.width}x{r.scene.height}, {na + nb} spp in {ref_s:.1f} s "
        f"(own relMSE {ref_rel:.2e}), mean luminance {info['ref_mean_luminance']:.5f} "
        f"(se {info['ref_mean_luminance_stderr']:.1e}); peers at {test_spp} spp: relMSE "
        + ", ".join(f"{p['rel_mse']:.3e}" for p in peer)
        + (f" (mean {info['peer_rel_mse']:.3e})" if peer else ""),
        flush=True,
    )
    return info


# ---------------------------------------------------------------------------------------------
# Mitsuba's BSDFs against rayflow's formulas (kernels/src/bsdf.rs), value by value.


def rayflow_ggx(wo, wi, alpha):
    h = wo + wi
    h /= np.linalg.norm(h)
    a2 = alpha * alpha
    d = a2 / (math.pi * (h[2] ** 2 * (a2 - 1) + 1) ** 2)

    def g1(w):
        c2 = w[2] ** 2
        tan2 = max((1 - c2) / c2, 0.0)
        return 2 / (1 + math.sqrt(1 + a2 * tan2))

    return d * g1(wo) * g1(wi) / (4 * wo[2] * wi[2])


def check_bsdfs():
    """Evaluate Mitsuba's BSDFs (as this script builds them) against kernels/src/bsdf.rs's
    formulas at random direction pairs, both sides of the surface; prints the worst ratio."""
    rng = np.random.default_rng(7)
    worst = 0.0
    cases = [
        material("lambert", "diffuse", [0.7, 0.4, 0.1], [0] * 3, 1.0, [0] * 3, 1.5),
        material("ggx010", "glossy", [0.05, 0.08, 0.15], [0.8, 0.75, 0.7], 198.0, [0] * 3, 1.5),
        material("ggx030", "glossy", [0.05, 0.08, 0.15], [0.8, 0.75, 0.7], 20.222222, [0] * 3, 1.5),
        material("ggx060", "glossy", [0.0] * 3, [1.0] * 3, 3.5555556, [0] * 3, 1.5),
    ]
    for m in cases:
        bsdf = mi.load_dict(mitsuba_bsdf(m))
        for _ in range(200):
            wo = rng.normal(size=3)
            wi = rng.normal(size=3)
            wo /= np.linalg.norm(wo)
            wi /= np.linalg.norm(wi)
            if wo[2] * wi[2] <= 0 or abs(wo[2]) < 0.05 or abs(wi[2]) < 0.05:
                continue
            si = mi.SurfaceInteraction3f()
            si.wi = mi.Vector3f(*map(float, wo))
            si.sh_frame = mi.Frame3f(mi.Vector3f(0, 0, 1))
            v = np.array(bsdf.eval(mi.BSDFContext(), si, mi.Vector3f(*map(float, wi)))).ravel()[:3]
            # rayflow's f · |cos θi|, the two-sided BSDF evaluated on wo's side.
            s = 1.0 if wo[2] > 0 else -1.0
            a, b = wo * [1, 1, s], wi * [1, 1, s]
            f = np.asarray(m["kd"]) / math.pi
            if m["kind"] == "glossy":
                f = f + np.asarray(m["ks"]) * rayflow_ggx(a, b, m["alpha"])
            want = f * abs(wi[2])
            ratio = np.max(np.abs(v - want) / np.maximum(want, 1e-6))
            worst = max(worst, ratio)
        print(f"{m['name']}: Mitsuba eval against rayflow's formula: worst relative difference so far {worst:.2e}")
    # The mirror: conductor "none" reflects everything.
    for m in (material("mirror", "mirror", [0] * 3, [0.9, 0.6, 0.3], 1.0, [0] * 3, 1.5),):
        bsdf = mi.load_dict(mitsuba_bsdf(m))
        si = mi.SurfaceInteraction3f()
        si.wi = mi.Vector3f(0.3, 0.2, math.sqrt(1 - 0.13))
        si.sh_frame = mi.Frame3f(mi.Vector3f(0, 0, 1))
        bs, w = bsdf.sample(mi.BSDFContext(), si, 0.5, mi.Point2f(0.5, 0.5))
        print(f"mirror: sampled weight {np.array(w).ravel()[:3]} (rayflow: Ks {m['ks']})")
    return worst


def table(cpu_json, gpu_json):
    """docs/conformance.md's table from the rows tests/conformance.rs wrote for each backend."""
    cpu = {r["name"]: r for r in json.load(open(cpu_json))}
    gpu = {r["name"]: r for r in json.load(open(gpu_json))} if gpu_json and os.path.exists(gpu_json) else {}
    print("| feature | scene | spp | relMSE, rayflow CPU | rayflow GPU | Mitsuba (peer) | ratio CPU, GPU | mean luminance: reference | rayflow CPU | rayflow GPU | peer |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")

    def pct(x, ref):
        return f"{100 * (x / ref - 1):+.2f} %"

    for name, c in cpu.items():
        g = gpu.get(name)
        peer = c["peer_rel_mse"]
        def ratio(r):
            if r is None:
                return "–"
            return f"{r['rel_mse'] / peer:.2f}" if peer > 0 else "(both 0)" if r["rel_mse"] == 0 else "∞"

        print(
            f"| {c['feature']} | `{name}` | {c['spp']} | {c['rel_mse']:.3e} | "
            + (f"{g['rel_mse']:.3e}" if g else "–")
            + f" | {peer:.3e} | {ratio(c)}, {ratio(g)}"
            + f" | {c['ref_mean']:.5f} | {pct(c['mean'], c['ref_mean'])} | "
            + (pct(g["mean"], g["ref_mean"]) if g else "–")
            + f" | {pct(c['peer_mean'], c['ref_mean'])} |"
        )


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--suite", default=os.path.join(DATA, "suite.toml"))
    ap.add_argument("--scenes", help="comma-separated names of suite.toml's scenes (default: all)")
    ap.add_argument("--ref-spp", type=int, help="override every scene's ref_spp")
    ap.add_argument("--peers", type=int, default=4, help="peer renders at the test's spp (default 4)")
    ap.add_argument("--chunk", type=int, default=256, help="spp per Mitsuba launch")
    ap.add_argument("--out", help="output folder (suite) or EXR (--scene-file); default tests/data/conformance")
    ap.add_argument("--scene-file", help="one scene file instead of the suite")
    ap.add_argument("--peer-spp", type=int, default=64, help="--scene-file: the peers' spp")
    ap.add_argument("--frames", type=int, default=64)
    ap.add_argument("--check-bsdfs", action="store_true")
    ap.add_argument("--sky-map", metavar="EXR", help="write the suite's sky map (env_map.toml) and stop")
    ap.add_argument("--tiles-png", metavar="PNG", help="write the suite's texture (textured.toml) and stop")
    ap.add_argument("--peers-only", action="store_true", help="keep the references, render the peers again")
    ap.add_argument("--table", nargs="+", metavar="JSON", help="print docs/conformance.md's table from target/tmp/conformance-cpu.json [and -gpu.json]")
    a = ap.parse_args()
    if a.sky_map:
        write_sky_map(a.sky_map)
        return
    if a.tiles_png:
        write_tiles_png(a.tiles_png)
        return
    if a.table:
        table(a.table[0], a.table[1] if len(a.table) > 1 else None)
        return
    if a.check_bsdfs:
        worst = check_bsdfs()
        sys.exit(0 if worst < 1e-3 else 1)
    if a.scene_file:
        out = a.out or "ref.exr"
        make_reference(a.scene_file, a.frames, a.ref_spp or 4096, a.peer_spp, a.peers, a.chunk, out, os.path.splitext(out)[0] + ".json", {})
        return
    suite = tomllib.load(open(a.suite, "rb"))
    out = a.out or os.path.dirname(os.path.abspath(a.suite))
    os.makedirs(out, exist_ok=True)
    want = set(a.scenes.split(",")) if a.scenes else None
    for s in suite["scene"]:
        if want and s["name"] not in want:
            continue
        path = os.path.join(os.path.dirname(os.path.abspath(a.suite)), s["file"])
        make_reference(
            path,
            s.get("frames", a.frames),
            a.ref_spp or s["ref_spp"],
            s["spp"],
            a.peers,
            a.chunk,
            os.path.join(out, s["name"] + ".exr"),
            os.path.join(out, s["name"] + ".json"),
            {"name": s["name"], "feature": s["feature"]},
            a.peers_only,
        )


if __name__ == "__main__":
    main()
