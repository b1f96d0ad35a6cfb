"""YCB objects as twin objects: loading, convex decomposition, mass, and the ``ycb`` pile.

Two folder layouts are read (one level below the YCB folder, ``--ycb-dir`` or
``$CLUTTERNAV_YCB_DIR``):

* official: ``NNN_name/google_16k/textured.obj`` (or ``nontextured.obj``) — one raw mesh, which
  gets a convex decomposition with CoACD, cached as ``collision_coacd.obj`` beside the source or,
  when that folder is read-only, in ``$CLUTTERNAV_CACHE_DIR`` (default ``~/.cache/clutternav/ycb``);
* decomposed: ``YcbName/collision_vhacd.obj`` (one ``o`` block per convex hull) with
  ``model.urdf`` giving the mass (as ``../shared/ycb``).

Both map to short names (``006_mustard_bottle``, ``YcbMustardBottle`` → ``mustard_bottle``).

Object frame: the mesh's vertices are rotated and shifted into the frame of their tight oriented
box (smallest-volume box with one face on a face of the convex hull; axes sorted longest first),
so the body origin is the box centre and `ObjectSpec.size` its full extents (m). Mass: the URDF
mass, else the YCB data-sheet mass, else ``DEFAULT_DENSITY``; ``density`` given explicitly wins.
The density is uniform: ρ = m / Σ V_hull, so MuJoCo's per-hull inertia sums to the mass.
"""

from __future__ import annotations

import functools
import hashlib
import math
import os
import re
import xml.etree.ElementTree as ET
from collections.abc import Iterable
from dataclasses import dataclass, replace
from pathlib import Path

import mujoco
import numpy as np
from scipy.spatial import ConvexHull, QhullError

from twin.errors import DataError, UsageError
from twin.geometry.box import Box
from twin.sim.compose import MeshPart, ObjectSpec
from twin.sim.mesh_surface import shape_of
from twin.sim.scene import Scene

ENV_DIR = "CLUTTERNAV_YCB_DIR"
ENV_CACHE = "CLUTTERNAV_CACHE_DIR"
MAX_MASS_KG = 50.0  # a URDF mass above this is no tabletop object (ten times the UR5e's 5 kg payload)
DEFAULT_DENSITY = 400.0  # kg/m^3, for objects without a known mass (roughly a filled package)
MIN_HULL_VOLUME = 1e-9  # m^3 (1 mm^3): a hull below this has no volume
MIN_THICKNESS = 0.002  # m: a raw mesh thinner than this (its tight box's smallest side) is not decomposed
# m: a mesh wider than this along any axis is no tabletop object (the largest YCB object is under 0.3 m; a
# millimetre export read as metres is 1000x too big) and is refused before anything is built from it.
MAX_EXTENT_M = 1.0
MAX_OBJ_BYTES = 256 << 20  # an OBJ file larger than this is refused before it is read (google_16k: ~2 MB)
OBTAIN = ("the ycb scenario needs YCB object models: download the YCB object set's google_16k meshes "
          "(https://www.ycbbenchmarks.com, e.g. 006_mustard_bottle/google_16k/textured.obj) or a "
          "convex-decomposition layout (YcbHammer/collision_vhacd.obj + model.urdf) and pass "
          f"--ycb-dir DIR or set {ENV_DIR}; the tests use ../shared/ycb from the project root")
# Masses of the YCB data sheet (kg), the same as the URDFs of ../shared/ycb.
YCB_MASS_KG = {"hammer": 0.665, "mustard_bottle": 0.603, "foam_brick": 0.028, "gelatin_box": 0.097,
               "power_drill": 0.895, "banana": 0.066, "medium_clamp": 0.059, "tomato_soup_can": 0.349,
               "cracker_box": 0.411, "master_chef_can": 0.404, "potted_meat_can": 0.370}
RAW_MESHES = ("textured.obj", "nontextured.obj")
Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]


