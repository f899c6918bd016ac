"""Fast construction of :mod:`shield` scene objects from values the simulator has already checked.

The shield's frozen dataclasses validate every field on construction (type, finiteness, sign,
lane/zone consistency), which costs ~4 us per object; a step builds ~15 of them. The simulator
produces these values itself (finite floats by construction), so it may build the *same*
objects without re-running the checks: each ``make_*`` below returns an instance equal, field by
field, to the validated constructor's result, after its own cheap guard (a NaN or infinity, or a
negative sigma, still raises ``ValueError``: a bug in the world must never reach the verifier
unvalidated).

Safety net: at import the fast path is compared with the validated constructors on sample values
(same class, same ``vars()``); if the shield's types ever change shape (new fields, ``slots``,
normalisation) the check fails and every ``make_*`` falls back to the validated constructor.
``tests/test_env_api.py::test_fast_scene_equals_validated_scene`` also compares both paths on
simulated scenes.
"""

from __future__ import annotations

import math
from typing import Any

from shield import Ego, FrontVehicle, Lane, Scene, Track, Zone

_new = object.__new__
_BIG = 1e300  # -_BIG < x < _BIG holds for finite x only (NaN fails every comparison)

def track(d: float, v: float, sigma_d: float, sigma_v: float, length: float, id: int) -> Track:
    """The validated :class:`shield.Track` of a measurement, named ``id``."""
    return Track(d, v, sigma_d, sigma_v, length, id=id)


def track_box(d_lo: float, d_hi: float, v_lo: float, v_hi: float, length: float, id: int) -> Track:
    """The validated :meth:`shield.Track.from_bounds`, named ``id``."""
    return Track.from_bounds(d_lo, d_hi, v_lo, v_hi, length, id=id)


def front(gap: float, v: float, sigma_d: float, sigma_v: float, id: int) -> FrontVehicle:
    """The validated :class:`shield.FrontVehicle`, named ``id``."""
    return FrontVehicle(gap, v, sigma_d, sigma_v, id=id)


def _make_track(d: float, v: float, sigma_d: float, sigma_v: float, length: float, id: int) -> Track:
    if not (-_BIG < d < _BIG and -_BIG < v < _BIG and 0.0 <= sigma_d < _BIG
            and 0.0 <= sigma_v < _BIG and 0.0 < length < _BIG):
        raise ValueError(f"simulator produced an invalid track {(d, v, sigma_d, sigma_v, length)}")
    t = _new(Track)
    t.__dict__.update(d=d, v=v, sigma_d=sigma_d, sigma_v=sigma_v, length=length, id=id, bounds=None)
    return t


def _make_track_box(d_lo: float, d_hi: float, v_lo: float, v_hi: float, length: float, id: int) -> Track:
    if not (-_BIG < d_lo <= d_hi < _BIG and 0.0 <= v_lo <= v_hi < _BIG and 0.0 < length < _BIG):
        raise ValueError(f"simulator produced an invalid track box {(d_lo, d_hi, v_lo, v_hi, length)}")
    t = _new(Track)
    # the centre and zero sigmas as Track.from_bounds sets them
    t.__dict__.update(d=0.5 * (d_lo + d_hi), v=0.5 * (v_lo + v_hi), sigma_d=0.0, sigma_v=0.0,
                      length=length, id=id, bounds=(d_lo, d_hi, v_lo, v_hi))
    return t


def _make_zone(enter: float, exit: float, lane: str, length_on_lane: float) -> Zone:
    if not (-_BIG < enter < exit < _BIG and 0.0 < length_on_lane < _BIG):
        raise ValueError(f"simulator produced an invalid zone {(enter, exit, length_on_lane)}")
    z = _new(Zone)
    z.__dict__.update(enter=enter, exit=exit, lane=lane, length_on_lane=length_on_lane)
    return z


def _make_lane(id: str, v_max: float, visible_until: float, tracks: tuple[Track, ...]) -> Lane:
    if not (0.0 < v_max < _BIG and visible_until > -_BIG and visible_until == visible_until):
        raise ValueError(f"simulator produced an invalid lane {(v_max, visible_until)}")
    ln = _new(Lane)
    ln.__dict__.update(id=id, v_max=v_max, visible_until=visible_until, tracks=tracks)
    return ln


