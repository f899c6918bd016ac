"""Hypothesis strategies for shield scenes and configs: run your own fuzzing campaigns.

This module imports Hypothesis; ``import shield`` does not import it (nor this module). Every
strategy draws *valid* input, the kind ``shield.safe_actions`` accepts without a
``ShieldInputError``: ego states inside the config's limits, zones with ``exit > enter``, one
lane per zone with unique ids, measured speeds with ``v + k * sigma_v >= 0``.

Every keyword knob takes ``None`` (the default range), a plain value (always that value) or a
Hypothesis strategy (drawn from), so the strategies compose:

.. code-block:: python

    from hypothesis import given, strategies as st
    import shield
    from shield.strategies import configs, front_vehicles, scenes

    @given(scenes(max_zones=2, front=front_vehicles(sigma_d=0.0, sigma_v=0.0)))
    def test_safe_actions_are_configured_actions(scene):
        assert set(shield.safe_actions(scene)) <= set(shield.DEFAULT_CONFIG.actions)

    @given(configs(dt=st.sampled_from([0.1, 0.3])).flatmap(lambda c: scenes(c).map(lambda s: (c, s))))
    def test_any_config(config_and_scene):
        config, scene = config_and_scene
        shield.emergency_action(scene, config)

(:func:`configured_scenes` is that last ``flatmap``; ``scenes(config=configs(...))`` draws the
config too, when the test does not need it.) Random scenes rarely sit where the shield decides:
most have every action safe or none. :func:`boundary_scenes` bisects a monotone knob of a drawn
scene (its traffic pushed away, its visibility widened, its front gap widened: the knobs of
:func:`shield.testing.falsify.knobs_of`, the same bisection as ``python -m shield fuzz``) onto the
boundary at which the first action becomes PSA, so that most draws have mixed verdicts:

.. code-block:: python

    @given(boundary_scenes(max_zones=2))
    def test_my_planner_respects_the_shield(scene):
        safe = shield.safe_actions(scene)
        assert my_planner(scene) in safe or not safe

For closed-loop campaigns feed a drawn scene to :func:`shield.testing.falsify.setup_from_scene` and
:func:`shield.testing.falsify.run_setup`.
"""

from __future__ import annotations

import math
from typing import Any, TypeVar

try:
    from hypothesis import strategies as st
    from hypothesis.strategies import SearchStrategy
except ImportError as exc:  # pragma: no cover - depends on the environment
    raise ImportError(
        "shield.strategies needs Hypothesis (pip install hypothesis); the rest of shield does not"
    ) from exc

from ..types import DEFAULT_CONFIG, Config, Ego, FrontVehicle, Lane, LaneId, Scene, Track, Zone

T = TypeVar("T")

__all__ = [
    "boundary_scenes",
    "configs",
    "configured_boundary_scenes",
    "configured_scenes",
    "egos",
    "front_vehicles",
    "lane_ids",
    "lanes",
    "scenes",
    "tracks",
    "zones",
]


def _knob(value: Any, default: SearchStrategy[T]) -> SearchStrategy[T]:
    """``None`` -> ``default``; a strategy -> itself; anything else -> ``just(value)``."""
    if value is None:
        return default
    if isinstance(value, SearchStrategy):
        return value
    return st.just(value)


def _reals(lo: float, hi: float) -> SearchStrategy[float]:
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


def _sigmas(hi: float) -> SearchStrategy[float]:
    return st.one_of(st.just(0.0), _reals(0.0, hi))


# --------------------------------------------------------------------------------------
# Config


def _action_sets(min_size: int = 1) -> SearchStrategy[tuple[float, ...]]:
    """``min_size``-5 distinct jerk commands in [-8, 8] m/s^3 (multiples of 0.01), sorted."""
    jerk = st.floats(-8.0, 8.0, allow_nan=False).map(lambda x: round(x, 2))
    return st.lists(jerk, min_size=min_size, max_size=5, unique=True).map(lambda xs: tuple(sorted(xs)))


