"""The contact pipeline's :class:`~drake_grasp.parameters.HandParameters` derived from sampled
fingertip workspaces **[ours]** (METHOD A1 only says they are to be derived from the model)."""

from __future__ import annotations

import itertools
import math

import numpy as np

from ..parameters import HandParameters
from .description import Finger, FingerWorkspace

#: Two pads "face each other" when each normal is within this angle of the line to the other.
FACING_ANGLE_DEG = 45.0
#: For the aperture, each pad may be at most this far from facing the other contact.
APERTURE_FACING_LIMIT_DEG = 95.0
#: The palm clearance is this percentile of the facing chords' heights above the palm.
PALM_CLEARANCE_PERCENTILE = 90.0


def pairwise_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)


def facing_pairs(
    pa: np.ndarray, na: np.ndarray, pb: np.ndarray, nb: np.ndarray, cos_limit: float
) -> tuple[np.ndarray, np.ndarray]:
    """Distance matrix and mask of sample pairs whose pads face each other within the limit."""
    d = pb[None, :, :] - pa[:, None, :]
    dist = np.linalg.norm(d, axis=2)
    u = d / np.maximum(dist, 1e-12)[..., None]
    ok = (np.einsum("ik,ijk->ij", na, u) >= cos_limit) & (
        np.einsum("jk,ijk->ij", nb, -u) >= cos_limit
    )
    return dist, ok


def subsample(n: int, m: int) -> np.ndarray:
    return np.arange(n) if n <= m else np.linspace(0, n - 1, m).astype(int)