@dataclass(frozen=True)
class YcbModel:
    """A loaded object: hulls (object frame, m), box ``size`` (m), mass (kg) and where they came
    from. ``R_obj_mesh``/``p_obj_mesh`` map mesh-file coordinates to the object frame:
    x_obj = R_obj_mesh @ x_mesh + p_obj_mesh."""

    name: str
    source: Path
    hulls: tuple[MeshPart, ...]
    size: tuple[float, float, float]
    volume: float  # m^3, sum of the hull volumes
    mass: float  # kg
    mass_source: str  # "urdf", "ycb data sheet", "density"
    R_obj_mesh: np.ndarray
    p_obj_mesh: np.ndarray
    visual: Path | None = None  # the textured mesh, when the folder has one

    @property
    def density(self) -> float:
        return self.mass / self.volume

    def spec(self, name: str, pos: tuple[float, float, float], quat: tuple[float, float, float, float],
             rgba: tuple[float, float, float, float] = (0.8, 0.8, 0.8, 1.0)) -> ObjectSpec:
        return ObjectSpec(name, self.size, pos, quat, density=self.density, rgba=rgba, meshes=self.hulls,
                          kind=self.name)


def short_name(folder: str) -> str:
    """``006_mustard_bottle`` / ``YcbMustardBottle`` / ``mustard_bottle`` → ``mustard_bottle``."""
    if folder.startswith("Ycb") and len(folder) > 3:
        return re.sub(r"(?<!^)(?=[A-Z])", "_", folder[3:]).lower()
    return re.sub(r"^\d+[_-]", "", folder).lower()


def resolve_dir(ycb_dir: str | os.PathLike[str] | None) -> Path:
    """The YCB folder: the argument, else ``$CLUTTERNAV_YCB_DIR``; `UsageError` saying how to get
    the models when neither is set or the folder does not exist."""
    raw = ycb_dir if ycb_dir is not None else os.environ.get(ENV_DIR) or None
    if raw is None:
        raise UsageError(OBTAIN)
    root = Path(raw).expanduser()
    if root.exists() and not root.is_dir():
        raise UsageError(f"YCB folder {str(root)!r} is a file, expected a folder; {OBTAIN}")
    if not root.is_dir():
        raise UsageError(f"YCB folder {str(root)!r} does not exist; {OBTAIN}")
    return root


def _collision_file(folder: Path) -> Path | None:
    if (folder / "collision_vhacd.obj").is_file():
        return folder / "collision_vhacd.obj"
    for raw in RAW_MESHES:
        if (folder / "google_16k" / raw).is_file():
            return folder / "google_16k" / raw
    return None


def find_objects(root: Path) -> dict[str, Path]:
    """Short name → object folder, for every child of ``root`` in one of the two layouts;
    `UsageError` listing what is there when none is."""
    found = {short_name(d.name): d for d in sorted(root.iterdir()) if d.is_dir() and _collision_file(d)}
    if not found:
        seen = sorted(p.name for p in root.iterdir())[:12]
        raise UsageError(f"no YCB meshes in {str(root)!r} (expected NNN_name/google_16k/textured.obj or "
                         f"YcbName/collision_vhacd.obj); found: {', '.join(seen) or 'nothing'}")
    return found


def load(root: str | os.PathLike[str] | None, name: str, density: float | None = None,
         cache_dir: str | os.PathLike[str] | None = None) -> YcbModel:
    """Load object ``name`` (short or folder name) from the YCB folder ``root``."""
    folder_root = resolve_dir(root)
    found = find_objects(folder_root)
    key = short_name(name)
    if key not in found:
        raise UsageError(f"unknown YCB object {name!r} in {str(folder_root)!r}; found: {', '.join(found)}")
    if density is not None and not (np.isfinite(density) and density > 0):
        raise UsageError(f"density must be > 0 kg/m^3, got {density}")
    cache = None if cache_dir is None else str(Path(cache_dir).expanduser())
    return _load(str(found[key]), key, density, cache)


