"""Vectorised batch API: PSA masks of N scenes of one shape at once (for RL training).

``safe_action_masks(batch, config)[i, j]`` is **exactly** ``safe_action_mask(batch.scene(i),
config)[j]`` of :mod:`shield.verifier`, on every row: the batch API accelerates the scalar
verifier, it is never a second opinion. Only numpy is used.

How exactness is kept (DESIGN.md, "Soundness", item 4):

* The ego dynamics are :func:`shield.dynamics.run` vectorised operation by operation (same
  IEEE operations in the same order, including the reading of subnormal values as 0), so the
  predicted states and the maneuver segments are the scalar code's, bit for bit; one-phase
  steps (no event in the step, standing, pinned at ``v_max``, held at an acceleration bound)
  take a direct path with the same operations.
* Everything else (arrival bounds, stopping distances, clearing times, the smallest front
  gap) is computed in plain floating point from the formulas the scalar code evaluates with
  outward rounding; both agree to ~1e-13 relative. A verdict is taken from the vectorised path
  only where every margin it depends on clears its threshold by a band (``_REL = 1e-9``
  relative to the magnitudes involved, plus the conditioning of the roots); a (row, action)
  whose margin falls inside a band, whose arrival bound hinges on a "surely left the zone"
  decision too close to call, whose leave step count ``ceil((t_last - dt) / dt)`` is too close
  to an integer, or whose front check could exhaust the scalar branch-and-bound budget is
  re-decided by the scalar ``safe_action_mask`` of ``batch.scene(i)`` (for the undecided
  actions only). The verdicts are therefore the scalar ones by construction; on random
  batches the scalar path is taken for well under 1% of the rows (``stats``).
* The front check. The scalar calls a maneuver front-safe when a lower bound of the gap
  ``g = x_front - x_ego`` exceeds ``sg_d``: a quick bound (the front vehicle never goes back,
  the ego never passes its final position) or a branch and bound over the maneuver's pieces.
  Here: the quick bound in closed form; "not front-safe" is certified by the gap node at the
  end of the maneuver (at most the front vehicle's stopping point minus the ego's final
  position); otherwise the exact minimum of ``g`` on each polynomial piece (ends and roots of
  ``g'``) decides, and from the piece minima the number of nodes the scalar branch and bound
  can need is bounded (``g'' <= -a_min``): rows that might exhaust its budget take the scalar
  path.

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
enter``, ...), and :func:`safe_action_masks` for the first row ``validate_scene`` rejects
under its config (``ego.v > v_max``, ``v + k sigma_v < 0``, ...). The arrays are copied and
made read-only on construction, so a batch stays valid.

Work is organised for numpy: dense stages over all (row, action) pairs, zone-major layouts so
that reductions over zones are whole-array operations, arrival bounds only for the scenes whose
verdict reads them, and the rare paths (zones left during the step, the full front analysis)
once over the rows that need them.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from .dynamics import _SMALL_DISC
from .errors import ShieldInputError
from .types import (
    DEFAULT_CONFIG,
    MAX_ACCEL,
    MAX_DISTANCE,
    MAX_SPEED,
    MIN_RATE,
    Config,
    Ego,
    FrontVehicle,
    Lane,
    Scene,
    Track,
    Zone,
    validate_scene,
)
from .verifier import _MAX_FRONT_NODES, _MIN_FRONT_WIDTH, POSITION_SLACK, safe_action_mask

FArr = npt.NDArray[np.float64]
BArr = npt.NDArray[np.bool_]
IArr = npt.NDArray[np.intp]

_INF = math.inf
_MAXF = sys.float_info.max  # = math.nextafter(inf, 0): the scalar's arrival time of no ghost
_REL = 1e-9  # decision band, relative to the magnitudes a margin is computed from
_MAX_PHASES = 16  # as in shield.dynamics
_TINY = sys.float_info.min  # as in shield.dynamics: subnormal speeds/accelerations read as 0
# nodes the scalar front branch and bound may use, with a margin (more: the scalar path)
_FRONT_BUDGET = int(_MAX_FRONT_NODES * 0.95) - 8

__all__ = ["BatchScenes", "safe_action_masks"]


# ----------------------------------------------------------------------------------------
# The batch container.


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
    read-only copies checked on construction)."""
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
            k = config.k
            bad = ~(b.ego_v <= config.v_max) | ~((config.a_min <= b.ego_a) & (b.ego_a <= config.a_max))
            vbad = tr(b.track_v) + k * tr(b.track_sigma_v) < 0
            if has_box is not None:
                vbad &= ~has_box
            if vbad.any():
                bad[row_of[vbad]] = True
            bad |= fm & (b.front_v + k * b.front_sigma_v < 0)
            out: BArr = np.asarray(bad, dtype=bool)
            return out
        # the magnitude limits of shield.types (NaN and infinities fail them too)
        def dist(x: FArr) -> BArr:
            r: BArr = np.abs(x) <= MAX_DISTANCE
            return r

        def speed(x: FArr) -> BArr:
            r: BArr = np.abs(x) <= MAX_SPEED
            return r

        bad = ~speed(b.ego_v) | (b.ego_v < 0) | ~(np.abs(b.ego_a) <= MAX_ACCEL)
        lol = b.zone_length_on_lane
        vis = b.lane_visible_until
        zbad = (
            ~dist(b.zone_enter)
            | ~dist(b.zone_exit)
            | ~(b.zone_exit > b.zone_enter)
            | (~np.isnan(lol) & (~dist(lol) | (lol <= 0)))
            | ~((b.lane_v_max >= MIN_RATE) & (b.lane_v_max <= MAX_SPEED))
            | ~(dist(vis) | (vis == _INF))
        )
        bad |= (zm & zbad).any(axis=1)
        if idx.size:
            ln = tr(b.track_length)
            sd = tr(b.track_sigma_d)
            sv = tr(b.track_sigma_v)
            tbad = (
                ~dist(tr(b.track_d))
                | ~speed(tr(b.track_v))
                | ~dist(sd)
                | (sd < 0)
                | ~speed(sv)
                | (sv < 0)
                | (~np.isnan(ln) & (~dist(ln) | (ln <= 0)))
            )
            if has_box is not None:
                c0, c1, c2, c3 = cols
                box_bad = ~(dist(c0) & dist(c1) & speed(c2) & speed(c3)) | (c1 < c0) | (c3 < c2) | (c3 < 0)
                tbad |= has_box & box_bad
            if tbad.any():
                bad[row_of[tbad]] = True
        fbad = (
            ~dist(b.front_gap)
            | ~speed(b.front_v)
            | ~dist(b.front_sigma_d)
            | (b.front_sigma_d < 0)
            | ~speed(b.front_sigma_v)
            | (b.front_sigma_v < 0)
        )
        bad |= fm & fbad
    out = np.asarray(bad, dtype=bool)
    return out


# ----------------------------------------------------------------------------------------
# Vectorised ego dynamics: shield.dynamics.run, operation by operation.


class _Slot(NamedTuple):
    """One phase of a vectorised run for the rows ``rows`` (a Segment per row)."""

    rows: IArr
    t0: FArr
    t1: FArr
    s0: FArr
    v0: FArr
    a0: FArr
    j: FArr


