"""Atomic checkpoints: write a new folder, then switch a ``latest`` pointer with ``os.replace``.

A kill at any moment leaves the previous checkpoint intact: the new one is
written under a temporary name, renamed once complete, and only then does
``latest`` (itself replaced atomically) point to it. Older checkpoints are
removed after the switch.
"""

from __future__ import annotations

import json
import os
import random
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torchrl.data import ReplayBuffer

__all__ = ["CheckpointManager", "get_rng_state", "run_complete", "set_rng_state"]


def run_complete(run_dir: str | os.PathLike) -> bool:
    """Whether a training run finished: its ``result.json`` (written last) says ``complete``.

    Examples:
        >>> import tempfile
        >>> run_complete(tempfile.mkdtemp())
        False
    """
    result = Path(run_dir) / "result.json"
    return result.exists() and json.loads(result.read_text()).get("status") == "complete"


def get_rng_state() -> dict[str, Any]:
    """Python, numpy and torch RNG states."""
    state = {
        "python": random.getstate(),
        "numpy": np.random.get_state(),  # noqa: NPY002 - the legacy global RNG other libraries use
        "torch": torch.get_rng_state(),
    }
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def set_rng_state(state: dict[str, Any]) -> None:
    """Restores what :func:`get_rng_state` returned."""
    random.setstate(state["python"])
    np.random.set_state(state["numpy"])  # noqa: NPY002
    torch.set_rng_state(state["torch"])
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


class CheckpointManager:
    """Saves and loads ``<root>/checkpoint-<frames>/{state.pt, buffer/}`` with a ``latest`` pointer.

    Args:
        root: the folder holding the checkpoints (inside the run directory).
        keep: how many complete checkpoints to keep (at least 1).

    Examples:
        >>> import tempfile
        >>> root = tempfile.mkdtemp()
        >>> ckpt = CheckpointManager(root)
        >>> _ = ckpt.save({"frames": 10}, frames=10)
        >>> ckpt.load()[0]["frames"]
        10
    """

    def __init__(self, root: str | os.PathLike, keep: int = 1) -> None:
        self.root = Path(root)
        self.keep = max(1, keep)

    @property
    def latest_path(self) -> Path | None:
        """The folder of the last complete checkpoint, or ``None``."""
        pointer = self.root / "latest"
        if not pointer.exists():
            return None
        path = self.root / pointer.read_text().strip()
        return path if (path / "state.pt").exists() else None

    def save(self, state: dict[str, Any], frames: int, buffer: ReplayBuffer | None = None) -> Path:
        """Writes ``state`` (and the replay buffer) atomically; returns the checkpoint folder."""
        self.root.mkdir(parents=True, exist_ok=True)
        name = f"checkpoint-{frames:012d}"
        revision = 0
        while (self.root / name).exists():  # same frame count saved again (resume, signal): new name
            revision += 1
            name = f"checkpoint-{frames:012d}-r{revision}"
        final, tmp = self.root / name, self.root / f".{name}.tmp"
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir()
        torch.save(state, tmp / "state.pt")
        if buffer is not None:
            buffer.dumps(tmp / "buffer")
        os.replace(tmp, final)
        pointer_tmp = self.root / ".latest.tmp"
        pointer_tmp.write_text(name)
        os.replace(pointer_tmp, self.root / "latest")
        self._prune(keep_name=name)  # only once `latest` points at the new, complete folder
        return final

    def _prune(self, keep_name: str) -> None:
        done = sorted(
            (p for p in self.root.glob("checkpoint-*") if p.is_dir()), key=lambda p: p.stat().st_mtime
        )
        others = [p for p in done if p.name != keep_name]
        for path in others[: max(0, len(others) - (self.keep - 1))]:
            shutil.rmtree(path, ignore_errors=True)

    def load(self, buffer: ReplayBuffer | None = None) -> tuple[dict[str, Any], Path] | None:
        """Loads the latest checkpoint (filling ``buffer``); ``None`` when there is none."""
        path = self.latest_path
        if path is None:
            return None
        state = torch.load(path / "state.pt", weights_only=False)
        if buffer is not None and (path / "buffer").exists():
            buffer.loads(path / "buffer")
        return state, path
