"""Procedural surface textures for the simulated warehouse (no downloaded images).

Each texture is a small RGB image made with numpy from a fixed seed per (kind, variant):
concrete floor tiles with seams and painted lane marks, wall panels, shelf bays with
cartons and labels, concrete pillars with a hazard band at the foot, pallet planks and
cartons. They are written once per process as PNG under a cache folder named by a hash of
this file, so a changed generator never picks up stale images, and loaded per physics
client with p.loadTexture.

PyBullet's own GEOM_BOX visual squeezes the whole of each face into one quarter-square of
the texture (a cube-map atlas), stretching it with the face. Textured boxes therefore get
a mesh visual (`box_visual`) whose texture coordinates are in metres divided by the
texture's period, so a pattern keeps its physical scale on any box and repeats (TinyRenderer
wraps texture coordinates). The collision shape stays a plain box.

Colours stay dull (HSV saturation below MAX_SATURATION), so no texture can pass for a
vivid target colour in the colour detector.
"""
from __future__ import annotations

import hashlib
import os
import tempfile
import zlib
from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np
import pybullet as p

SIZE = 128                 # texture side in pixels
VARIANTS = 3               # variants per kind
MAX_SATURATION = 0.45      # HSV saturation cap (the colour detector wants >= 0.5)
# Texture period (u along the surface horizontally, v vertically or along y) in metres.
PERIOD_M = {
    "floor": (2.0, 2.0), "wall": (2.5, 2.5), "shelf": (2.0, 2.0), "pillar": (1.0, 2.5),
    "pallet": (1.2, 1.2), "box": (1.0, 1.0),
}
KINDS = tuple(PERIOD_M)


# ---------------------------------------------------------------- drawing helpers