def _fpr(p0: FArr, p1: FArr, p2: FArr) -> FArr:
    """Vectorised :func:`shield.dynamics.first_positive_root` (same operations)."""
    with np.errstate(all="ignore"):
        r_lin = -p0 / p1
        r_lin = np.where((p1 != 0.0) & (r_lin > 0.0), r_lin, _INF)
        r_zero = -p1 / p2
        r_zero = np.where(r_zero > 0.0, r_zero, _INF)
        disc = p1 * p1 - 4.0 * p2 * p0
        # the scalar's rescue of underflowing discriminants, by the same power of two
        e = np.frexp(np.maximum(np.maximum(np.abs(p0), np.abs(p1)), np.abs(p2)))[1]
        rescue = (disc < _SMALL_DISC) & (e < 0)
        if rescue.any():
            p0 = np.where(rescue, np.ldexp(p0, -e), p0)
            p1 = np.where(rescue, np.ldexp(p1, -e), p1)
            p2 = np.where(rescue, np.ldexp(p2, -e), p2)
            disc = np.where(rescue, p1 * p1 - 4.0 * p2 * p0, disc)
        q = -0.5 * (p1 + np.copysign(np.sqrt(disc), p1))
        r1 = q / p2
        best = np.where((r1 > 0.0) & (r1 < _INF), r1, _INF)
        r2 = p0 / q
        best = np.where((q != 0.0) & (r2 > 0.0) & (r2 < best), r2, best)
        best = np.where(disc < 0.0, _INF, best)
        out: FArr = np.where(p2 == 0.0, r_lin, np.where(p0 == 0.0, r_zero, best))
    return out


def _speed_events(v: FArr, a: FArr, jk: FArr, horizon: FArr, v_max: float) -> tuple[FArr, FArr]:
    """``first_positive_root(v, a, jk/2)`` (speed reaches 0) and
    ``first_positive_root(v - v_max, a, jk/2)`` (speed reaches ``v_max``), computed exactly
    (same operations as the scalar) for the rows where that root can come before
    ``horizon`` = min(tau_a, remaining time); elsewhere ``inf``. That is exact for the phase
    machine: a root beyond the horizon never wins the ``min`` and never equals it.

    A row is skipped only when its speed stays, over ``[0, 1.001 horizon]``, away from 0 and
    from ``v_max`` by ``1e-6`` of the speed scale (far beyond the float error of the roots,
    ~1e-8 relative even at a near-double root)."""
    n = v.shape[0]
    t0 = np.full(n, _INF)
    tm = np.full(n, _INF)
    with np.errstate(all="ignore"):
        h = horizon * 1.001 + 1e-9
        v_end = v + h * (a + 0.5 * jk * h)
        tv = -a / jk
        inner = (jk != 0.0) & (tv > 0.0) & (tv < h)
        v_vert = np.where(inner, v - a * a / (2.0 * jk), v)
        lo = np.minimum(np.minimum(v, v_end), v_vert)
        hi = np.maximum(np.maximum(v, v_end), v_vert)
        margin = 1e-6 * (1.0 + v + np.abs(a) * h + np.abs(jk) * h * h)
        unsure = ~np.isfinite(margin) | ~np.isfinite(lo) | ~np.isfinite(hi)
        need0 = (lo <= margin) | unsure
        needm = (hi >= v_max - margin) | unsure
    if need0.any():
        i = np.flatnonzero(need0)
        t0[i] = _fpr(v[i], a[i], 0.5 * jk[i])
    if needm.any():
        i = np.flatnonzero(needm)
        tm[i] = _fpr(v[i] - v_max, a[i], 0.5 * jk[i])
    return t0, tm


def _free_step(v: FArr, a: FArr, jk: float, cfg: Config) -> tuple[BArr, FArr, FArr, FArr]:
    """One free phase of ``run`` over the whole step with the Python-float jerk ``jk``: the
    rows where no event can come first (``ok``), and ``s, v, a`` after the step (the scalar
    code's operations; only meaningful where ``ok``)."""
    dt, v_max, a_max, a_min = cfg.dt, cfg.v_max, cfg.a_max, cfg.a_min
    h = dt * 1.001 + 1e-9
    if jk > 0.0:
        ok = (a_max - a) / jk > dt  # the acceleration bound is not reached
    elif jk < 0.0:
        ok = (a_min - a) / jk > dt
    else:
        ok = np.ones(v.shape, dtype=bool)
    # no speed event (0 or v_max) within 1.001 dt, by a margin (see _speed_events)
    v_end = v + h * (a + 0.5 * jk * h)
    lo = np.minimum(v, v_end)
    hi = np.maximum(v, v_end)
    if jk != 0.0:
        tv = -a / jk
        inner = (tv > 0.0) & (tv < h)
        if inner.any():
            v_vert = np.where(inner, v - a * a / (2.0 * jk), v)
            lo = np.minimum(lo, v_vert)
            hi = np.maximum(hi, v_vert)
    margin = 1e-6 * (1.0 + v + np.abs(a) * h + abs(jk) * h * h)
    # at v = 0 (resp. v_max) run's root is first_positive_root's p0 == 0 branch, -a / (jk/2):
    # computed exactly here instead of by the margin
    if jk != 0.0:
        r_edge = -a / (0.5 * jk)
        edge_ok = ~(r_edge > 0.0) | (r_edge > dt)
    else:
        edge_ok = np.ones(v.shape, dtype=bool)
    ok &= np.where(v <= 0.0, edge_ok, lo > margin)
    ok &= np.where(v >= v_max, edge_ok, hi < v_max - margin)
    s = 0.0 + dt * (v + dt * (0.5 * a + dt * jk / 6.0))
    v_new = np.minimum(np.maximum(v + dt * (a + 0.5 * jk * dt), 0.0), v_max)
    a_new = np.minimum(np.maximum(a + jk * dt, a_min), a_max)
    a_new = np.where((a_new > -_TINY) & (a_new < _TINY), 0.0, a_new)
    return ok, s, v_new, a_new


