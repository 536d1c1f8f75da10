"""A simulated pinhole colour camera.

In: a :class:`~imfurn.sim.raycast.Scene` (world frame), the pose ``T_world_camera`` of the
camera's optical frame (x right, y down, z forward), :class:`Lighting`.  Out: a
:class:`Rendering`, the BGR image with per-pixel depth (z in the camera frame) and object labels.
Pixel ``(u, v)`` has its centre at ``u = fx x / z + cx``, ``v = fy y / z + cy``; no distortion.
``rng=None`` renders without sensor noise; the same seed gives the same image.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt
from pydantic import BaseModel, ConfigDict, Field

from imfurn._types import BoolArray, FloatArray, Points3, Pose
from imfurn.camera import CameraIntrinsics
from imfurn.sim.raycast import Hits, Scene, SceneLike, cast_rays, checked_pose
from imfurn.sim.textures import albedo

__all__ = ["Camera", "Lighting", "RenderSettings", "Rendering"]

Float32Array = npt.NDArray[np.float32]
IntArray = npt.NDArray[np.int64]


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

    image: npt.NDArray[np.uint8]
    depth: FloatArray
    object_index: IntArray
    object_names: list[str]

    def mask(self, name: str) -> BoolArray:
        """(H,W) bool: pixels showing the object called ``name``."""
        if name not in self.object_names:
            return np.zeros(self.object_index.shape, dtype=bool)
        return self.object_index == self.object_names.index(name)


@dataclass(frozen=True)
class _Surface:
    """What the camera's rays see (world frame): ``dirs`` for every ray, the rest per hit."""

    hits: Hits
    dirs: FloatArray  # (h*w, 3) unit ray directions
    points: Points3  # (n, 3) hit points
    obj: IntArray  # (n,) scene object index


@dataclass(frozen=True)
class _Materials:
    """Material parameters per hit: linear albedo, specular weight, shininess."""

    albedo: Float32Array
    specular: Float32Array
    shininess: Float32Array


def _materials(scn: Scene, surf: _Surface) -> _Materials:
    n_hit = len(surf.hits.index)
    alb = np.empty((n_hit, 3), dtype=np.float32)
    spec = np.zeros(n_hit, dtype=np.float32)
    shin = np.ones(n_hit, dtype=np.float32)
    for i, o in enumerate(scn.objects):
        sel = np.flatnonzero(surf.obj == i)
        if len(sel) == 0:
            continue
        alb[sel] = albedo(o, surf.points[sel], surf.hits.normal[sel])
        spec[sel] = o.material.specular
        shin[sel] = o.material.shininess
    return _Materials(alb, spec, shin)


