"""Procedural surface textures of the simulated world: periodic, seeded, cached.

In: a :class:`~imfurn.sim.raycast.SceneObject` and world-frame hit points and normals.  Out:
their linear BGR albedo, a texture tri-planar mapped in the object's ``T_world_local`` frame
(so a moving board's grain moves with it).  One texture tile covers 2.048 m.
"""

from __future__ import annotations

import functools
import hashlib

import numpy as np
import numpy.typing as npt
import scipy.fft

from imfurn._types import FloatArray, Points3
from imfurn.sim.raycast import SceneObject, TextureKind

__all__ = ["albedo", "stable_seed", "texture"]

Float32Array = npt.NDArray[np.float32]

_TEX_SIZE = 1024  # texels per side
_TEX_PITCH = 0.002  # metres per texel: one tile covers 2.048 m


def stable_seed(*parts: object) -> int:
    """A seed from ``parts`` that is the same in every process (unlike ``hash``)."""
    h = hashlib.blake2b(repr(parts).encode(), digest_size=8).digest()
    return int.from_bytes(h, "little")


def _periodic_noise(rng: np.random.Generator, sigma_a: float, sigma_b: float) -> Float32Array:
    """(S,S) periodic Gaussian-filtered noise (unit std); sigmas in texels along a (cols), b."""
    n = _TEX_SIZE
    white = rng.standard_normal((n, n), dtype=np.float32)
    fb = np.fft.fftfreq(n).astype(np.float32)[:, None]
    fa = np.fft.rfftfreq(n).astype(np.float32)[None, :]
    k = np.float32(-2.0 * np.pi**2)
    filt = np.exp(k * (fa * sigma_a) ** 2) * np.exp(k * (fb * sigma_b) ** 2)
    out = scipy.fft.irfft2(scipy.fft.rfft2(white, workers=-1) * filt, s=(n, n), workers=-1)
    return out / (out.std() + np.float32(1e-12))


def _wood(rng: np.random.Generator) -> Float32Array:
    n = _TEX_SIZE
    b = np.arange(n, dtype=np.float32)[:, None] * np.float32(_TEX_PITCH)
    warp = _periodic_noise(rng, 120.0, 60.0)
    spacing = 0.006 + 0.003 * rng.random()
    n_rings = round(n * _TEX_PITCH / spacing)  # integer -> periodic
    phase = np.float32(2.0 * np.pi * n_rings / (n * _TEX_PITCH)) * b + np.float32(2.2) * warp
    rings = np.square(np.square(0.5 + 0.5 * np.sin(phase)))
    fibre = _periodic_noise(rng, 25.0, 0.7)
    blotch = _periodic_noise(rng, 60.0, 40.0)
    return 1.0 - 0.28 * rings + 0.05 * fibre + 0.05 * blotch


def _tiles(rng: np.random.Generator) -> Float32Array:
    n = _TEX_SIZE
    a = np.arange(n)[None, :] * _TEX_PITCH
    b = np.arange(n, dtype=np.float32)[:, None] * np.float32(_TEX_PITCH)
    pitch = n * _TEX_PITCH / 5.0  # 5 tiles per texture period (0.41 m)
    grout = (np.mod(a, pitch) < 0.006) | (np.mod(b, pitch) < 0.006)
    tex = 1.0 + 0.05 * _periodic_noise(rng, 30.0, 30.0) + 0.03 * _periodic_noise(rng, 2, 2)
    return np.where(grout, 0.6, tex)


@functools.lru_cache(maxsize=32)
def texture(kind: TextureKind, seed: int) -> Float32Array:
    """(S,S) float32 albedo modulation around 1 (rows: b, cols: a)."""
    rng = np.random.default_rng(stable_seed("texture", kind, seed))
    if kind == "wood":
        tex = _wood(rng)
    elif kind == "metal":
        tex = 1.0 + 0.06 * _periodic_noise(rng, 40.0, 0.6)
    elif kind == "tiles":
        tex = _tiles(rng)
    else:
        tex = 1.0 + 0.025 * _periodic_noise(rng, 50.0, 50.0) + 0.01 * _periodic_noise(rng, 1, 1)
    return np.clip(tex, 0.2, 1.6).astype(np.float32)


def _sample_texture(tex: Float32Array, a: FloatArray, b: FloatArray) -> Float32Array:
    """Bilinear, wrapping lookup at coordinates (metres) a (columns), b (rows)."""
    n = tex.shape[0]
    fa, fb = a / _TEX_PITCH, b / _TEX_PITCH
    ia, ib = np.floor(fa), np.floor(fb)
    wa, wb = (fa - ia).astype(np.float32), (fb - ib).astype(np.float32)
    a0 = ia.astype(np.int64) % n
    b0 = ib.astype(np.int64) % n
    a1, b1 = (a0 + 1) % n, (b0 + 1) % n
    top = tex[b0, a0] * (1 - wa) + tex[b0, a1] * wa
    bot = tex[b1, a0] * (1 - wa) + tex[b1, a1] * wa
    return top * (1 - wb) + bot * wb


def albedo(obj: SceneObject, points: Points3, normals: Points3) -> Float32Array:
    """(n,3) linear BGR albedo of ``obj`` at WORLD points with WORLD normals (tri-planar map)."""
    mat = obj.material
    T = np.asarray(obj.T_world_local, dtype=np.float64)
    p = (points - T[:3, 3]) @ T[:3, :3]
    nl = np.abs(normals @ T[:3, :3])
    dom = np.argmax(nl, axis=1)
    # face with normal along local x -> (y, z); along y -> (x, z); along z -> (x, y)
    a = np.where(dom == 0, p[:, 1], p[:, 0])
    b = np.where(dom == 2, p[:, 1], p[:, 2])
    a = a + mat.texture_offset[0]
    b = b + mat.texture_offset[1]
    mod = _sample_texture(texture(mat.texture, int(mat.seed)), a, b)
    base = (np.asarray(mat.color_bgr, dtype=np.float32) / 255.0) ** 2.2
    return mod[:, None] * base[None, :]