def _step(v: FArr, a: FArr, acts: Sequence[float], cfg: Config) -> tuple[FArr, FArr, FArr]:
    """``run(v, a, j, cfg.dt, cfg)`` for every row and every action ``j``: (n, A) arrays of
    ``s, v, a``, bit for bit.

    With the jerk a Python float, the one-phase steps are computed directly with the scalar
    code's operations: standing (``v = 0``, ``a <= 0``, ``j <= 0``); pinned at ``v_max``
    with the acceleration bound not reached in the step; a free phase (or a hold at an
    acceleration bound) that meets no event in the step. The other rows go through
    :func:`_run`."""
    dt, v_max, a_max, a_min = cfg.dt, cfg.v_max, cfg.a_max, cfg.a_min
    n = v.shape[0]
    na = len(acts)
    s1 = np.empty((n, na))
    v1 = np.empty((n, na))
    a1 = np.empty((n, na))
    with np.errstate(all="ignore"):
        # run's input normalisation: subnormal speeds and accelerations read as 0
        low = v < _TINY
        v = np.where(low, 0.0, v)
        a = np.where((low & (a < 0.0)) | ((a > -_TINY) & (a < _TINY)), 0.0, a)
        v = np.minimum(v, v_max)
        at_zero = (v <= 0.0) & (a <= 0.0)
        at_vmax = v >= v_max
        slow: list[IArr] = []
        for c, j in enumerate(acts):
            j = float(j)
            ok, s1[:, c], v1[:, c], a1[:, c] = _free_step(v, a, j, cfg)
            # standing
            standing = at_zero if j <= 0.0 else np.zeros(n, dtype=bool)
            # pinned at v_max: v held, a follows the jerk (run's pinned phase over the step)
            pinned = at_vmax & ((a > 0.0) | ((a == 0.0) & (j > 0.0)))
            # free with a held at the bound it reached: jerk 0 from the bound
            held = (a >= a_max) if j > 0.0 else ((a <= a_min) if j < 0.0 else np.zeros(n, dtype=bool))
            held &= ~standing & ~pinned
            ok &= ~standing & ~pinned & ~held
            if standing.any():
                i = np.flatnonzero(standing)
                s1[i, c] = 0.0
                v1[i, c] = 0.0
                a1[i, c] = 0.0
            if pinned.any():
                i = np.flatnonzero(pinned)
                pa = a[i]
                if j > 0.0:
                    below = pa < a_max
                    tau = np.where(below, (a_max - pa) / j, _INF)
                    rate = np.where(below, j, 0.0)
                elif j < 0.0:
                    tau = pa / -j
                    rate = np.full(i.size, j)
                else:
                    tau = np.full(i.size, _INF)
                    rate = np.zeros(i.size)
                quiet = tau > dt  # the phase outlasts the step
                s1[i, c] = 0.0 + v_max * dt
                v1[i, c] = v_max
                a1[i, c] = np.minimum(np.maximum(pa + rate * dt, a_min), a_max)
                ok[i[quiet]] = True
            if held.any():
                i = np.flatnonzero(held)
                bound = a_max if j > 0.0 else a_min
                hok, hs, hv, ha = _free_step(v[i], np.full(i.size, bound), 0.0, cfg)
                s1[i, c], v1[i, c], a1[i, c] = hs, hv, ha
                ok[i[hok]] = True
            ok |= standing
            slow.append(np.flatnonzero(~ok))
        rows = np.concatenate(slow)
        if rows.size:
            cols = np.concatenate([np.full(x.size, c) for c, x in enumerate(slow)])
            jerks = np.asarray(acts, dtype=np.float64)[cols]
            s1[rows, cols], v1[rows, cols], a1[rows, cols], _ = _run(v[rows], a[rows], jerks, dt, cfg)
    return s1, v1, a1


def _as(x: Any, n: int) -> FArr:
    arr: FArr = np.array(np.broadcast_to(np.asarray(x, dtype=np.float64), (n,)))
    return arr


def _sel(idx: Any, *xs: FArr) -> list[FArr]:
    return [x[idx] for x in xs]


def _run(
    v: FArr,
    a: FArr,
    jerk: Any,
    duration: Any,
    cfg: Config,
    t_start: Any = 0.0,
    s_start: Any = 0.0,
    record: bool = False,
) -> tuple[FArr, FArr, FArr, list[_Slot]]:
    """Vectorised :func:`shield.dynamics.run`: final ``(s, v, a)`` per row and, with
    ``record``, the segments phase by phase (``_Slot`` per phase, rows that have it)."""
    n = v.shape[0]
    v_max, a_max, a_min = cfg.v_max, cfg.a_max, cfg.a_min
    v = np.array(v, dtype=np.float64)
    a = np.array(a, dtype=np.float64)
    low = v < _TINY  # subnormal speeds and accelerations read as 0 (as in run)
    if low.any():
        v[low] = 0.0
        a[low & (a < 0.0)] = 0.0
    a[(a > -_TINY) & (a < _TINY)] = 0.0
    np.minimum(v, v_max, out=v)
    jerk = _as(jerk, n)
    dur = _as(duration, n)
    ts = _as(t_start, n)
    s = _as(s_start, n)
    t = np.zeros(n)
    rows: IArr = np.arange(n)
    out_s = np.empty(n)
    out_v = np.empty(n)
    out_a = np.empty(n)
    slots: list[_Slot] = []
    zeros = np.zeros(n)
    with np.errstate(all="ignore"):
        for _ in range(_MAX_PHASES):
            if rows.size == 0:
                break
            stop = t >= dur
            standing = (v <= 0.0) & (a <= 0.0) & (jerk <= 0.0)
            if standing.any():
                st = standing & ~stop
                if record and st.any():
                    m = int(st.sum())
                    slots.append(
                        _Slot(
                            rows[st], ts[st] + t[st], ts[st] + dur[st], s[st], zeros[:m], zeros[:m], zeros[:m]
                        )
                    )
                v = np.where(st, 0.0, v)
                a = np.where(st, 0.0, a)
                stop = stop | st
            if stop.any():
                out_s[rows[stop]] = s[stop]
                out_v[rows[stop]] = v[stop]
                out_a[rows[stop]] = a[stop]
                keep = ~stop
                rows = rows[keep]
                v, a, s, t, jerk, dur, ts = _sel(keep, v, a, s, t, jerk, dur, ts)
                if rows.size == 0:
                    break
            rem = dur - t
            pinned = (v >= v_max) & ((a > 0.0) | ((a == 0.0) & (jerk > 0.0)))
            if pinned.any():
                pi = np.flatnonzero(pinned)
                fi = np.flatnonzero(~pinned)
                # ---- pinned at v_max: v held, the acceleration state follows the jerk
                pa, pj, pr, pt, ps, pts = a[pi], jerk[pi], rem[pi], t[pi], s[pi], ts[pi]
                jp = pj > 0.0
                jn = pj < 0.0
                below = pa < a_max
                tau = np.where(jp, np.where(below, (a_max - pa) / pj, _INF), np.where(jn, pa / -pj, _INF))
                rate = np.where(jp & below, pj, np.where(jn, pj, 0.0))
                target = np.where(jp, np.where(below, a_max, pa), np.where(jn, 0.0, pa))
                step = np.where(tau < pr, tau, pr)
                if record:
                    m = pi.size
                    slots.append(
                        _Slot(
                            rows[pi], pts + pt, pts + pt + step, ps, np.full(m, v_max), zeros[:m], zeros[:m]
                        )
                    )
                ps = ps + v_max * step
                pt = pt + step
                pa = np.where(
                    step == tau, target, np.minimum(np.maximum(pa + rate * step, a_min), a_max)
                )
                p_rows = rows[pi]
                p_state = [np.full(pi.size, v_max), pa, ps, pt, pj, dur[pi], pts]
                rows = rows[fi]
                v, a, s, t, jerk, dur, ts, rem = _sel(fi, v, a, s, t, jerk, dur, ts, rem)
            else:
                p_state = None
            if rows.size:
                # ---- free motion with the jerk, unless a is held at a bound it reached
                jk = jerk
                hold_hi = (jk > 0.0) & (a >= a_max)
                hold_lo = (jk < 0.0) & (a <= a_min)
                held = hold_hi | hold_lo
                if held.any():
                    a = np.where(hold_hi, a_max, np.where(hold_lo, a_min, a))
                    jk = np.where(held, 0.0, jk)
                tau_a = np.where(jk > 0.0, (a_max - a) / jk, np.where(jk < 0.0, (a_min - a) / jk, _INF))
                tau_0, tau_m = _speed_events(v, a, jk, np.minimum(tau_a, rem), v_max)
                tau = np.minimum(np.minimum(tau_a, tau_0), tau_m)
                step = np.where(tau < rem, tau, rem)
                if record:
                    slots.append(_Slot(rows, ts + t, ts + t + step, s, v, a, jk))
                forever = (tau == _INF) & (rem == _INF)  # no event ever (as in run)
                if forever.any():
                    fi2 = np.flatnonzero(forever)
                    rf = rows[fi2]
                    moving = (v[fi2] > 0.0) | (a[fi2] > 0.0) | (jk[fi2] > 0.0)
                    out_s[rf] = np.where(moving, _INF, s[fi2])
                    out_v[rf] = v[fi2]
                    out_a[rf] = a[fi2]
                    ci = np.flatnonzero(~forever)
                    rows = rows[ci]
                    v, a, s, t, jerk, dur, ts, jk, tau, tau_0, tau_m, tau_a, step, rem = _sel(
                        ci, v, a, s, t, jerk, dur, ts, jk, tau, tau_0, tau_m, tau_a, step, rem
                    )
                s = s + step * (v + step * (0.5 * a + step * jk / 6.0))
                v_new = v + step * (a + 0.5 * jk * step)
                a_new = a + jk * step
                t = t + step
                ended = step < tau
                if ended.any():
                    ei = np.flatnonzero(ended)
                    ri = rows[ei]
                    out_s[ri] = s[ei]
                    ve = np.minimum(np.maximum(v_new[ei], 0.0), v_max)
                    ae = np.minimum(np.maximum(a_new[ei], a_min), a_max)
                    out_v[ri] = np.where(ve < _TINY, 0.0, ve)
                    out_a[ri] = np.where((ae > -_TINY) & (ae < _TINY), 0.0, ae)
                    ci = np.flatnonzero(~ended)
                    rows = rows[ci]
                    s, t, jerk, dur, ts = _sel(ci, s, t, jerk, dur, ts)
                    v_new, a_new, jk, tau, tau_0, tau_m, tau_a = _sel(
                        ci, v_new, a_new, jk, tau, tau_0, tau_m, tau_a
                    )
                if rows.size:
                    e0 = tau == tau_0
                    em = ~e0 & (tau == tau_m)
                    v = np.where(
                        e0, 0.0, np.where(em, v_max, np.minimum(np.maximum(v_new, 0.0), v_max))
                    )
                    a = np.where(
                        e0,
                        0.0,
                        np.where(
                            em,
                            np.where(tau == tau_a, a_max, np.maximum(a_new, 0.0)),
                            np.where(jk > 0.0, a_max, a_min),
                        ),
                    )
                else:
                    v = v_new
                    a = a_new
            if p_state is not None:
                rows = np.concatenate((p_rows, rows))
                v, a, s, t, jerk, dur, ts = [
                    np.concatenate((p, q))
                    for p, q in zip(p_state, (v, a, s, t, jerk, dur, ts), strict=True)
                ]
        else:
            if rows.size:
                raise AssertionError("ego dynamics: too many phases (a logic error, please report)")
    return out_s, out_v, out_a, slots