@functools.lru_cache(maxsize=64)
def _load(folder_s: str, key: str, density: float | None, cache_dir: str | None) -> YcbModel:
    folder = Path(folder_s)
    src = _collision_file(folder)
    assert src is not None
    visual = None
    if src.parent.name == "google_16k":
        visual = src if src.name == "textured.obj" else None
        src = decompose(src, None if cache_dir is None else Path(cache_dir), key)
    blocks = [v for _, v in parse_obj(src)]
    R, p, size = oriented_box(np.vstack(blocks), src)
    hulls, volume = [], 0.0
    for k, v in enumerate(blocks):
        vol = hull_volume(v, f"{src} hull {k}")
        volume += vol
        hulls.append(MeshPart(f"hull{k:02d}", v @ R.T + p))
    urdf = _urdf_mass(folder / "model.urdf")
    if density is not None:
        mass, how = density * volume, "density"
    elif urdf is not None:
        mass, how = urdf, "urdf"
    elif key in YCB_MASS_KG:
        mass, how = YCB_MASS_KG[key], "ycb data sheet"
    else:
        mass, how = DEFAULT_DENSITY * volume, "density"
    return YcbModel(key, src, tuple(hulls), size, volume, mass, how, R, p, visual)


def _obj_lines(path: Path) -> list[str]:
    """The lines of an OBJ file of at most `MAX_OBJ_BYTES` (a regular file: a FIFO would block)."""
    from twin.schema import read_bytes

    size = path.stat().st_size
    if size > MAX_OBJ_BYTES:
        raise DataError(f"{path}: {size / 2**20:.0f} MiB; at most {MAX_OBJ_BYTES >> 20} MiB for an object mesh")
    return read_bytes(path).decode("utf-8", errors="replace").splitlines()


def _face(tok: list[str], n_v: int, path: Path, k: int) -> list[int]:
    """0-based vertex indices of one ``f`` line (``i``, ``i/t``, ``i/t/n``; negative = relative to
    the ``n_v`` vertices read so far); `DataError` for text or an index outside the file's vertices."""
    out = []
    for t in tok:
        try:
            i = int(t.split("/")[0])
        except ValueError:
            raise DataError(f"{path}: line {k} is not a face of vertex indices: {' '.join(tok)[:60]!r}") from None
        j = i - 1 if i > 0 else n_v + i
        if i == 0 or j < 0:
            raise DataError(f"{path}: line {k}: face index {i} names no vertex ({n_v} read before it)")
        out.append(j)
    return out


def check_extent(V: np.ndarray, path: Path) -> None:
    """Refuse a mesh wider than `MAX_EXTENT_M` along an axis (before anything is sized from it)."""
    if len(V):
        ext = float(np.max(V.max(axis=0) - V.min(axis=0)))
        if ext > MAX_EXTENT_M:
            raise DataError(f"{path}: the mesh is {ext:.4g} m wide; at most {MAX_EXTENT_M:g} m for a tabletop "
                            "object (vertices must be in metres)")


def parse_obj(path: Path) -> list[tuple[str, np.ndarray]]:
    """(name, vertices (V, 3)) of every ``o``/``g`` block of an OBJ file that has faces (the
    vertices its faces use; OBJ indices are global and 1-based, negative = relative). Vertices
    finite, faces naming existing vertices, the mesh at most `MAX_EXTENT_M` wide."""
    verts: list[list[float]] = []
    blocks: list[tuple[str, list[int]]] = []
    for k, line in enumerate(_obj_lines(path), 1):
        tok = line.split()
        if not tok:
            continue
        if tok[0] == "v":
            try:
                xyz = [float(t) for t in tok[1:4]]
            except ValueError:
                xyz = []
            if len(xyz) != 3:
                raise DataError(f"{path}: line {k} is not a vertex of three numbers: {line[:60]!r}")
            verts.append(xyz)
        elif tok[0] in ("o", "g") and (not blocks or blocks[-1][1]):
            blocks.append((" ".join(tok[1:]), []))
        elif tok[0] == "f":
            if not blocks:
                blocks.append(("mesh", []))
            blocks[-1][1].extend(_face(tok[1:], len(verts), path, k))
    V = _finite(np.asarray(verts, float).reshape(-1, 3), path)
    bad = [i for _, ix in blocks for i in ix if i >= len(V)]
    if bad:
        raise DataError(f"{path}: a face names vertex {bad[0] + 1}; the file has {len(V)}")
    check_extent(V, path)
    out = [(n, V[np.unique(ix)]) for n, ix in blocks if ix]
    if not out:
        raise DataError(f"{path}: no faces found (an OBJ mesh needs 'v' and 'f' lines)")
    return out


