"""How the simulated person teaches: speeds, pauses, hand compliance and sensor noise.

In: a :class:`TeacherStyle` and the session's ``np.random.Generator``.  Out: progress profiles
(dimensionless, 0 to 1) and small hand offsets (``T_handle_hand``, hand frame) about the handle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from imfurn._types import FloatArray, Poses

__all__ = ["TeacherStyle", "compliance_offsets", "insert_fractions", "speed_profile"]


@dataclass(frozen=True)
class TeacherStyle:
    """How the simulated person teaches and how the robot's sensors read.

    Speeds are the hand's typical speeds (m/s) in free motion and while opening; the actual
    speed varies by ``speed_variation`` (relative, log-normal) and pauses occur with
    ``pause_prob`` per phase.  ``compliance`` is the std (m) of the hand's offset from the
    handle while in contact (clipped at 2.5x), ``compliance_rot`` its rotation std (rad).
    """

    approach_speed: tuple[float, float] = (0.12, 0.22)
    opening_speed: tuple[float, float] = (0.07, 0.14)
    base_speed: tuple[float, float] = (0.15, 0.25)
    speed_variation: float = 0.3
    pause_prob: float = 0.5
    compliance: float = 0.002
    compliance_rot: float = 0.01
    encoder_sigma: float = 0.001
    gripper_sigma: float = 0.0003
    gripper_open: tuple[float, float] = (0.06, 0.08)
    time_jitter: float = 0.002


def smooth_noise(rng: np.random.Generator, n: int, sigma: float, corr: float = 0.8) -> FloatArray:
    """(n,) AR(1) noise with stationary std ``sigma`` and lag-one correlation ``corr``."""
    out = np.empty(n)
    x = rng.normal(0.0, sigma)
    innov = rng.normal(0.0, sigma * math.sqrt(1.0 - corr**2), n)
    for k in range(n):
        x = corr * x + innov[k]
        out[k] = x
    return out


def speed_profile(
    n: int, rng: np.random.Generator, style: TeacherStyle, pause: int = 0
) -> FloatArray:
    """(n + 1,) progress from 0 to 1 at n + 1 equal time steps: a bell-shaped speed with
    log-normal modulation and an optional pause of ``pause`` steps in the middle part."""
    if n <= 0:
        return np.ones(1)
    tau = (np.arange(n) + 0.5) / n
    speed = np.sin(np.pi * tau) ** 0.8 + 0.2
    speed = speed * np.exp(smooth_noise(rng, n, style.speed_variation, 0.6))
    if pause > 0 and n >= pause + 4:
        k = int(rng.integers(2, n - pause - 1))
        speed[k : k + pause] = 0.0
    s = np.concatenate(([0.0], np.cumsum(speed)))
    return s / s[-1]


def insert_fractions(rng: np.random.Generator, n: int) -> FloatArray:
    """(n,) uneven cumulative fractions of a short straight hand motion, ending at 1."""
    fr = np.cumsum(rng.uniform(0.6, 1.4, n))
    return fr / fr[-1]


def compliance_offsets(rng: np.random.Generator, n: int, style: TeacherStyle) -> Poses:
    """(n, 4, 4) small hand offsets (hand frame) from the handle: AR(1) in translation and
    rotation, clipped at 2.5 sigma."""
    t = np.stack([smooth_noise(rng, n, style.compliance, 0.7) for _ in range(3)], axis=1)
    t = np.clip(t, -2.5 * style.compliance, 2.5 * style.compliance)
    r = np.stack([smooth_noise(rng, n, style.compliance_rot, 0.7) for _ in range(3)], axis=1)
    out = np.tile(np.eye(4), (n, 1, 1))
    out[:, :3, :3] = Rotation.from_rotvec(r).as_matrix()
    out[:, :3, 3] = t
    return out
