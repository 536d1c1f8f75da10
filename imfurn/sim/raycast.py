"""Ray casting a scene of named meshes: the common ground of the simulated laser and camera.

In: world-frame meshes with a :class:`Material` each (a :class:`Scene`), ray origins and unit
directions in the world frame.  Out: the first hit of each ray (:class:`Hits`, world frame).
trimesh casts with Intel Embree (``embreex``) when it is installed (:data:`HAS_EMBREE`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import numpy.typing as npt
import trimesh

from imfurn._types import FloatArray, Pose
from imfurn.errors import InputError
from imfurn.geometry import rigid_problem

__all__ = [
    "HAS_EMBREE",
    "Hits",
    "Material",
    "Scene",
    "SceneLike",
    "SceneObject",
    "TextureKind",
    "cast_rays",
    "checked_pose",
]

#: True when trimesh ray casts with Embree (fast); the pure-numpy fallback is ~100x slower.
HAS_EMBREE: bool = bool(getattr(trimesh.ray, "has_embree", False))

TextureKind = Literal["wood", "plain", "metal", "tiles"]
IntArray = npt.NDArray[np.int64]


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
    T_world_local: Pose = field(default_factory=lambda: np.eye(4))


class Scene:
    """A list of :class:`SceneObject` (world frame) that the sensors can ray cast.

    The concatenated mesh and the face-to-object map are built lazily and cached.
    """

    def __init__(self, objects: Sequence[SceneObject] = ()) -> None:
        self.objects: list[SceneObject] = list(objects)
        self._cache: tuple[trimesh.Trimesh, IntArray] | None = None

    @classmethod
    def from_meshes(
        cls, meshes: Mapping[str, trimesh.Trimesh], materials: Mapping[str, Material] | None = None
    ) -> Scene:
        """Scene from ``{name: world mesh}``; missing materials default to plain grey."""
        materials = materials or {}
        return cls([SceneObject(n, m, materials.get(n, Material())) for n, m in meshes.items()])

    @classmethod
    def coerce(cls, scene: SceneLike) -> Scene:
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

    def _build(self) -> tuple[trimesh.Trimesh, IntArray]:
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
    def face_object(self) -> IntArray:
        """(F,) index into :attr:`objects` for each face of :attr:`mesh`."""
        return self._build()[1]


SceneLike = Scene | trimesh.Trimesh | Mapping[str, trimesh.Trimesh]
"""What the sensors accept as a scene (see :meth:`Scene.coerce`)."""


@dataclass(frozen=True)
class Hits:
    """First hits of a bundle of rays (world frame); arrays are over the hit rays only."""

    index: IntArray  # (n,) indices of the rays that hit
    face: IntArray  # (n,) face index in the cast mesh
    distance: FloatArray  # (n,) distance along the unit ray
    normal: FloatArray  # (n,3) unit face normal, flipped to face the ray origin


def cast_rays(mesh: trimesh.Trimesh, origins: FloatArray, directions: FloatArray) -> Hits:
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
    return Hits(idx, face, t, n)


def checked_pose(T: Pose, name: str) -> Pose:
    """``T`` as a float64 pose; :class:`InputError` naming ``name`` when it is not rigid."""
    T = np.asarray(T, dtype=np.float64)
    problem = rigid_problem(T)
    if problem is not None:
        raise InputError(f"not a rigid pose: {problem}", field=name)
    return T