def hull_volume(v: np.ndarray, what: str) -> float:
    try:
        vol = float(ConvexHull(v).volume) if len(v) >= 4 else 0.0
    except QhullError:
        vol = 0.0
    if vol < MIN_HULL_VOLUME:
        raise DataError(f"{what}: the mesh has no volume ({len(v)} vertices, {vol:.2e} m^3; at least "
                         f"{MIN_HULL_VOLUME:.0e} m^3 needed)")
    return vol


def oriented_box(points: np.ndarray, what: Path | str = "mesh") -> tuple[np.ndarray, np.ndarray, Vec3]:
    """Tight oriented box of a point set: for every facet normal n of the convex hull, the
    smallest rectangle (rotating calipers over the 2D hull edges) in the plane ⟂ n; the smallest
    volume wins. Returns R (rows = box axes in mesh coordinates, longest first), p (so that
    x_box = R x + p is centred) and the full extents (m)."""
    hull_volume(points, str(what))
    hull = ConvexHull(points)
    P = points[hull.vertices]
    best: tuple[float, np.ndarray] | None = None
    for n in np.unique(np.round(hull.equations[:, :3], 6), axis=0):
        n = n / np.linalg.norm(n)
        a = np.cross(n, [1.0, 0, 0] if abs(n[0]) < 0.9 else [0, 1.0, 0])
        a /= np.linalg.norm(a)
        b = np.cross(n, a)
        q = P @ np.column_stack([a, b])
        h2 = q[ConvexHull(q).vertices]
        e = np.roll(h2, -1, axis=0) - h2
        ang = np.arctan2(e[:, 1], e[:, 0])
        c, s = np.cos(ang), np.sin(ang)
        u, w = q @ np.vstack([c, s]), q @ np.vstack([-s, c])  # (V, E) coordinates per edge frame
        area = np.ptp(u, axis=0) * np.ptp(w, axis=0)
        k = int(np.argmin(area))
        vol = float(area[k] * np.ptp(P @ n))
        if best is None or vol < best[0]:
            ax_u, ax_w = c[k] * a + s[k] * b, -s[k] * a + c[k] * b
            best = (vol, np.vstack([ax_u, ax_w, n]))
    assert best is not None
    R = best[1]
    ext = np.ptp(P @ R.T, axis=0)
    R = R[np.argsort(-ext)]
    if np.linalg.det(R) < 0:
        R[2] = -R[2]
    x = P @ R.T
    lo, hi = x.min(axis=0), x.max(axis=0)
    size = hi - lo
    return R, -(lo + hi) / 2, (float(size[0]), float(size[1]), float(size[2]))


def _urdf_mass(path: Path) -> float | None:
    if not path.is_file():
        return None
    try:
        node = ET.parse(path).getroot().find(".//inertial/mass")
    except ET.ParseError as exc:
        raise DataError(f"{path}: not a readable URDF ({exc})") from None
    if node is None or "value" not in node.attrib:
        return None
    text = node.attrib["value"]
    try:
        mass = float(text)
    except ValueError:
        raise DataError(f"{path}: <mass value> must be a number of kg, got {text[:40]!r}") from None
    if not (math.isfinite(mass) and 0 < mass <= MAX_MASS_KG):
        raise DataError(f"{path}: mass must be in (0, {MAX_MASS_KG:g}] kg, got {text[:40]!r}")
    return mass


