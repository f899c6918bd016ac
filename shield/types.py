"""Scene and configuration types: frozen dataclasses validated on construction.

Construction checks what a field can check on its own (type, finiteness, sign).
What needs the :class:`Config` (ego limits, ``v + k*sigma_v >= 0``) is checked by
:func:`validate_scene` before every verdict. Every failure is a
:class:`~shield.errors.ShieldInputError` naming the field.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from .errors import ShieldInputError

LaneId = str | int


def _real(value: Any, name: str, *, allow_inf: bool = False) -> float:
    """Return ``value`` as a float, or raise: bools, strings and NaN are not numbers here."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ShieldInputError(name, f"expected a real number, got {type(value).__name__}")
    try:
        x = float(value)
    except OverflowError:
        raise ShieldInputError(name, "too large for a float") from None
    if math.isnan(x):
        raise ShieldInputError(name, "is NaN")
    if math.isinf(x) and not (allow_inf and x > 0):
        raise ShieldInputError(name, f"must be finite, got {x}")
    return x


def _nonneg(value: Any, name: str) -> float:
    x = _real(value, name)
    if x < 0:
        raise ShieldInputError(name, f"must be >= 0, got {x}")
    return x


def _pos(value: Any, name: str) -> float:
    x = _real(value, name)
    if x <= 0:
        raise ShieldInputError(name, f"must be > 0, got {x}")
    return x


def _opt_pos(value: Any, name: str) -> float | None:
    return None if value is None else _pos(value, name)


def _lane_id(value: Any, name: str) -> LaneId:
    if isinstance(value, bool) or not isinstance(value, str | int):
        raise ShieldInputError(name, f"lane id must be a str or int, got {type(value).__name__}")
    return value


def _set(obj: object, name: str, value: object) -> None:
    object.__setattr__(obj, name, value)


@dataclass(frozen=True)
class Ego:
    """The ego's own state, known exactly: speed ``v`` [m/s] and acceleration ``a`` [m/s^2]."""

    v: float
    a: float

    def __post_init__(self) -> None:
        _set(self, "v", _nonneg(self.v, "ego.v"))
        _set(self, "a", _real(self.a, "ego.a"))


@dataclass(frozen=True)
class Zone:
    """A conflict zone on the ego path [m, measured from the ego front].

    ``enter``: distance the ego front travels until it enters the zone (<= 0 once entered).
    ``exit``: distance the ego front travels until the ego *rear* has left it (> enter).
    ``length_on_lane``: the zone's extent along its lane (enables the "surely left" rule).
    """

    enter: float
    exit: float
    lane: LaneId
    length_on_lane: float | None = None

    def __post_init__(self) -> None:
        _set(self, "enter", _real(self.enter, "zone.enter"))
        _set(self, "exit", _real(self.exit, "zone.exit"))
        if not self.exit > self.enter:
            raise ShieldInputError("zone.exit", f"must be > enter ({self.exit} <= {self.enter})")
        _set(self, "lane", _lane_id(self.lane, "zone.lane"))
        _set(self, "length_on_lane", _opt_pos(self.length_on_lane, "zone.length_on_lane"))