def configs(
    *,
    dt: Any = None,
    actions: Any = None,
    j_emg: Any = None,
    sg_d: Any = None,
    sg_t: Any = None,
    k: Any = None,
    v_max: Any = None,
    a_max: Any = None,
    a_min: Any = None,
    other_a_max: Any = None,
    front_b_max: Any = None,
) -> SearchStrategy[Config]:
    """Valid :class:`~shield.Config` objects, every field within its contract signs.

    Defaults: ``dt`` in [0.05, 0.6] s, ``actions`` 1-5 distinct jerks in [-8, 8] m/s^3 (they
    may exceed ``j_emg``), ``j_emg`` in [0.5, 10], ``sg_d`` in [0, 2] m, ``sg_t`` in [0, 1.5] s,
    ``k`` in [0, 4], ``v_max`` in [3, 30] m/s, ``a_max`` in [0.3, 4], ``a_min`` in [-12, -0.5]
    m/s^2, ``other_a_max`` in [0.1, 4], ``front_b_max`` in [0.5, 12] m/s^2. Each keyword fixes
    its field (a value) or draws it (a strategy). Examples shrink towards small values.

    .. code-block:: pycon

        >>> configs().example()  # doctest: +SKIP
        Config(dt=0.3, actions=(-1.5, 0.0, 1.5), j_emg=5.0, ...)
        >>> configs(k=3.0, front_b_max=st.floats(1.0, 4.0)).example().k  # doctest: +SKIP
        3.0
    """
    return st.builds(
        Config,
        dt=_knob(dt, _reals(0.05, 0.6)),
        actions=_knob(actions, _action_sets()),
        j_emg=_knob(j_emg, _reals(0.5, 10.0)),
        sg_d=_knob(sg_d, _reals(0.0, 2.0)),
        sg_t=_knob(sg_t, _reals(0.0, 1.5)),
        k=_knob(k, _reals(0.0, 4.0)),
        v_max=_knob(v_max, _reals(3.0, 30.0)),
        a_max=_knob(a_max, _reals(0.3, 4.0)),
        a_min=_knob(a_min, _reals(-12.0, -0.5)),
        other_a_max=_knob(other_a_max, _reals(0.1, 4.0)),
        front_b_max=_knob(front_b_max, _reals(0.5, 12.0)),
    )


# --------------------------------------------------------------------------------------
# Scene parts


def egos(config: Config = DEFAULT_CONFIG, *, v: Any = None, a: Any = None) -> SearchStrategy[Ego]:
    """Ego states inside ``config``'s limits: ``0 <= v <= v_max``, ``a_min <= a <= a_max``.

    The defaults often hit the limits themselves (standing, at ``v_max``, at ``a_min`` /
    ``a_max``), where the ego dynamics switch phase.

    .. code-block:: pycon

        >>> egos(v=0.0).example()  # doctest: +SKIP
        Ego(v=0.0, a=-3.25)
    """
    speeds = st.one_of(st.sampled_from([0.0, config.v_max]), _reals(0.0, config.v_max))
    accels = st.one_of(st.sampled_from([0.0, config.a_min, config.a_max]), _reals(config.a_min, config.a_max))
    return st.builds(Ego, v=_knob(v, speeds), a=_knob(a, accels))


def tracks(
    config: Config = DEFAULT_CONFIG,
    *,
    d: Any = None,
    v: Any = None,
    sigma_d: Any = None,
    sigma_v: Any = None,
    length: Any = None,
    exact_box: Any = None,
) -> SearchStrategy[Track]:
    """Observed vehicles on a crossing lane: ``d`` in [-15, 150] m (negative: inside or past
    the zone), sigmas 0 or in [0, 2] m / [0, 1.5] m/s, ``length`` ``None`` or in [3, 6] m.

    The measured speed may be negative by up to ``k * sigma_v`` (a noisy measurement; the
    contract only rejects ``v + k sigma_v < 0``); the default ``v`` is drawn after the sigma
    so that this always holds. ``exact_box=True`` gives :meth:`Track.from_bounds` tracks
    (``None``: sometimes).

    .. code-block:: pycon

        >>> tracks(sigma_d=0.0, sigma_v=0.0, length=None).example()  # doctest: +SKIP
        Track(d=12.5, v=3.0, sigma_d=0.0, sigma_v=0.0, length=None, bounds=None)
    """
    k = config.k

    @st.composite
    def build(draw: st.DrawFn) -> Track:
        sd = draw(_knob(sigma_d, _sigmas(2.0)))
        sv = draw(_knob(sigma_v, _sigmas(1.5)))
        dd = draw(_knob(d, _reals(-15.0, 150.0)))
        vv = draw(_knob(v, _reals(-k * sv, 20.0)))
        ln = draw(_knob(length, st.one_of(st.none(), _reals(3.0, 6.0))))
        box = draw(_knob(exact_box, st.integers(0, 5).map(lambda i: i == 5)))
        if box:
            v_lo = max(0.0, vv - k * sv)
            v_hi = max(v_lo, vv + k * sv)
            return Track.from_bounds(dd - k * sd, dd + k * sd, v_lo, v_hi, ln)
        return Track(dd, vv, sd, sv, ln)

    return build()