def decompose(src: Path, cache_dir: Path | None, key: str, threshold: float = 0.05, max_hulls: int = 16) -> Path:
    """CoACD convex decomposition of a raw mesh, cached as an OBJ with one ``o`` block per hull:
    ``collision_coacd.obj`` beside ``src`` when that folder is writable, else in ``cache_dir``
    (default ``$CLUTTERNAV_CACHE_DIR`` or ``~/.cache/clutternav/ycb``). The cache records the
    source's SHA-256 and the parameters and is rebuilt when they differ."""
    tag = f"# coacd sha256={hashlib.sha256(src.read_bytes()).hexdigest()} threshold={threshold} max_hulls={max_hulls}"
    if cache_dir is None and os.access(src.parent, os.W_OK):
        out = src.parent / "collision_coacd.obj"
    else:
        base = cache_dir or Path(os.environ.get(ENV_CACHE) or "~/.cache/clutternav/ycb").expanduser()
        out = base / f"{key}_{tag.split('=')[1][:12]}.obj"
    if out.is_file() and out.read_text(errors="replace").split("\n", 1)[0] == tag:
        return out
    V, F = mesh_for_decomposition(src)  # every check before CoACD runs and before anything is cached
    try:
        import coacd
    except ImportError:
        raise UsageError(f"{src} needs a convex decomposition: install coacd (pip install "
                         "'clutternav-twin[ycb]') or use a decomposed layout") from None
    coacd.set_log_level("error")
    try:
        parts = coacd.run_coacd(coacd.Mesh(V, F), threshold=threshold, max_convex_hull=max_hulls, seed=0)
    except Exception as exc:  # the library's own failure, whatever its type: one line for the user
        raise UsageError(f"{src}: the convex decomposition failed ({type(exc).__name__}: {exc})") from None
    if not parts:
        raise UsageError(f"{src}: the convex decomposition produced no parts")
    for k, (pv, _) in enumerate(parts):  # checked before anything is cached
        hull_volume(np.asarray(pv, float), f"{src} (decomposed part {k})")
    lines, base_i = [tag], 1
    for k, (pv, pf) in enumerate(parts):
        lines.append(f"o hull_{k}")
        lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in pv]
        lines += [f"f {a + base_i} {b + base_i} {c + base_i}" for a, b, c in pf]
        base_i += len(pv)
    text = "\n".join(lines) + "\n"
    try:
        return _write(out, text)
    except OSError:  # e.g. a read-only mount that os.access did not report
        base = cache_dir or Path(os.environ.get(ENV_CACHE) or "~/.cache/clutternav/ycb").expanduser()
        return _write(base / f"{key}_{tag.split('=')[1][:12]}.obj", text)


def _write(out: Path, text: str) -> Path:
    """``text`` to ``out`` through a temporary file that is renamed when complete (and removed if
    anything, a signal included, stops the write): the cache is never half-written."""
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(f".tmp{os.getpid()}")
    try:
        tmp.write_text(text)
        tmp.replace(out)
    finally:
        tmp.unlink(missing_ok=True)
    return out


def _finite(V: np.ndarray, path: Path) -> np.ndarray:
    """``V`` when every vertex of ``path`` is finite; else a `UsageError` naming that file (the
    source mesh, not a cache derived from it) and the first bad vertex."""
    bad = np.flatnonzero(~np.isfinite(V).all(axis=1))
    if bad.size:
        raise DataError(f"{path}: {bad.size} vertices are not finite numbers (vertex {bad[0] + 1}: "
                         f"{V[bad[0]].tolist()}); fix or re-export the mesh")
    return V


