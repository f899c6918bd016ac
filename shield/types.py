"""Scene and configuration types: frozen dataclasses validated on construction, and their JSON.

Construction checks what a field can check on its own (type, finiteness, sign, magnitude).
What needs the :class:`Config` (ego limits, ``v + k*sigma_v >= 0``) is checked by
:func:`validate_scene` before every verdict. Every failure is a
:class:`~shield.errors.ShieldInputError` naming the field.

Numbers. Python and numpy real scalars (``int``, ``float``, ``np.float32``, ``np.int64``,
``fractions.Fraction``, ...) are read as floats; ``bool`` (and ``np.bool_``) is not a number.
Magnitudes are bounded so that no formula overflows or underflows into a wrong sign
(:data:`LIMITS` lists them; the README's "Units, signs and ranges" table is generated from the
same numbers): scene distances within ``MAX_DISTANCE`` = 1e6 m, speeds within ``MAX_SPEED`` =
1e3 m/s, accelerations within ``MAX_ACCEL`` = 1e3 m/s^2; each ``Config`` field within its range.

JSON (``to_dict`` / ``from_dict``). Every infinite number is the string ``"inf"`` (or
``"-inf"``): JSON has no infinity. ``null`` where a number is expected is an error (JavaScript
writes NaN as ``null``: a failed visibility estimate must not read as "fully visible");
``"front": null`` says there is no front vehicle (the key is required). A missing required key
or an unknown key is an error; the optional keys (``length``, ``length_on_lane``, ``id``) are
omitted when absent, and ``to_dict`` omits them. A track (or front vehicle) is given either by
its measurement (``d``, ``v``, ``sigma_d``, ``sigma_v``) or by an exact ``bounds`` box, never
both. Errors name the place in the document (``lanes[1].tracks[0].sigma_d``).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, TypeVar

from .errors import ShieldInputError

LaneId = str | int
VehicleId = str | int
_T = TypeVar("_T")

INF = math.inf
MAX_DISTANCE = 1e6  # [m] largest scene distance (zone ends, track and front distances, visibility)
MAX_SPEED = 1e3  # [m/s] largest speed anywhere in a scene or config
MAX_ACCEL = 1e3  # [m/s^2] largest acceleration (ego state, config limits)
MIN_RATE = 1e-3  # smallest positive limit (v_max, accelerations, j_emg): no underflow to 0

# Every bounded field: (low, high, what the range is for). ``Config`` fields and the scene's.
LIMITS: dict[str, tuple[float, float, str]] = {
    "config.dt": (1e-3, 10.0, "s, the decision period"),
    "config.actions[i]": (-MAX_ACCEL, MAX_ACCEL, "m/s^3, each jerk command"),
    "config.j_emg": (MIN_RATE, 100.0, "m/s^3 (the emergency search visits 2 j_emg / 0.01 jerks)"),
    "config.sg_d": (0.0, MAX_DISTANCE, "m"),
    "config.sg_t": (0.0, 1e3, "s"),
    "config.k": (0.0, 10.0, "sigmas"),
    "config.v_max": (MIN_RATE, MAX_SPEED, "m/s"),
    "config.a_max": (MIN_RATE, MAX_ACCEL, "m/s^2"),
    "config.a_min": (-MAX_ACCEL, -MIN_RATE, "m/s^2"),
    "config.other_a_max": (MIN_RATE, MAX_ACCEL, "m/s^2"),
    "config.front_b_max": (MIN_RATE, MAX_ACCEL, "m/s^2"),
    "ego.v": (0.0, MAX_SPEED, "m/s (and <= config.v_max)"),
    "ego.a": (-MAX_ACCEL, MAX_ACCEL, "m/s^2 (and within [config.a_min, config.a_max])"),
    "zone.enter, zone.exit": (-MAX_DISTANCE, MAX_DISTANCE, "m (exit > enter)"),
    "zone.length_on_lane": (0.0, MAX_DISTANCE, "m, > 0, optional"),
    "lane.v_max": (MIN_RATE, MAX_SPEED, "m/s"),
    "lane.visible_until": (-MAX_DISTANCE, MAX_DISTANCE, 'm, or inf ("inf" in JSON)'),
    "track.d, front.gap": (-MAX_DISTANCE, MAX_DISTANCE, "m"),
    "track.v, front.v": (-MAX_SPEED, MAX_SPEED, "m/s (v + k sigma_v >= 0)"),
    "track.sigma_d, front.sigma_d": (0.0, MAX_DISTANCE, "m"),
    "track.sigma_v, front.sigma_v": (0.0, MAX_SPEED, "m/s"),
    "track.length": (0.0, MAX_DISTANCE, "m, > 0, optional"),
    "bounds (d_lo, d_hi, gap_lo, gap_hi)": (-MAX_DISTANCE, MAX_DISTANCE, "m"),
    "bounds (v_lo, v_hi)": (-MAX_SPEED, MAX_SPEED, "m/s (v_hi >= 0)"),
}


# Every number field of a scene: the LIMITS row that bounds it and how ("closed": lo <= x <= hi;
# "or inf": also +inf; "positive": 0 < x <= hi; "nonnegative": 0 <= x <= hi) and whether it is
# optional (None; NaN in the batch arrays). The one declaration of the field rules: the scalar
# constructors below (``_field``) and the batch validator (``shield.batch.types``, through
# ``field_ok``) both read it.
FIELDS: dict[str, tuple[str, str, bool]] = {
    "ego.v": ("ego.v", "closed", False),
    "ego.a": ("ego.a", "closed", False),
    "zone.enter": ("zone.enter, zone.exit", "closed", False),
    "zone.exit": ("zone.enter, zone.exit", "closed", False),
    "zone.length_on_lane": ("zone.length_on_lane", "positive", True),
    "lane.v_max": ("lane.v_max", "closed", False),
    "lane.visible_until": ("lane.visible_until", "or inf", False),
    "track.d": ("track.d, front.gap", "closed", False),
    "track.v": ("track.v, front.v", "closed", False),
    "track.sigma_d": ("track.sigma_d, front.sigma_d", "closed", False),
    "track.sigma_v": ("track.sigma_v, front.sigma_v", "closed", False),
    "track.length": ("track.length", "positive", True),
    "front.gap": ("track.d, front.gap", "closed", False),
    "front.v": ("track.v, front.v", "closed", False),
    "front.sigma_d": ("track.sigma_d, front.sigma_d", "closed", False),
    "front.sigma_v": ("track.sigma_v, front.sigma_v", "closed", False),
    "bounds.x": ("bounds (d_lo, d_hi, gap_lo, gap_hi)", "closed", False),  # d_lo, d_hi, gap_lo, gap_hi
    "bounds.v_lo": ("bounds (v_lo, v_hi)", "closed", False),
    "bounds.v_hi": ("bounds (v_lo, v_hi)", "nonnegative", False),
}


def field_rule(name: str) -> tuple[float, float, str, bool]:
    """``(lo, hi, kind, optional)`` of a scene field (:data:`FIELDS`, :data:`LIMITS`)."""
    row, kind, optional = FIELDS[name]
    lo, hi, _ = LIMITS[row]
    return lo, hi, kind, optional


def field_ok(x: Any, name: str) -> Any:
    """Whether ``x`` obeys the field's rule: a float gives a bool, a numpy array a bool array
    (NaN fails, except that it stands for None where the field is optional)."""
    lo, hi, kind, optional = field_rule(name)
    if kind == "positive":
        ok = (x > 0.0) & (x <= hi)
    elif kind == "nonnegative":
        ok = (x >= 0.0) & (x <= hi)
    else:
        ok = (x >= lo) & (x <= hi)
        if kind == "or inf":
            ok = ok | (x == INF)
    return ok | (x != x) if optional else ok


def _field(value: Any, name: str) -> Any:
    """``value`` read as the field ``name`` by its rule (:data:`FIELDS`), or raise."""
    lo, hi, kind, optional = field_rule(name)
    if optional and value is None:
        return None
    if kind == "positive":
        return _positive(value, name, hi)
    if kind == "nonnegative":
        return _real(value, name, 0.0, hi)
    return _real(value, name, lo, hi, allow_inf=kind == "or inf")


def _real(value: Any, name: str, lo: float = -INF, hi: float = INF, *, allow_inf: bool = False) -> float:
    """``value`` as a float in ``[lo, hi]`` (or ``+inf`` when ``allow_inf``), or raise.

    Python and numpy reals are numbers; bools, strings, ``None`` and NaN are not."""
    if type(value) is float:
        x = value
    elif isinstance(value, bool) or not isinstance(value, numbers.Real):
        got = "null" if value is None else type(value).__name__
        raise ShieldInputError(name, f"expected a real number, got {got}")
    else:
        try:
            x = float(value)
        except OverflowError:
            raise ShieldInputError(name, "too large for a float") from None
    if not lo <= x <= hi:  # NaN fails here too
        if math.isnan(x):
            raise ShieldInputError(name, "is NaN")
        if allow_inf and x == INF:
            return x
        if math.isinf(x):
            raise ShieldInputError(name, f"must be finite, got {x}")
        raise ShieldInputError(name, f"must lie in [{lo:g}, {hi:g}], got {x!r}")
    return x


def _positive(value: Any, name: str, hi: float) -> float:
    x = _real(value, name, 0.0, hi)
    if not x > 0.0:
        raise ShieldInputError(name, f"must be > 0, got {x!r}")
    return x


def _opt_positive(value: Any, name: str, hi: float) -> float | None:
    return None if value is None else _positive(value, name, hi)


def _lane_id(value: Any, name: str) -> LaneId:
    if isinstance(value, bool) or not isinstance(value, str | int):
        raise ShieldInputError(name, f"must be a str or int, got {type(value).__name__}")
    return value


def _opt_id(value: Any, name: str) -> VehicleId | None:
    return None if value is None else _lane_id(value, name)


def _set(obj: object, name: str, value: object) -> None:
    object.__setattr__(obj, name, value)


_BOX_FIELDS = ("bounds.x", "bounds.x", "bounds.v_lo", "bounds.v_hi")  # (x_lo, x_hi, v_lo, v_hi)


def _box(
    values: Any, name: str, names: tuple[str, str, str, str]
) -> tuple[float, float, float, float]:
    """An exact box ``(x_lo, x_hi, v_lo, v_hi)``: ordered bounds, ``v_hi >= 0``. Errors name
    the bound by its index, as in the JSON array (``track.bounds[2]``), and say which it is."""
    if isinstance(values, str | bytes) or not isinstance(values, Sequence) or len(values) != 4:
        raise ShieldInputError(name, f"must be ({', '.join(names)})")
    box = []
    for i, (x, what, rule) in enumerate(zip(values, names, _BOX_FIELDS, strict=True)):
        lo, hi, kind, _ = field_rule(rule)
        try:
            box.append(_real(x, f"{name}[{i}]", 0.0 if kind == "nonnegative" else lo, hi))
        except ShieldInputError as exc:
            raise ShieldInputError(exc.field, f"{what} {exc.message}") from None
    x_lo, x_hi, v_lo, v_hi = box
    if x_hi < x_lo:
        raise ShieldInputError(f"{name}[1]", f"{names[1]} must be >= {names[0]} ({x_hi!r} < {x_lo!r})")
    if v_hi < v_lo:
        raise ShieldInputError(f"{name}[3]", f"{names[3]} must be >= {names[2]} ({v_hi!r} < {v_lo!r})")
    return (x_lo, x_hi, v_lo, v_hi)


@dataclass(frozen=True)
class Ego:
    """The ego's own state, known exactly: speed ``v`` [m/s] and acceleration ``a`` [m/s^2]."""

    v: float
    a: float

    def __post_init__(self) -> None:
        _set(self, "v", _field(self.v, "ego.v"))
        _set(self, "a", _field(self.a, "ego.a"))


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
        _set(self, "enter", _field(self.enter, "zone.enter"))
        _set(self, "exit", _field(self.exit, "zone.exit"))
        if not self.exit > self.enter:
            raise ShieldInputError("zone.exit", f"must be > enter ({self.exit!r} <= {self.enter!r})")
        _set(self, "lane", _lane_id(self.lane, "zone.lane"))
        _set(self, "length_on_lane", _field(self.length_on_lane, "zone.length_on_lane"))