_tracks = tracks  # lanes() has a keyword of the same name


def lane_ids() -> SearchStrategy[LaneId]:
    """Lane ids: short strings or small ints (both are allowed; ``1`` and ``"1"`` differ)."""
    return st.one_of(st.integers(0, 99), st.text("abcdefgh", min_size=1, max_size=4))


def lanes(
    lane_id: Any = None,
    *,
    config: Config = DEFAULT_CONFIG,
    v_max: Any = None,
    visible_until: Any = None,
    tracks: Any = None,
    max_tracks: int = 3,
) -> SearchStrategy[Lane]:
    """Lanes feeding a zone: ``v_max`` in [1, 25] m/s, ``visible_until`` ``inf`` (fully
    visible), in [-5, 0] (the ghost is at the zone) or in [0, 150] m, up to ``max_tracks``
    tracks drawn from :func:`tracks` (``tracks=`` takes a strategy of sequences).

    .. code-block:: pycon

        >>> lanes("north", visible_until=math.inf, max_tracks=1).example()  # doctest: +SKIP
        Lane(id='north', v_max=13.9, visible_until=inf, tracks=(Track(...),))
    """
    vis = st.one_of(st.just(math.inf), _reals(-5.0, 0.0), _reals(0.0, 150.0))
    tr = tracks if tracks is not None else st.lists(_tracks(config), max_size=max_tracks)
    return st.builds(
        Lane,
        id=_knob(lane_id, lane_ids()),
        v_max=_knob(v_max, _reals(1.0, 25.0)),
        visible_until=_knob(visible_until, vis),
        tracks=_knob(tr, st.just(())).map(tuple),
    )


def zones(
    lane: Any, *, enter: Any = None, width: Any = None, length_on_lane: Any = None
) -> SearchStrategy[Zone]:
    """Conflict zones fed by ``lane`` (a lane id): ``enter`` in [-10, 80] m (<= 0: the ego
    is already in it), ``exit = enter + width`` with ``width`` in [0.05, 25] m (it includes the
    ego length), ``length_on_lane`` ``None`` or in [1, 10] m.

    .. code-block:: pycon

        >>> zones("north", enter=st.floats(5, 10)).example()  # doctest: +SKIP
        Zone(enter=7.5, exit=18.0, lane='north', length_on_lane=None)
    """

    @st.composite
    def build(draw: st.DrawFn) -> Zone:
        e = draw(_knob(enter, _reals(-10.0, 80.0)))
        w = draw(_knob(width, _reals(0.05, 25.0)))
        x = e + w
        if not x > e:  # tiny width lost to rounding
            x = math.nextafter(e, math.inf)
        return Zone(
            e,
            x,
            draw(_knob(lane, lane_ids())),
            draw(_knob(length_on_lane, st.one_of(st.none(), _reals(1.0, 10.0)))),
        )

    return build()


def front_vehicles(
    config: Config = DEFAULT_CONFIG,
    *,
    gap: Any = None,
    v: Any = None,
    sigma_d: Any = None,
    sigma_v: Any = None,
) -> SearchStrategy[FrontVehicle]:
    """Front vehicles: ``gap`` in [-1, 80] m (a gap below ``sg_d`` is valid input, and unsafe),
    ``v`` drawn after ``sigma_v`` in [-k sigma_v, 25] m/s, sigmas 0 or in [0, 1.5] / [0, 1].

    .. code-block:: pycon

        >>> front_vehicles(v=0.0, sigma_v=0.0).example()  # doctest: +SKIP
        FrontVehicle(gap=20.0, v=0.0, sigma_d=0.5, sigma_v=0.0)
    """
    k = config.k

    @st.composite
    def build(draw: st.DrawFn) -> FrontVehicle:
        sd = draw(_knob(sigma_d, _sigmas(1.5)))
        sv = draw(_knob(sigma_v, _sigmas(1.0)))
        g = draw(_knob(gap, _reals(-1.0, 80.0)))
        vv = draw(_knob(v, _reals(-k * sv, 25.0)))
        return FrontVehicle(g, vv, sd, sv)

    return build()


# --------------------------------------------------------------------------------------
# Scenes


