"""Ground-truth substitutes for parts of the perception layer (bench only): which part of
the people benchmark's contacts the tracker causes, and which the controller would have
with perfect knowledge. A diagnostic: the library never sees the true world.

``install(controller, world, mode)`` turns the controller's Perception into one whose
``scene`` replaces the moving obstacles by the truth of the simulated world, at the
command time, in the body frame the scene uses:

* ``tracker``: nothing replaced (the shipped perception);
* ``velocity``: every track the tracker flags moving keeps its position, extent and
  uncertainty radius, but walks at the true velocity of the nearest walker (within
  ``MATCH_M``): the tracker's velocity error alone removed;
* ``cv``: every walker present, at its true position and velocity, predicted at constant
  velocity, kept at d_s + its true radius (no uncertainty radius); the tracks are dropped.
  The static cloud stays as perceived (the walkers' current returns and remembered points
  are static points, as for young tracks), so only the moving-obstacle model changes:
  perfect perception with the constant-velocity assumption;
* ``future``: as ``cv`` with the walkers' true future positions at every step time: a
  perfect prediction (what no sensor can give; the controller's own best case).
"""

from __future__ import annotations

import numpy as np

MODES = ("tracker", "velocity", "cv", "future")
#: (m) a track follows the walker whose true centre is nearest, if closer than this: the
#: centroid of a 0.3 m walker's visible arc lies ~0.2 m in front of its centre
MATCH_M = 0.6
#: (s) central difference for the true velocity (exact between a path's waypoints)
_H = 0.05


def _truth(world, t: float, pose) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(positions (M, 2), velocities (M, 2), present (M,)) of the walkers, body frame."""
    p, present = world.moving.poses_at(t)
    a, _ = world.moving.poses_at(t - _H)
    b, _ = world.moving.poses_at(t + _H)
    inv = pose.inverse()
    return inv.apply(p[:, :2]), inv.rotate((b[:, :2] - a[:, :2]) / (2 * _H)), present


def _scene(self, pose_now, now_s):
    sc = self._oracle_base_scene(pose_now, now_s)
    world, mode = self._oracle_world, self._oracle_mode
    n1 = self.horizon_steps + 1
    dt = self.sample_time_s * np.arange(n1)
    pos, vel, present = _truth(world, float(now_s), pose_now)
    if mode == "velocity":
        moving = [t for t in sc.tracks if t.moving]
        if not moving:
            return sc
        M = sc.moving_m.copy()
        for k, t in enumerate(moving):
            gap = np.where(present, np.hypot(*(pos - t.position_m).T), np.inf)
            i = int(np.argmin(gap))
            if gap[i] <= MATCH_M:
                M[:, k] = t.position_m[None] + dt[:, None] * vel[i][None]
        object.__setattr__(sc, "moving_m", np.ascontiguousarray(M))
        return sc
    if mode == "cv":
        M = pos[None, present] + dt[:, None, None] * vel[None, present]
    else:
        inv = pose_now.inverse()
        M = np.stack([inv.apply(world.moving.poses_at(float(now_s + d))[0][present, :2]) for d in dt])
    radius = world.moving._dims[present, 0]  # discs: the walkers' radii
    object.__setattr__(sc, "moving_m", np.ascontiguousarray(M.reshape(n1, -1, 2)))
    object.__setattr__(sc, "moving_distance_m",
                       np.ascontiguousarray(np.repeat((self.safety_distance_m + radius)[None], n1, axis=0)))
    object.__setattr__(sc, "tracks", ())
    return sc


def install(controller, world, mode: str):
    """Replace the moving-obstacle part of ``controller``'s perception (see the module
    docstring); returns the controller. mode "tracker" leaves it as it is."""
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    if mode == "tracker":
        return controller
    perception = controller._perception
    if perception is None:
        raise ValueError("the controller's perception is off: there is nothing to replace")
    base = type(perception)
    perception.__class__ = type(f"Oracle{base.__name__}", (base,), {
        "scene": _scene, "_oracle_base_scene": base.scene, "_oracle_world": world, "_oracle_mode": mode})
    return controller
