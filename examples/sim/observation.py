"""The observation the policy sees: the paper's matrix (III-C) as a stacked ``gymnasium`` dict.

Raw SI units; frame 0 = newest; ``n_stack`` frames, the initial frame repeated before the first
step:

* ``ego`` (F, 4): ``[d_stl, v, d_goal, a]`` (distance of the ego front to the stop line, negative
  past it; speed; distance to the goal position; acceleration);
* ``vehicles`` (F, 12, 3): ``[d_i, v_i, d_e_i]`` of every observed vehicle that has not surely
  left its zone (the scene's tracks): measured distance of its front to its zone entry, measured
  speed, the ego front's distance to that zone's entry; ``vehicles_mask`` (F, 12). A vehicle keeps
  its slot while it is observed, and a freed slot is reused only after the oldest free one
  (slots free for ``n_stack`` frames first), so slot ``j`` is one vehicle across the stack
  whenever 12 slots allow it. More than 12: the 12 closest to their zones.
* ``ghosts`` (F, 2, 3): per lane (0 = near, 1 = far/target) ``[visible_until, lane v_max, d_e]``;
  ``ghosts_mask`` (F, 2) is 0 once the ego has cleared that lane's zone;
* ``front`` (F, 3): ``[gap, v, present]`` of the front vehicle (merging), ``[cap, 0, 0]`` if none;
* ``policy_mask`` (F, A), only when the env computes it (its ``policy_mask`` option, on by
  default): 1 where the action of ``actions`` is PSA under the policy's own jerk range (the
  shield config with ``j_emg = max |A|``, :func:`.config.policy_shield_config`), else 0.

Every entry is clipped to ``[-obs_cap, obs_cap]`` (100), which also replaces infinities (the
observation space's bounds).

One frame is stored flat (:data:`OBS_LAYOUT`); the stack is one ``(n_stack, FRAME_SIZE)`` float32
buffer per step and the observation's arrays are views of it (one allocation and one copy per
step; returned observations are never mutated afterwards, so agents may keep them).
"""

from __future__ import annotations

import struct
from collections.abc import Sequence

import numpy as np
from gymnasium import spaces

from .perception import Percept
from .traffic import Vehicle

MAX_VEHICLES = 12
MAX_LANES = 2

# ego (4) | vehicles (12 x 3) | vehicles_mask (12) | ghosts (2 x 3) | ghosts_mask (2) | front (3)
OBS_LAYOUT = (
    ("ego", 4, (4,)),
    ("vehicles", 3 * MAX_VEHICLES, (MAX_VEHICLES, 3)),
    ("vehicles_mask", MAX_VEHICLES, (MAX_VEHICLES,)),
    ("ghosts", 3 * MAX_LANES, (MAX_LANES, 3)),
    ("ghosts_mask", MAX_LANES, (MAX_LANES,)),
    ("front", 3, (3,)),
)
_OFFSETS = {}
_o = 0
for _key, _size, _ in OBS_LAYOUT:
    _OFFSETS[_key] = _o
    _o += _size
FRAME_SIZE = _o
_VEH, _VMASK, _GHOST, _GMASK, _FRONT = (
    _OFFSETS[k] for k in ("vehicles", "vehicles_mask", "ghosts", "ghosts_mask", "front")
)


def observation_space(n_stack: int, cap: float, n_policy_mask: int = 0) -> spaces.Dict:
    """The ``gymnasium`` space of the stacked observation (bounds ``[-cap, cap]``, masks [0, 1]);
    ``n_policy_mask`` = number of actions of the ``policy_mask`` entry (0: no such entry)."""

    def box(*shape: int) -> spaces.Box:
        return spaces.Box(-cap, cap, shape, np.float32)

    n = n_stack
    return spaces.Dict(
        {
            "ego": box(n, 4),
            "vehicles": box(n, MAX_VEHICLES, 3),
            "vehicles_mask": spaces.Box(0.0, 1.0, (n, MAX_VEHICLES), np.float32),
            "ghosts": box(n, MAX_LANES, 3),
            "ghosts_mask": spaces.Box(0.0, 1.0, (n, MAX_LANES), np.float32),
            "front": box(n, 3),
            **({"policy_mask": spaces.Box(0.0, 1.0, (n, n_policy_mask), np.float32)}
               if n_policy_mask else {}),
        }
    )


def frame_dtype(n_policy_mask: int = 0) -> np.dtype:
    """One frame as a numpy structured type: the fields of :data:`OBS_LAYOUT` in its order,
    then ``policy_mask`` (``n_policy_mask`` entries; 0: none), float32, packed (its item is the
    flat frame's bytes)."""
    fields: list[tuple[str, type, tuple[int, ...]]] = [(k, np.float32, shape) for k, _, shape in OBS_LAYOUT]
    if n_policy_mask:
        fields.append(("policy_mask", np.float32, (n_policy_mask,)))
    return np.dtype(fields)


def views(rows: np.ndarray) -> dict[str, np.ndarray]:
    """The observation dict as views of a stack of frames, a 1-d array of :func:`frame_dtype`
    (each entry a ``(n_stack, *shape)`` float32 view, the same strides as slicing the flat
    ``(n_stack, width)`` buffer: a field view costs a third of a slice and a reshape, and this
    runs every step)."""
    return {name: rows[name] for name in rows.dtype.names}  # type: ignore[union-attr]