# ----------------------------------------------------------------------------------------
# Closed forms in plain floating point (the scalar code computes them rounded outward).


def _stop_distance(v: FArr, a: FArr, cfg: Config) -> FArr:
    """Stopping distance [m] of the emergency stop (``kinematics.stopping_distance`` without
    outward rounding; the same real-valued formula)."""
    J = cfg.j_emg
    with np.errstate(all="ignore"):
        pos = a > 0.0
        out: FArr = _ramp_stop(v, np.minimum(a, 0.0), cfg)
        if pos.any():
            i = np.flatnonzero(pos)
            vp, ap = v[i], a[i]
            peak = vp + ap * ap / (2.0 * J)
            capped = peak > cfg.v_max
            a1 = np.sqrt(np.maximum(ap * ap - 2.0 * J * (cfg.v_max - vp), 0.0))
            a1 = np.minimum(a1, ap)
            da = ap - a1
            rise_c = (vp * da + da * da * (2.0 * ap + a1) / (6.0 * J)) / J + cfg.v_max * a1 / J
            rise_u = vp * ap / J + ap * ap * ap / (3.0 * J * J)
            v_r = np.where(capped, cfg.v_max, peak)
            rise = np.where(capped, rise_c, rise_u)
            out[i] = rise + _ramp_stop(v_r, np.zeros(i.size), cfg)
    return out


def _ramp_stop(v: FArr, a: FArr, cfg: Config) -> FArr:
    """``kinematics._ramp_stop_distance`` without outward rounding (``v >= 0``, ``a <= 0``)."""
    J = cfg.j_emg
    A = cfg.a_min
    delta = a - A
    v1 = v - delta * (-(a + A)) / (2.0 * J)
    vv = np.maximum(v1, 0.0)
    hold = delta / J * (vv + delta * (-a - 2.0 * A) / (6.0 * J)) + vv * vv / (-2.0 * A)
    r = np.sqrt(a * a + 2.0 * J * v)
    apr = 2.0 * J * v / (r - a)  # = a + r, without cancellation
    ramp = apr * apr * (2.0 * r - a) / (6.0 * J * J)
    out: FArr = np.where(v <= 0.0, 0.0, np.where(v1 > 0.0, hold, ramp))
    return out


def _ghost_arrivals(b: BatchScenes, zm: BArr) -> FArr:
    """Arrival bound [s] of each lane's ghost (N, Z), ``inf`` for zones that do not count
    (``ghost_arrival``; no ghost: the scalar's ``nextafter(inf, 0)``)."""
    with np.errstate(all="ignore"):
        vis = b.lane_visible_until
        ghost = np.where(vis <= 0.0, 0.0, np.where(np.isinf(vis), _MAXF, vis / b.lane_v_max))
        out: FArr = np.where(zm, ghost, _INF)
    return out


def _track_arrivals(b: BatchScenes, cfg: Config, idx: IArr) -> tuple[IArr, FArr, BArr]:
    """Earliest worst-case arrival [s] of the tracks at flat indices ``idx`` of (N, Z, T)
    (``verifier.zone_arrival`` without outward rounding; ``inf`` for a track that has surely
    left its zone), their flat zone indices, and whether the "surely left" decision is too
    close to call (such rows go to the scalar path)."""
    assert b.track_d is not None and b.track_v is not None and b.track_length is not None
    assert b.track_sigma_d is not None and b.track_sigma_v is not None
    nt = b.max_tracks
    with np.errstate(all="ignore"):
        zi = idx // nt
        k = cfg.k
        d = b.track_d.reshape(-1)[idx]
        kd = k * b.track_sigma_d.reshape(-1)[idx]
        d_lo = d - kd
        d_hi = d + kd
        v_hi = b.track_v.reshape(-1)[idx] + k * b.track_sigma_v.reshape(-1)[idx]
        if b.track_bounds is not None:
            # a valid row's box is present iff its first bound is not NaN
            flat = b.track_bounds.reshape(-1)
            box_lo = flat[idx * 4]
            box = ~np.isnan(box_lo)
            if box.any():
                bi = np.flatnonzero(box)
                fb = idx[bi] * 4
                d_lo[bi] = box_lo[bi]
                d_hi[bi] = flat[fb + 1]
                v_hi[bi] = flat[fb + 3]
        reach = -(b.zone_length_on_lane.reshape(-1)[zi] + b.track_length.reshape(-1)[idx])
        left = d_hi < reach  # "surely left the zone": ignored (False when a length is None)
        close = np.abs(d_hi - reach) <= _REL * (1.0 + np.abs(d_hi) + np.abs(reach))
        lane_v = b.lane_v_max.reshape(-1)[zi]
        v_cap = np.where(lane_v > v_hi, lane_v, v_hi)
        A = cfg.other_a_max
        dv = v_cap - v_hi
        d_cap = dv * (v_cap + v_hi) / (2.0 * A)
        t_cap = d_lo / v_cap + dv * dv / (2.0 * A * v_cap)
        t_acc = 2.0 * d_lo / (v_hi + np.sqrt(v_hi * v_hi + 2.0 * A * d_lo))
        arr = np.where(d_lo > d_cap, t_cap, t_acc)
        arr = np.where(v_hi >= v_cap, d_lo / v_cap, arr)
        arr = np.where(d_lo <= 0.0, 0.0, arr)
        arr = np.where(left, _INF, arr)
    return zi, arr, close