@dataclass(frozen=True)
class Track:
    """An observed vehicle: front at ``d`` [m] before its zone entry, measured speed ``v`` [m/s].

    With truncation ``k`` the true state lies in
    ``[d - k sigma_d, d + k sigma_d] x [max(0, v - k sigma_v), v + k sigma_v]``.
    ``bounds`` (set by :meth:`from_bounds`) is an exact box that ignores ``k``.
    ``length`` [m] is the vehicle length (enables the "surely left" rule).
    """

    d: float
    v: float
    sigma_d: float = 0.0
    sigma_v: float = 0.0
    length: float | None = None
    bounds: tuple[float, float, float, float] | None = None

    def __post_init__(self) -> None:
        _set(self, "d", _real(self.d, "track.d"))
        _set(self, "v", _real(self.v, "track.v"))
        _set(self, "sigma_d", _nonneg(self.sigma_d, "track.sigma_d"))
        _set(self, "sigma_v", _nonneg(self.sigma_v, "track.sigma_v"))
        _set(self, "length", _opt_pos(self.length, "track.length"))
        if self.bounds is not None:
            if not isinstance(self.bounds, Sequence) or len(self.bounds) != 4:
                raise ShieldInputError("track.bounds", "must be (d_lo, d_hi, v_lo, v_hi)")
            names = ("d_lo", "d_hi", "v_lo", "v_hi")
            d_lo, d_hi, v_lo, v_hi = (
                _real(x, f"track.bounds.{n}") for x, n in zip(self.bounds, names, strict=True)
            )
            if d_hi < d_lo:
                raise ShieldInputError("track.bounds.d_hi", "must be >= d_lo")
            if v_hi < v_lo:
                raise ShieldInputError("track.bounds.v_hi", "must be >= v_lo")
            if v_hi < 0:
                raise ShieldInputError("track.bounds.v_hi", "must be >= 0")
            _set(self, "bounds", (d_lo, d_hi, v_lo, v_hi))

    @classmethod
    def from_bounds(
        cls, d_lo: float, d_hi: float, v_lo: float, v_hi: float, length: float | None = None
    ) -> Track:
        """A track whose true state is known to lie in the given exact box (no ``k`` applied)."""
        box = (
            _real(d_lo, "track.bounds.d_lo"),
            _real(d_hi, "track.bounds.d_hi"),
            _real(v_lo, "track.bounds.v_lo"),
            _real(v_hi, "track.bounds.v_hi"),
        )
        return cls(d=(box[0] + box[1]) / 2, v=(box[2] + box[3]) / 2, length=length, bounds=box)


@dataclass(frozen=True)
class Lane:
    """The lane feeding one zone: speed limit ``v_max`` [m/s] of its vehicles and
    ``visible_until`` [m]: distance from the zone entry of the first point not seen
    (``math.inf``: fully visible). Required, so a planner cannot silently lose the ghost."""

    id: LaneId
    v_max: float
    visible_until: float
    tracks: tuple[Track, ...] = ()

    def __post_init__(self) -> None:
        _set(self, "id", _lane_id(self.id, "lane.id"))
        _set(self, "v_max", _pos(self.v_max, "lane.v_max"))
        _set(self, "visible_until", _real(self.visible_until, "lane.visible_until", allow_inf=True))
        if isinstance(self.tracks, Track | str | bytes | bytearray) or not isinstance(self.tracks, Sequence):
            raise ShieldInputError("lane.tracks", "must be a sequence of Track")
        tracks = tuple(self.tracks)
        for i, t in enumerate(tracks):
            if not isinstance(t, Track):
                raise ShieldInputError(f"lane.tracks[{i}]", f"expected Track, got {type(t).__name__}")
        _set(self, "tracks", tracks)


@dataclass(frozen=True)
class FrontVehicle:
    """Closest vehicle ahead on the ego's (target) lane: ``gap`` [m] from the ego front to its
    rear along the ego path, measured speed ``v`` [m/s], with perception sigmas."""

    gap: float
    v: float
    sigma_d: float = 0.0
    sigma_v: float = 0.0

    def __post_init__(self) -> None:
        _set(self, "gap", _real(self.gap, "front.gap"))
        _set(self, "v", _real(self.v, "front.v"))
        _set(self, "sigma_d", _nonneg(self.sigma_d, "front.sigma_d"))
        _set(self, "sigma_v", _nonneg(self.sigma_v, "front.sigma_v"))


def _tuple_of(value: Any, kind: type, name: str) -> tuple[Any, ...]:
    if isinstance(value, kind | str | bytes | bytearray) or not isinstance(value, Sequence):
        raise ShieldInputError(name, f"must be a sequence of {kind.__name__}")
    items = tuple(value)
    for i, x in enumerate(items):
        if not isinstance(x, kind):
            raise ShieldInputError(f"{name}[{i}]", f"expected {kind.__name__}, got {type(x).__name__}")
    return items