@dataclass(frozen=True)
class Track:
    """An observed vehicle: front at ``d`` [m] before its zone entry (<= 0: it has reached the
    zone), measured speed ``v`` [m/s] toward the zone, perception sigmas ``sigma_d`` [m] and
    ``sigma_v`` [m/s] (required: an exact measurement says 0).

    With truncation ``k`` the true state lies in
    ``[d - k sigma_d, d + k sigma_d] x [max(0, v - k sigma_v), v + k sigma_v]``.
    ``bounds`` (set by :meth:`from_bounds`) is an exact box ``(d_lo, d_hi, v_lo, v_hi)`` that
    ignores ``k``; ``d``, ``v`` are then its centre and the sigmas 0.
    ``length`` [m] is the vehicle length (enables the "surely left" rule); ``id`` (str or int)
    the caller's name for the vehicle, which witnesses and reasons quote and ``shield.Tracker``
    associates boxes by.
    """

    d: float
    v: float
    sigma_d: float
    sigma_v: float
    length: float | None = None
    id: VehicleId | None = None
    bounds: tuple[float, float, float, float] | None = None

    def __post_init__(self) -> None:
        if self.bounds is not None:
            box = _box(self.bounds, "track.bounds", ("d_lo", "d_hi", "v_lo", "v_hi"))
            _set(self, "bounds", box)
        _set(self, "d", _field(self.d, "track.d"))
        _set(self, "v", _field(self.v, "track.v"))
        _set(self, "sigma_d", _field(self.sigma_d, "track.sigma_d"))
        _set(self, "sigma_v", _field(self.sigma_v, "track.sigma_v"))
        _set(self, "length", _field(self.length, "track.length"))
        _set(self, "id", _opt_id(self.id, "track.id"))

    @classmethod
    def from_bounds(
        cls,
        d_lo: float,
        d_hi: float,
        v_lo: float,
        v_hi: float,
        length: float | None = None,
        id: VehicleId | None = None,
    ) -> Track:
        """A track whose true state is known to lie in the given exact box [m, m, m/s, m/s]
        (no ``k`` applied): what :class:`shield.Tracker` returns."""
        box = _box((d_lo, d_hi, v_lo, v_hi), "track.bounds", ("d_lo", "d_hi", "v_lo", "v_hi"))
        return cls(0.5 * (box[0] + box[1]), 0.5 * (box[2] + box[3]), 0.0, 0.0, length, id, box)


