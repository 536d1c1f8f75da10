"""Simulated sensors: a tilting 2D laser scanner and a colour camera.

Both sensors ray cast a triangle scene with trimesh, which uses Intel Embree (``embreex``) when it
is installed (:data:`HAS_EMBREE`).  Nothing here knows about furniture: a :class:`Scene` is a list
of named world-frame meshes with a :class:`Material` each.

Frames
------
- **W** (world): z up, floor at z = 0.
- **L** (laser): x forward, y left, z up.  At tilt angle 0 the scan plane is L's xy plane; beam
  angle ``theta`` turns counter-clockwise about +z from +x.  The scan plane is tilted by a
  right-hand rotation ``phi`` about L's +y axis, so a positive tilt pitches the forward beam
  *down*.  The tilt axis passes through L's origin (the scanner's optical centre).
- **C** (camera optical frame): x right, y down, z forward; pixel ``(u, v)`` (column, row) has
  its centre at integer coordinates: ``u = fx * x / z + cx``, ``v = fy * y / z + cy``.  No lens
  distortion.

Randomness comes only from the ``np.random.Generator`` passed in; ``rng=None`` gives the ideal,
noise-free sensor.  The same seed gives bit-identical output.
"""

from __future__ import annotations

import functools
import hashlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Literal

import cv2
import numpy as np
import scipy.fft
import trimesh
from pydantic import BaseModel, ConfigDict, Field

from imfurn.camera import CameraIntrinsics, look_at, project
from imfurn.errors import InputError

__all__ = [
    "HAS_EMBREE",
    "Camera",
    "CameraIntrinsics",
    "LaserScan",
    "Lighting",
    "Material",
    "RenderSettings",
    "Rendering",
    "Scene",
    "SceneObject",
    "TiltingLaser",
    "look_at",
    "project",
]

#: True when trimesh ray casts with Embree (fast); the pure-numpy fallback is ~100x slower.
HAS_EMBREE: bool = bool(getattr(trimesh.ray, "has_embree", False))

TextureKind = Literal["wood", "plain", "metal", "tiles"]


# --------------------------------------------------------------------------------------------
# scene description
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Material:
    """Surface appearance of one scene object.

    ``color_bgr`` is the sRGB albedo (0..255, OpenCV channel order).  ``texture`` selects a
    procedural pattern generated from ``seed``; ``texture_offset`` (metres) shifts it so that two
    objects with the same wood do not show continuous grain.  ``specular`` / ``shininess`` add a
    Blinn-Phong highlight (metal).
    """

    color_bgr: tuple[float, float, float] = (180.0, 180.0, 180.0)
    texture: TextureKind = "plain"
    seed: int = 0
    specular: float = 0.0
    shininess: float = 30.0
    texture_offset: tuple[float, float] = (0.0, 0.0)


@dataclass(frozen=True)
class SceneObject:
    """A named mesh in WORLD coordinates with its material.

    ``T_world_local`` is the frame the texture is attached to (the board's frame for a moving
    board, so that its wood grain moves with it).
    """

    name: str
    mesh: trimesh.Trimesh
    material: Material = field(default_factory=Material)
    T_world_local: np.ndarray = field(default_factory=lambda: np.eye(4))