@dataclass(frozen=True)
class Scene:
    """Everything one check needs. Lane ids are unique; every zone names a lane of the scene,
    every lane feeds exactly one zone (track distances are measured to that zone's entry)."""

    ego: Ego
    zones: tuple[Zone, ...] = ()
    lanes: tuple[Lane, ...] = ()
    front: FrontVehicle | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.ego, Ego):
            raise ShieldInputError("ego", f"expected Ego, got {type(self.ego).__name__}")
        zones = _tuple_of(self.zones, Zone, "zones")
        lanes = _tuple_of(self.lanes, Lane, "lanes")
        if self.front is not None and not isinstance(self.front, FrontVehicle):
            raise ShieldInputError("front", f"expected FrontVehicle or None, got {type(self.front).__name__}")
        ids: dict[LaneId, int] = {}
        for i, lane in enumerate(lanes):
            if lane.id in ids:
                raise ShieldInputError(f"lanes[{i}].id", f"duplicate lane id {lane.id!r}")
            ids[lane.id] = i
        fed: dict[LaneId, int] = {}
        for i, z in enumerate(zones):
            if z.lane not in ids:
                raise ShieldInputError(f"zones[{i}].lane", f"unknown lane id {z.lane!r}")
            if z.lane in fed:
                raise ShieldInputError(
                    f"zones[{i}].lane", f"lane {z.lane!r} already feeds zones[{fed[z.lane]}]"
                )
            fed[z.lane] = i
        for i, lane in enumerate(lanes):
            if lane.id not in fed:
                raise ShieldInputError(f"lanes[{i}].id", f"lane {lane.id!r} feeds no zone")
        _set(self, "zones", zones)
        _set(self, "lanes", lanes)

    def lane_of(self, zone_index: int) -> Lane:
        """The lane that feeds ``zones[zone_index]``."""
        lane_id = self.zones[zone_index].lane
        for lane in self.lanes:
            if lane.id == lane_id:
                return lane
        raise AssertionError("validated on construction")

    # ---- JSON round trip (JSON has no infinity: a fully visible lane is ``null``) ----
    def to_dict(self) -> dict[str, Any]:
        def track(t: Track) -> dict[str, Any]:
            # An exact box is written alone: losing the key then cannot turn it into a point.
            if t.bounds is not None:
                return {"bounds": list(t.bounds), "length": t.length}
            return {"d": t.d, "v": t.v, "sigma_d": t.sigma_d, "sigma_v": t.sigma_v, "length": t.length}

        return {
            "ego": {"v": self.ego.v, "a": self.ego.a},
            "zones": [
                {
                    "enter": z.enter,
                    "exit": z.exit,
                    "lane": z.lane,
                    "length_on_lane": z.length_on_lane,
                }
                for z in self.zones
            ],
            "lanes": [
                {
                    "id": ln.id,
                    "v_max": ln.v_max,
                    "visible_until": None if math.isinf(ln.visible_until) else ln.visible_until,
                    "tracks": [track(t) for t in ln.tracks],
                }
                for ln in self.lanes
            ],
            "front": None
            if self.front is None
            else {
                "gap": self.front.gap,
                "v": self.front.v,
                "sigma_d": self.front.sigma_d,
                "sigma_v": self.front.sigma_v,
            },
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Scene:
        """Inverse of :meth:`to_dict`. Every key that could drop a worst case if it went
        missing is required (``zones``, ``lanes``, ``front`` (``null`` for none), ``tracks``,
        each track's ``d``, ``v``, ``sigma_d``, ``sigma_v``, or its exact ``bounds``; a lane's
        ``visible_until``); only ``length_on_lane`` and ``length`` (whose absence is the
        cautious case: a track then never counts as gone) may be left out.
        Missing keys and wrong shapes raise ``ShieldInputError`` naming the field."""

        def need(m: Any, key: str, where: str) -> Any:
            if not isinstance(m, Mapping):
                raise ShieldInputError(where, "expected a JSON object")
            if key not in m:
                raise ShieldInputError(f"{where}.{key}" if where else key, "missing")
            return m[key]

        def seq(m: Any, where: str) -> list[Any]:
            if not isinstance(m, list | tuple):
                raise ShieldInputError(where, "expected a JSON array")
            return list(m)

        def obj(m: Any, where: str) -> Mapping[str, Any]:
            if not isinstance(m, Mapping):
                raise ShieldInputError(where, "expected a JSON object")
            return m

        obj(data, "scene")
        ego_d = need(data, "ego", "")
        ego = Ego(need(ego_d, "v", "ego"), need(ego_d, "a", "ego"))
        zones = []
        for i, z in enumerate(seq(need(data, "zones", ""), "zones")):
            w = f"zones[{i}]"
            zones.append(
                Zone(
                    need(z, "enter", w),
                    need(z, "exit", w),
                    need(z, "lane", w),
                    obj(z, w).get("length_on_lane"),
                )
            )
        lanes = []
        for i, ln in enumerate(seq(need(data, "lanes", ""), "lanes")):
            w = f"lanes[{i}]"
            vis = need(ln, "visible_until", w)
            tracks = []
            for k, t in enumerate(seq(need(ln, "tracks", w), f"{w}.tracks")):
                tw = f"{w}.tracks[{k}]"
                t = obj(t, tw)
                if t.get("bounds") is not None:
                    b = seq(t["bounds"], f"{tw}.bounds")
                    if len(b) != 4:
                        raise ShieldInputError(f"{tw}.bounds", "must be [d_lo, d_hi, v_lo, v_hi]")
                    tracks.append(Track.from_bounds(b[0], b[1], b[2], b[3], length=t.get("length")))
                    continue
                tracks.append(
                    Track(
                        need(t, "d", tw),
                        need(t, "v", tw),
                        need(t, "sigma_d", tw),
                        need(t, "sigma_v", tw),
                        t.get("length"),
                    )
                )
            lanes.append(
                Lane(
                    need(ln, "id", w),
                    need(ln, "v_max", w),
                    math.inf if vis is None else vis,
                    tuple(tracks),
                )
            )
        f = need(data, "front", "")
        front = (
            None
            if f is None
            else FrontVehicle(
                need(f, "gap", "front"),
                need(f, "v", "front"),
                need(f, "sigma_d", "front"),
                need(f, "sigma_v", "front"),
            )
        )
        return cls(ego, tuple(zones), tuple(lanes), front)


_DT_RANGE = (1e-3, 10.0)  # [s] decision periods the shield accepts
_J_EMG_MAX = 100.0  # [m/s^3] largest emergency jerk limit the shield accepts


@dataclass(frozen=True)
class Config:
    """Shield parameters, SI units. Signs are part of the contract.

    dt [s] decision period; actions [m/s^3] the jerk commands checked by ``safe_actions``
    (they may exceed ``j_emg``); j_emg > 0 [m/s^3] emergency jerk limit; sg_d [m], sg_t [s]
    safety gaps; k truncation of the perception boxes (in sigmas); ego v_max [m/s],
    a_max > 0, a_min < 0 [m/s^2]; other_a_max > 0 [m/s^2] other vehicles' maximum
    acceleration; front_b_max > 0 [m/s^2] the front vehicle's maximum braking.
    """

    dt: float = 0.3
    actions: tuple[float, ...] = (-1.5, 0.0, 1.5)
    j_emg: float = 5.0
    sg_d: float = 0.5
    sg_t: float = 0.5
    k: float = 3.0
    v_max: float = 14.0
    a_max: float = 2.0
    a_min: float = -8.0
    other_a_max: float = 1.0
    front_b_max: float = 10.0

    def __post_init__(self) -> None:
        dt = _pos(self.dt, "config.dt")
        if not _DT_RANGE[0] <= dt <= _DT_RANGE[1]:
            raise ShieldInputError("config.dt", f"must lie in [{_DT_RANGE[0]}, {_DT_RANGE[1]}] s, got {dt}")
        _set(self, "dt", dt)
        if isinstance(self.actions, str | bytes | bytearray) or not isinstance(self.actions, Sequence):
            raise ShieldInputError("config.actions", "must be a sequence of jerks")
        acts = tuple(_real(x, f"config.actions[{i}]") for i, x in enumerate(self.actions))
        if not acts:
            raise ShieldInputError("config.actions", "must not be empty")
        _set(self, "actions", acts)
        j_emg = _pos(self.j_emg, "config.j_emg")
        if j_emg > _J_EMG_MAX:  # the emergency search visits 2 j_emg / 0.01 candidates
            raise ShieldInputError("config.j_emg", f"must be <= {_J_EMG_MAX} m/s^3, got {j_emg}")
        _set(self, "j_emg", j_emg)
        _set(self, "sg_d", _nonneg(self.sg_d, "config.sg_d"))
        _set(self, "sg_t", _nonneg(self.sg_t, "config.sg_t"))
        _set(self, "k", _nonneg(self.k, "config.k"))
        _set(self, "v_max", _pos(self.v_max, "config.v_max"))
        _set(self, "a_max", _pos(self.a_max, "config.a_max"))
        a_min = _real(self.a_min, "config.a_min")
        if not a_min < 0:
            raise ShieldInputError("config.a_min", f"must be < 0, got {a_min}")
        _set(self, "a_min", a_min)
        _set(self, "other_a_max", _pos(self.other_a_max, "config.other_a_max"))
        _set(self, "front_b_max", _pos(self.front_b_max, "config.front_b_max"))

    def to_dict(self) -> dict[str, Any]:
        return {name: (list(v) if name == "actions" else v) for name, v in self.__dict__.items()}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Config:
        """Missing fields take their defaults; unknown fields are errors."""
        if not isinstance(data, Mapping):
            raise ShieldInputError("config", "expected a JSON object")
        known = set(cls.__dataclass_fields__)
        for key in data:
            if key not in known:
                raise ShieldInputError(f"config.{key}", "unknown field")
        kwargs = dict(data)
        if "actions" in kwargs:
            if not isinstance(kwargs["actions"], list | tuple):
                raise ShieldInputError("config.actions", "expected a JSON array")
            kwargs["actions"] = tuple(kwargs["actions"])
        return cls(**kwargs)


DEFAULT_CONFIG = Config()


def validate_scene(scene: Any, config: Config) -> None:
    """Checks that need the config; raise ``ShieldInputError`` naming the field."""
    if not isinstance(scene, Scene):
        raise ShieldInputError("scene", f"expected Scene, got {type(scene).__name__}")
    if not isinstance(config, Config):
        raise ShieldInputError("config", f"expected Config, got {type(config).__name__}")
    ego = scene.ego
    if ego.v > config.v_max:
        raise ShieldInputError("ego.v", f"{ego.v} exceeds config.v_max = {config.v_max}")
    if not config.a_min <= ego.a <= config.a_max:
        raise ShieldInputError("ego.a", f"{ego.a} outside [a_min, a_max] = [{config.a_min}, {config.a_max}]")
    k = config.k
    for i, lane in enumerate(scene.lanes):
        for m, t in enumerate(lane.tracks):
            if t.bounds is None and t.v + k * t.sigma_v < 0:
                raise ShieldInputError(
                    f"lanes[{i}].tracks[{m}].v", f"v + k*sigma_v = {t.v + k * t.sigma_v} < 0"
                )
    f = scene.front
    if f is not None and f.v + k * f.sigma_v < 0:
        raise ShieldInputError("front.v", f"v + k*sigma_v = {f.v + k * f.sigma_v} < 0")


__all__ = [
    "Config",
    "DEFAULT_CONFIG",
    "Ego",
    "FrontVehicle",
    "Lane",
    "LaneId",
    "Scene",
    "Track",
    "Zone",
    "validate_scene",
]
