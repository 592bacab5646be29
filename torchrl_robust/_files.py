"""Whole-file writes that a kill or a power cut cannot tear.

A run folder is read back on every resume (``config.yaml``, ``result.json``): a file written in place and
killed half-way parses as a shorter, different config (a torn ``config.yaml`` lost its ``algo.name`` to a
SIGKILL in the kill soak of 2026-12-21), so every such file is written beside itself, flushed to disk,
then renamed over the old one. A reader sees the previous file or the new one, never part of either.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from omegaconf import OmegaConf

__all__ = ["save_yaml_atomic", "write_text_atomic"]


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Writes ``text`` to ``path`` through a flushed sibling file and an ``os.replace``.

    Args:
        path: the file to (re)write; its folder must exist.
        text: the whole new content.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Examples:
        >>> import tempfile
        >>> from pathlib import Path
        >>> from torchrl_robust._files import write_text_atomic
        >>> folder = Path(tempfile.mkdtemp())
        >>> write_text_atomic(folder / "note.txt", "whole").read_text()
        'whole'
        >>> sorted(p.name for p in folder.iterdir())  # no sibling left behind
        ['note.txt']
    """
    path = Path(path)
    # the process id keeps two writers of one file (concurrent sweep jobs) off each other's sibling
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())  # a power cut leaves the previous file or this one, never an empty one
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)  # only left when the write itself failed (a full disk)
    return path


def save_yaml_atomic(config: Any, path: str | Path) -> Path:
    """:func:`omegaconf.OmegaConf.save`, written with :func:`write_text_atomic`.

    Args:
        config: a ``DictConfig``, dataclass or plain container.
        path: the YAML file to (re)write.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Examples:
        >>> import tempfile
        >>> from pathlib import Path
        >>> from omegaconf import OmegaConf
        >>> from torchrl_robust._files import save_yaml_atomic
        >>> path = save_yaml_atomic({"algo": {"name": "ear_ddpg"}}, Path(tempfile.mkdtemp()) / "config.yaml")
        >>> OmegaConf.load(path).algo.name
        'ear_ddpg'
    """
    return write_text_atomic(path, OmegaConf.to_yaml(config))
