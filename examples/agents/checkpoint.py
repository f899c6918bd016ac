"""Checkpoint format: one directory, human-readable metadata, checksummed payloads.

```
DIR/
  meta.json    format, agent, command, seed, git revision, hyperparameters, env id + kwargs,
               observation-space signature, step, and the sha256 + size of every payload file
  model.pt     the online network's weights only (small: what evaluation and deployment need)
  resume.pt    optional: target network, optimizer, RNG states, training counters
  replay.npz   optional: the replay buffer (compressed; only with resume.pt)
```

``load_checkpoint`` verifies everything before it returns: a missing or unparsable file, a
checksum mismatch (truncation, bit rot), an unknown format version, another agent, other
hyperparameter fields or another observation-space signature raise :class:`CheckpointError`
with a message that names the problem. Tensors are read with ``torch.load(weights_only=True)``
(no arbitrary code runs when a checkpoint is opened). Writes go to a temporary directory that
is renamed into place, so an interrupted save leaves the previous checkpoint intact.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import os
import shutil
import subprocess
import sys
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from shield.types import json_safe

FORMAT = "shield-rl-checkpoint/1"
META, MODEL, RESUME, REPLAY = "meta.json", "model.pt", "resume.pt", "replay.npz"


class CheckpointError(Exception):
    """A checkpoint that cannot be used: corrupt, incomplete, or made for something else."""


@dataclass
class Checkpoint:
    meta: dict[str, Any]
    model: dict[str, torch.Tensor]
    resume: dict[str, Any] | None = None
    replay: dict[str, Any] | None = None


def git_revision(cwd: str | Path | None = None) -> str:
    """``git rev-parse HEAD`` of the checkout (with ``+dirty`` when tracked files changed)."""
    cwd = Path(__file__).resolve().parents[2] if cwd is None else cwd
    try:
        rev = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=cwd, capture_output=True, text=True, check=True, timeout=10
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=cwd,
            capture_output=True,
            text=True,
            timeout=10,
        ).stdout.strip()
        return rev + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _torch_bytes(obj: Any) -> bytes:
    buf = io.BytesIO()
    torch.save(obj, buf)
    return buf.getvalue()


def save_checkpoint(
    directory: str | Path,
    *,
    agent: str,
    hyperparams: Any,
    obs_signature: dict[str, Any],
    seed: int,
    step: int,
    model_state: dict[str, torch.Tensor],
    env: dict[str, Any] | None = None,
    command: list[str] | None = None,
    resume_state: dict[str, Any] | None = None,
    replay_state: dict[str, Any] | None = None,
    extra: dict[str, Any] | None = None,
    revision: str | None = None,
) -> Path:
    """Write a checkpoint directory atomically and return its path. ``revision``: the git
    revision of the code that made the weights (a training run passes the one it started
    at; default: the checkout's now)."""
    directory = Path(directory)
    tmp = directory.with_name(directory.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    files: dict[str, bytes | None] = {MODEL: _torch_bytes(model_state)}
    if resume_state is not None:
        files[RESUME] = _torch_bytes(resume_state)
    for name, data in files.items():
        (tmp / name).write_bytes(data)  # type: ignore[arg-type]
    if replay_state is not None:
        arrays = {f"a.{k}": v for k, v in replay_state["arrays"].items()}
        scalars = {k: v for k, v in replay_state.items() if k != "arrays"}
        arrays["scalars_json"] = np.frombuffer(json.dumps(scalars).encode(), dtype=np.uint8)
        np.savez_compressed(tmp / REPLAY, **arrays)
    payload = {
        name: {"sha256": _sha256(tmp / name), "bytes": (tmp / name).stat().st_size}
        for name in sorted(os.listdir(tmp))
    }
    meta = {
        "format": FORMAT,
        "agent": agent,
        "command": list(sys.argv if command is None else command),
        "seed": int(seed),
        "step": int(step),
        "git_revision": git_revision() if revision is None else revision,
        "hyperparameters": dataclasses.asdict(hyperparams),
        "env": env or {},
        "obs_signature": obs_signature,
        "torch": torch.__version__,
        "files": payload,
        **(extra or {}),
    }
    (tmp / META).write_text(json.dumps(json_safe(meta), indent=2, sort_keys=True, allow_nan=False) + "\n")
    old = directory.with_name(directory.name + ".old")
    shutil.rmtree(old, ignore_errors=True)
    if directory.exists():
        directory.rename(old)
    tmp.rename(directory)
    shutil.rmtree(old, ignore_errors=True)
    return directory


def read_meta(directory: str | Path) -> dict[str, Any]:
    """The parsed ``meta.json`` (raises :class:`CheckpointError`)."""
    path = Path(directory) / META
    if not path.is_file():
        raise CheckpointError(f"{directory}: not a checkpoint (no {META})")
    try:
        meta = json.loads(path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CheckpointError(f"{path}: corrupt metadata ({exc})") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        got = meta.get("format") if isinstance(meta, dict) else type(meta).__name__
        raise CheckpointError(f"{path}: unknown checkpoint format {got!r} (expected {FORMAT!r})")
    for key in ("agent", "seed", "step", "hyperparameters", "obs_signature", "files"):
        if key not in meta:
            raise CheckpointError(f"{path}: metadata lacks {key!r}")
    return meta


def _verified(directory: Path, meta: dict[str, Any], name: str) -> Path | None:
    entry = meta["files"].get(name)
    path = directory / name
    if entry is None:
        return None
    if not path.is_file():
        raise CheckpointError(f"{path}: missing (listed in {META})")
    if path.stat().st_size != entry.get("bytes") or _sha256(path) != entry.get("sha256"):
        raise CheckpointError(
            f"{path}: corrupt (size or sha256 differs from {META}); the file was truncated or altered"
        )
    return path


def _load_torch(path: Path) -> Any:
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - any failure to parse is corruption
        raise CheckpointError(f"{path}: cannot be read ({type(exc).__name__}: {exc})") from None


def check_compatible(
    meta: dict[str, Any], *, agent: str | None, config_cls: type | None, obs_signature: dict[str, Any] | None
) -> None:
    """Raise :class:`CheckpointError` when the checkpoint was made for another setup."""
    if agent is not None and meta["agent"] != agent:
        raise CheckpointError(f"checkpoint is for agent {meta['agent']!r}, not {agent!r}")
    if config_cls is not None:
        fields = {f.name for f in dataclasses.fields(config_cls)}
        stored = set(meta["hyperparameters"])
        if stored != fields:
            raise CheckpointError(
                f"hyperparameters do not match {config_cls.__name__}: "
                f"unknown {sorted(stored - fields)}, missing {sorted(fields - stored)}"
            )
    if obs_signature is not None and meta["obs_signature"] != obs_signature:
        diff = {
            k: (meta["obs_signature"].get(k), obs_signature.get(k))
            for k in sorted(set(meta["obs_signature"]) | set(obs_signature))
            if meta["obs_signature"].get(k) != obs_signature.get(k)
        }
        raise CheckpointError(f"observation space mismatch (key: (checkpoint, env)): {diff}")


def load_checkpoint(
    directory: str | Path,
    *,
    agent: str | None = None,
    config_cls: type | None = None,
    obs_signature: dict[str, Any] | None = None,
    with_resume: bool = False,
) -> Checkpoint:
    """Read and verify a checkpoint; ``with_resume`` also loads the resume state and replay."""
    directory = Path(directory)
    meta = read_meta(directory)
    check_compatible(meta, agent=agent, config_cls=config_cls, obs_signature=obs_signature)
    model_path = _verified(directory, meta, MODEL)
    if model_path is None:
        raise CheckpointError(f"{directory}: no {MODEL} listed in {META}")
    model = _load_torch(model_path)
    if not isinstance(model, dict) or not all(isinstance(v, torch.Tensor) for v in model.values()):
        raise CheckpointError(f"{model_path}: not a state dict of tensors")
    ckpt = Checkpoint(meta, model)
    if with_resume:
        resume_path = _verified(directory, meta, RESUME)
        replay_path = _verified(directory, meta, REPLAY)
        if resume_path is None or replay_path is None:
            raise CheckpointError(f"{directory}: holds no resume state (saved without {RESUME} / {REPLAY})")
        ckpt.resume = _load_torch(resume_path)
        try:
            with np.load(replay_path, allow_pickle=False) as z:
                scalars = json.loads(bytes(z["scalars_json"]).decode())
                arrays = {k[2:]: z[k] for k in z.files if k.startswith("a.")}
        except (OSError, ValueError, KeyError, zipfile.BadZipFile, json.JSONDecodeError) as exc:
            raise CheckpointError(f"{replay_path}: cannot be read ({exc})") from None
        ckpt.replay = {"arrays": arrays, **scalars}
    return ckpt


def hyperparams_from_meta(meta: dict[str, Any], config_cls: type) -> Any:
    """Rebuild the frozen hyperparameter dataclass stored in ``meta``."""
    check_compatible(meta, agent=None, config_cls=config_cls, obs_signature=None)
    try:
        return config_cls(**meta["hyperparameters"])
    except (TypeError, ValueError) as exc:
        raise CheckpointError(f"hyperparameters cannot build {config_cls.__name__}: {exc}") from None