def derive_parameters(
    fingers: tuple[Finger, ...],
    workspaces: dict[str, FingerWorkspace],
    palm_center: np.ndarray,
    palm_normal: np.ndarray,
    forward_axis: np.ndarray,
) -> tuple[HandParameters, dict[str, float]]:
    """HandParameters of ``fingers`` (thumb first) from their sampled workspaces [ours]:

    * fingertip_radius: the mean fingertip sphere radius;
    * max_aperture: the largest distance between the thumb's and a finger's pad contact points
      over the sampled postures in which neither pad faces away from the other contact (each
      pad normal within 95 degrees of the line to the other contact): an upper bound on the
      object width the hand can span, as METHOD A4 test 1 needs;
    * min_spacing / max_spacing: over adjacent non-thumb fingers, the smallest distance between
      the fingertip sphere centres that do not overlap, and the largest pad-point distance with
      the two pads within 60 degrees of each other (both pushing the same way, as opposed
      fingers do) and the contacts side by side across the palm (their line within 30 degrees
      of the lateral axis, palm_normal x forward_axis);
    * palm_clearance: the 90th percentile (``PALM_CLEARANCE_PERCENTILE``) of the height above
      the palm face of the midpoint of thumb-finger chords whose pads face each other within
      45 degrees: how far from its palm the hand can hold a pinch;
    * finger_angle_deg (phi_F): the median, over thumb and adjacent-finger sample triples with
      both fingers facing the thumb, of the angle at the thumb's contact between the two
      fingers' contacts.

    For two fingers (no adjacent pair) the spacing is [2 r_f, max_aperture] and phi_F is the
    HandParameters default; neither is used for n = 2. Returns the parameters and the aperture
    per finger name."""
    thumb, others = fingers[0], fingers[1:]
    wt = workspaces[thumb.name]
    lateral = np.cross(palm_normal, forward_axis)
    cos_aperture = math.cos(math.radians(APERTURE_FACING_LIMIT_DEG))
    cos_facing = math.cos(math.radians(FACING_ANGLE_DEG))
    it = subsample(len(wt.points), 700)
    apertures: dict[str, float] = {}
    heights: list[np.ndarray] = []
    for f in others:
        wf = workspaces[f.name]
        jf = subsample(len(wf.points), 700)
        dist, ok = facing_pairs(
            wt.points[it], wt.normals[it], wf.points[jf], wf.normals[jf], cos_aperture
        )
        apertures[f.name] = float(dist[ok].max()) if ok.any() else float(dist.max())
        _, strict = facing_pairs(
            wt.points[it], wt.normals[it], wf.points[jf], wf.normals[jf], cos_facing
        )
        if strict.any():
            mid = 0.5 * (wt.points[it][:, None, :] + wf.points[jf][None, :, :])
            h = (mid - palm_center) @ palm_normal
            heights.append(h[strict])
    radius = float(np.mean([f.radius for f in fingers]))
    max_aperture = max(apertures.values())
    h_all = np.concatenate(heights) if heights else np.zeros(0)
    h_all = h_all[h_all > 0]
    # The palm test asks whether *some* hand pose keeps the palm clear (METHOD A4), and a
    # pinch across an object of radius R passes only with a clearance >= R: the clearance is
    # how far the hand can hold a facing thumb-finger chord from its palm, an upper statistic
    # of that (a median made long-fingered hands, which also grasp with their fingers
    # curled, reject grasps from above they make easily).
    palm_clearance = (
        float(np.percentile(h_all, PALM_CLEARANCE_PERCENTILE)) if len(h_all) else 0.5 * max_aperture
    )
    if len(others) < 2:
        min_spacing, max_spacing = 2 * radius, max(2 * radius, max_aperture)
        phi = HandParameters.finger_angle_deg
    else:
        mins, maxs, angles = [], [], []
        for a, b in itertools.pairwise(others):
            wa, wb = workspaces[a.name], workspaces[b.name]
            ia, ib = subsample(len(wa.points), 600), subsample(len(wb.points), 600)
            dc = pairwise_distance(wa.centers[ia], wb.centers[ib])
            apart = dc >= a.radius + b.radius
            mins.append(float(dc[apart].min()) if apart.any() else a.radius + b.radius)
            d = wb.points[ib][None, :, :] - wa.points[ia][:, None, :]
            dp = np.linalg.norm(d, axis=2)
            across = np.abs(d @ lateral) >= math.cos(math.radians(30.0)) * dp
            same_way = ((wa.normals[ia] @ wb.normals[ib].T) >= 0.5) & across
            maxs.append(float(dp[same_way].max()) if same_way.any() else float(dp.max()))
            angles.append(_finger_angle(wt, wa, wb, cos_facing))
        min_spacing, max_spacing = min(mins), max(maxs)
        valid = [a for a in angles if a is not None]
        phi = float(np.median(valid)) if valid else HandParameters.finger_angle_deg
        phi = float(np.clip(phi, 5.0, 55.0))
    params = HandParameters(
        num_fingers=len(fingers),
        fingertip_radius=round(radius, 6),
        max_aperture=round(max_aperture, 6),
        min_spacing=round(min_spacing, 6),
        max_spacing=round(max(max_spacing, min_spacing), 6),
        palm_clearance=round(palm_clearance, 6),
        finger_angle_deg=round(phi, 3),
    )
    return params, apertures


def _finger_angle(
    wt: FingerWorkspace, wa: FingerWorkspace, wb: FingerWorkspace, cos_facing: float
) -> float | None:
    """Median angle (deg) at the thumb contact between two adjacent fingers' contacts, over the
    samples (thumb sample i, finger samples i) where both fingers face the thumb."""
    n = min(len(wt.points), len(wa.points), len(wb.points))
    rng = np.random.default_rng(1)
    i = np.arange(n)
    angles = []
    for shift in range(8):
        j = np.roll(i, shift * 37)
        k = rng.permutation(n)
        pt, nt = wt.points[i], wt.normals[i]
        va, vb = wa.points[j] - pt, wb.points[k] - pt
        la, lb = np.linalg.norm(va, axis=1), np.linalg.norm(vb, axis=1)
        ua, ub = va / la[:, None], vb / lb[:, None]
        ok = (
            (np.einsum("ij,ij->i", nt, ua) >= cos_facing)
            & (np.einsum("ij,ij->i", nt, ub) >= cos_facing)
            & (np.einsum("ij,ij->i", wa.normals[j], -ua) >= cos_facing)
            & (np.einsum("ij,ij->i", wb.normals[k], -ub) >= cos_facing)
        )
        cosang = np.clip(np.einsum("ij,ij->i", ua, ub), -1, 1)
        angles.append(np.degrees(np.arccos(cosang[ok])))
    all_angles = np.concatenate(angles)
    return float(np.median(all_angles)) if len(all_angles) else None