class _Arrivals:
    """Arrival bounds per (scene, zone slot), computed on demand for the scenes whose
    verdict reads them."""

    def __init__(self, b: BatchScenes, cfg: Config, zm: BArr) -> None:
        assert b.track_mask is not None
        self.b, self.cfg = b, cfg
        self.nz = b.max_zones
        self.flat = _ghost_arrivals(b, zm).reshape(-1)
        nt = b.max_tracks
        present = b.track_mask & zm[:, :, None] if nt else np.zeros((b.n, self.nz, 0), dtype=bool)
        self.tracks = np.flatnonzero(present)
        self.per_row = max(1, self.nz * nt)
        self.done = np.zeros(b.n, dtype=bool)
        self.unsure = np.zeros(b.n, dtype=bool)

    def need(self, rows: BArr) -> None:
        todo = rows & ~self.done
        if not todo.any() or self.tracks.size == 0:
            self.done |= todo
            return
        sel = self.tracks[todo[self.tracks // self.per_row]]
        for p in _pieces(sel):
            zi, arr, close = _track_arrivals(self.b, self.cfg, p)
            np.minimum.at(self.flat, zi, arr)
            if close.any():
                self.unsure[zi[close] // self.nz] = True
        self.done |= todo

    def of(self, rows: IArr) -> FArr:
        """(Z, len(rows)) arrival bounds of the scenes ``rows`` (computed before)."""
        out: FArr = self.flat[rows[None, :] * self.nz + np.arange(self.nz)[:, None]]
        return out


def _pos(s0: FArr, v0: FArr, a0: FArr, j: FArr | float, tau: FArr) -> FArr:
    out: FArr = s0 + tau * (v0 + tau * (0.5 * a0 + tau * j / 6.0))
    return out


_NEWTON_STEPS = 4


def _solve_segment(
    s0: FArr, v0: FArr, a0: FArr, j: FArr, length: FArr, goal: FArr
) -> tuple[FArr, FArr]:
    """First ``tau`` in ``[0, length]`` with ``s0 + tau (v0 + tau (a0/2 + tau j/6)) = goal``
    (the position is nondecreasing and reaches ``goal`` by ``length``), and an error
    allowance [s] for it.

    The bracket is first cut at the inflection ``tau = -a0/j``, so that the position is
    convex or concave on it; from the chord's root, Newton then converges monotonically
    (after at most one overshoot) and quadratically."""
    n = s0.shape[0]
    with np.errstate(all="ignore"):
        lin = (j == 0.0) & (a0 == 0.0)
        tau = (goal - s0) / v0
        err = np.zeros(n)
        nl = np.flatnonzero(~lin)
        if nl.size:
            S, V, A, Jk, L, G = s0[nl], v0[nl], a0[nl], j[nl], length[nl], goal[nl]
            ti = np.where(Jk != 0.0, -A / Jk, np.where(A >= 0.0, 0.0, L))
            ti = np.minimum(np.maximum(ti, 0.0), L)
            left = _pos(S, V, A, Jk, ti) >= G
            lo = np.where(left, 0.0, ti)
            hi = np.where(left, ti, L)
            f_lo = _pos(S, V, A, Jk, lo) - G
            f_hi = _pos(S, V, A, Jk, hi) - G
            x = lo + (hi - lo) * (-f_lo / (f_hi - f_lo))
            x = np.where(np.isfinite(x), np.minimum(np.maximum(x, lo), hi), hi)
            for _ in range(_NEWTON_STEPS):
                f = _pos(S, V, A, Jk, x) - G
                fp = V + x * (A + 0.5 * Jk * x)
                nx = x - f / fp
                x = np.where(np.isfinite(nx), np.minimum(np.maximum(nx, lo), hi), x)
            f = _pos(S, V, A, Jk, x) - G
            fp = V + x * (A + 0.5 * Jk * x)
            e = 2.0 * np.abs(f) / fp
            floor = 1e-12 * (1.0 + x) + 1e-13 * (1.0 + np.abs(G) + np.abs(S)) / fp
            slow = ~(e <= floor)
            if slow.any():  # rare: a root where the speed is nearly 0; iterate on
                si = np.flatnonzero(slow)
                xs, Ss, Vs, As_, Js, Gs, los, his, fl = (
                    y[si] for y in (x, S, V, A, Jk, G, lo, hi, floor)
                )
                es = e[si]
                for it in range(48):
                    f = _pos(Ss, Vs, As_, Js, xs) - Gs
                    fp = Vs + xs * (As_ + 0.5 * Js * xs)
                    nx = xs - f / fp
                    xs = np.where(np.isfinite(nx), np.minimum(np.maximum(nx, los), his), xs)
                    if it % 8 == 7:
                        f = _pos(Ss, Vs, As_, Js, xs) - Gs
                        fp = Vs + xs * (As_ + 0.5 * Js * xs)
                        es = 2.0 * np.abs(f) / fp
                        if (es <= fl).all():
                            break
                f = _pos(Ss, Vs, As_, Js, xs) - Gs
                fp = Vs + xs * (As_ + 0.5 * Js * xs)
                x[si] = xs
                e[si] = 2.0 * np.abs(f) / fp
            x = np.where(_pos(S, V, A, Jk, lo) >= G, lo, x)
            tau[nl] = x
            err[nl] = np.where(np.isnan(e), _INF, e)
        speed = v0 + tau * (a0 + 0.5 * j * tau)
        scale = 1.0 + np.abs(goal) + np.abs(s0)
        err = err + 1e-11 * (1.0 + np.abs(tau)) + 1e-14 * scale / speed
        err = np.where(np.isnan(err), _INF, err)
    return tau, err


def _reach(slots: list[_Slot], n: int, goal: FArr) -> tuple[FArr, FArr]:
    """Vectorised ``verifier._time_to_reach``: first time [s] each row's front reaches
    ``goal + POSITION_SLACK`` on the recorded segments (``goal``: (n, K), NaN = not
    wanted), ``inf`` if never; and an error allowance [s] of that time."""
    g = goal + POSITION_SLACK
    kk = g.shape[1]
    res = np.full((n, kk), _INF)
    err = np.zeros((n, kk))
    done = np.isnan(g)
    with np.errstate(all="ignore"):
        for sl in slots:
            if done.all():
                break
            length = sl.t1 - sl.t0
            end = _pos(sl.s0, sl.v0, sl.a0, sl.j, length)
            end = np.where(sl.t1 < _INF, end, np.where(sl.v0 > 0.0, _INF, sl.s0))
            G = g[sl.rows]
            hit = ~done[sl.rows] & (end[:, None] >= G)
            if not hit.any():
                continue
            r, c = np.nonzero(hit)
            rr = sl.rows[r]
            tau, e = _solve_segment(sl.s0[r], sl.v0[r], sl.a0[r], sl.j[r], length[r], G[r, c])
            res[rr, c] = sl.t0[r] + tau
            err[rr, c] = e
            done[rr, c] = True
    return res, err


def _leave_times(
    v1: FArr, a1: FArr, s1: FArr, t1: float, goal: FArr, cfg: Config
) -> tuple[FArr, FArr]:
    """Clearing times [s] under the emergency leave (jerk ``+j_emg`` from ``(v1, a1)`` at
    ``(t1, s1)``): the first time the front reaches ``goal + POSITION_SLACK`` (``goal``:
    (K, n), NaN = not wanted), with an error allowance. The leave profile in closed form:
    an optional ramp to standstill (from a braking state), a ramp of ``a`` to ``a_max`` (or
    until the limiter), a hold at ``a_max`` until ``v_max``, then ``v_max``: the phases
    ``shield.dynamics.run`` goes through."""
    J, vm, am = cfg.j_emg, cfg.v_max, cfg.a_max
    g = goal + POSITION_SLACK
    with np.errstate(all="ignore"):
        low = v1 < _TINY
        v = np.minimum(np.where(low, 0.0, v1), vm)
        a = np.where((low & (a1 < 0.0)) | ((a1 > -_TINY) & (a1 < _TINY)), 0.0, a1)
        pin0 = (v >= vm) & (a >= 0.0)
        dip = ~pin0 & (a < 0.0) & (v - a * a / (2.0 * J) <= 0.0) & (v > 0.0)
        tau0 = 2.0 * v / (-a + np.sqrt(np.maximum(a * a - 2.0 * J * v, 0.0)))
        tau0 = np.where(dip, tau0, 0.0)
        s_dip = s1 + tau0 * (v + tau0 * (0.5 * a + tau0 * J / 6.0))
        vr = np.where(dip, 0.0, v)
        ar = np.where(dip, 0.0, a)
        sr = np.where(dip, s_dip, s1)
        tr = t1 + tau0
        tau_a = np.maximum((am - ar) / J, 0.0)
        dvm = vm - vr
        root = np.sqrt(ar * ar + 2.0 * J * dvm)
        tau_m = np.where(ar > 0.0, 2.0 * dvm / (ar + root), (root - ar) / J)
        ramp = np.where(pin0, 0.0, np.minimum(tau_a, tau_m))
        s_ramp = sr + ramp * (vr + ramp * (0.5 * ar + ramp * J / 6.0))
        v_h = vr + ramp * (ar + 0.5 * J * ramp)
        hold = ~pin0 & (tau_a < tau_m)
        hold_len = np.where(hold, np.maximum(vm - v_h, 0.0) / am, 0.0)
        s_hold = s_ramp + hold_len * (v_h + 0.5 * am * hold_len)
        t_lin = tr + ramp + hold_len
        # per wanted (zone, row) pair: the linear piece by default, else an earlier piece
        res = np.full(g.shape, _INF)
        err = np.zeros(g.shape)
        c, r = np.nonzero(~np.isnan(g))
        gp = g[c, r]
        tp = t_lin[r] + (gp - s_hold[r]) / vm
        ep = 1e-11 * (1.0 + np.abs(tp)) + 1e-14 * (1.0 + np.abs(gp) + np.abs(s1[r])) / vm
        in_dip = dip[r] & (gp <= s_dip[r])
        in_ramp = ~in_dip & (ramp[r] > 0.0) & (gp <= s_ramp[r])
        in_hold = ~in_dip & ~in_ramp & hold[r] & (gp <= s_hold[r])
        for sel, kind in ((in_dip, 0), (in_ramp, 1)):
            if sel.any():
                q = np.flatnonzero(sel)
                rq = r[q]
                if kind == 0:
                    ss, vv, aa, ll, t0 = s1[rq], v[rq], a[rq], tau0[rq], np.full(q.size, t1)
                else:
                    ss, vv, aa, ll, t0 = sr[rq], vr[rq], ar[rq], ramp[rq], tr[rq]
                tau, e = _solve_segment(ss, vv, aa, np.full(q.size, J), ll, gp[q])
                tp[q] = t0 + tau
                ep[q] = e
        if in_hold.any():
            q = np.flatnonzero(in_hold)
            rq = r[q]
            d = gp[q] - s_ramp[rq]
            vh = v_h[rq]
            tau = 2.0 * d / (vh + np.sqrt(vh * vh + 2.0 * am * d))
            t = tr[rq] + ramp[rq] + tau
            tp[q] = t
            ep[q] = 1e-11 * (1.0 + np.abs(t)) + 1e-14 * (1.0 + np.abs(gp[q]) + np.abs(s1[rq])) / (
                vh + am * tau
            )
        res[c, r] = tp
        err[c, r] = np.where(np.isnan(ep), _INF, ep)
    return res, err


def _decide(x: FArr, thr: float | FArr, tol: FArr) -> tuple[BArr, BArr]:
    """``x > thr`` as (surely true, surely false); within ``tol`` (or NaN): neither."""
    d = x - thr
    yes: BArr = d > tol
    no: BArr = d < -tol
    return yes, no


def _front_min(
    slots: list[_Slot], n: int, gap_lo: FArr, v_lo: FArr, cfg: Config, req: float, tol: FArr
) -> tuple[FArr, FArr]:
    """Smallest gap [m] to the worst-case front vehicle over the moving segments (the exact
    minimum on each polynomial piece, which the scalar branch and bound approximates from
    below), and a bound on the number of nodes the scalar branch and bound needs to
    certify it. A node interval of width ``w`` is split only while ``min g - c w^2 <= sg_d``
    (``c = -a_min/8``), i.e. only while ``w >= w0 = sqrt(e / c)`` on a piece whose minimum
    exceeds ``sg_d`` by ``e``; the dyadic tree of a piece of length ``L`` then has at most
    ``2^(D+2) - 1 <= 4 L / w0 + 1`` nodes (``2^D <= L / w0``), or 1 when ``L < w0``."""
    b = cfg.front_b_max
    c = -cfg.a_min / 8.0
    with np.errstate(all="ignore"):
        t_f = v_lo / b
        f_stop = gap_lo + v_lo * v_lo / (2.0 * b)
        gmin = np.full(n, _INF)
        pops = np.zeros(n)
        moving_any = np.zeros(n, dtype=bool)
        for sl in slots:
            mv = (sl.t1 > sl.t0) & ~((sl.v0 == 0.0) & (sl.a0 == 0.0) & (sl.j == 0.0))
            if not mv.any():
                continue
            rows = sl.rows[mv]
            t0, t1, s0, v0, a0, j = sl.t0[mv], sl.t1[mv], sl.s0[mv], sl.v0[mv], sl.a0[mv], sl.j[mv]
            moving_any[rows] = True
            tf, gl, vl, fs, tl = t_f[rows], gap_lo[rows], v_lo[rows], f_stop[rows], tol[rows]
            m_all = np.full(rows.size, _INF)
            p_all = np.zeros(rows.size)
            for before in (True, False):
                if before:
                    sel = t0 < tf
                    ta = t0
                    tb = np.minimum(t1, tf)
                else:
                    sel = t1 > tf
                    ta = np.maximum(t0, tf)
                    tb = t1
                if not sel.any():
                    continue
                ua = ta - t0
                ub = tb - t0
                c2 = -0.5 * j
                if before:
                    c0 = vl - b * t0 - v0
                    c1 = -b - a0
                else:
                    c0 = -v0
                    c1 = -a0
                disc = np.maximum(c1 * c1 - 4.0 * c2 * c0, 0.0)
                q = -0.5 * (c1 + np.copysign(np.sqrt(disc), c1))
                r1 = np.where(c2 != 0.0, q / c2, -c0 / c1)
                r2 = np.where(c2 != 0.0, c0 / q, ua)
                best = np.full(rows.size, _INF)
                for u in (ua, ub, r1, r2):
                    u = np.where(np.isfinite(u), np.minimum(np.maximum(u, ua), ub), ua)
                    t = t0 + u
                    front = gl + vl * t - 0.5 * b * t * t if before else fs
                    g = front - _pos(s0, v0, a0, j, u) - POSITION_SLACK
                    best = np.minimum(best, g)
                best = np.where(sel, best, _INF)
                width = ub - ua
                excess = best - req - tl
                w0 = np.sqrt(excess / c) * (1.0 - 1e-6)
                p = np.where(width < w0, 1.0, 4.0 * width / w0 + 1.0)
                p = np.where((excess > 0.0) & (w0 > 4.0 * _MIN_FRONT_WIDTH), p, _INF)
                p = np.where(np.isnan(p), _INF, p)
                p_all += np.where(sel, p, 0.0)
                m_all = np.minimum(m_all, best)
            gmin[rows] = np.minimum(gmin[rows], m_all)
            pops[rows] += p_all
        gmin = np.where(moving_any, gmin, gap_lo - POSITION_SLACK)
    return gmin, pops


def _front_decide(
    slots: list[_Slot], n: int, gap_lo: FArr, v_lo: FArr, cfg: Config, tol: FArr
) -> tuple[BArr, BArr]:
    """The scalar front verdict (``_front_gap(...) > sg_d``) where the quick bound did not
    settle it: (surely front-safe, surely not)."""
    req = cfg.sg_d
    gmin, pops = _front_min(slots, n, gap_lo, v_lo, cfg, req, tol)
    yes, no = _decide(gmin, req, tol)
    yes &= pops <= _FRONT_BUDGET
    return yes, no


# ----------------------------------------------------------------------------------------
# The batch verdict.

_CHUNK = 16384  # rows per dense vectorised pass: keeps the temporaries in cache


def _config_subset(cfg: Config, actions: tuple[float, ...], cache: dict[Any, Config]) -> Config:
    got = cache.get(actions)
    if got is None:
        got = replace(cfg, actions=actions)
        cache[actions] = got
    return got


def safe_action_masks(
    batch: BatchScenes, config: Config | None = None, *, stats: dict[str, Any] | None = None
) -> BArr:
    """PSA of each of ``config.actions`` for each row: a bool array (N, len(actions)), equal
    to ``[safe_action_mask(batch.scene(i), config) for i in range(N)]``.

    Raises ``ShieldInputError(field, message, row=i)`` for the first row the scalar API
    rejects. ``stats`` (optional dict) receives ``rows``, ``checks``, ``fallback_rows`` and
    ``fallback_checks`` (how many rows / (row, action) pairs took the scalar path).
    """
    cfg = DEFAULT_CONFIG if config is None else config
    if not isinstance(batch, BatchScenes):
        raise ShieldInputError("batch", f"expected BatchScenes, got {type(batch).__name__}")
    if not isinstance(cfg, Config):
        raise ShieldInputError("config", f"expected Config, got {type(cfg).__name__}")
    batch.validate(cfg)
    yes, no = _vectorised(batch, cfg)
    out = yes
    unk = ~(yes | no)
    rows = np.flatnonzero(unk.any(axis=1))
    cache: dict[Any, Config] = {}
    acts = cfg.actions
    for i in rows:
        cols = np.flatnonzero(unk[i])
        sub = _config_subset(cfg, tuple(acts[c] for c in cols), cache)
        out[i, cols] = safe_action_mask(batch.scene(int(i)), sub)
    if stats is not None:
        stats["rows"] = batch.n
        stats["checks"] = int(unk.size)
        stats["fallback_rows"] = int(rows.size)
        stats["fallback_checks"] = int(unk.sum())
    return out


def _pieces(idx: IArr, size: int = _CHUNK) -> list[IArr]:
    return [idx[p : p + size] for p in range(0, idx.size, size)]


def _any0(x: BArr) -> BArr:
    out = x[0].copy() if x.shape[0] else np.zeros(x.shape[1:], dtype=bool)
    for i in range(1, x.shape[0]):
        out |= x[i]
    return out


def _all0(x: BArr) -> BArr:
    out = x[0].copy() if x.shape[0] else np.ones(x.shape[1:], dtype=bool)
    for i in range(1, x.shape[0]):
        out &= x[i]
    return out


def _min0(x: FArr) -> FArr:
    out = x[0].copy() if x.shape[0] else np.full(x.shape[1:], _INF)
    for i in range(1, x.shape[0]):
        np.minimum(out, x[i], out=out)
    return out


def _max0(x: FArr) -> FArr:
    out = x[0].copy() if x.shape[0] else np.full(x.shape[1:], -_INF)
    for i in range(1, x.shape[0]):
        np.maximum(out, x[i], out=out)
    return out


def _vectorised(b: BatchScenes, cfg: Config) -> tuple[BArr, BArr]:
    """(surely PSA, surely not PSA) per (row, action); neither: the scalar path decides.

    Dense stages run in cache-sized chunks; the rare paths (zones left during the step, the
    full front analysis) run once over the rows that need them. Per-zone arrays are
    zone-major, (Z, rows), so that reductions over zones are a few whole-array operations."""
    assert b.front_mask is not None and b.front_gap is not None and b.front_v is not None
    assert b.front_sigma_d is not None and b.front_sigma_v is not None
    n, nz = b.n, b.max_zones
    acts = np.asarray(cfg.actions, dtype=np.float64)
    na = acts.size
    m = n * na
    dt, J, k = cfg.dt, cfg.j_emg, cfg.k
    sg_d, sg_t = cfg.sg_d, cfg.sg_t
    with np.errstate(all="ignore"):
        # ---- per scene: arrival bounds; per (scene, action): the step and zone relations
        inst = np.empty((nz, m), dtype=bool)  # zones the ego leaves during the step
        remz = np.empty((nz, m), dtype=bool)  # zones not yet cleared after it
        exit_t = np.ascontiguousarray(b.zone_exit.T)
        v0 = np.repeat(b.ego_v, na)
        a0 = np.repeat(b.ego_a, na)
        jerk = np.tile(acts, n)
        zm_all = b.zone_mask & (b.zone_exit > 0.0)
        arrivals = _Arrivals(b, cfg, zm_all)
        s3, v3, a3 = _step(b.ego_v, b.ego_a, cfg.actions, cfg)
        s1 = s3.reshape(-1)
        v1 = v3.reshape(-1)
        a1 = a3.reshape(-1)
        inside = np.zeros(m, dtype=bool)
        near = np.full(m, _INF)
        for z in range(nz):
            ez = b.zone_exit[:, z, None]
            mz = zm_all[:, z, None]
            passed = (ez <= s3).reshape(-1)
            mzm = np.broadcast_to(mz, s3.shape).reshape(-1)
            inst[z] = mzm & passed
            rz = mzm & ~passed
            remz[z] = rz
            enz = np.broadcast_to(b.zone_enter[:, z, None], s3.shape).reshape(-1)
            inside |= rz & (enz <= s1)
            np.minimum(near, np.where(rz, enz, _INF), out=near)
        fm = b.front_mask
        fmm = np.repeat(fm, na)
        gap_lo_r = b.front_gap - k * b.front_sigma_d
        v_lo_r = np.maximum(b.front_v - k * b.front_sigma_v, 0.0)
        # three-valued results: (surely true, surely false)
        # ---- the step: zones left during it
        step_y = np.ones(m, dtype=bool)
        step_n = np.zeros(m, dtype=bool)
        ri = np.flatnonzero(_any0(inst))
        if ri.size:
            rr = ri // na
            need_rows = np.zeros(n, dtype=bool)
            need_rows[rr] = True
            arrivals.need(need_rows)
            _, _, _, slots = _run(v0[ri], a0[ri], jerk[ri], dt, cfg, record=True)
            sel = inst[:, ri]
            goal = np.where(sel, exit_t[:, rr], np.nan)
            t_out, err = _reach(slots, ri.size, goal.T)
            t_out = np.minimum(t_out.T, dt)
            ta = arrivals.of(rr)
            tol = _REL * (1.0 + np.abs(ta) + np.abs(t_out)) + err.T
            y, no_ = _decide(ta - t_out, sg_t, tol)
            step_y[ri] = _all0(y | ~sel)
            step_n[ri] = _any0(no_ & sel)
        live = ~step_n
        # ---- stop: zones
        has_near = near < _INF
        sd = np.zeros(m)
        for ni in _pieces(np.flatnonzero(live & ~inside & (has_near | fmm))):
            sd[ni] = _stop_distance(v1[ni], a1[ni], cfg)
        margin = (near - s1) - sd
        tol = _REL * (1.0 + np.abs(near) + np.abs(s1) + sd)
        y, no_ = _decide(margin, sg_d, tol)
        sz_y = ~inside & (~has_near | y)
        sz_n = inside | (has_near & no_)
        # ---- stop: front (quick bound, then the full analysis where it does not settle it)
        sf_y = np.ones(m, dtype=bool)
        sf_n = np.zeros(m, dtype=bool)
        rf = np.flatnonzero(live & ~sz_n & fmm)
        if rf.size:
            rr = rf // na
            gl, vl = gap_lo_r[rr], v_lo_r[rr]
            fin = s1[rf] + sd[rf]
            tolf = _REL * (1.0 + np.abs(gl) + np.abs(fin) + vl * vl / cfg.front_b_max)
            qy, _ = _decide(gl - fin - POSITION_SLACK, sg_d, tolf)
            # the node at the end of the maneuver: at most the front vehicle's stopping point
            # minus the ego's final position; below sg_d it decides "not front-safe"
            _, qn = _decide(gl + vl * vl / (2.0 * cfg.front_b_max) - fin - POSITION_SLACK, sg_d, tolf)
            sf_y[rf] = qy
            sf_n[rf] = qn & ~qy
            full = np.flatnonzero(~qy & ~qn)
            if full.size:
                rs = rf[full]
                _, _, _, pre = _run(v0[rs], a0[rs], jerk[rs], dt, cfg, record=True)
                _, _, _, man = _run(v1[rs], a1[rs], -J, _INF, cfg, dt, s1[rs], record=True)
                fy, fn = _front_decide(pre + man, rs.size, gl[full], vl[full], cfg, tolf[full])
                sf_y[rs] = fy
                sf_n[rs] = fn
        stop_y = sz_y & sf_y
        stop_n = sz_n | sf_n
        # ---- leave (only where it can change the verdict)
        lv_y = np.zeros(m, dtype=bool)
        lv_n = np.zeros(m, dtype=bool)
        need = live & ~stop_y
        any_rem = _any0(remz)
        same = need & ~any_rem  # no zone left to clear: the leave check is the stop's
        lv_y[same] = stop_y[same]
        lv_n[same] = stop_n[same]
        rl = np.flatnonzero(need & any_rem)
        lz_y = np.zeros(m, dtype=bool)
        lz_n = np.zeros(m, dtype=bool)
        t_last = np.zeros(m)
        t_err = np.zeros(m)
        need_rows = np.zeros(n, dtype=bool)
        need_rows[rl // na] = True
        arrivals.need(need_rows)
        for p in _pieces(rl):
            rr = p // na
            sel = remz[:, p]
            goal = np.where(sel, exit_t[:, rr], np.nan)
            t_clear, err = _leave_times(v1[p], a1[p], s1[p], dt, goal, cfg)
            ta = arrivals.of(rr)
            tol = _REL * (1.0 + np.abs(ta) + np.abs(t_clear)) + err
            y, no_ = _decide(ta - t_clear, sg_t, tol)
            lz_y[p] = _all0(y | ~sel)
            lz_n[p] = _any0(no_ & sel)
            t_last[p] = _max0(np.where(sel, t_clear, -_INF))
            t_err[p] = _max0(np.where(sel, err + _REL * (1.0 + np.abs(t_clear)), 0.0))
        lf_y = np.ones(m, dtype=bool)
        lf_n = np.zeros(m, dtype=bool)
        rs = rl[~lz_n[rl] & fmm[rl]]
        if rs.size:
            # +j_emg for whole steps until the step in which the last zone is cleared ends
            x = (t_last[rs] - dt) / dt
            ok_n = ~(np.abs(x - np.round(x)) <= t_err[rs] / dt + 1e-12 * (1.0 + x))
            ok_n &= np.isfinite(x)
            dur = np.where(ok_n, np.ceil(x), 1.0) * dt
            sn, vn, an, _ = _run(v1[rs], a1[rs], J, dur, cfg, dt, s1[rs])
            rrf = rs // na
            gl, vl = gap_lo_r[rrf], v_lo_r[rrf]
            fin = sn + _stop_distance(vn, an, cfg)
            tolf = _REL * (1.0 + np.abs(gl) + np.abs(fin) + vl * vl / cfg.front_b_max)
            qy, _ = _decide(gl - fin - POSITION_SLACK, sg_d, tolf)
            _, qn = _decide(gl + vl * vl / (2.0 * cfg.front_b_max) - fin - POSITION_SLACK, sg_d, tolf)
            fy = qy.copy()
            fn = qn & ~qy
            full = np.flatnonzero(~qy & ~qn)
            if full.size:
                rs2 = rs[full]
                _, _, _, pre = _run(v0[rs2], a0[rs2], jerk[rs2], dt, cfg, record=True)
                sa, va, aa, man1 = _run(
                    v1[rs2], a1[rs2], J, dur[full], cfg, dt, s1[rs2], record=True
                )
                _, _, _, man2 = _run(va, aa, -J, _INF, cfg, dt + dur[full], sa, record=True)
                fy[full], fn[full] = _front_decide(
                    pre + man1 + man2, rs2.size, gl[full], vl[full], cfg, tolf[full]
                )
            lf_y[rs] = fy & ok_n
            lf_n[rs] = fn & ok_n
        lv_y[rl] = lz_y[rl] & lf_y[rl]
        lv_n[rl] = lz_n[rl] | lf_n[rl]
        yes = step_y & ~step_n & (stop_y | lv_y)
        no = step_n | (stop_n & lv_n)
        ru = np.repeat(arrivals.unsure, na)
        yes &= ~ru
        no &= ~ru
    return yes.reshape(n, na), no.reshape(n, na)