def scenes(
    config: Config | SearchStrategy[Config] = DEFAULT_CONFIG,
    *,
    ego: Any = None,
    min_zones: int = 0,
    max_zones: int = 3,
    max_tracks: int = 3,
    tracks_per_lane: Any = None,
    front: Any = None,
    sigmas: bool = True,
    lengths: Any = None,
    visible_until: Any = None,
    v_max: Any = None,
    enter: Any = None,
) -> SearchStrategy[Scene]:
    """Valid scenes for ``config``: an ego from :func:`egos`, ``min_zones``-``max_zones``
    zones each fed by its own lane (unique ids) with up to ``max_tracks`` tracks, and a front
    vehicle.

    ``config`` may be a strategy of configs (e.g. :func:`configs`): each scene is then valid
    for a config drawn for it (use :func:`configured_scenes` to get that config too).
    ``tracks_per_lane``: the number of tracks of each lane (an int, or a strategy of ints drawn
    per lane, e.g. ``st.integers(1, 4)``; default: 0 to ``max_tracks``).

    Knobs: ``ego`` (an :class:`~shield.Ego` or a strategy), ``front`` (``None``: sometimes,
    ``True``: always, ``False``: never, or a strategy / a :class:`~shield.FrontVehicle`),
    ``sigmas=False`` (every perception sigma 0: exact observations), ``lengths`` (``True``:
    track and zone lengths always known, ``False``: never), ``visible_until``, ``v_max``
    (every lane's), ``enter`` (every zone's entry distance). Examples shrink towards fewer
    zones, fewer tracks and no front vehicle.

    .. code-block:: pycon

        >>> scenes(min_zones=1, max_zones=1, front=False, sigmas=False).example()  # doctest: +SKIP
        Scene(ego=Ego(v=14.0, a=0.0), zones=(Zone(...),), lanes=(Lane(...),), front=None)
        >>> # a scene family of your own: two occluded crossings, exact front vehicle
        >>> scenes(min_zones=2, max_zones=2, visible_until=st.floats(0, 30),
        ...        front=front_vehicles(sigma_d=0.0, sigma_v=0.0))  # doctest: +SKIP
    """
    if not 0 <= min_zones <= max_zones:
        raise ValueError("need 0 <= min_zones <= max_zones")
    zero = 0.0 if not sigmas else None

    def length_knob(lo: float, hi: float) -> SearchStrategy[float | None]:
        known: SearchStrategy[float | None] = _reals(lo, hi)
        if lengths is True:
            return known
        if lengths is False:
            return st.none()
        return st.one_of(st.none(), known)

    if isinstance(tracks_per_lane, int) and not isinstance(tracks_per_lane, bool) and tracks_per_lane < 0:
        raise ValueError("tracks_per_lane must be >= 0")
    per_lane = _knob(tracks_per_lane, st.integers(0, max_tracks))

    @st.composite
    def build(draw: st.DrawFn) -> Scene:
        cfg = draw(config) if isinstance(config, SearchStrategy) else config
        e = draw(_knob(ego, egos(cfg)))
        n = draw(st.integers(min_zones, max_zones))
        ids = draw(st.lists(lane_ids(), min_size=n, max_size=n, unique=True))
        zs, ls = [], []
        for lane_id in ids:
            count = draw(per_lane)
            tr = st.lists(
                tracks(cfg, sigma_d=zero, sigma_v=zero, length=length_knob(3.0, 6.0)),
                min_size=count,
                max_size=count,
            )
            ls.append(draw(lanes(lane_id, config=cfg, tracks=tr, visible_until=visible_until, v_max=v_max)))
            zs.append(draw(zones(lane_id, enter=enter, length_on_lane=length_knob(1.0, 10.0))))
        if front is None:
            fr = draw(st.one_of(st.none(), front_vehicles(cfg, sigma_d=zero, sigma_v=zero)))
        elif front is True:
            fr = draw(front_vehicles(cfg, sigma_d=zero, sigma_v=zero))
        elif front is False:
            fr = None
        else:
            fr = draw(_knob(front, st.none()))
        return Scene(e, tuple(zs), tuple(ls), fr)

    return build()


def configured_scenes(config: Any = None, **scene_knobs: Any) -> SearchStrategy[tuple[Config, Scene]]:
    """``(config, scene)`` pairs: a config from ``config`` (default :func:`configs`), then a
    scene valid for it from :func:`scenes` with ``scene_knobs``.

    .. code-block:: pycon

        >>> configured_scenes(configs(k=1.0), max_zones=1).example()  # doctest: +SKIP
        (Config(dt=..., k=1.0, ...), Scene(...))
    """
    cfgs = _knob(config, configs())
    return cfgs.flatmap(lambda c: scenes(c, **scene_knobs).map(lambda s: (c, s)))