def _noise(rng: np.random.Generator, scales=(2, 8, 32), weights=(0.5, 0.3, 0.2)) -> np.ndarray:
    """Tileable multi-scale value noise in about [-1, 1] (SIZE x SIZE)."""
    out = np.zeros((SIZE, SIZE), np.float32)
    for s, w in zip(scales, weights):
        cells = max(1, SIZE // s)
        coarse = rng.normal(0, 1, (cells, cells)).astype(np.float32)
        # wrap-padded cubic upsampling keeps the noise tileable
        pad = np.pad(coarse, 2, mode="wrap")
        big = cv2.resize(pad, ((cells + 4) * s, (cells + 4) * s), interpolation=cv2.INTER_CUBIC)
        out += w * big[2 * s: 2 * s + SIZE, 2 * s: 2 * s + SIZE]
    return out / max(1e-6, float(np.abs(out).max()))


def _fill(img: np.ndarray, r0: int, r1: int, c0: int, c1: int, rgb) -> None:
    img[max(r0, 0): max(r1, 0), max(c0, 0): max(c1, 0)] = rgb


def _cap_saturation(img: np.ndarray) -> np.ndarray:
    """Scale each pixel's chroma so its HSV saturation is at most MAX_SATURATION."""
    hi = img.max(-1, keepdims=True)
    lo = img.min(-1, keepdims=True)
    sat = (hi - lo) / np.maximum(hi, 1e-6)
    k = np.where(sat > MAX_SATURATION, MAX_SATURATION / np.maximum(sat, 1e-6), 1.0)
    return hi - (hi - img) * k


def _shade(base, rng: np.random.Generator, jitter: float = 0.04) -> np.ndarray:
    return np.clip(np.asarray(base, np.float32) + rng.uniform(-jitter, jitter, 3), 0, 1)


# ---------------------------------------------------------------- the kinds

def _floor(rng: np.random.Generator, variant: int) -> np.ndarray:
    base = _shade([(0.46, 0.46, 0.48), (0.50, 0.48, 0.45), (0.40, 0.42, 0.45)][variant], rng, 0.02)
    img = base + 0.06 * _noise(rng)[..., None]
    specks = rng.random((SIZE, SIZE)) < 0.02
    img[specks] *= rng.uniform(0.8, 1.15, (int(specks.sum()), 1)).astype(np.float32)
    tile = SIZE // 2                                     # 1 m tiles in a 2 m texture
    for k in range(0, SIZE, tile):                       # seams, dark and 2 px wide
        img[k: k + 2] *= 0.7
        img[:, k: k + 2] *= 0.7
    if variant == 1:                                     # a painted lane line
        c = int(rng.integers(10, tile - 10))
        img[:, c: c + 5] = _shade((0.72, 0.68, 0.48), rng, 0.03)
    if variant == 2:                                     # a worn stain
        yy, xx = np.mgrid[:SIZE, :SIZE]
        cy, cx, r = rng.uniform(20, SIZE - 20, 2).tolist() + [rng.uniform(8, 18)]
        img[(yy - cy) ** 2 + (xx - cx) ** 2 < r * r] *= 0.85
    return img


def _wall(rng: np.random.Generator, variant: int) -> np.ndarray:
    base = _shade([(0.80, 0.80, 0.77), (0.72, 0.74, 0.76), (0.78, 0.76, 0.70)][variant], rng, 0.02)
    img = base + 0.025 * _noise(rng, (4, 16), (0.5, 0.5))[..., None]
    panel = SIZE // 2                                    # 1.25 m panels
    for k in range(0, SIZE, panel):
        img[:, k: k + 2] *= 0.72
        for r in range(6, SIZE - 20, 24):                # bolts along the seam
            _fill(img, r, r + 2, k + 4, k + 6, base * 0.6)
    skirting = SIZE - SIZE * 3 // 25                     # bottom 0.3 m
    img[skirting:] = _shade([(0.35, 0.36, 0.38), (0.45, 0.42, 0.38), (0.30, 0.30, 0.30)][variant], rng)
    img[skirting: skirting + 1] *= 0.6
    if variant == 2:                                     # a horizontal stripe
        r = int(rng.integers(40, 70))
        img[r: r + 4] = _shade((0.55, 0.55, 0.58), rng)
    return img


def _carton(img, rng, r0, r1, c0, c1) -> None:
    """A cardboard carton with a white label and a barcode."""
    _fill(img, r0, r1, c0, c1, _shade((0.60, 0.50, 0.38), rng, 0.06))
    _fill(img, r0, r0 + 1, c0, c1, img[r0, c0] * 1.15)   # lit top edge
    if r1 - r0 > 8 and c1 - c0 > 10:
        lr, lc = r0 + (r1 - r0) // 3, c0 + int(rng.integers(2, max(3, (c1 - c0) // 2)))
        _fill(img, lr, lr + 6, lc, lc + 8, (0.9, 0.9, 0.88))
        for k in range(lc + 1, lc + 7, 2):
            _fill(img, lr + 1, lr + 4, k, k + 1, (0.1, 0.1, 0.1))
    if rng.random() < 0.5:                               # packing tape
        mid = (c0 + c1) // 2
        _fill(img, r0, r1, mid - 1, mid + 1, _shade((0.68, 0.60, 0.48), rng))


def _shelf(rng: np.random.Generator, variant: int) -> np.ndarray:
    """One 2 m bay: uprights at both sides, beams every 0.5 m, cartons on the beams."""
    img = np.empty((SIZE, SIZE, 3), np.float32)
    img[:] = _shade((0.16, 0.16, 0.18), rng, 0.02)       # the dark inside of the rack
    steel = _shade([(0.35, 0.40, 0.50), (0.45, 0.45, 0.47), (0.40, 0.36, 0.30)][variant], rng)
    beam = _shade([(0.66, 0.52, 0.40), (0.50, 0.52, 0.56), (0.60, 0.58, 0.45)][variant], rng)
    level = SIZE // 4                                    # 0.5 m levels
    for top in range(0, SIZE, level):                    # cartons standing on each beam
        c = 6
        while c < SIZE - 10:
            w = int(rng.integers(12, 34))
            h = int(rng.integers(level // 3, level - 6))
            if rng.random() < 0.8:
                _carton(img, rng, top + level - 4 - h, top + level - 4, c, min(c + w, SIZE - 6))
            c += w + int(rng.integers(1, 6))
    for top in range(0, SIZE, level):
        img[top + level - 4: top + level] = beam
        img[top + level - 4] *= 1.15
    img[:, :5] = steel
    img[:, SIZE - 5:] = steel
    for r in range(2, SIZE, 8):                          # punched holes in the uprights
        _fill(img, r, r + 2, 2, 3, (0.1, 0.1, 0.1))
        _fill(img, r, r + 2, SIZE - 3, SIZE - 2, (0.1, 0.1, 0.1))
    return img + 0.02 * _noise(rng, (4, 16), (0.5, 0.5))[..., None]


def _pillar(rng: np.random.Generator, variant: int) -> np.ndarray:
    base = _shade([(0.60, 0.60, 0.62), (0.55, 0.56, 0.55), (0.66, 0.64, 0.60)][variant], rng, 0.02)
    img = base + 0.06 * _noise(rng, (4, 16, 64), (0.4, 0.4, 0.2))[..., None]
    band = SIZE - SIZE * 2 // 10                         # hazard stripes on the bottom 0.5 m
    yy, xx = np.mgrid[band:SIZE, :SIZE]
    stripes = ((xx + yy) // 12) % 2 == 0
    img[band:] = np.where(stripes[..., None], _shade((0.72, 0.66, 0.46), rng), (0.14, 0.14, 0.14))
    if variant == 1:                                     # a number plate
        _fill(img, 30, 44, 40, 88, (0.88, 0.88, 0.86))
        for k in range(46, 84, 8):
            _fill(img, 33, 41, k, k + 4, (0.15, 0.15, 0.15))
    return img


def _pallet(rng: np.random.Generator, variant: int) -> np.ndarray:
    """Planks running along u, 0.15 m apart, with dark gaps and wood grain."""
    wood = _shade([(0.68, 0.55, 0.38), (0.62, 0.52, 0.40), (0.72, 0.62, 0.46)][variant], rng, 0.03)
    grain = _noise(rng, (1, 4), (0.6, 0.4))
    grain = cv2.resize(grain[:, :SIZE // 8], (SIZE, SIZE), interpolation=cv2.INTER_LINEAR)
    img = wood * (1 + 0.08 * grain[..., None])
    plank = SIZE // 8
    for k in range(0, SIZE, plank):
        img[k: k + 3] = (0.22, 0.19, 0.15)
        img[k + 3: k + plank] *= rng.uniform(0.9, 1.1)
    return img


def _box(rng: np.random.Generator, variant: int) -> np.ndarray:
    img = np.empty((SIZE, SIZE, 3), np.float32)
    img[:] = _shade((0.5, 0.5, 0.55), rng, 0.03)
    _carton(img, rng, 4, SIZE - 4, 4, SIZE - 4)
    if variant == 2:                                     # a grey crate with slats instead
        img[:] = _shade((0.5, 0.5, 0.55), rng, 0.03)
        for k in range(0, SIZE, 16):
            img[k: k + 2] *= 0.6
    return img + 0.02 * _noise(rng, (4, 16), (0.5, 0.5))[..., None]


_MAKERS = {"floor": _floor, "wall": _wall, "shelf": _shelf, "pillar": _pillar,
           "pallet": _pallet, "box": _box}


def make_texture(kind: str, variant: int = 0) -> np.ndarray:
    """The texture of `kind` (see KINDS) and `variant` (0..VARIANTS-1): uint8 SIZE x SIZE x 3
    RGB, the same on every call. Image rows run down the surface (row 0 at the top)."""
    if kind not in _MAKERS:
        raise ValueError(f"unknown texture kind {kind!r}; expected one of {KINDS}")
    rng = np.random.default_rng(zlib.crc32(f"{kind}/{variant}".encode()))
    img = _cap_saturation(np.clip(_MAKERS[kind](rng, variant % VARIANTS), 0, 1))
    return np.rint(img * 255).astype(np.uint8)


# ---------------------------------------------------------------- files and PyBullet

@lru_cache(maxsize=1)
def texture_dir() -> Path:
    """Cache folder for this generator's PNGs, named by a hash of this file's source."""
    tag = hashlib.sha1(Path(__file__).read_bytes()).hexdigest()[:10]
    d = Path(tempfile.gettempdir()) / f"testbed-textures-{tag}"
    d.mkdir(parents=True, exist_ok=True)
    return d


@lru_cache(maxsize=None)
def texture_file(kind: str, variant: int = 0) -> str:
    """Path of the PNG for (kind, variant), written on first use in this process."""
    path = texture_dir() / f"{kind}_{variant}.png"
    if not path.is_file():
        tmp = path.with_name(f".{path.stem}.{os.getpid()}.png")  # atomic against other processes
        if not cv2.imwrite(str(tmp), cv2.cvtColor(make_texture(kind, variant), cv2.COLOR_RGB2BGR)):
            raise OSError(f"cannot write texture {tmp}")
        os.replace(tmp, path)
    return str(path)


def load_texture(kind: str, variant: int, client: int) -> int:
    """Texture id of (kind, variant) in physics client `client`."""
    return p.loadTexture(texture_file(kind, variant), physicsClientId=client)


# Faces of a box: (normal axis, sign, u axis, v axis): side faces have u horizontal and v
# up along z, top and bottom faces u along x and v along y.
_FACES = [(0, 1, 1, 2), (0, -1, 1, 2), (1, 1, 0, 2), (1, -1, 0, 2), (2, 1, 0, 1), (2, -1, 0, 1)]


def box_mesh(centre, half, period=(1.0, 1.0), phase=(0.0, 0.0)):
    """Vertices, normals, uvs and triangle indices of a box (local frame at its centre).

    Texture coordinates are world metres over `period` plus `phase` (in periods): u along
    the face's horizontal axis and v up along z on side faces (PyBullet loads images bottom
    row first, so with phase 0 an image's bottom row sits at the floor and it reads upright);
    u along x and v along y on top and bottom faces."""
    centre, half = np.asarray(centre, float), np.asarray(half, float)
    verts, norms, uvs, idx = [], [], [], []
    for axis, sign, ua, va in _FACES:
        others = [a for a in range(3) if a != axis]
        n = np.zeros(3)
        n[axis] = sign
        base = len(verts)
        corners = [(-1, -1), (1, -1), (1, 1), (-1, 1)]
        for s0, s1 in corners:
            v = n * half
            v[others[0]] = s0 * half[others[0]]
            v[others[1]] = s1 * half[others[1]]
            w = centre + v
            u_tex = w[ua] / period[0] + phase[0]
            v_tex = w[va] / period[1] + phase[1]
            verts.append(v.tolist())
            norms.append(n.tolist())
            uvs.append([u_tex, v_tex])
        # counter-clockwise seen from outside: (e0 x e1) must point along the normal
        e0 = np.eye(3)[others[0]]
        e1 = np.eye(3)[others[1]]
        if np.dot(np.cross(e0, e1), n) > 0:
            idx += [base, base + 1, base + 2, base, base + 2, base + 3]
        else:
            idx += [base, base + 2, base + 1, base, base + 3, base + 2]
    return verts, norms, uvs, idx


def box_visual(client: int, centre, half, kind: str, phase=(0.0, 0.0)) -> int:
    """Mesh visual shape of a box with texture coordinates scaled for `kind`'s period."""
    verts, norms, uvs, idx = box_mesh(centre, half, PERIOD_M[kind], phase)
    return p.createVisualShape(p.GEOM_MESH, vertices=verts, indices=idx, uvs=uvs, normals=norms,
                               rgbaColor=[1, 1, 1, 1], physicsClientId=client)