class Scene:
    """A list of :class:`SceneObject` (world frame) that the sensors can ray cast.

    The concatenated mesh and the face-to-object map are built lazily and cached.
    """

    def __init__(self, objects: Sequence[SceneObject] = ()) -> None:
        self.objects: list[SceneObject] = list(objects)
        self._cache: tuple[trimesh.Trimesh, np.ndarray] | None = None

    @classmethod
    def from_meshes(
        cls, meshes: Mapping[str, trimesh.Trimesh], materials: Mapping[str, Material] | None = None
    ) -> Scene:
        """Scene from ``{name: world mesh}``; missing materials default to plain grey."""
        materials = materials or {}
        return cls([SceneObject(n, m, materials.get(n, Material())) for n, m in meshes.items()])

    @classmethod
    def coerce(cls, scene: Scene | trimesh.Trimesh | Mapping[str, trimesh.Trimesh]) -> Scene:
        """Accept a Scene, a single world mesh or a ``{name: mesh}`` mapping."""
        if isinstance(scene, Scene):
            return scene
        if isinstance(scene, trimesh.Trimesh):
            return cls([SceneObject("mesh", scene)])
        if isinstance(scene, Mapping):
            return cls.from_meshes(scene)
        raise InputError(
            f"expected Scene, Trimesh or mapping, got {type(scene).__name__}", field="scene"
        )

    def add(self, obj: SceneObject) -> None:
        """Append an object (invalidates the cached concatenation)."""
        self.objects.append(obj)
        self._cache = None

    @property
    def names(self) -> list[str]:
        """Object names, in order; index ``i`` matches :attr:`face_object` value ``i``."""
        return [o.name for o in self.objects]

    def _build(self) -> tuple[trimesh.Trimesh, np.ndarray]:
        if self._cache is None:
            if not self.objects:
                raise InputError("scene has no objects", field="scene")
            vs, fs, ids = [], [], []
            offset = 0
            for i, o in enumerate(self.objects):
                v = np.asarray(o.mesh.vertices, dtype=np.float64)
                f = np.asarray(o.mesh.faces, dtype=np.int64)
                vs.append(v)
                fs.append(f + offset)
                ids.append(np.full(len(f), i, dtype=np.int64))
                offset += len(v)
            mesh = trimesh.Trimesh(np.vstack(vs), np.vstack(fs), process=False)
            self._cache = (mesh, np.concatenate(ids))
        return self._cache

    @property
    def mesh(self) -> trimesh.Trimesh:
        """All objects concatenated (world frame, faces in object order)."""
        return self._build()[0]

    @property
    def face_object(self) -> np.ndarray:
        """(F,) index into :attr:`objects` for each face of :attr:`mesh`."""
        return self._build()[1]


@dataclass(frozen=True)
class _Hits:
    """First hits of a bundle of rays (world frame); arrays are over the hit rays only."""

    index: np.ndarray  # (n,) indices of the rays that hit
    face: np.ndarray  # (n,) face index in the cast mesh
    distance: np.ndarray  # (n,) distance along the unit ray
    normal: np.ndarray  # (n,3) unit face normal, flipped to face the ray origin


def _cast(mesh: trimesh.Trimesh, origins: np.ndarray, directions: np.ndarray) -> _Hits:
    """First hit of each ray.  ``directions`` must be unit vectors; distances in float64."""
    face_all = np.asarray(mesh.ray.intersects_first(origins, directions), dtype=np.int64)
    idx = np.flatnonzero(face_all >= 0)
    face = face_all[idx]
    n = np.asarray(mesh.face_normals)[face]
    p0 = np.asarray(mesh.triangles)[face, 0, :]
    o = origins[idx]
    d = directions[idx]
    dn = np.einsum("ij,ij->i", d, n)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.einsum("ij,ij->i", p0 - o, n) / dn
    ok = np.isfinite(t) & (t > 0)
    idx, face, t, n, dn = idx[ok], face[ok], t[ok], n[ok], dn[ok]
    n = np.where((dn > 0)[:, None], -n, n)
    return _Hits(idx, face, t, n)


def _as_pose(T: np.ndarray, name: str) -> np.ndarray:
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise InputError("expected a finite 4x4 pose", field=name)
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise InputError("rotation part is not a proper rotation", field=name)
    return T


