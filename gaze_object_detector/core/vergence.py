"""Depth from binocular eye state: where the two visual axes come closest. NumPy + stdlib.

Input per sample, in the scene camera's frame (x right, y down, z forward, millimetres): both
eyeball centres and both eyes' optical axes (unit vectors), as Neon's eye state gives them
(the native recording's ``eye_state`` stream and the Real-Time API's eye-state gaze).

**Visual axes.** The optical axis (through the pupil centre) is not the line of sight: the
visual axis through the fovea is turned nasally by the angle kappa. On the real Neon
recording of ``test/data/neon_demo_recording`` the optical axes *diverge* by a median 4.0
degrees, so their closest approach lies behind the eyes. The recording gives no per-eye gaze
for the left eye (only the right eye's monocular gaze) and no known fixation distance, so a
per-wearer kappa cannot be estimated from it; :func:`visual_axis` therefore turns each optical
axis nasally by a fixed horizontal kappa, :data:`KAPPA_DEG` = 5 degrees, the typical value
(Guestrin and Eizenman 2006, IEEE TBME 53(6), take 5 degrees horizontally). The vertical part
of kappa (about 1.5 degrees, the same for both eyes) moves the closest approach by well under
a millimetre in depth and is left out. Per-eye gaze directions, where a tracker gives them,
are visual axes already: pass them with ``kappa_deg=0``. Real kappa varies between people
(sd about 1.5 degrees per eye), so the absolute depth of one wearer can be off by a constant
factor; the sample-to-sample noise (what the simulator's ``vergence`` model is calibrated on)
does not depend on it.

**Depth.** The midpoint of the shortest segment between the two visual-axis rays; ``z`` is
its z component in metres (what Pupil Core's ``gaze_point_3d[2] / 1000`` means). NaN when an
input is not finite, an axis has no length, the rays are parallel, or they meet behind
either eye (diverging axes).

:func:`vergence_z` is vectorised for recordings; :func:`vergence_z_one` computes one sample
with ``math`` only (no NumPy call), for the bridge's per-sample path. Both give the same
number to rounding.
"""

from __future__ import annotations

import math

import numpy as np

#: Horizontal angle kappa (degrees) by which each optical axis is turned nasally.
KAPPA_DEG = 5.0

#: Rays whose directions' cross product is below this (squared sine) count as parallel.
PARALLEL_EPS = 1e-12


def visual_axis(axis: np.ndarray, left: bool, kappa_deg: float = KAPPA_DEG) -> np.ndarray:
    """Turn optical axes (n, 3) nasally by ``kappa_deg`` about the camera's y axis; unit rows.

    Nasal is +x for the left eye (it sits at negative x) and -x for the right eye.
    """
    a = np.asarray(axis, dtype=np.float64)
    phi = math.radians(kappa_deg if left else -kappa_deg)
    c, s = math.cos(phi), math.sin(phi)
    x, y, z = a[..., 0], a[..., 1], a[..., 2]
    out = np.stack([c * x + s * z, y, c * z - s * x], axis=-1)
    with np.errstate(divide='ignore', invalid='ignore'):
        unit: np.ndarray = out / np.linalg.norm(out, axis=-1, keepdims=True)
    return unit


def vergence_z(centre_left: np.ndarray, axis_left: np.ndarray, centre_right: np.ndarray,
               axis_right: np.ndarray, kappa_deg: float = KAPPA_DEG) -> np.ndarray:
    """Depth z (m) of the closest approach of the two visual axes, per sample (n,).

    Args:
        centre_left: Left eyeball centres (n, 3), mm, scene camera frame.
        axis_left: Left optical axes (n, 3) (any length > 0; normalised here).
        centre_right: Right eyeball centres (n, 3), mm.
        axis_right: Right optical axes (n, 3).
        kappa_deg: Horizontal kappa; 0 when the axes given are visual axes (per-eye gaze).

    Returns:
        z in metres; NaN where an input is invalid, the rays are parallel or diverge.
    """
    p1 = np.asarray(centre_left, dtype=np.float64)
    p2 = np.asarray(centre_right, dtype=np.float64)
    d1 = visual_axis(axis_left, True, kappa_deg)
    d2 = visual_axis(axis_right, False, kappa_deg)
    w0 = p1 - p2
    b = np.einsum('ij,ij->i', d1, d2)
    d = np.einsum('ij,ij->i', d1, w0)
    e = np.einsum('ij,ij->i', d2, w0)
    den = 1.0 - b * b                            # unit directions: a = c = 1
    with np.errstate(divide='ignore', invalid='ignore'):
        s = (b * e - d) / den
        t = (e - b * d) / den
        z = (p1[:, 2] + s * d1[:, 2] + p2[:, 2] + t * d2[:, 2]) / 2000.0
    ok = (np.isfinite(p1).all(axis=1) & np.isfinite(p2).all(axis=1) & np.isfinite(z)
          & (den > PARALLEL_EPS) & (s > 0.0) & (t > 0.0))
    return np.where(ok, z, np.nan)


def _turn(x: float, y: float, z: float, phi: float) -> tuple[float, float, float] | None:
    """Rotate (x, y, z) by ``phi`` about y and normalise; None without a finite length."""
    c, s = math.cos(phi), math.sin(phi)
    u, v, w = c * x + s * z, y, c * z - s * x
    n = math.sqrt(u * u + v * v + w * w)
    if not (math.isfinite(n) and n > 0.0):
        return None
    return u / n, v / n, w / n


def vergence_z_one(centre_left: tuple[float, float, float],
                   axis_left: tuple[float, float, float],
                   centre_right: tuple[float, float, float],
                   axis_right: tuple[float, float, float],
                   kappa_deg: float = KAPPA_DEG) -> float:
    """One sample of :func:`vergence_z` with ``math`` only (the bridge's per-sample path)."""
    phi = math.radians(kappa_deg)
    d1 = _turn(*axis_left, phi)
    d2 = _turn(*axis_right, -phi)
    if d1 is None or d2 is None or not all(
            math.isfinite(v) for v in (*centre_left, *centre_right)):
        return math.nan
    w0 = [centre_left[i] - centre_right[i] for i in range(3)]
    b = d1[0] * d2[0] + d1[1] * d2[1] + d1[2] * d2[2]
    d = d1[0] * w0[0] + d1[1] * w0[1] + d1[2] * w0[2]
    e = d2[0] * w0[0] + d2[1] * w0[1] + d2[2] * w0[2]
    den = 1.0 - b * b
    if not den > PARALLEL_EPS:
        return math.nan
    s = (b * e - d) / den
    t = (e - b * d) / den
    if not (s > 0.0 and t > 0.0):
        return math.nan
    z = (centre_left[2] + s * d1[2] + centre_right[2] + t * d2[2]) / 2000.0
    return z if math.isfinite(z) else math.nan


def horizontal_vergence_deg(axis_left: np.ndarray, axis_right: np.ndarray,
                            kappa_deg: float = KAPPA_DEG) -> np.ndarray:
    """Horizontal angle (degrees) between the visual axes in the x-z plane; > 0 converging."""
    d1 = visual_axis(axis_left, True, kappa_deg)
    d2 = visual_axis(axis_right, False, kappa_deg)
    angle: np.ndarray = np.degrees(np.arctan2(d1[:, 0], d1[:, 2]) - np.arctan2(d2[:, 0], d2[:, 2]))
    return angle