def _make_front(gap: float, v: float, sigma_d: float, sigma_v: float, id: int) -> FrontVehicle:
    if not (-_BIG < gap < _BIG and -_BIG < v < _BIG and 0.0 <= sigma_d < _BIG and 0.0 <= sigma_v < _BIG):
        raise ValueError(f"simulator produced an invalid front vehicle {(gap, v, sigma_d, sigma_v)}")
    f = _new(FrontVehicle)
    f.__dict__.update(gap=gap, v=v, sigma_d=sigma_d, sigma_v=sigma_v, id=id, bounds=None)
    return f


def _make_ego(v: float, a: float) -> Ego:
    if not (0.0 <= v < _BIG and -_BIG < a < _BIG):
        raise ValueError(f"simulator produced an invalid ego state {(v, a)}")
    e = _new(Ego)
    e.__dict__.update(v=v, a=a)
    return e


def _make_scene(ego: Ego, zones: tuple[Zone, ...], lanes: tuple[Lane, ...],
                front: FrontVehicle | None) -> Scene:
    """Callers guarantee: lane ids unique and zone ``i`` fed by lane ``i``."""
    sc = _new(Scene)
    sc.__dict__.update(ego=ego, zones=zones, lanes=lanes, front=front)
    return sc


def _self_check() -> bool:
    """Whether the fast constructors reproduce the validated ones exactly."""
    try:
        pairs: list[tuple[Any, Any]] = []
        t_fast, t_ref = _make_track(3.5, 7.25, 0.5, 1.0, 4.5, 7), track(3.5, 7.25, 0.5, 1.0, 4.5, 7)
        b_fast, b_ref = _make_track_box(1.5, 4.25, 0.5, 14.0, 4.5, 8), track_box(1.5, 4.25, 0.5, 14.0, 4.5, 8)
        z_fast, z_ref = _make_zone(2.0, 9.5, "near", 1.8), Zone(2.0, 9.5, "near", 1.8)
        l_fast = _make_lane("near", 14.0, 30.0, (t_fast, b_fast))
        l_ref = Lane("near", 14.0, 30.0, (t_ref, b_ref))
        f_fast, f_ref = _make_front(12.0, 5.0, 0.2, 0.4, 9), front(12.0, 5.0, 0.2, 0.4, 9)
        e_fast, e_ref = _make_ego(5.0, -1.0), Ego(5.0, -1.0)
        s_fast = _make_scene(e_fast, (z_fast,), (l_fast,), f_fast)
        s_ref = Scene(e_ref, (z_ref,), (l_ref,), f_ref)
        pairs = [(t_fast, t_ref), (b_fast, b_ref), (z_fast, z_ref), (l_fast, l_ref), (f_fast, f_ref),
                 (e_fast, e_ref), (s_fast, s_ref)]
        for fast, ref in pairs:
            if type(fast) is not type(ref) or vars(fast) != vars(ref) or fast != ref:
                return False
        lane_inf = _make_lane("far", 14.0, math.inf, ())
        return vars(lane_inf) == vars(Lane("far", 14.0, math.inf, ()))
    except Exception:  # any change in the shield's types: use the validated path
        return False


FAST_OK = _self_check()

if FAST_OK:
    make_track, make_track_box, make_zone, make_lane = _make_track, _make_track_box, _make_zone, _make_lane
    make_front, make_ego, make_scene = _make_front, _make_ego, _make_scene
else:  # pragma: no cover - only if the shield's types change shape
    make_track, make_track_box, make_zone, make_lane = track, track_box, Zone, Lane
    make_front, make_ego, make_scene = front, Ego, Scene

# The validated constructors, for callers (and tests) that want them.
SAFE_CONSTRUCTORS = {"track": Track, "zone": Zone, "lane": Lane, "front": FrontVehicle,
                     "ego": Ego, "scene": Scene}