# --------------------------------------------------------------------------------------------
# laser
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class LaserScan:
    """One 3D scan of a tilting 2D scanner, ordered (scan line x beam).

    - ``ranges`` (lines, beams): range in metres along each beam, NaN for no return.
    - ``tilt_angles`` (lines,), ``beam_angles`` (beams,): radians, see the module docstring.
    - ``points`` (M,3): returns in the LASER frame, row-major over (line, beam), valid ones only;
      ``point_index`` (M,2) gives their (line, beam).  ``points_grid`` keeps the grid shape.
    - ``T_world_laser``: the pose the scan was simulated from (ground truth; a real recorder
      would store the pose from odometry and kinematics).
    """

    ranges: np.ndarray
    tilt_angles: np.ndarray
    beam_angles: np.ndarray
    points: np.ndarray
    point_index: np.ndarray
    T_world_laser: np.ndarray
    min_range: float
    max_range: float

    @property
    def valid(self) -> np.ndarray:
        """(lines, beams) bool: beam returned a range."""
        return np.isfinite(self.ranges)

    @property
    def directions(self) -> np.ndarray:
        """(lines, beams, 3) unit beam directions in the LASER frame."""
        return _beam_directions(self.tilt_angles, self.beam_angles)

    @property
    def points_grid(self) -> np.ndarray:
        """(lines, beams, 3) points in the LASER frame, NaN where no return."""
        return self.ranges[..., None] * self.directions

    def points_world(self) -> np.ndarray:
        """(M,3) the valid points in the WORLD frame (using ``T_world_laser``)."""
        return self.points @ self.T_world_laser[:3, :3].T + self.T_world_laser[:3, 3]


def _beam_directions(tilts: np.ndarray, beams: np.ndarray) -> np.ndarray:
    """(L,B,3) d = R_y(phi) @ (cos theta, sin theta, 0) in the laser frame."""
    cp, sp = np.cos(tilts)[:, None], np.sin(tilts)[:, None]
    ct, st = np.cos(beams)[None, :], np.sin(beams)[None, :]
    return np.stack(np.broadcast_arrays(cp * ct, np.zeros_like(cp * ct) + st, -sp * ct), axis=-1)


