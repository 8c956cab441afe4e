"""How the scene's objects moved during one motion, from their poses at its two ends.

Objects are only sampled when a motion ends (the simulator is stepped inside the arm driver), so
between two samples an object either rode in the hand (its pose relative to the tool is the same
at both ends: it follows the measured tool poses) or it did not move with the hand (it keeps its
old pose until the motion's end, then takes the new one).
"""

from __future__ import annotations

import numpy as np

STILL_M = 0.001  # an object that moved less than this has not moved
HELD_M = 0.01  # relative to the tool, a held object stays within this between the motion's ends

Track = tuple[np.ndarray, list[np.ndarray]]  # times on the trial timeline, T_base_object at each


def object_tracks(before: dict[int, np.ndarray], after: dict[int, np.ndarray], times: np.ndarray,
                  tool: list[np.ndarray] | None) -> dict[int, Track]:
    """Poses to log for each object that moved between ``before`` (at ``times[0]``) and ``after``.

    ``tool`` (T_base_tool at each of ``times``; None without kinematics) lets a held object follow the hand.
    """
    tracks: dict[int, Track] = {}
    for i, end in after.items():
        start = before.get(i)
        if start is None:
            tracks[i] = (times[-1:], [end])
            continue
        if np.linalg.norm(end[:3, 3] - start[:3, 3]) < STILL_M:
            continue
        if tool is not None and len(tool) == len(times):
            rel_start = np.linalg.inv(tool[0]) @ start
            rel_end = np.linalg.inv(tool[-1]) @ end
            if np.linalg.norm(rel_end[:3, 3] - rel_start[:3, 3]) < HELD_M:
                tracks[i] = (times, [T @ rel_end for T in tool])
                continue
        tracks[i] = (np.array([times[0], times[-1]]), [start, end])
    return tracks
