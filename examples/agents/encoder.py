"""The paper's Deep Sets encoder (Kamran et al. 2021, Fig. 2), shared by IQN and DQN.

Input: the simulator's stacked observation (raw SI units; frame 0 is the newest):

* ``ego`` (F, 4) = [d_stl, v, d_goal, a], ``front`` (F, 3) = [gap, v, present],
* ``vehicles`` (F, M, 3) = [d_i, v_i, d_e_i] with ``vehicles_mask`` (F, M),
* ``ghosts`` (F, G, 3) = [d_o, v_o, d_e_o] with ``ghosts_mask`` (F, G);
* ``policy_mask`` (F, A): 1 where action ``a`` is PSA under the policy's own jerk range
  (the simulator's own, ``examples/sim/observation.py``), used when the encoder is built with
  ``n_mask = F * A``.

Architecture: ``phi_real`` (``phi_ghost``) embeds every real (ghost) element, the embeddings of
the present elements are summed (permutation invariant, any number of elements), and
``rho_real(sum_real, ego, front)`` and ``rho_ghost(sum_ghost, ego)`` map each sum together with
the ego state to a fixed-size feature; the encoder returns both features concatenated. The front
vehicle is a single, distinguished object (not a set member) and enters ``rho_real`` beside the
ego state. The policy mask (when used) is part of the ego state: it says which of the ego's own
actions keep it inside what its own jerks can rescue, which neither set can say alone.

History (``n_stack`` frames). Two ways are implemented, chosen by ``history``:

``"element"`` (default)
    one set member per *slot*: its features in all F frames, each with its mask bit, are
    concatenated ``[x_0, m_0, x_1, m_1, ...]`` before ``phi``; a slot counts when it is present
    in any frame. ``phi`` thus sees each vehicle's own short trajectory, which is what the paper
    relies on to read a driver's intention (a yielding vehicle decelerates). This needs slot
    ``j`` to be the same vehicle in every frame, which the simulator guarantees (a vehicle keeps
    its slot while it is tracked; see ``examples/sim``). Permuting the slots (the same
    permutation in every frame) leaves the output unchanged.
``"frame"``
    one set member per (frame, slot), tagged with a one-hot frame index; pooling is per frame
    and the F pooled vectors are concatenated. It needs no slot identity across frames but only
    sees aggregate motion, so it cannot attribute a deceleration to one vehicle.

Normalisation: distances / 50 m, speeds / 14 m/s, acceleration / 4 m/s^2, then clipped to
[-5, 5] (non-finite values, e.g. an infinite visibility, become the clip bound); masked
entries are zeroed before they reach any layer.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import torch
from torch import nn

DIST, SPEED, ACC = 50.0, 14.0, 4.0
SCALES = {
    "ego": (DIST, SPEED, DIST, ACC),  # d_stl, v, d_goal, a
    "front": (DIST, SPEED, 1.0),  # gap, v, present
    "vehicles": (DIST, SPEED, DIST),  # d_i, v_i, d_e_i
    "ghosts": (DIST, SPEED, DIST),  # d_o, v_o, d_e_o
}
CLIP = 5.0
OBS_KEYS = ("ego", "front", "vehicles", "vehicles_mask", "ghosts", "ghosts_mask")
MASK_KEY = "policy_mask"


def normalise(x: torch.Tensor, key: str) -> torch.Tensor:
    scale = torch.tensor(SCALES[key], dtype=torch.float32, device=x.device)
    x = torch.nan_to_num(x.float() / scale, nan=0.0, posinf=CLIP, neginf=-CLIP)
    return x.clamp(-CLIP, CLIP)


def mlp(n_in: int, n_hidden: int, n_out: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(n_in, n_hidden), nn.ReLU(), nn.Linear(n_hidden, n_out), nn.ReLU())


class DeepSetsEncoder(nn.Module):
    """phi_real / phi_ghost per element, sum pooling, rho_real / rho_ghost with the ego state.

    Args:
        n_stack: number of stacked frames F; n_feat: features per element (3).
        hidden: width of phi (and size of each pooled vector); rho_hidden: width of rho;
        features: output size of each rho (the encoder outputs ``2 * features``).
        history: ``"element"`` or ``"frame"`` (module docstring).
        n_mask: entries of ``policy_mask`` fed beside the ego state (0: the key is ignored).
    """

    def __init__(
        self,
        n_stack: int,
        *,
        hidden: int = 64,
        rho_hidden: int = 128,
        features: int = 64,
        history: str = "element",
        n_feat: int = 3,
        n_ego: int = 4,
        n_front: int = 3,
        n_mask: int = 0,
    ) -> None:
        super().__init__()
        if history not in ("element", "frame"):
            raise ValueError(f"history must be 'element' or 'frame', got {history!r}")
        self.n_stack, self.history = n_stack, history
        if history == "element":
            element_in, pooled = n_stack * (n_feat + 1), hidden
        else:
            element_in, pooled = n_feat + n_stack, hidden * n_stack
        self.n_mask = n_mask
        ego_in, front_in = n_stack * n_ego + n_mask, n_stack * n_front
        self.phi_real = mlp(element_in, hidden, hidden)
        self.phi_ghost = mlp(element_in, hidden, hidden)
        self.rho_real = mlp(pooled + ego_in + front_in, rho_hidden, features)
        self.rho_ghost = mlp(pooled + ego_in, rho_hidden, features)
        self.out_dim = 2 * features

    def pool(self, phi: nn.Module, x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """Sum of ``phi`` over the present elements: x (B, F, M, C), mask (B, F, M)."""
        mask = mask.float()
        x = x * mask[..., None]
        if self.history == "element":
            # (B, F, M, C+1) -> (B, M, F*(C+1)): each slot's trajectory is one set member.
            member = torch.cat([x, mask[..., None]], dim=-1).permute(0, 2, 1, 3).flatten(2)
            present = mask.amax(dim=1)  # (B, M)
            return (phi(member) * present[..., None]).sum(dim=1)
        b, f, m, _ = x.shape
        frame = torch.eye(f, device=x.device)[None, :, None, :].expand(b, f, m, f)
        h = phi(torch.cat([x, frame], dim=-1)) * mask[..., None]  # (B, F, M, H)
        return h.sum(dim=2).flatten(1)  # per-frame sums, concatenated

    def forward(self, obs: Mapping[str, torch.Tensor]) -> torch.Tensor:
        ego = normalise(obs["ego"], "ego").flatten(1)
        if self.n_mask:
            ego = torch.cat([ego, obs[MASK_KEY].float().flatten(1)], 1)
        front = normalise(obs["front"], "front").flatten(1)
        real = self.pool(self.phi_real, normalise(obs["vehicles"], "vehicles"), obs["vehicles_mask"])
        ghost = self.pool(self.phi_ghost, normalise(obs["ghosts"], "ghosts"), obs["ghosts_mask"])
        return torch.cat(
            [self.rho_real(torch.cat([real, ego, front], 1)), self.rho_ghost(torch.cat([ghost, ego], 1))], 1
        )


def obs_to_torch(obs: Mapping[str, object]) -> dict[str, torch.Tensor]:
    """One observation (numpy arrays) -> a batch of one (float32 tensors)."""
    keys = (*OBS_KEYS, MASK_KEY) if MASK_KEY in obs else OBS_KEYS
    return {k: torch.as_tensor(obs[k], dtype=torch.float32).unsqueeze(0) for k in keys}


def obs_signature(space: object) -> dict[str, dict[str, object]]:
    """A JSON-able signature of a Dict observation space: shape and dtype per key."""
    spaces = getattr(space, "spaces", None)
    if spaces is None:
        raise TypeError(f"expected a gymnasium Dict space, got {space!r}")
    return {k: {"shape": list(s.shape), "dtype": str(s.dtype)} for k, s in sorted(spaces.items())}


def masked_argmax(values: np.ndarray, mask: np.ndarray | None, use_mask: bool) -> int:
    """argmax over ``values``; with ``use_mask``, over the actions the mask marks PSA (all of
    them when none is: the shield then substitutes its emergency action anyway)."""
    if use_mask and mask is not None and mask.any():
        values = np.where(mask, values, -np.inf)
    return int(np.argmax(values))


def exploration_set(
    obs: Mapping[str, object], mask: np.ndarray | None, rule: str, n_actions: int
) -> np.ndarray:
    """The actions a random exploration step draws from (indices).

    ``rule``: ``"policy"`` = the policy mask of the newest frame within the acting mask (the
    actions the policy's own jerks can rescue), falling back to the acting mask ``A_PSA`` and then
    to all actions when it is empty; ``"psa"`` = ``A_PSA`` (then all); ``"all"`` = every action
    (the paper's exploration)."""
    if rule not in ("policy", "psa", "all"):
        raise ValueError(f"explore must be 'policy', 'psa' or 'all', got {rule!r}")
    candidates: list[np.ndarray] = []
    psa = None if mask is None else np.asarray(mask, dtype=bool)
    if rule == "policy" and MASK_KEY in obs:
        pol = np.asarray(obs[MASK_KEY])[0] > 0.5
        candidates.append(pol if psa is None else pol & psa)
    if rule != "all" and psa is not None:
        candidates.append(psa)
    for c in candidates:
        if c.any():
            return np.flatnonzero(c)
    return np.arange(n_actions)