# --------------------------------------------------------------------------------------
# Scenes on the shield's decision boundary


def _verdict_counts(scene: Scene, config: Config) -> int:
    from .. import verifier

    return len(verifier.safe_actions(scene, config))


def _on_boundary(draw: st.DrawFn, scene: Scene, config: Config, slack: float) -> Scene:
    """``scene`` moved onto a decision boundary of ``config``'s actions.

    The knobs are :data:`shield.testing.falsify.ALL_KNOBS` (every knob at once) and then those of
    :func:`shield.testing.falsify.knobs_of` one by one (in a drawn order). For every action
    :func:`shield.testing.falsify.bisect_boundary` finds the setting at which it becomes PSA; the scene
    is placed ``slack`` [m] past or before one of those boundaries, drawn among the placements
    that give mixed verdicts (some action PSA, some not), with the first knob that has one.
    Returned as drawn when it has no knob, and at the first boundary found (``+ slack``) when no
    placement is mixed (e.g. the boundaries of all actions lie within ``slack`` of each other,
    or ``config`` has a single action)."""
    from . import falsify  # numpy only; the engine behind ``python -m shield fuzz``

    knobs = falsify.knobs_of(scene, config)
    if not knobs:
        return scene
    order = list(knobs)
    if len(order) > 1:  # every knob at once first, then the single knobs in a drawn order
        order = [falsify.ALL_KNOBS, *draw(st.permutations(order))]
    n = len(config.actions)
    first: Scene | None = None
    for knob in order:
        found = sorted(
            lam
            for jerk in config.actions
            if (lam := falsify.bisect_boundary(scene, knob, float(jerk), config)) is not None
        )
        placements = [
            falsify.apply_knob(scene, knob, lam + side, config) for lam in found for side in (slack, -slack)
        ]
        mixed = [p for p in placements if 0 < _verdict_counts(p, config) < n]
        if mixed:
            return mixed[draw(st.integers(0, len(mixed) - 1))]
        if first is None and placements:
            first = placements[0]
    return scene if first is None else first


def boundary_scenes(
    config: Config = DEFAULT_CONFIG, *, slack: float | None = None, **scene_knobs: Any
) -> SearchStrategy[Scene]:
    """Scenes on the shield's decision boundary for ``config``: a scene from :func:`scenes`
    (``scene_knobs``; at least one zone unless ``min_zones`` says otherwise) with one monotone
    knob bisected onto the setting at which the first action becomes PSA, plus ``slack`` [m]
    (default :data:`shield.testing.falsify.BOUNDARY_SLACK`, 1 cm). Most draws have mixed verdicts (some
    actions PSA, some not: ``tests/test_strategies.py`` measures the share); a draw without a
    knob (no tracks, no front vehicle, every lane seen whole) or without a boundary in the
    knob's range stays as drawn. Costs about 20 bisection steps per action per draw.

    .. code-block:: pycon

        >>> scene = boundary_scenes(max_zones=2).example()  # doctest: +SKIP
        >>> shield.safe_actions(scene)  # doctest: +SKIP
        (-1.5,)
    """
    from .falsify import BOUNDARY_SLACK

    gap = BOUNDARY_SLACK if slack is None else float(slack)
    if not (math.isfinite(gap) and gap >= 0.0):
        raise ValueError(f"slack must be a finite number >= 0, got {slack!r}")
    scene_knobs.setdefault("min_zones", 1)

    @st.composite
    def build(draw: st.DrawFn) -> Scene:
        return _on_boundary(draw, draw(scenes(config, **scene_knobs)), config, gap)

    return build()


def configured_boundary_scenes(
    config: Any = None, *, slack: float | None = None, **scene_knobs: Any
) -> SearchStrategy[tuple[Config, Scene]]:
    """``(config, scene)`` pairs: a config from ``config`` (a :class:`~shield.Config` or a
    strategy; default :func:`configs` with 2 to 5 actions: a single action cannot have mixed
    verdicts), then a scene on its boundary from :func:`boundary_scenes`.

    .. code-block:: pycon

        >>> config, scene = configured_boundary_scenes(max_zones=1).example()  # doctest: +SKIP
        >>> 0 < len(shield.safe_actions(scene, config)) < len(config.actions)  # doctest: +SKIP
        True
    """
    cfgs = _knob(config, configs(actions=_action_sets(min_size=2)))
    return cfgs.flatmap(lambda c: boundary_scenes(c, slack=slack, **scene_knobs).map(lambda s: (c, s)))