def _radiance(
    scn: Scene, surf: _Surface, mats: _Materials, light: Lighting, shadows: bool
) -> FloatArray:
    """(n, 3) linear colour of each hit: Lambertian ambient + headlight + key light (shadow
    rays when ``shadows``), Blinn-Phong highlights."""
    hits, n, shin = surf.hits, surf.hits.normal, mats.shininess
    view = -surf.dirs[hits.index]  # towards the camera
    cos_v = np.clip(np.einsum("ij,ij->i", n, view), 0.0, 1.0)
    falloff = np.minimum(1.0, (1.2 / np.maximum(hits.distance, 1e-3)) ** 2)
    irr = light.ambient + light.headlight_intensity * cos_v * falloff
    spec_term = light.headlight_intensity * falloff * cos_v**shin
    ldir = -np.asarray(light.key_direction_world, dtype=np.float64)
    ldir /= np.linalg.norm(ldir)
    cos_l = np.einsum("ij,j->i", n, ldir)
    lit = cos_l > 0
    if shadows and lit.any():
        li = np.flatnonzero(lit)
        o_s = surf.points[li] + n[li] * 1e-4
        blocked = scn.mesh.ray.intersects_any(o_s, np.broadcast_to(ldir, o_s.shape).copy())
        lit[li[blocked]] = False
    key = np.where(lit, np.clip(cos_l, 0.0, 1.0), 0.0)
    irr = irr + light.key_intensity * key
    half = view + ldir
    half /= np.linalg.norm(half, axis=1, keepdims=True)
    cos_h = np.clip(np.einsum("ij,ij->i", n, half), 0.0, 1.0)
    spec_term = spec_term + np.where(lit, light.key_intensity * cos_h**shin, 0.0)
    return mats.albedo * irr[:, None].astype(np.float32) + (mats.specular * spec_term)[:, None]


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
    def K(self) -> FloatArray:
        """(3,3) camera matrix."""
        return self.intrinsics.K

    def render(
        self,
        scene: SceneLike,
        T_world_camera: Pose,
        rng: np.random.Generator | None,
        lighting: Lighting | None = None,
    ) -> npt.NDArray[np.uint8]:
        """(H,W,3) uint8 BGR image of ``scene`` seen from the OPTICAL frame ``T_world_camera``."""
        return self.render_full(scene, T_world_camera, rng, lighting).image

    def render_full(
        self,
        scene: SceneLike,
        T_world_camera: Pose,
        rng: np.random.Generator | None,
        lighting: Lighting | None = None,
    ) -> Rendering:
        """Like :meth:`render`, also returning depth and per-pixel object labels.

        ``rng=None`` renders without sensor noise.
        """
        scn = Scene.coerce(scene)
        T = checked_pose(T_world_camera, "T_world_camera")
        light = lighting or Lighting()
        surf = self._look(scn, T)
        colour = _radiance(scn, surf, _materials(scn, surf), light, self.settings.shadows)
        img = self._linear_image(surf, colour)
        depth, labels = self._ground_truth(surf)
        self._occlude(img, depth)
        img, depth, labels = self._to_pixels(img, depth, labels)
        return Rendering(
            image=self._develop(img, light, rng),
            depth=depth,
            object_index=labels,
            object_names=scn.names,
        )

    # ---- the steps of render_full, at the sub-pixel resolution until _to_pixels -------------

    @property
    def _grid(self) -> tuple[int, int]:
        ss = self.settings.supersample
        return self.intrinsics.height * ss, self.intrinsics.width * ss

    def _look(self, scn: Scene, T_world_camera: Pose) -> _Surface:
        dirs = self._dirs_cam @ T_world_camera[:3, :3].T
        eye = T_world_camera[:3, 3]
        hits = cast_rays(scn.mesh, np.broadcast_to(eye, dirs.shape).copy(), dirs)
        pts = eye + hits.distance[:, None] * dirs[hits.index]
        return _Surface(hits, dirs, pts, scn.face_object[hits.face])

    def _linear_image(self, surf: _Surface, colour: FloatArray) -> Float32Array:
        """(h, w, 3) linear image: the hits' colour over the background."""
        h, w = self._grid
        bg = (np.asarray(self.settings.background_bgr, dtype=np.float32) / 255.0) ** 2.2
        img = np.empty((h * w, 3), dtype=np.float32)
        img[:] = bg
        img[surf.hits.index] = colour
        return img.reshape(h, w, 3)

    def _ground_truth(self, surf: _Surface) -> tuple[FloatArray, IntArray]:
        """(h, w) depth (z in the camera frame, NaN: nothing) and object labels (-1)."""
        h, w = self._grid
        idx = surf.hits.index
        depth = np.full(h * w, np.nan)
        depth[idx] = surf.hits.distance * self._dirs_cam[idx, 2]
        labels = np.full(h * w, -1, dtype=np.int64)
        labels[idx] = surf.obj
        return depth.reshape(h, w), labels.reshape(h, w)

    def _occlude(self, img: Float32Array, depth: FloatArray) -> None:
        """Screen-space occlusion, in place: darken pixels a little behind their neighbourhood."""
        st = self.settings
        if st.occlusion_strength > 0:
            dz = np.nan_to_num(depth, nan=50.0).astype(np.float32)
            local = cv2.GaussianBlur(dz, (0, 0), 2.5 * st.supersample)
            diff = dz - local
            occ = np.clip(diff / 0.01, 0.0, 1.0) * (diff < 0.08)
            img *= (1.0 - st.occlusion_strength * occ)[..., None]

    def _to_pixels(
        self, img: Float32Array, depth: FloatArray, labels: IntArray
    ) -> tuple[Float32Array, FloatArray, IntArray]:
        """Sub-pixels to pixels: the image averaged, the ground truth of the central sample."""
        ss = self.settings.supersample
        if ss == 1:
            return img, depth, labels
        k = self.intrinsics
        img = cv2.resize(img, (k.width, k.height), interpolation=cv2.INTER_AREA)
        c = ss // 2  # keep the sub-sample nearest the pixel centre for the ground truth
        depth = np.ascontiguousarray(depth[c::ss, c::ss])
        labels = np.ascontiguousarray(labels[c::ss, c::ss])
        return img, depth, labels

    def _develop(
        self, img: Float32Array, light: Lighting, rng: np.random.Generator | None
    ) -> npt.NDArray[np.uint8]:
        """Exposure, optics blur, vignetting, shot and read noise, gamma: the 8-bit image."""
        st = self.settings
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
        return out.astype(np.uint8)