class ObservationEncoder:
    """Encodes each step's :class:`~.perception.Percept` into the stacked observation, keeping
    the vehicles' slots across frames (see module docstring). One per env; :meth:`reset` at the
    start of every episode.

    ``slot_of``: vehicle id -> slot of the vehicles observed in the newest frame;
    ``n_policy_mask``: length of the ``policy_mask`` entry (0: none).

    Every observation is a new ``(n_stack, width)`` float32 buffer whose arrays are views of it:
    observations share no memory with each other (gymnasium's rule: users keep what they are
    given). The stack is kept as packed float32 bytes, newest frame first: a step packs the new
    frame (``struct``, round to nearest as numpy's float32 cast), prepends it, drops the oldest
    and hands numpy one writable copy (a third of the cost of shifting a numpy stack and
    converting a list row).
    """

    def __init__(self, n_stack: int, cap: float, n_policy_mask: int = 0) -> None:
        self.n_stack = n_stack
        self.cap = float(cap)
        self.n_policy_mask = n_policy_mask
        self.width = FRAME_SIZE + n_policy_mask
        self._pack = struct.Struct(f"={self.width}f").pack
        self._row_bytes = 4 * self.width
        self._dtype = frame_dtype(n_policy_mask)
        self.reset()

    def reset(self) -> None:
        self.slot_of: dict[int, int] = {}
        self._free_since = [-(10**9)] * MAX_VEHICLES
        self._frames = bytes(self._row_bytes * self.n_stack)
        self.obs = views(np.zeros(self.n_stack, self._dtype))

    def frame(self, d_stl: float, v: float, d_goal: float, a: float, percept: Percept,
              step: int, policy_mask: np.ndarray | None = None) -> list[float]:
        """The newest frame as one flat list in the layout of :data:`OBS_LAYOUT` (then the
        policy mask, when the encoder has one), every entry clipped to ``[-obs_cap, obs_cap]``
        (speeds and accelerations are far inside); ``step`` = the decision step (it orders the
        freed slots); ``policy_mask``: bool per action."""
        cap = self.cap
        ncap = -cap
        row = [0.0] * self.width
        if self.n_policy_mask:
            assert policy_mask is not None and len(policy_mask) == self.n_policy_mask
            row[FRAME_SIZE:] = [1.0 if m else 0.0 for m in policy_mask]
        row[0:4] = (ncap if d_stl < ncap else (cap if d_stl > cap else d_stl), v,
                    ncap if d_goal < ncap else (cap if d_goal > cap else d_goal), a)
        items: Sequence[tuple[float, float, float, Vehicle]] = percept.items
        if len(items) > MAX_VEHICLES:
            items = sorted(items, key=lambda it: it[0])[:MAX_VEHICLES]
        slot_of, free_since = self.slot_of, self._free_since
        stale = len(slot_of) > len(items)  # a slot's vehicle is gone (or one is new: below)
        if not stale:
            for it in items:
                if it[3].vid not in slot_of:
                    stale = True
                    break
        if stale:
            keep = {it[3].vid for it in items}
            for vid in [vid for vid in slot_of if vid not in keep]:
                free_since[slot_of.pop(vid)] = step
        for dm, vm, de, vh in items:
            j = slot_of.get(vh.vid)
            if j is None:
                used = set(slot_of.values())
                # the slot free for longest: a vehicle never inherits a slot whose previous
                # owner is still in the stacked frames while another slot is available
                j = min((x for x in range(MAX_VEHICLES) if x not in used), key=free_since.__getitem__)
                slot_of[vh.vid] = j
            o = _VEH + 3 * j
            row[o : o + 3] = (ncap if dm < ncap else (cap if dm > cap else dm),
                              ncap if vm < ncap else (cap if vm > cap else vm),
                              ncap if de < ncap else (cap if de > cap else de))
            row[_VMASK + j] = 1.0
        for i, g in enumerate(percept.ghosts):
            if g is not None:
                o = _GHOST + 3 * i
                row[o : o + 3] = (ncap if g[0] < ncap else (cap if g[0] > cap else g[0]),
                                  g[1] if g[1] < cap else cap,
                                  ncap if g[2] < ncap else (cap if g[2] > cap else g[2]))
                row[_GMASK + i] = 1.0
        f = percept.scene.front
        if f is None:
            row[_FRONT] = cap
        else:
            gap, fv = f.gap, f.v
            row[_FRONT : _FRONT + 3] = (ncap if gap < ncap else (cap if gap > cap else gap),
                                        ncap if fv < ncap else (cap if fv > cap else fv), 1.0)
        return row

    def observe(self, d_stl: float, v: float, d_goal: float, a: float, percept: Percept,
                step: int, policy_mask: np.ndarray | None = None,
                first: bool = False) -> dict[str, np.ndarray]:
        """The stacked observation with this frame as the newest (ego ``d_stl`` [m], ``v``
        [m/s], ``d_goal`` [m], ``a`` [m/s^2]); ``first``: the episode's first observation, the
        frame repeated in every slot of the stack."""
        packed = self._pack(*self.frame(d_stl, v, d_goal, a, percept, step, policy_mask))
        if first:
            self._frames = packed * self.n_stack
        else:
            self._frames = packed + self._frames[: -self._row_bytes]
        self.obs = views(np.frombuffer(bytearray(self._frames), self._dtype))
        return self.obs
