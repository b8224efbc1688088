"""The contact pipeline's :class:`~drake_grasp.parameters.HandParameters` derived from sampled
fingertip workspaces **[ours]** (METHOD A1 only says they are to be derived from the model)."""

from __future__ import annotations

import itertools
import math

import numpy as np

from ..parameters import HandParameters
from .description import Finger, FingerWorkspace, PadFace

#: Two pads "face each other" when each normal is within this angle of the line to the other.
FACING_ANGLE_DEG = 45.0
#: For the aperture, each pad may be at most this far from facing the other contact.
APERTURE_FACING_LIMIT_DEG = 95.0
#: The palm clearance is this percentile of the facing chords' heights above the palm.
PALM_CLEARANCE_PERCENTILE = 90.0
#: Sampling margins of the pad-alignment limits: the workspace samples may miss the extremes.
PAD_ALIGNMENT_MARGIN_DEG = 3.0
PAD_OFFSET_MARGIN = 0.003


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


def pad_alignment_limits(
    fingers: tuple[Finger, ...],
    workspaces: dict[str, FingerWorkspace],
    pads: dict[str, PadFace],
    tilt_deg: dict[str, float],
    max_aperture: float,
) -> tuple[float | None, float | None]:
    """(max misalignment in degrees, max lateral offset in m) that a thumb-finger contact pair
    of ``fingers`` can have when every one of them touches with a flat pad laid flat (``pads``,
    each tilted at most ``tilt_deg`` off the inward surface normal) [ours]; (None, None) when a
    finger has no such pad (a sphere tip can roll to any contact normal) or its workspace has
    no sampled orientations.

    The misalignment of two contacts is the angle between the thumb's outward normal and the
    negated finger's: 0 for antipodal normals. Two flat pads hold it within the largest angle
    their own face normals make (the thumb's against the negated finger's, over every pair of
    workspace samples) plus both tilts. The lateral offset is the finger contact's distance
    from the line along the thumb contact's normal; the pads bound it by the samples' largest
    offset of the finger's face centre across the thumb's face normal, plus both faces' half
    diagonals (a contact may be anywhere on its face), plus ``max_aperture`` times the sine of
    the thumb's tilt. Both are necessary conditions of the inverse kinematics's flat-pad
    constraints (:mod:`drake_grasp.ik`), widened by sampling margins where the joints change
    the pads' relative pose (``PAD_ALIGNMENT_MARGIN_DEG``, ``PAD_OFFSET_MARGIN``); for a
    parallel gripper, whose jaws keep their pads parallel, they say the contact normals must
    be antipodal within a few degrees and the contacts across from each other within the
    pads."""
    if not fingers or any(
        f.name not in pads or workspaces[f.name].rotations is None for f in fingers
    ):
        return None, None

    def faces(f: Finger) -> tuple[np.ndarray, np.ndarray]:
        """Face centres and normals of finger ``f``'s samples (palm frame)."""
        w, face = workspaces[f.name], pads[f.name]
        k = subsample(len(w.centers), 400)
        R = w.rotations[k]
        centres = w.centers[k] + R @ (np.asarray(face.center) - np.asarray(f.sphere_center))
        return centres, R @ np.asarray(face.normal, float)

    thumb, others = fingers[0], fingers[1:]
    ct, nt = faces(thumb)
    tilt_t = tilt_deg[thumb.name]
    reach_t = float(np.linalg.norm(pads[thumb.name].half_extents))
    worst_angle, worst_offset = 0.0, 0.0
    spread_angle, spread_offset = 0.0, 0.0
    for f in others:
        cf, nf = faces(f)
        angles = np.degrees(np.arccos(np.clip(nt @ (-nf).T, -1.0, 1.0)))
        d = cf[None, :, :] - ct[:, None, :]
        along = np.einsum("ijk,ik->ij", d, nt)
        across = np.sqrt(np.maximum(np.einsum("ijk,ijk->ij", d, d) - along**2, 0.0))
        spread_angle = max(spread_angle, float(angles.max() - angles.min()))
        spread_offset = max(spread_offset, float(across.max() - across.min()))
        worst_angle = max(worst_angle, float(angles.max()) + tilt_t + tilt_deg[f.name])
        worst_offset = max(
            worst_offset,
            float(across.max())
            + reach_t
            + float(np.linalg.norm(pads[f.name].half_extents))
            + max_aperture * math.sin(math.radians(tilt_t)),
        )
    # The margins cover extremes that the samples miss; pads whose relative pose the joints
    # do not change (a parallel gripper's prismatic jaws) have none to miss.
    angle = worst_angle + (PAD_ALIGNMENT_MARGIN_DEG if spread_angle > 0.1 else 0.0)
    offset = worst_offset + (PAD_OFFSET_MARGIN if spread_offset > 1e-4 else 0.0)
    return (angle if angle < 180.0 else None), offset


def pad_reach_beyond_contact(
    fingers: tuple[Finger, ...],
    workspaces: dict[str, FingerWorkspace],
    pads: dict[str, PadFace],
    palm_normal: np.ndarray,
) -> float:
    """How much farther from the palm than its pad point a flat pad's contact can be (m)
    [ours]: the face's extent beyond the pad point along the palm normal (its farthest corner,
    the median over the workspace samples), averaged over ``fingers``, since a chord's
    midpoint rises by the mean of its two ends; 0 when a finger has no laid-flat pad or no
    sampled orientations (the palm clearance is measured at the pad points)."""
    if not fingers or any(
        f.name not in pads or workspaces[f.name].rotations is None for f in fingers
    ):
        return 0.0
    normal = np.asarray(palm_normal, float)
    reach = []
    for f in fingers:
        face, R = pads[f.name], workspaces[f.name].rotations
        corners = np.array(
            [
                face.center
                + s * face.half_extents[0] * face.axes[0]
                + t * face.half_extents[1] * face.axes[1]
                for s in (-1, 1)
                for t in (-1, 1)
            ]
        ) - np.asarray(f.contact_point, float)
        heights = np.einsum("nij,kj,i->nk", R, corners, normal)
        reach.append(float(np.median(heights.max(axis=1))))
    return max(0.0, float(np.mean(reach)))
