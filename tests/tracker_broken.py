"""Deliberately broken trackers, each one rule of DESIGN.md "Tracking across steps" undone.

The tests keep them (``tests/test_tracker_broken.py``): each must make a property test fail.
"""

from __future__ import annotations

import math

import shield
from shield.tracker import Box, Tracker, _hull

INF = math.inf


class NoOcclusionMemory(Tracker):
    """The returned visible_until is the measured one."""

    def occlusion_memory(self, measured: float, last_returned: float, lane_v_max: float) -> float:
        return measured


class NoHiddenTracks(Tracker):
    """A vanished track is dropped."""

    def hidden_box(self, propagated: Box, measured_visible_until: float) -> Box | None:
        return None


class VanishedAsGhost(Tracker):
    """A vanished track is turned into the ghost's bound (the simulator's old occlusion memory):
    it is dropped and the lane's visible_until lowered to its d_lo."""

    def update(self, scene: shield.Scene, executed_jerk: float | None) -> shield.Scene:
        out = super().update(scene, executed_jerk)
        gone = set(self.hidden)
        if not gone:
            return out
        lanes = []
        for lane in out.lanes:
            ghosts = [t for t in lane.tracks if (lane.id, t.id) in gone]
            if not ghosts:
                lanes.append(lane)
                continue
            vis = min([lane.visible_until] + [t.bounds[0] for t in ghosts if t.bounds is not None])
            kept = tuple(t for t in lane.tracks if (lane.id, t.id) not in gone)
            lanes.append(shield.Lane(lane.id, lane.v_max, vis, kept))
            mem = self._lanes[lane.id]
            mem.visible_until = vis
            mem.tracks = [e for e in mem.tracks if (lane.id, e[0]) not in gone]
        self.hidden = ()
        out = shield.Scene(out.ego, out.zones, tuple(lanes), out.front)
        self._scene = out
        return out


class NoVmaxCut(Tracker):
    """Speeds are not cut to the lane's v_max."""

    def _cut_speed(self, box: Box, v_max: float) -> Box | None:
        return super()._cut_speed(box, INF)


class NoAccelTerm(Tracker):
    """d_lo propagated as d_lo - v_hi dt (the acceleration term dropped)."""

    def propagate(self, box: Box, lane_v_max: float) -> Box:
        lo, hi, _, v_hi = super().propagate(box, lane_v_max)
        return (box[0] - box[3] * self.config.dt, hi, 0.0, v_hi)


class FrontBrakingIgnored(Tracker):
    """The front vehicle propagated at constant speed (no braking)."""

    def front_after(self, box: Box, ego_distance: float) -> Box:
        g_lo, _, v_lo, _ = box
        return (g_lo + v_lo * self.config.dt - ego_distance, 1e6, v_lo, 1e3)


class NewIdWithoutVanished(Tracker):
    """The new-id bound without the vanished tracks: last visible_until - v_max dt only."""

    def new_id_bound(self, last_visible_until: float, lane_v_max: float, vanished: list[Box]) -> float:  # type: ignore[override]
        return super().new_id_bound(last_visible_until, lane_v_max, [])


class Widened(Tracker):
    """Boxes widened instead of narrowed: the hull of measured and propagated, not the
    intersection."""

    def intersect(self, measured: Box, propagated: Box) -> Box | None:
        return _hull(measured, propagated)


BY_PROPERTY = [NoHiddenTracks, NoVmaxCut, NoAccelTerm, FrontBrakingIgnored, NewIdWithoutVanished, Widened]
BY_CLOSED_LOOP = [NoOcclusionMemory, VanishedAsGhost, NoHiddenTracks]
