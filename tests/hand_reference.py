"""Reference values for the shipped hands computed from their link lengths (no Drake)."""

from __future__ import annotations

import math

import numpy as np

from drake_grasp.hands.shipped_models import FingerSpec, HandSpec

FACING_LIMIT = math.cos(math.radians(95.0))


def _rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def straight_pads(finger: FingerSpec, n: int = 41) -> tuple[np.ndarray, np.ndarray]:
    """Pad points and normals (palm frame) of the straight finger (all flexion joints at zero)
    over its base joints: a finger's abduction about the palm normal; the thumb's palmar
    abduction and its flexion across the palm (or the axial rotation of its metacarpal)."""
    reach = (
        finger.knuckle_length
        + finger.lengths[0]
        + finger.lengths[1]
        + finger.lengths[2]
        - finger.tip_radius
    )
    rotations = []
    if finger.is_thumb:
        second = _rot_z if finger.thumb_twist else _rot_x
        for a in np.linspace(*finger.limits[0], n):
            for b in np.linspace(*finger.limits[1], n):
                rotations.append(_rot_x(-finger.tilt) @ _rot_y(a) @ second(b))
        local_normal = np.array([0.0, -1.0, 0.0])
    else:
        rotations = [_rot_x(-finger.tilt) @ _rot_x(a) for a in np.linspace(*finger.limits[0], n)]
        local_normal = np.array([1.0, 0.0, 0.0])
    points, normals = [], []
    for R in rotations:
        normal = R @ local_normal
        centre = np.asarray(finger.base) + reach * (R @ np.array([0.0, 0.0, 1.0]))
        points.append(centre + finger.tip_radius * normal)
        normals.append(normal)
    return np.array(points), np.array(normals)


def aperture_from_link_lengths(spec: HandSpec, finger_name: str) -> float:
    """Largest thumb-to-finger pad distance with both fingers straight (flexion joints at zero,
    base joints over their ranges) and neither pad facing away from the other contact."""
    thumb = next(f for f in spec.fingers if f.is_thumb)
    finger = next(f for f in spec.fingers if f.name == finger_name)
    pt, nt = straight_pads(thumb)
    pf, nf = straight_pads(finger)
    d = pf[None, :, :] - pt[:, None, :]
    dist = np.linalg.norm(d, axis=2)
    u = d / dist[..., None]
    ok = (np.einsum("ik,ijk->ij", nt, u) >= FACING_LIMIT) & (
        np.einsum("jk,ijk->ij", nf, -u) >= FACING_LIMIT
    )
    return float(dist[ok].max())