@dataclass(frozen=True)
class Lane:
    """The lane feeding one zone: speed limit ``v_max`` [m/s] of its vehicles,
    ``visible_until`` [m] (distance from the zone entry of the first point not seen;
    ``math.inf``: no vehicle can enter it unseen; a lane that vehicles can enter never reports
    more than the distance of its entry) and its observed ``tracks`` (``()`` when empty).
    Every field is required, so a planner cannot silently lose a worst case."""

    id: LaneId
    v_max: float
    visible_until: float
    tracks: tuple[Track, ...]

    def __post_init__(self) -> None:
        _set(self, "id", _lane_id(self.id, "lane.id"))
        _set(self, "v_max", _field(self.v_max, "lane.v_max"))
        _set(
            self,
            "visible_until",
            _field(self.visible_until, "lane.visible_until"),
        )
        _set(self, "tracks", _tuple_of(self.tracks, Track, "lane.tracks"))


@dataclass(frozen=True)
class FrontVehicle:
    """Closest vehicle ahead on the ego's (target) lane: ``gap`` [m] from the ego front to its
    rear along the ego path, measured speed ``v`` [m/s], perception sigmas ``sigma_d`` [m],
    ``sigma_v`` [m/s] (required; 0 for an exact measurement), the caller's ``id``.
    ``bounds`` (set by :meth:`from_bounds`): an exact box ``(gap_lo, gap_hi, v_lo, v_hi)``."""

    gap: float
    v: float
    sigma_d: float
    sigma_v: float
    id: VehicleId | None = None
    bounds: tuple[float, float, float, float] | None = None

    def __post_init__(self) -> None:
        if self.bounds is not None:
            _set(self, "bounds", _box(self.bounds, "front.bounds", ("gap_lo", "gap_hi", "v_lo", "v_hi")))
        _set(self, "gap", _field(self.gap, "front.gap"))
        _set(self, "v", _field(self.v, "front.v"))
        _set(self, "sigma_d", _field(self.sigma_d, "front.sigma_d"))
        _set(self, "sigma_v", _field(self.sigma_v, "front.sigma_v"))
        _set(self, "id", _opt_id(self.id, "front.id"))

    @classmethod
    def from_bounds(
        cls, gap_lo: float, gap_hi: float, v_lo: float, v_hi: float, id: VehicleId | None = None
    ) -> FrontVehicle:
        """A front vehicle whose true gap [m] and speed [m/s] lie in the given exact box."""
        box = _box((gap_lo, gap_hi, v_lo, v_hi), "front.bounds", ("gap_lo", "gap_hi", "v_lo", "v_hi"))
        return cls(0.5 * (box[0] + box[1]), 0.5 * (box[2] + box[3]), 0.0, 0.0, id, box)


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
    every lane feeds exactly one zone (track distances are measured to that zone's entry);
    vehicle ids are unique on a lane."""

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
            seen: set[VehicleId] = set()
            for m, t in enumerate(lane.tracks):
                if t.id is not None:
                    if t.id in seen:
                        raise ShieldInputError(f"lanes[{i}].tracks[{m}].id", f"duplicate id {t.id!r}")
                    seen.add(t.id)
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

    def to_dict(self) -> dict[str, Any]:
        """The JSON form (module docstring): infinities as ``"inf"``, absent optional keys
        omitted."""
        return {
            "ego": {"v": self.ego.v, "a": self.ego.a},
            "zones": [_zone_dict(z) for z in self.zones],
            "lanes": [
                {
                    "id": ln.id,
                    "v_max": ln.v_max,
                    "visible_until": json_number(ln.visible_until),
                    "tracks": [_track_dict(t) for t in ln.tracks],
                }
                for ln in self.lanes
            ],
            "front": None if self.front is None else _front_dict(self.front),
        }

    @classmethod
    def from_dict(cls, data: Any) -> Scene:
        """Inverse of :meth:`to_dict` (the module docstring gives the rules). Every key whose
        absence could drop a worst case is required; errors name the place in the document."""
        doc = _keys(data, "scene", ("ego", "zones", "lanes", "front"))
        e = _keys(doc["ego"], "ego", ("v", "a"))
        ego = _build(Ego, "ego", "ego", _num(e, "v", "ego"), _num(e, "a", "ego"))
        zones = []
        for i, z in enumerate(_array(doc["zones"], "zones")):
            w = f"zones[{i}]"
            z = _keys(z, w, ("enter", "exit", "lane"), ("length_on_lane",))
            zones.append(
                _build(
                    Zone, "zone", w, _num(z, "enter", w), _num(z, "exit", w), z["lane"],
                    _num(z, "length_on_lane", w, optional=True),
                )
            )  # fmt: skip
        lanes = []
        for i, ln in enumerate(_array(doc["lanes"], "lanes")):
            w = f"lanes[{i}]"
            ln = _keys(ln, w, ("id", "v_max", "visible_until", "tracks"))
            items = _array(ln["tracks"], f"{w}.tracks")
            tracks = tuple(_track_from(t, f"{w}.tracks[{m}]") for m, t in enumerate(items))
            lanes.append(
                _build(Lane, "lane", w, ln["id"], _num(ln, "v_max", w), _num(ln, "visible_until", w), tracks)
            )
        front = None if doc["front"] is None else _front_from(doc["front"], "front")
        return cls(ego, tuple(zones), tuple(lanes), front)  # its errors name the place already


# ---- JSON helpers (one convention for every encoder of the package) ----------------------


def json_number(x: float) -> float | str:
    """A float as JSON can carry it: finite as is, infinities as ``"inf"`` / ``"-inf"``,
    NaN as ``"nan"`` (which every reader here refuses)."""
    if x - x == 0.0:  # finite (inf - inf and NaN are NaN)
        return x
    if x != x:
        return "nan"
    return "inf" if x > 0 else "-inf"


def json_safe(obj: Any) -> Any:
    """``obj`` with every non-finite float replaced by :func:`json_number`'s string, tuples as
    lists and mapping keys as strings: ready for ``json.dumps(..., allow_nan=False)``."""
    if isinstance(obj, float):
        return json_number(obj)
    if isinstance(obj, Mapping):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_safe(v) for v in obj]
    return obj


def _zone_dict(z: Zone) -> dict[str, Any]:
    out: dict[str, Any] = {"enter": z.enter, "exit": z.exit, "lane": z.lane}
    if z.length_on_lane is not None:
        out["length_on_lane"] = z.length_on_lane
    return out


def _track_dict(t: Track) -> dict[str, Any]:
    # An exact box is written alone: losing the key then cannot turn it into a point.
    out: dict[str, Any] = (
        {"bounds": list(t.bounds)}
        if t.bounds is not None
        else {"d": t.d, "v": t.v, "sigma_d": t.sigma_d, "sigma_v": t.sigma_v}
    )
    if t.length is not None:
        out["length"] = t.length
    if t.id is not None:
        out["id"] = t.id
    return out


def _front_dict(f: FrontVehicle) -> dict[str, Any]:
    out: dict[str, Any] = (
        {"bounds": list(f.bounds)}
        if f.bounds is not None
        else {"gap": f.gap, "v": f.v, "sigma_d": f.sigma_d, "sigma_v": f.sigma_v}
    )
    if f.id is not None:
        out["id"] = f.id
    return out


def _path(where: str, key: str) -> str:
    return f"{where}.{key}" if where else key


def _keys(m: Any, where: str, required: Sequence[str], optional: Sequence[str] = ()) -> Mapping[str, Any]:
    """``m`` as a JSON object with exactly the ``required`` keys and some of the ``optional``."""
    if not isinstance(m, Mapping):
        raise ShieldInputError(where, f"expected a JSON object, got {_json_kind(m)}")
    for key in m:
        if key not in required and key not in optional:
            raise ShieldInputError(_path(where, str(key)), "unknown key")
    for key in required:
        if key not in m:
            raise ShieldInputError(_path(where, key), "missing")
    return m


def _array(m: Any, where: str) -> list[Any]:
    if not isinstance(m, list | tuple):
        raise ShieldInputError(where, f"expected a JSON array, got {_json_kind(m)}")
    return list(m)


def _json_kind(m: Any) -> str:
    return "null" if m is None else type(m).__name__


def _num(m: Mapping[str, Any], key: str, where: str, *, optional: bool = False) -> Any:
    """The number at ``m[key]`` (an absent optional key is ``None``); see :func:`_json_value`."""
    if key not in m:
        if optional:
            return None
        raise ShieldInputError(_path(where, key), "missing")
    return _json_value(m[key], _path(where, key))


def _nums(values: Any, where: str, n: int | None = None) -> list[Any]:
    """The numbers of the JSON array ``values`` (exactly ``n`` of them when given)."""
    items = _array(values, where)
    if n is not None and len(items) != n:
        raise ShieldInputError(where, f"must hold {n} numbers, got {len(items)}")
    return [_json_value(x, f"{where}[{i}]") for i, x in enumerate(items)]


def _json_value(value: Any, where: str) -> Any:
    """A JSON number: ``"inf"`` / ``"-inf"`` read as infinities, ``null`` refused. The
    constructor then checks the type and the range."""
    if value is None:
        raise ShieldInputError(where, "is null: a number is required (NaN is written as null)")
    if isinstance(value, str):
        if value == "inf":
            return INF
        if value == "-inf":
            return -INF
        raise ShieldInputError(where, f'expected a number (or "inf"), got the string {value!r}')
    return value


def _build(cls: Callable[..., _T], own: str, where: str, *args: Any) -> _T:
    """``cls(*args)`` with a constructor error moved to the document's place ``where``."""
    try:
        return cls(*args)
    except ShieldInputError as exc:
        raise exc.at(where, own) from None


def _track_from(t: Any, where: str) -> Track:
    if isinstance(t, Mapping) and "bounds" in t:
        t = _keys(t, where, ("bounds",), ("length", "id"))
        box = _nums(t["bounds"], f"{where}.bounds", 4)  # [d_lo, d_hi, v_lo, v_hi]
        length = _num(t, "length", where, optional=True)
        return _build(Track.from_bounds, "track", where, *box, length, t.get("id"))
    t = _keys(t, where, ("d", "v", "sigma_d", "sigma_v"), ("length", "id"))
    return _build(
        Track, "track", where, _num(t, "d", where), _num(t, "v", where), _num(t, "sigma_d", where),
        _num(t, "sigma_v", where), _num(t, "length", where, optional=True), t.get("id"),
    )  # fmt: skip


def _front_from(f: Any, where: str) -> FrontVehicle:
    if isinstance(f, Mapping) and "bounds" in f:
        f = _keys(f, where, ("bounds",), ("id",))
        box = _nums(f["bounds"], f"{where}.bounds", 4)  # [gap_lo, gap_hi, v_lo, v_hi]
        return _build(FrontVehicle.from_bounds, "front", where, *box, f.get("id"))
    f = _keys(f, where, ("gap", "v", "sigma_d", "sigma_v"), ("id",))
    return _build(
        FrontVehicle, "front", where, _num(f, "gap", where), _num(f, "v", where),
        _num(f, "sigma_d", where), _num(f, "sigma_v", where), f.get("id"),
    )  # fmt: skip


# ---- configuration -----------------------------------------------------------------------


@dataclass(frozen=True)
class Config:
    """Shield parameters, SI units. Signs are part of the contract; ranges in :data:`LIMITS`.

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
        if isinstance(self.actions, str | bytes | bytearray) or not isinstance(self.actions, Sequence):
            raise ShieldInputError("config.actions", "must be a sequence of jerks")
        lo, hi, _ = LIMITS["config.actions[i]"]
        acts = tuple(_real(x, f"config.actions[{i}]", lo, hi) for i, x in enumerate(self.actions))
        if not acts:
            raise ShieldInputError("config.actions", "must not be empty")
        _set(self, "actions", acts)
        for name in _SCALAR_FIELDS:
            lo, hi, _ = LIMITS[f"config.{name}"]
            _set(self, name, _real(getattr(self, name), f"config.{name}", lo, hi))

    def to_dict(self) -> dict[str, Any]:
        return {name: (list(v) if name == "actions" else v) for name, v in self.__dict__.items()}

    @classmethod
    def from_dict(cls, data: Any) -> Config:
        """Missing fields take their defaults; unknown fields and ``null`` are errors."""
        known = tuple(cls.__dataclass_fields__)
        doc = _keys(data, "config", (), known)
        kwargs: dict[str, Any] = {}
        for key in doc:
            if key == "actions":
                kwargs[key] = tuple(_nums(doc[key], "config.actions"))
            else:
                kwargs[key] = _num(doc, key, "config")
        return cls(**kwargs)


_SCALAR_FIELDS = ("dt", "j_emg", "sg_d", "sg_t", "k", "v_max", "a_max", "a_min", "other_a_max", "front_b_max")
DEFAULT_CONFIG = Config()
MAX_DURATION = 1e3  # [s] longest span ``step_ego`` / ``advance_ego`` / ``ego_trajectory`` accept per call


def read_jerk(value: Any, name: str = "jerk") -> float:
    """A jerk command [m/s^3] as a float (a finite real within ``MAX_ACCEL``), or raise."""
    return _real(value, name, -MAX_ACCEL, MAX_ACCEL)


def read_duration(value: Any, name: str = "dt") -> float:
    """A duration [s] in ``[0, MAX_DURATION]`` as a float, or raise."""
    return _real(value, name, 0.0, MAX_DURATION)


def ego_ok(v: Any, a: Any, config: Config) -> Any:
    """Whether the ego state lies within the config's limits (floats: a bool; numpy arrays: a
    bool array; NaN fails): the rule ``validate_ego`` and the batch validator both apply."""
    return (v >= 0.0) & (v <= config.v_max) & (a >= config.a_min) & (a <= config.a_max)


def speed_box_ok(v: Any, sigma_v: Any, k: float) -> Any:
    """Whether a measured speed's box ``v + k sigma_v`` reaches 0 (DESIGN.md: only a box
    entirely below 0 is invalid; floats or arrays as :func:`ego_ok`)."""
    return v + k * sigma_v >= 0.0


def validate_ego(ego: Any, config: Config) -> None:
    """``ego`` is an :class:`Ego` within the config's limits (NaN fails: written so)."""
    if not isinstance(ego, Ego):
        raise ShieldInputError("ego", f"expected Ego, got {type(ego).__name__}")
    if not isinstance(config, Config):
        raise ShieldInputError("config", f"expected Config, got {type(config).__name__}")
    if not ego_ok(ego.v, ego.a, config):
        if not 0.0 <= ego.v <= config.v_max:
            raise ShieldInputError("ego.v", f"{ego.v!r} outside [0, config.v_max = {config.v_max!r}]")
        raise ShieldInputError("ego.a", f"{ego.a!r} outside [config.a_min, config.a_max]")


