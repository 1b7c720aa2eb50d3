"""Optimal base repositioning (paper Sec. IV, Algorithm 1).

For every candidate hip (pelvis) frame H_j of the table's stored semantic information and every
non-colliding grasp G_i, the grasping region is a cube of side c (the positioning uncertainty)
around the grasp position; in it the capability map gives r_i, the number of voxels reachable
with the grasp's orientation, and c_i, their average capability. The base dexterity of H_j is

    d_i = r_i * c_i        (1)          d = sum_i d_i        (2)

and the robot goes to the hip frame with the highest d.
"""

from __future__ import annotations

import numpy as np

from toro_envs.spatial import se2_to_matrix


def hip_frames(bases_se2: np.ndarray, pelvis_height: float) -> np.ndarray:
    """Hip frames (M, 4, 4) from planar pelvis poses (M, 3) (x, y, yaw) at a constant height [m]."""
    return np.stack([se2_to_matrix(*b, z=pelvis_height) for b in np.atleast_2d(bases_se2)])


def base_dexterity(cmap, grasp_poses_world: np.ndarray, hip_frames_world: np.ndarray,
                   cube: float = 0.20) -> np.ndarray:
    """d_i = r_i * c_i of every grasp i at every hip frame j, (M, N) (eq. 1)."""
    g = np.asarray(grasp_poses_world, dtype=float).reshape(-1, 4, 4)
    h = np.asarray(hip_frames_world, dtype=float).reshape(-1, 4, 4)
    if len(g) == 0:
        return np.zeros((len(h), 0))
    inv = np.linalg.inv(h)
    in_base = np.einsum("mij,njk->mnik", inv, g).reshape(-1, 4, 4)  # every grasp seen from every hip
    return cmap.cube_query(in_base, cube=cube).dexterity.reshape(len(h), len(g))


def rank_bases(cmap, grasp_poses_world: np.ndarray, hip_frames_world: np.ndarray, cube: float = 0.20) -> np.ndarray:
    """Algorithm 1 of the paper: the overall base dexterity d of each hip frame, (M,).

    Args:
        cmap: ``reachability.CapabilityMap`` of the manipulation chain (base frame = pelvis).
        grasp_poses_world: the non-colliding grasp TCP poses G_1..G_n, (N, 4, 4) world.
        hip_frames_world: the candidate hip frames H_1..H_m, (M, 4, 4) world.
        cube: side c of the grasping region: the uncertainty of reaching a base pose [m].

    Returns:
        d (M,); ``np.argsort(-d)`` sorts the frames best first (line 10), ``argmax`` is H_opt.
    """
    # Lines 1-6: for each hip frame H_j and each grasp G_i, c_i and r_i from the maps, d_i = r_i c_i.
    d_ij = base_dexterity(cmap, grasp_poses_world, hip_frames_world, cube)
    # Lines 7-8: the overall base dexterity of H_j, one entry of D per hip frame.
    return d_ij.sum(axis=1)


#: How far a grasp lies from the pelvis' vertical axis, for the sweep of a yaw error [m]: the arm's
#: work area in front of the right hand reaches about 0.6 m from the pelvis (``gaze_xy`` is 0.40 m).
GRASP_LEVER = 0.6


def cube_from_walk_errors(errors: np.ndarray, resolution: float, lever: float = GRASP_LEVER,
                          quantile: float = 0.95, step: float = 0.01) -> float:
    """The side of the uncertainty cube [m] that covers the measured walking error: a grasp lands
    up to ``e = quantile(distance) + lever * quantile(yaw)`` from where it was planned, in any
    direction, so the cube spans ``2 e``, rounded up to a multiple of ``step``, and at least one
    voxel of the map (``resolution``: a smaller cube may hold no voxel centre, and every base
    would score 0).

    Args:
        errors: final pelvis errors of walks against their goals, (N, 2): distance [m], |yaw| [rad]
            (``info["walk_error"]``, the ``walk_errors`` column of ``expert.evaluate``).
        resolution: the capability map's voxel side [m] (``CapabilityMap.resolution``).
        lever: distance of a grasp from the pelvis' vertical axis [m].
        quantile: the error's quantile that the cube covers [1].
        step: rounding of the side [m].

    Raises:
        ValueError: no errors, a shape other than (N, 2), negative or non-finite entries.
    """
    e = np.asarray(errors, dtype=float)
    if e.ndim != 2 or e.shape[1] != 2 or len(e) == 0:
        raise ValueError(f"walk errors are (N >= 1, 2) rows of (distance [m], yaw [rad]), got shape {e.shape}")
    if not (np.all(np.isfinite(e)) and np.all(e >= 0)):
        raise ValueError("walk errors must be finite and >= 0 (distance [m], |yaw| [rad])")
    reach = float(np.quantile(e[:, 0], quantile) + lever * np.quantile(e[:, 1], quantile))
    return max(float(np.ceil(2.0 * reach / step - 1e-9) * step), float(resolution))