class TiltingLaser(BaseModel):
    """A Hokuyo URG-04LX-like 2D scanner on a tilt unit (defaults give 61 x 667 = 40,687 beams).

    Noise model: Gaussian range noise ``range_sigma``; each beam drops out with probability
    ``dropout_prob``, and with a probability rising linearly from 0 at ``grazing_start_deg`` to
    1 at ``grazing_end_deg`` of incidence angle; returns outside ``[min_range, max_range]`` are
    dropped.  Dropped beams are NaN in :attr:`LaserScan.ranges`.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    fov_deg: float = Field(240.0, gt=0.0, le=360.0)
    step_deg: float = Field(0.36, gt=0.0)
    min_range: float = Field(0.02, ge=0.0)
    max_range: float = Field(4.0, gt=0.0)
    range_sigma: float = Field(0.01, ge=0.0)
    dropout_prob: float = Field(0.01, ge=0.0, le=1.0)
    grazing_start_deg: float = Field(70.0, ge=0.0, le=90.0)
    grazing_end_deg: float = Field(88.0, ge=0.0, le=90.0)
    tilt_min_deg: float = Field(-30.0, ge=-90.0, le=90.0)
    tilt_max_deg: float = Field(30.0, ge=-90.0, le=90.0)
    n_lines: int = Field(61, ge=1)

    @property
    def beam_angles(self) -> np.ndarray:
        """(B,) beam angles (rad), symmetric about 0, ``step_deg`` apart."""
        n = int(np.floor(self.fov_deg / self.step_deg + 1e-9)) // 2
        return np.deg2rad(np.arange(-n, n + 1) * self.step_deg)

    @property
    def tilt_angles(self) -> np.ndarray:
        """(L,) tilt angles (rad) of the scan lines, evenly from min to max."""
        return np.deg2rad(np.linspace(self.tilt_min_deg, self.tilt_max_deg, self.n_lines))

    def directions(self) -> np.ndarray:
        """(L,B,3) unit beam directions in the LASER frame."""
        return _beam_directions(self.tilt_angles, self.beam_angles)

    def scan(
        self,
        scene: Scene | trimesh.Trimesh | Mapping[str, trimesh.Trimesh],
        T_world_laser: np.ndarray,
        rng: np.random.Generator | None,
    ) -> LaserScan:
        """Scan ``scene`` (WORLD-frame meshes) from the laser pose ``T_world_laser``.

        ``rng=None`` gives exact ranges without noise and dropouts.
        """
        T = _as_pose(T_world_laser, "T_world_laser")
        mesh = Scene.coerce(scene).mesh
        tilts, beams = self.tilt_angles, self.beam_angles
        d_l = _beam_directions(tilts, beams).reshape(-1, 3)
        d_w = d_l @ T[:3, :3].T
        origins = np.broadcast_to(T[:3, 3], d_w.shape).copy()
        hits = _cast(mesh, origins, d_w)
        r = np.full(len(d_l), np.nan)
        r_hit = hits.distance.copy()
        if rng is not None:
            cos_inc = np.abs(np.einsum("ij,ij->i", hits.normal, d_w[hits.index]))
            inc = np.degrees(np.arccos(np.clip(cos_inc, 0.0, 1.0)))
            span = max(self.grazing_end_deg - self.grazing_start_deg, 1e-9)
            p_graze = np.clip((inc - self.grazing_start_deg) / span, 0.0, 1.0)
            p_drop = self.dropout_prob + (1.0 - self.dropout_prob) * p_graze
            noise = rng.standard_normal(len(r_hit)) * self.range_sigma
            keep = rng.random(len(r_hit)) >= p_drop
            r_hit = np.where(keep, r_hit + noise, np.nan)
        r[hits.index] = r_hit
        with np.errstate(invalid="ignore"):
            r[(r < self.min_range) | (r > self.max_range)] = np.nan
        ranges = r.reshape(len(tilts), len(beams))
        valid = np.isfinite(ranges)
        point_index = np.argwhere(valid)
        points = ranges[valid][:, None] * d_l.reshape(len(tilts), len(beams), 3)[valid]
        return LaserScan(
            ranges=ranges,
            tilt_angles=tilts,
            beam_angles=beams,
            points=points,
            point_index=point_index,
            T_world_laser=T.copy(),
            min_range=self.min_range,
            max_range=self.max_range,
        )


# --------------------------------------------------------------------------------------------
# camera
# --------------------------------------------------------------------------------------------


class Lighting(BaseModel):
    """Scene lighting: ambient + a directional key light (with cast shadows) + a headlight.

    ``key_direction_world`` is the direction the key light travels (from the lamp to the scene,
    WORLD frame).  The headlight sits at the camera centre (no visible shadows) with a soft
    distance falloff.  ``tint_bgr`` scales the channels (colour temperature), ``exposure`` all.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    ambient: float = Field(0.28, ge=0.0)
    key_intensity: float = Field(0.55, ge=0.0)
    key_direction_world: tuple[float, float, float] = (0.35, 0.25, -1.0)
    headlight_intensity: float = Field(0.45, ge=0.0)
    tint_bgr: tuple[float, float, float] = (1.0, 1.0, 1.0)
    exposure: float = Field(1.0, gt=0.0)

    def varied(self, rng: np.random.Generator, amount: float = 0.2) -> Lighting:
        """A random variation (relative amplitude ``amount``) for robustness tests."""
        a = float(amount)
        d = np.asarray(self.key_direction_world, dtype=np.float64)
        d = d / np.linalg.norm(d) + rng.normal(0.0, a, 3)
        d[2] = -abs(d[2]) - 0.2
        k = 1.0 + rng.uniform(-a, a, 4)
        tint = np.clip(1.0 + rng.normal(0.0, a * 0.25, 3), 0.7, 1.3)
        return self.model_copy(
            update=dict(
                ambient=self.ambient * k[0],
                key_intensity=self.key_intensity * k[1],
                headlight_intensity=self.headlight_intensity * k[2],
                exposure=self.exposure * k[3],
                key_direction_world=tuple(float(x) for x in d),
                tint_bgr=tuple(float(x) for x in tint),
            )
        )