def validate_scene(scene: Any, config: Config) -> None:
    """Checks that need the config; raise ``ShieldInputError`` naming the field. The
    comparisons are written so that a NaN (in an object whose validation was bypassed) fails."""
    if not isinstance(scene, Scene):
        raise ShieldInputError("scene", f"expected Scene, got {type(scene).__name__}")
    validate_ego(scene.ego, config)
    k = config.k
    for lane in scene.lanes:
        for t in lane.tracks:
            if t.bounds is None and not speed_box_ok(t.v, t.sigma_v, k):
                where = f"lanes[{scene.lanes.index(lane)}].tracks[{lane.tracks.index(t)}].v"
                raise ShieldInputError(where, f"v + k*sigma_v = {t.v + k * t.sigma_v!r} < 0")
    f = scene.front
    if f is not None and f.bounds is None and not speed_box_ok(f.v, f.sigma_v, k):
        raise ShieldInputError("front.v", f"v + k*sigma_v = {f.v + k * f.sigma_v!r} < 0")


__all__ = [
    "FIELDS",
    "Config",
    "DEFAULT_CONFIG",
    "Ego",
    "FrontVehicle",
    "LIMITS",
    "Lane",
    "LaneId",
    "MAX_ACCEL",
    "MAX_DISTANCE",
    "MAX_SPEED",
    "Scene",
    "Track",
    "VehicleId",
    "Zone",
    "ego_ok",
    "field_ok",
    "field_rule",
    "json_number",
    "json_safe",
    "read_duration",
    "read_jerk",
    "speed_box_ok",
    "validate_ego",
    "validate_scene",
]
