"""The batch container: ``N`` scenes of one shape as padded arrays, validated as the scalar
types validate one scene (the twin of :mod:`shield.types`).

Layout of :class:`BatchScenes` (``N`` rows, ``Z`` zone slots, ``T`` track slots per zone):
zone slot ``z`` of a row is present iff ``zone_mask[i, z]``; the lane that feeds it is lane
slot ``z`` (``lane_v_max``, ``lane_visible_until``). The ghost of a lane is present iff its
``lane_visible_until`` is finite (``+inf``: the lane is fully visible, no ghost; a value
``<= 0`` puts the ghost at the zone; NaN is an error, so a forgotten value cannot silently
remove the ghost). Track slot ``(z, m)`` is present iff ``track_mask[i, z, m]`` and its zone
is present. NaN in ``zone_length_on_lane`` and ``track_length`` means ``None``;
``track_bounds[i, z, m]`` (optional) holds an exact box ``(d_lo, d_hi, v_lo, v_hi)`` or all
NaN (no box: the k-sigma box of ``d, v, sigma`` applies). The front vehicle is present iff
``front_mask[i]``. Values in absent slots are never read (they may be anything, NaN included).

``batch.scene(i)`` builds the row's :class:`~shield.types.Scene`: the present zones in slot
order, lane id = zone slot index ``z``, lanes in zone order. Input errors are
``ShieldInputError(field, message, row=i)`` with the field named as in that scene
(``"lanes[1].tracks[0].v"``; slot holes close up, so with zone slot 0 absent slot 1 is
``zones[0]``). As with a list of scenes built and then checked in order, the constructor
raises for the first row a scalar constructor rejects (NaN, inf, negative sigma, ``exit <=
enter``, ...), and ``safe_action_masks`` for the first row ``validate_scene`` rejects under
its config (``ego.v > v_max``, ``v + k sigma_v < 0``, ...). The field rules are the scalar
API's declarations (``shield.types.FIELDS``, ``field_ok``, ``ego_ok``, ``speed_box_ok``),
applied to arrays: one rule, two validators. The arrays are copied and made read-only on
construction, so a batch stays valid.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
import numpy.typing as npt

from ..errors import ShieldInputError
from ..types import (
    Config,
    Ego,
    FrontVehicle,
    Lane,
    Scene,
    Track,
    Zone,
    ego_ok,
    field_ok,
    speed_box_ok,
    validate_scene,
)

FArr = npt.NDArray[np.float64]
BArr = npt.NDArray[np.bool_]
IArr = npt.NDArray[np.intp]

__all__ = ["BatchScenes"]

_FLOAT_FIELDS_N = ("ego_v", "ego_a")
_ZONE_FIELDS = ("zone_enter", "zone_exit", "zone_length_on_lane", "lane_v_max", "lane_visible_until")
_TRACK_FIELDS = ("track_d", "track_v", "track_sigma_d", "track_sigma_v", "track_length")
_FRONT_FIELDS = ("front_gap", "front_v", "front_sigma_d", "front_sigma_v")


def _float_array(value: Any, name: str) -> FArr:
    try:
        arr = np.asarray(value)
    except Exception as exc:  # pragma: no cover - exotic inputs
        raise ShieldInputError(name, f"not an array: {exc}") from None
    if arr.dtype.kind not in "fiu":
        raise ShieldInputError(name, f"expected a real (float or int) array, got dtype {arr.dtype}")
    out = np.array(arr, dtype=np.float64, copy=True)
    out.flags.writeable = False
    return out


def _bool_array(value: Any, name: str) -> BArr:
    arr = np.asarray(value)
    if arr.dtype.kind != "b":
        raise ShieldInputError(name, f"expected a bool array, got dtype {arr.dtype}")
    out = np.array(arr, dtype=np.bool_, copy=True)
    out.flags.writeable = False
    return out


@dataclass(frozen=True, eq=False)
class BatchScenes:
    """``N`` scenes of one shape as padded arrays (see the module docstring for the layout).

    Shapes: ``ego_v, ego_a``: (N,) [m/s, m/s^2]. ``zone_enter, zone_exit`` [m],
    ``zone_length_on_lane`` [m] (NaN = None), ``zone_mask``: (N, Z). ``lane_v_max`` [m/s],
    ``lane_visible_until`` [m] (+inf = fully visible, no ghost): (N, Z), lane slot ``z``
    feeds zone slot ``z``. ``track_d`` [m], ``track_v`` [m/s], ``track_sigma_d``,
    ``track_sigma_v``, ``track_length`` [m] (NaN = None), ``track_mask``: (N, Z, T);
    ``track_bounds``: (N, Z, T, 4) or None. ``front_gap`` [m], ``front_v`` [m/s],
    ``front_sigma_d``, ``front_sigma_v``, ``front_mask``: (N,).

    Track and front arrays may be omitted (``None``): no tracks (T = 0) / no front vehicle.
    Omitted sigmas are 0, omitted lengths None. Arrays are copied and made read-only; values
    are validated on construction as the scalar types do (config-free rules) and against the
    config by :func:`safe_action_masks` (the rules of ``validate_scene``); the first bad row
    raises ``ShieldInputError(field, message, row=i)``.
    """

    ego_v: FArr
    ego_a: FArr
    zone_enter: FArr
    zone_exit: FArr
    zone_length_on_lane: FArr
    zone_mask: BArr
    lane_v_max: FArr
    lane_visible_until: FArr
    track_d: FArr | None = None
    track_v: FArr | None = None
    track_sigma_d: FArr | None = None
    track_sigma_v: FArr | None = None
    track_length: FArr | None = None
    track_mask: BArr | None = None
    track_bounds: FArr | None = None
    front_gap: FArr | None = None
    front_v: FArr | None = None
    front_sigma_d: FArr | None = None
    front_sigma_v: FArr | None = None
    front_mask: BArr | None = None

    def __post_init__(self) -> None:
        put = object.__setattr__
        for name in _FLOAT_FIELDS_N + _ZONE_FIELDS:
            put(self, name, _float_array(getattr(self, name), name))
        put(self, "zone_mask", _bool_array(self.zone_mask, "zone_mask"))
        if self.ego_v.ndim != 1:
            raise ShieldInputError("ego_v", f"expected shape (N,), got {self.ego_v.shape}")
        n = self.ego_v.shape[0]
        if self.ego_a.shape != (n,):
            raise ShieldInputError("ego_a", f"expected shape ({n},), got {self.ego_a.shape}")
        if self.zone_mask.ndim != 2 or self.zone_mask.shape[0] != n:
            raise ShieldInputError("zone_mask", f"expected shape ({n}, Z), got {self.zone_mask.shape}")
        nz = self.zone_mask.shape[1]
        for name in _ZONE_FIELDS:
            if getattr(self, name).shape != (n, nz):
                raise ShieldInputError(
                    name, f"expected shape ({n}, {nz}), got {getattr(self, name).shape}"
                )
        # tracks
        if self.track_d is None:
            for name in _TRACK_FIELDS[1:] + ("track_mask", "track_bounds"):
                if getattr(self, name) is not None:
                    raise ShieldInputError(name, "given without track_d")
            shape3: tuple[int, ...] = (n, nz, 0)
            for name in _TRACK_FIELDS:
                put(self, name, _float_array(np.zeros(shape3), name))
            put(self, "track_mask", _bool_array(np.zeros(shape3, dtype=bool), "track_mask"))
        else:
            put(self, "track_d", _float_array(self.track_d, "track_d"))
            td = self.track_d
            assert td is not None
            if td.ndim != 3 or td.shape[:2] != (n, nz):
                raise ShieldInputError("track_d", f"expected shape ({n}, {nz}, T), got {td.shape}")
            shape3 = td.shape
            if self.track_v is None or self.track_mask is None:
                raise ShieldInputError(
                    "track_v" if self.track_v is None else "track_mask", "required with track_d"
                )
            defaults = {"track_sigma_d": 0.0, "track_sigma_v": 0.0, "track_length": math.nan}
            for name in _TRACK_FIELDS[1:]:
                val = getattr(self, name)
                if val is None:
                    val = np.full(shape3, defaults[name])
                put(self, name, _float_array(val, name))
                if getattr(self, name).shape != shape3:
                    raise ShieldInputError(
                        name, f"expected shape {shape3}, got {getattr(self, name).shape}"
                    )
            put(self, "track_mask", _bool_array(self.track_mask, "track_mask"))
            if self.track_mask is None or self.track_mask.shape != shape3:
                raise ShieldInputError("track_mask", f"expected shape {shape3}")
            if self.track_bounds is not None:
                put(self, "track_bounds", _float_array(self.track_bounds, "track_bounds"))
                tb = self.track_bounds
                assert tb is not None
                if tb.shape != shape3 + (4,):
                    raise ShieldInputError(
                        "track_bounds", f"expected shape {shape3 + (4,)}, got {tb.shape}"
                    )
        # front
        if self.front_gap is None:
            for name in _FRONT_FIELDS[1:] + ("front_mask",):
                if getattr(self, name) is not None:
                    raise ShieldInputError(name, "given without front_gap")
            for name in _FRONT_FIELDS:
                put(self, name, _float_array(np.zeros(n), name))
            put(self, "front_mask", _bool_array(np.zeros(n, dtype=bool), "front_mask"))
        else:
            if self.front_v is None or self.front_mask is None:
                raise ShieldInputError(
                    "front_v" if self.front_v is None else "front_mask", "required with front_gap"
                )
            for name in _FRONT_FIELDS:
                val = getattr(self, name)
                if val is None:
                    val = np.zeros(n)
                put(self, name, _float_array(val, name))
                if getattr(self, name).shape != (n,):
                    raise ShieldInputError(name, f"expected shape ({n},)")
            put(self, "front_mask", _bool_array(self.front_mask, "front_mask"))
            if self.front_mask is None or self.front_mask.shape != (n,):
                raise ShieldInputError("front_mask", f"expected shape ({n},)")
        bad = _bad_rows(self, None)
        if bad.any():
            self._raise_row(int(np.argmax(bad)), None)

    # ---- shape -------------------------------------------------------------------------
    @property
    def n(self) -> int:
        """Number of rows (scenes)."""
        return int(self.ego_v.shape[0])

    def __len__(self) -> int:
        return self.n

    @property
    def max_zones(self) -> int:
        """Number of zone slots ``Z``."""
        return int(self.zone_mask.shape[1])

    @property
    def max_tracks(self) -> int:
        """Number of track slots per zone ``T``."""
        assert self.track_mask is not None
        return int(self.track_mask.shape[2])

    # ---- conversions -------------------------------------------------------------------
    @classmethod
    def from_scenes(
        cls,
        scenes: Sequence[Scene],
        max_tracks: int | None = None,
        max_zones: int | None = None,
    ) -> BatchScenes:
        """Pack scenes into arrays. ``max_zones`` / ``max_tracks`` fix the padded shape (a
        scene with more zones, or a lane with more tracks, raises: dropping a vehicle is never
        silent); by default they are the largest counts in ``scenes``. Lanes are stored in the
        order of the zones they feed; lane ids are not kept (``scene(i)`` uses the slot index).
        """
        if isinstance(scenes, Scene) or not isinstance(scenes, Sequence):
            raise ShieldInputError("scenes", "must be a sequence of Scene")
        for i, sc in enumerate(scenes):
            if not isinstance(sc, Scene):
                raise ShieldInputError("scenes", f"expected Scene, got {type(sc).__name__}", row=i)
        n = len(scenes)
        nz_need = max((len(sc.zones) for sc in scenes), default=0)
        nt_need = max((len(ln.tracks) for sc in scenes for ln in sc.lanes), default=0)
        nz = nz_need if max_zones is None else int(max_zones)
        nt = nt_need if max_tracks is None else int(max_tracks)
        nan = math.nan
        ego_v = np.zeros(n)
        ego_a = np.zeros(n)
        z_en = np.full((n, nz), nan)
        z_ex = np.full((n, nz), nan)
        z_len = np.full((n, nz), nan)
        z_mask = np.zeros((n, nz), dtype=bool)
        l_vmax = np.full((n, nz), nan)
        l_vis = np.full((n, nz), nan)
        t_d = np.full((n, nz, nt), nan)
        t_v = np.full((n, nz, nt), nan)
        t_sd = np.zeros((n, nz, nt))
        t_sv = np.zeros((n, nz, nt))
        t_len = np.full((n, nz, nt), nan)
        t_mask = np.zeros((n, nz, nt), dtype=bool)
        t_bounds: FArr | None = None
        f_gap = np.full(n, nan)
        f_v = np.full(n, nan)
        f_sd = np.zeros(n)
        f_sv = np.zeros(n)
        f_mask = np.zeros(n, dtype=bool)
        for i, sc in enumerate(scenes):
            if len(sc.zones) > nz:
                raise ShieldInputError(
                    "zones", f"{len(sc.zones)} zones, more than max_zones={nz}", row=i
                )
            ego_v[i] = sc.ego.v
            ego_a[i] = sc.ego.a
            for z, zone in enumerate(sc.zones):
                z_en[i, z] = zone.enter
                z_ex[i, z] = zone.exit
                z_len[i, z] = nan if zone.length_on_lane is None else zone.length_on_lane
                z_mask[i, z] = True
                lane = sc.lane_of(z)
                l_vmax[i, z] = lane.v_max
                l_vis[i, z] = lane.visible_until
                if len(lane.tracks) > nt:
                    raise ShieldInputError(
                        f"lanes[{z}].tracks",
                        f"{len(lane.tracks)} tracks, more than max_tracks={nt}",
                        row=i,
                    )
                for m, tr in enumerate(lane.tracks):
                    t_d[i, z, m] = tr.d
                    t_v[i, z, m] = tr.v
                    t_sd[i, z, m] = tr.sigma_d
                    t_sv[i, z, m] = tr.sigma_v
                    t_len[i, z, m] = nan if tr.length is None else tr.length
                    t_mask[i, z, m] = True
                    if tr.bounds is not None:
                        if t_bounds is None:
                            t_bounds = np.full((n, nz, nt, 4), nan)
                        t_bounds[i, z, m] = tr.bounds
            if sc.front is not None:
                f_gap[i] = sc.front.gap
                f_v[i] = sc.front.v
                f_sd[i] = sc.front.sigma_d
                f_sv[i] = sc.front.sigma_v
                f_mask[i] = True
        return cls(
            ego_v, ego_a, z_en, z_ex, z_len, z_mask, l_vmax, l_vis,
            t_d, t_v, t_sd, t_sv, t_len, t_mask, t_bounds,
            f_gap, f_v, f_sd, f_sv, f_mask,
        )  # fmt: skip

    def scene(self, i: int) -> Scene:
        """Row ``i`` as a :class:`Scene` (zones in slot order, lane id = zone slot index)."""
        return self._build(int(i))

    def scenes(self) -> list[Scene]:
        """Every row as a :class:`Scene`."""
        return [self._build(i) for i in range(self.n)]

    def take(self, rows: Any) -> BatchScenes:
        """The batch of the selected rows (an index array or a boolean mask)."""
        kw: dict[str, Any] = {}
        for f in fields(self):
            val = getattr(self, f.name)
            kw[f.name] = None if val is None else val[rows]
        return BatchScenes(**kw)

    # ---- row construction with paths ---------------------------------------------------
    def _build(self, i: int, config: Config | None = None) -> Scene:
        """Build row ``i`` through the scalar constructors (and ``validate_scene`` when a
        config is given); errors are re-raised with the full field path and the row."""
        if not 0 <= i < self.n:
            raise IndexError(f"row {i} out of range for a batch of {self.n}")
        assert self.track_mask is not None and self.front_mask is not None

        def fix(exc: ShieldInputError, prefix: str, short: str) -> ShieldInputError:
            moved = exc.at(prefix, short) if exc.field.startswith(short + ".") else exc
            return ShieldInputError(moved.field, moved.message, row=i)

        def f(x: Any) -> float:
            return float(x)

        def opt(x: Any) -> float | None:
            return None if math.isnan(x) else float(x)

        try:
            ego = Ego(f(self.ego_v[i]), f(self.ego_a[i]))
        except ShieldInputError as exc:
            raise fix(exc, "ego", "ego") from None
        zones: list[Zone] = []
        lanes: list[Lane] = []
        for z in np.flatnonzero(self.zone_mask[i]):
            zi = len(zones)
            try:
                zones.append(
                    Zone(
                        f(self.zone_enter[i, z]),
                        f(self.zone_exit[i, z]),
                        int(z),
                        opt(self.zone_length_on_lane[i, z]),
                    )
                )
            except ShieldInputError as exc:
                raise fix(exc, f"zones[{zi}]", "zone") from None
            tracks: list[Track] = []
            assert self.track_d is not None and self.track_v is not None
            assert self.track_sigma_d is not None and self.track_sigma_v is not None
            assert self.track_length is not None
            for m in np.flatnonzero(self.track_mask[i, z]):
                bounds: tuple[float, float, float, float] | None = None
                if self.track_bounds is not None:
                    b = self.track_bounds[i, z, m]
                    if not np.isnan(b).all():
                        bounds = (f(b[0]), f(b[1]), f(b[2]), f(b[3]))
                try:
                    tracks.append(
                        Track(
                            f(self.track_d[i, z, m]),
                            f(self.track_v[i, z, m]),
                            f(self.track_sigma_d[i, z, m]),
                            f(self.track_sigma_v[i, z, m]),
                            opt(self.track_length[i, z, m]),
                            bounds=bounds,
                        )
                    )
                except ShieldInputError as exc:
                    raise fix(exc, f"lanes[{zi}].tracks[{len(tracks)}]", "track") from None
            try:
                lanes.append(
                    Lane(int(z), f(self.lane_v_max[i, z]), f(self.lane_visible_until[i, z]), tuple(tracks))
                )
            except ShieldInputError as exc:
                raise fix(exc, f"lanes[{zi}]", "lane") from None
        front = None
        if self.front_mask[i]:
            assert self.front_gap is not None and self.front_v is not None
            assert self.front_sigma_d is not None and self.front_sigma_v is not None
            try:
                front = FrontVehicle(
                    f(self.front_gap[i]),
                    f(self.front_v[i]),
                    f(self.front_sigma_d[i]),
                    f(self.front_sigma_v[i]),
                )
            except ShieldInputError as exc:
                raise fix(exc, "front", "front") from None
        try:
            scene = Scene(ego, tuple(zones), tuple(lanes), front)
        except ShieldInputError as exc:  # pragma: no cover - the layout cannot produce these
            raise ShieldInputError(exc.field, exc.message, row=i) from None
        if config is not None:
            try:
                validate_scene(scene, config)
            except ShieldInputError as exc:
                raise ShieldInputError(exc.field, exc.message, row=i) from None
        return scene

    def _raise_row(self, i: int, config: Config | None) -> None:
        self._build(i, config)
        raise AssertionError(f"row {i} flagged invalid but builds (a batch validation bug)")

    def validate(self, config: Config | None = None) -> None:
        """Raise ``ShieldInputError(field, message, row=i)`` for the first row that
        ``validate_scene(self.scene(i), config)`` rejects (the constructors' rules were
        checked on construction)."""
        bad = _bad_rows(self, config)
        if bad.any():
            self._raise_row(int(np.argmax(bad)), config)


def _bad_rows(b: BatchScenes, config: Config | None) -> BArr:
    """Rows the scalar constructors reject (``config is None``), or, with a config, rows
    ``validate_scene`` rejects (the construction-time rules already hold: the arrays are
    read-only copies checked on construction). The rules are the scalar API's own
    declarations, applied to arrays: ``shield.types.field_ok`` (every field's range, from
    ``FIELDS`` / ``LIMITS``), ``ego_ok`` and ``speed_box_ok``."""
    assert b.track_d is not None and b.track_v is not None and b.track_mask is not None
    assert b.track_sigma_d is not None and b.track_sigma_v is not None
    assert b.track_length is not None and b.front_mask is not None
    assert b.front_gap is not None and b.front_v is not None
    assert b.front_sigma_d is not None and b.front_sigma_v is not None
    zm = b.zone_mask
    fm = b.front_mask
    nt = b.max_tracks
    # flat indices of the present tracks (in a present zone)
    idx = np.flatnonzero(b.track_mask & zm[:, :, None]) if nt else np.zeros(0, dtype=np.intp)
    row_of = idx // max(1, b.max_zones * nt)

    def tr(x: FArr) -> FArr:
        out: FArr = x.reshape(-1)[idx]
        return out

    has_box = None
    cols: list[FArr] = []
    if b.track_bounds is not None and idx.size:
        flat = b.track_bounds.reshape(-1)
        if config is not None:  # valid rows: a box is present iff its first bound is not NaN
            has_box = ~np.isnan(flat[idx * 4])
        else:
            cols = [flat[idx * 4 + c] for c in range(4)]
            has_box = ~(np.isnan(cols[0]) & np.isnan(cols[1]) & np.isnan(cols[2]) & np.isnan(cols[3]))
    with np.errstate(invalid="ignore", over="ignore"):
        if config is not None:
            bad = ~ego_ok(b.ego_v, b.ego_a, config)
            vbad = ~speed_box_ok(tr(b.track_v), tr(b.track_sigma_v), config.k)
            if has_box is not None:
                vbad &= ~has_box
            if vbad.any():
                bad[row_of[vbad]] = True
            bad |= fm & ~speed_box_ok(b.front_v, b.front_sigma_v, config.k)
            out: BArr = np.asarray(bad, dtype=bool)
            return out
        bad = ~field_ok(b.ego_v, "ego.v") | ~field_ok(b.ego_a, "ego.a")
        zbad = (
            ~field_ok(b.zone_enter, "zone.enter")
            | ~field_ok(b.zone_exit, "zone.exit")
            | ~(b.zone_exit > b.zone_enter)
            | ~field_ok(b.zone_length_on_lane, "zone.length_on_lane")
            | ~field_ok(b.lane_v_max, "lane.v_max")
            | ~field_ok(b.lane_visible_until, "lane.visible_until")
        )
        bad |= (zm & zbad).any(axis=1)
        if idx.size:
            tbad = (
                ~field_ok(tr(b.track_d), "track.d")
                | ~field_ok(tr(b.track_v), "track.v")
                | ~field_ok(tr(b.track_sigma_d), "track.sigma_d")
                | ~field_ok(tr(b.track_sigma_v), "track.sigma_v")
                | ~field_ok(tr(b.track_length), "track.length")
            )
            if has_box is not None:
                c0, c1, c2, c3 = cols
                box_ok = field_ok(c0, "bounds.x") & field_ok(c1, "bounds.x")
                box_ok &= field_ok(c2, "bounds.v_lo") & field_ok(c3, "bounds.v_hi")
                tbad |= has_box & (~box_ok | (c1 < c0) | (c3 < c2))
            if tbad.any():
                bad[row_of[tbad]] = True
        fbad = (
            ~field_ok(b.front_gap, "front.gap")
            | ~field_ok(b.front_v, "front.v")
            | ~field_ok(b.front_sigma_d, "front.sigma_d")
            | ~field_ok(b.front_sigma_v, "front.sigma_v")
        )
        bad |= fm & fbad
    out = np.asarray(bad, dtype=bool)
    return out