def mesh_for_decomposition(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V, 3) and triangles (T, 3, 0-based; polygons fanned) of a raw OBJ scan, checked
    as CoACD needs them: finite vertices, faces naming existing vertices, at most `MAX_EXTENT_M`
    wide, a volume and at least `MIN_THICKNESS` thick (`DataError` / `UsageError` naming the file)."""
    n_v, rows, tris = 0, [], []
    for k, ln in enumerate(_obj_lines(path), 1):
        if ln.startswith("v "):
            n_v += 1
            rows.append(ln.split()[1:4])
        elif ln.startswith("f "):
            ix = _face(ln.split()[1:], n_v, path, k)
            tris += [(ix[0], ix[j], ix[j + 1]) for j in range(1, len(ix) - 1)]
    try:
        V = _finite(np.asarray([[float(t) for t in r] for r in rows], float).reshape(-1, 3), path)
    except ValueError as exc:
        if isinstance(exc, DataError):
            raise
        raise DataError(f"{path}: a 'v' line does not hold three numbers ({exc})") from None
    F = np.asarray(tris, dtype=np.int64).reshape(-1, 3)
    if len(F) and int(F.max()) >= len(V):
        raise DataError(f"{path}: a face names vertex {int(F.max()) + 1}; the file has {len(V)}")
    check_extent(V, path)
    if not len(F):
        raise UsageError(f"{path}: no faces to decompose (an OBJ mesh needs 'f' lines)")
    thin = min(oriented_box(V, path)[2])  # raises for a mesh without volume (flat, a line, a point)
    if thin < MIN_THICKNESS:
        raise UsageError(f"{path}: the mesh is {thin * 1000:.2f} mm thin; at least {MIN_THICKNESS * 1000:.0f} mm "
                         "is needed to decompose it into solid parts")
    return V, F


# ---- mesh scenes and object lists ---------------------------------------------------------
PRESETS = {"paper": ("mustard_bottle", "foam_brick", "hammer")}  # bottle, soap-like bar, hammer
RGBA = {"hammer": (0.55, 0.42, 0.30, 1.0), "mustard_bottle": (0.95, 0.80, 0.15, 1.0),
        "foam_brick": (0.80, 0.25, 0.20, 1.0), "gelatin_box": (0.85, 0.30, 0.45, 1.0)}


class MeshScene(Scene):
    """A `Scene` whose ground-truth boxes carry each mesh object's shape — its outer surface
    points and normals and its centre of mass (`Box.points`, `Box.normals`, `Box.com`; box frame
    = object frame, `twin.sim.mesh_surface`) — so grasp planning sees the shape."""

    def __init__(self, model: mujoco.MjModel, objects: list[ObjectSpec], with_robot: bool) -> None:
        super().__init__(model, objects, with_robot)
        self._shape = {o.name: shape_of(o.meshes) for o in objects if o.meshes}

    def true_boxes(self, names: Iterable[str] | None = None) -> list[Box]:
        out = []
        for b in super().true_boxes(names):
            shape = self._shape.get(b.name)
            out.append(b if shape is None else replace(b, points=shape[0], normals=shape[1], com=shape[2]))
        return out


def object_list(objects: str | tuple[str, ...] | list[str] | None) -> tuple[str, ...]:
    """``"hammer,mustard_bottle"`` / a preset name / a sequence → short names (default: the
    ``paper`` preset)."""
    if objects is None:
        return PRESETS["paper"]
    if isinstance(objects, str):
        if objects in PRESETS:
            return PRESETS[objects]
        objects = [o for o in objects.split(",")]
    names = tuple(short_name(o.strip()) for o in objects)
    if not names or any(not n for n in names):
        raise UsageError(f"--objects-list needs comma-separated YCB names or a preset ({', '.join(PRESETS)}), "
                         f"got {objects!r}")
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise UsageError(f"--objects-list names {', '.join(repeated)} twice; list each YCB object once")
    return names