class RenderSettings(BaseModel):
    """Image formation: optics blur, vignetting, sensor noise, shadows, screen-space occlusion."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    blur_sigma: float = Field(0.6, ge=0.0)
    vignetting: float = Field(0.25, ge=0.0, le=1.0)
    full_well: float = Field(1500.0, gt=0.0)
    read_noise: float = Field(0.006, ge=0.0)
    gamma: float = Field(2.2, gt=0.0)
    shadows: bool = True
    supersample: int = Field(1, ge=1, le=4)
    """Rays per pixel side (anti-aliasing; cost grows with its square)."""
    occlusion_strength: float = Field(0.5, ge=0.0, le=1.0)
    background_bgr: tuple[float, float, float] = (40.0, 40.0, 45.0)


@dataclass(frozen=True, eq=False)
class Rendering:
    """A rendered frame with ground truth.

    ``image`` (H,W,3) uint8 BGR; ``depth`` (H,W) z in the CAMERA optical frame (m, NaN where no
    surface); ``object_index`` (H,W) index into ``object_names`` (-1: background).
    """

    image: np.ndarray
    depth: np.ndarray
    object_index: np.ndarray
    object_names: list[str]

    def mask(self, name: str) -> np.ndarray:
        """(H,W) bool: pixels showing the object called ``name``."""
        if name not in self.object_names:
            return np.zeros(self.object_index.shape, dtype=bool)
        return self.object_index == self.object_names.index(name)


# ---- procedural textures (periodic, seeded, cached) -----------------------------------------

_TEX_SIZE = 1024  # texels per side
_TEX_PITCH = 0.002  # metres per texel: one tile covers 2.048 m


def _stable_seed(*parts: object) -> int:
    h = hashlib.blake2b(repr(parts).encode(), digest_size=8).digest()
    return int.from_bytes(h, "little")


def _periodic_noise(rng: np.random.Generator, sigma_a: float, sigma_b: float) -> np.ndarray:
    """(S,S) periodic Gaussian-filtered noise (unit std); sigmas in texels along a (cols), b."""
    n = _TEX_SIZE
    white = rng.standard_normal((n, n), dtype=np.float32)
    fb = np.fft.fftfreq(n).astype(np.float32)[:, None]
    fa = np.fft.rfftfreq(n).astype(np.float32)[None, :]
    k = np.float32(-2.0 * np.pi**2)
    filt = np.exp(k * (fa * sigma_a) ** 2) * np.exp(k * (fb * sigma_b) ** 2)
    out = scipy.fft.irfft2(scipy.fft.rfft2(white, workers=-1) * filt, s=(n, n), workers=-1)
    return out / (out.std() + np.float32(1e-12))


@functools.lru_cache(maxsize=32)
def _texture(kind: TextureKind, seed: int) -> np.ndarray:
    """(S,S) float32 albedo modulation around 1 (rows: b, cols: a)."""
    rng = np.random.default_rng(_stable_seed("texture", kind, seed))
    n = _TEX_SIZE
    if kind == "wood":
        b = np.arange(n, dtype=np.float32)[:, None] * np.float32(_TEX_PITCH)
        warp = _periodic_noise(rng, 120.0, 60.0)
        spacing = 0.006 + 0.003 * rng.random()
        n_rings = round(n * _TEX_PITCH / spacing)  # integer -> periodic
        phase = np.float32(2.0 * np.pi * n_rings / (n * _TEX_PITCH)) * b + np.float32(2.2) * warp
        rings = np.square(np.square(0.5 + 0.5 * np.sin(phase)))
        fibre = _periodic_noise(rng, 25.0, 0.7)
        blotch = _periodic_noise(rng, 60.0, 40.0)
        tex = 1.0 - 0.28 * rings + 0.05 * fibre + 0.05 * blotch
    elif kind == "metal":
        tex = 1.0 + 0.06 * _periodic_noise(rng, 40.0, 0.6)
    elif kind == "tiles":
        a = np.arange(n)[None, :] * _TEX_PITCH
        b = np.arange(n, dtype=np.float32)[:, None] * np.float32(_TEX_PITCH)
        pitch = n * _TEX_PITCH / 5.0  # 5 tiles per texture period (0.41 m)
        grout = (np.mod(a, pitch) < 0.006) | (np.mod(b, pitch) < 0.006)
        tex = 1.0 + 0.05 * _periodic_noise(rng, 30.0, 30.0) + 0.03 * _periodic_noise(rng, 2, 2)
        tex = np.where(grout, 0.6, tex)
    else:
        tex = 1.0 + 0.025 * _periodic_noise(rng, 50.0, 50.0) + 0.01 * _periodic_noise(rng, 1, 1)
    return np.clip(tex, 0.2, 1.6).astype(np.float32)


def _sample_texture(tex: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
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


def _albedo(obj: SceneObject, points: np.ndarray, normals: np.ndarray) -> np.ndarray:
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
    mod = _sample_texture(_texture(mat.texture, int(mat.seed)), a, b)
    base = (np.asarray(mat.color_bgr, dtype=np.float32) / 255.0) ** 2.2
    return mod[:, None] * base[None, :]


class Camera:
    """A pinhole colour camera rendering a :class:`Scene` by per-pixel ray casting (Embree).

    Shading: Lambertian with ambient + key light (cast shadows by shadow rays) + headlight,
    Blinn-Phong highlights for specular materials, screen-space occlusion darkening of small
    cavities (the gaps round a board), optics blur, vignetting, shot + read noise, gamma.
    """

    def __init__(
        self,
        intrinsics: CameraIntrinsics | None = None,
        settings: RenderSettings | None = None,
    ) -> None:
        self.intrinsics = intrinsics or CameraIntrinsics()
        self.settings = settings or RenderSettings()
        k = self.intrinsics
        ss = self.settings.supersample
        # sub-pixel (U, V) of the ss-times finer grid has centre u = (U + 0.5) / ss - 0.5
        uu, vv = np.meshgrid(
            (np.arange(k.width * ss) + 0.5) / ss - 0.5, (np.arange(k.height * ss) + 0.5) / ss - 0.5
        )
        d = np.stack([(uu - k.cx) / k.fx, (vv - k.cy) / k.fy, np.ones_like(uu)], axis=-1)
        self._dirs_cam = (d / np.linalg.norm(d, axis=-1, keepdims=True)).reshape(-1, 3)
        u, v = np.meshgrid(np.arange(k.width, dtype=np.float64), np.arange(k.height))
        r2 = ((u - k.cx) ** 2 + (v - k.cy) ** 2) / (k.cx**2 + k.cy**2 + 1e-12)
        self._vignette = (1.0 - self.settings.vignetting * r2).astype(np.float32)

    @property
    def K(self) -> np.ndarray:
        """(3,3) camera matrix."""
        return self.intrinsics.K

    def render(
        self,
        scene: Scene | trimesh.Trimesh | Mapping[str, trimesh.Trimesh],
        T_world_camera: np.ndarray,
        rng: np.random.Generator | None,
        lighting: Lighting | None = None,
    ) -> np.ndarray:
        """(H,W,3) uint8 BGR image of ``scene`` seen from the OPTICAL frame ``T_world_camera``."""
        return self.render_full(scene, T_world_camera, rng, lighting).image

    def render_full(
        self,
        scene: Scene | trimesh.Trimesh | Mapping[str, trimesh.Trimesh],
        T_world_camera: np.ndarray,
        rng: np.random.Generator | None,
        lighting: Lighting | None = None,
    ) -> Rendering:
        """Like :meth:`render`, also returning depth and per-pixel object labels.

        ``rng=None`` renders without sensor noise.
        """
        scn = Scene.coerce(scene)
        T = _as_pose(T_world_camera, "T_world_camera")
        light = lighting or Lighting()
        st = self.settings
        k = self.intrinsics
        ss = st.supersample
        h, w = k.height * ss, k.width * ss
        mesh, face_obj = scn.mesh, scn.face_object

        dirs = self._dirs_cam @ T[:3, :3].T
        eye = T[:3, 3]
        hits = _cast(mesh, np.broadcast_to(eye, dirs.shape).copy(), dirs)
        idx, n = hits.index, hits.normal
        pts = eye + hits.distance[:, None] * dirs[idx]
        obj = face_obj[hits.face]

        # albedo and material parameters per hit
        albedo = np.empty((len(idx), 3), dtype=np.float32)
        spec = np.zeros(len(idx), dtype=np.float32)
        shin = np.ones(len(idx), dtype=np.float32)
        for i, o in enumerate(scn.objects):
            sel = np.flatnonzero(obj == i)
            if len(sel) == 0:
                continue
            albedo[sel] = _albedo(o, pts[sel], n[sel])
            spec[sel] = o.material.specular
            shin[sel] = o.material.shininess

        # lighting
        view = -dirs[idx]  # towards the camera
        cos_v = np.clip(np.einsum("ij,ij->i", n, view), 0.0, 1.0)
        falloff = np.minimum(1.0, (1.2 / np.maximum(hits.distance, 1e-3)) ** 2)
        irr = light.ambient + light.headlight_intensity * cos_v * falloff
        spec_term = light.headlight_intensity * falloff * cos_v**shin
        ldir = -np.asarray(light.key_direction_world, dtype=np.float64)
        ldir /= np.linalg.norm(ldir)
        cos_l = np.einsum("ij,j->i", n, ldir)
        lit = cos_l > 0
        if st.shadows and lit.any():
            li = np.flatnonzero(lit)
            o_s = pts[li] + n[li] * 1e-4
            blocked = mesh.ray.intersects_any(o_s, np.broadcast_to(ldir, o_s.shape).copy())
            lit[li[blocked]] = False
        key = np.where(lit, np.clip(cos_l, 0.0, 1.0), 0.0)
        irr = irr + light.key_intensity * key
        half = view + ldir
        half /= np.linalg.norm(half, axis=1, keepdims=True)
        cos_h = np.clip(np.einsum("ij,ij->i", n, half), 0.0, 1.0)
        spec_term = spec_term + np.where(lit, light.key_intensity * cos_h**shin, 0.0)

        bg = (np.asarray(st.background_bgr, dtype=np.float32) / 255.0) ** 2.2
        img = np.empty((h * w, 3), dtype=np.float32)
        img[:] = bg
        img[idx] = albedo * irr[:, None].astype(np.float32) + (spec * spec_term)[:, None]
        img = img.reshape(h, w, 3)

        depth = np.full(h * w, np.nan)
        depth[idx] = hits.distance * self._dirs_cam[idx, 2]
        depth = depth.reshape(h, w)
        labels = np.full(h * w, -1, dtype=np.int64)
        labels[idx] = obj
        labels = labels.reshape(h, w)

        # screen-space occlusion: darken pixels lying a little behind their neighbourhood
        if st.occlusion_strength > 0:
            dz = np.nan_to_num(depth, nan=50.0).astype(np.float32)
            local = cv2.GaussianBlur(dz, (0, 0), 2.5 * ss)
            diff = dz - local
            occ = np.clip(diff / 0.01, 0.0, 1.0) * (diff < 0.08)
            img *= (1.0 - st.occlusion_strength * occ)[..., None]

        if ss > 1:
            img = cv2.resize(img, (k.width, k.height), interpolation=cv2.INTER_AREA)
            c = ss // 2  # keep the sub-sample nearest the pixel centre for the ground truth
            depth = np.ascontiguousarray(depth[c::ss, c::ss])
            labels = np.ascontiguousarray(labels[c::ss, c::ss])
        img *= np.asarray(light.tint_bgr, dtype=np.float32) * np.float32(light.exposure)
        if st.blur_sigma > 0:
            img = cv2.GaussianBlur(img, (0, 0), st.blur_sigma)
        img *= self._vignette[..., None]
        img = np.clip(img, 0.0, 1.0)
        if rng is not None:
            shot = np.sqrt(img / st.full_well) * rng.standard_normal(img.shape, dtype=np.float32)
            read = st.read_noise * rng.standard_normal(img.shape, dtype=np.float32)
            img = np.clip(img + shot + read, 0.0, 1.0)
        out = np.power(img, 1.0 / st.gamma) * 255.0 + 0.5
        return Rendering(
            image=out.astype(np.uint8),
            depth=depth,
            object_index=labels,
            object_names=scn.names,
        )
