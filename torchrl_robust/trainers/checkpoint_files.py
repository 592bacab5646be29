"""A run's checkpoint folders and ``result.json`` as files: names, manifests, verification. No torch.

What can be known about a run without loading a tensor: which checkpoint folders it has and at
which frames (their names), whether a folder's files match its ``manifest.json`` (sizes and
SHA-256), whether the run finished (``result.json``). The evaluation job's resume check and the
record of evaluation sweeps use only this, so a rerun that finds its work done imports no torch;
:mod:`.checkpoint` (saving and loading, replay buffers, RNG states, the converter) builds on it.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import warnings
from pathlib import Path
from typing import Any

__all__ = [
    "BUFFER_FILE",
    "FORMAT_VERSION",
    "MANIFEST",
    "RESULT_FILE",
    "STATE_FILE",
    "CheckpointError",
    "CheckpointWarning",
    "checkpoint_folders",
    "checkpoint_frames",
    "newest_valid_checkpoint",
    "read_result",
    "run_complete",
    "verify_checkpoint",
]

#: The checkpoint format written (older ones are refused with the converter to run, ``--upgrade``).
FORMAT_VERSION = 2
#: A checkpoint folder's list of its files with their sizes and SHA-256, written last.
MANIFEST = "manifest.json"
#: The networks, optimisers, run state and RNG states of a checkpoint.
STATE_FILE = "state.pt"
#: The filled rows of the replay buffer (resumes need it; a record's slim checkpoints have none).
BUFFER_FILE = "buffer.pt"
UPGRADE_COMMAND = "python -m torchrl_robust.trainers.checkpoint --upgrade <run dir>"
_NAME = re.compile(r"^checkpoint-(\d+)(?:-r(\d+))?$")
_CHUNK = 1 << 20


class CheckpointError(RuntimeError):
    """A checkpoint that cannot be used: damaged, incomplete, of an old format, or unsafe to load."""


class CheckpointWarning(UserWarning):
    """Something on disk could not be used and was worked around; the message names it and how.

    A checkpoint skipped for an older one, a seed-stacked job resumed from an older common
    frame, a buffer-less resume that was asked for, a torn ``result.json`` rebuilt.
    """


#: A training run's result, written last: a run is complete when it says so.
RESULT_FILE = "result.json"


def read_result(run_dir: str | os.PathLike) -> dict[str, Any] | None:
    """A run's ``result.json``, or ``None`` when it has none or it is unreadable.

    An unreadable one (empty or torn: a power cut before its write reached the disk, a full
    disk, a copy cut short) warns with a :class:`CheckpointWarning` naming it and counts as
    missing, so the training command rebuilds it from the run's final checkpoint (which holds
    the final evaluation) instead of failing on a ``JSONDecodeError``.

    Examples:
        >>> import tempfile
        >>> run = Path(tempfile.mkdtemp())
        >>> _ = (run / "result.json").write_text('{"status": "comp')
        >>> with warnings.catch_warnings(record=True) as caught:
        ...     warnings.simplefilter("always")
        ...     read_result(run), "result.json is unreadable" in str(caught[0].message)
        (None, True)
    """
    path = Path(run_dir) / RESULT_FILE
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        return None
    try:
        result = json.loads(raw.decode())
        if not isinstance(result, dict):
            raise ValueError(f"a JSON {type(result).__name__}, not an object")
    except ValueError as err:  # JSONDecodeError and UnicodeDecodeError are ValueErrors
        warnings.warn(
            f"{path} is unreadable ({len(raw)} bytes: {err}); it counts as missing: the training command "
            "rebuilds it from the run's final checkpoint, which holds the final evaluation (nothing is "
            "trained or evaluated again).",
            CheckpointWarning,
            stacklevel=2,
        )
        return None
    return result


def run_complete(run_dir: str | os.PathLike) -> bool:
    """Whether a training run finished: its ``result.json`` (written last) says ``complete``.

    An unreadable ``result.json`` is not complete (:func:`read_result` warns about it).

    Examples:
        >>> import tempfile
        >>> run_complete(tempfile.mkdtemp())
        False
    """
    result = read_result(run_dir)
    return result is not None and result.get("status") == "complete"


# ---------------------------------------------------------------------- folders
def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(_CHUNK):
            digest.update(chunk)
    return digest.hexdigest()


def _sort_key(path: Path) -> tuple[int, int]:
    match = _NAME.match(path.name)
    return (int(match.group(1)), int(match.group(2) or 0)) if match else (-1, -1)


def checkpoint_frames(path: str | os.PathLike) -> int | None:
    """The frame count a checkpoint folder's name gives (``checkpoint-<frames>[-r<n>]``), else ``None``.

    Examples:
        >>> checkpoint_frames("checkpoints/checkpoint-000000002000-r1"), checkpoint_frames("latest")
        (2000, None)
    """
    frames = _sort_key(Path(path))[0]
    return None if frames < 0 else frames


def _own_file(name: Any) -> bool:
    """Whether a manifest entry names a file directly inside the checkpoint folder."""
    return isinstance(name, str) and name not in ("", ".", "..") and Path(name).name == name


def _no_manifest_reason(path: Path) -> str:
    if (path / BUFFER_FILE).exists():  # only the current format writes buffer.pt
        return (
            f"no {MANIFEST}, though its files are of the current format ({BUFFER_FILE}): its manifest was "
            f"lost, so its files cannot be checked. `{UPGRADE_COMMAND}` checks them (safe load, zip "
            "CRC-32) and writes the manifest again, keeping every file; or restore a copy"
        )
    if (path / STATE_FILE).exists():
        return (
            f"no {MANIFEST}: written by an older torchrl_robust (format 1), or a current one that lost its "
            f"manifest; `{UPGRADE_COMMAND}` tells them apart and converts or re-manifests it, keeping "
            "every file"
        )
    return f"incomplete (no {MANIFEST}, no {STATE_FILE})"


def _manifest(path: Path) -> dict[str, Any] | str:
    """The folder's manifest (``{file name: {"size", "sha256"}}``), or why there is none usable."""
    manifest = path / MANIFEST
    if not manifest.exists():
        return _no_manifest_reason(path)
    try:
        content = json.loads(manifest.read_text())
        files = content["files"]
        if not isinstance(files, dict):
            raise TypeError(f"'files' is a {type(files).__name__}, not an object")
    except (ValueError, KeyError, TypeError) as err:
        return f"{MANIFEST} is unreadable ({err})"
    if content.get("format") != FORMAT_VERSION:
        return f"{MANIFEST} is format {content.get('format')}, this torchrl_robust reads {FORMAT_VERSION}"
    for name, entry in files.items():
        if not _own_file(name):
            # a manifest names only its own folder's files: anything else is not ours to check or read
            return f"{MANIFEST} lists {name!r}, a path outside the checkpoint folder: refusing the checkpoint"
        if not isinstance(entry, dict) or not (
            isinstance(entry.get("size"), int) and isinstance(entry.get("sha256"), str)
        ):
            return f"{MANIFEST} is unreadable (its entry for {name} has no integer size and SHA-256)"
    return files


def checkpoint_folders(root: str | os.PathLike) -> list[Path]:
    """The checkpoint folders under ``root`` (``checkpoint-<frames>[-r<n>]``), newest first.

    Ordered by frames, then revision.

    Not the ``latest`` pointer first: a kill between a save's rename and its pointer swap leaves
    ``latest`` naming the previous folder while the new one is complete (its manifest was written
    and synced before the rename). Whatever comes first is verified before use.
    """
    root = Path(root)
    return sorted(
        (p for p in root.glob("checkpoint-*") if p.is_dir() and _NAME.match(p.name)),
        key=_sort_key,
        reverse=True,
    )


def verify_checkpoint(
    path: str | os.PathLike, *, hashes: bool = True, only: tuple[str, ...] | None = None
) -> str | None:
    """Why the checkpoint in ``path`` cannot be used, or ``None`` when it matches its manifest.

    Args:
        path: a checkpoint folder.
        hashes: also compare SHA-256 digests (sizes alone catch truncation and are free).
        only: check just these files, which must be listed in the manifest (a file it does
            not list is never read unchecked); default: every file it lists.
    """
    path = Path(path)
    files = _manifest(path)
    if isinstance(files, str):
        return files
    if only is not None:
        if missing := [name for name in only if name not in files]:
            on_disk = [name for name in missing if (path / name).exists()]
            why = f" ({', '.join(on_disk)} is on disk, unchecked: it is not read)" if on_disk else ""
            return f"{MANIFEST} does not list {', '.join(missing)}{why}"
        files = {name: files[name] for name in only}
    for name, expected in files.items():
        file = path / name
        if not file.is_file():
            return f"{name} is missing"
        size = file.stat().st_size
        if size != expected["size"]:
            return f"{name} is {size} bytes, the manifest says {expected['size']} (truncated?)"
        if hashes and _sha256(file) != expected["sha256"]:
            return f"{name} does not match its SHA-256 in the manifest (damaged or modified)"
    return None


def newest_valid_checkpoint(root: str | os.PathLike) -> Path | None:
    """The newest checkpoint folder whose ``state.pt`` matches its manifest; ``None`` when there are none.

    The folder :meth:`.checkpoint.CheckpointManager.load` would load without a buffer, found from the
    files alone: a failing one is skipped with a :class:`CheckpointWarning` naming it and why.

    Raises:
        CheckpointError: checkpoints exist but none is valid (each one's reason is listed).

    Examples:
        >>> import tempfile
        >>> newest_valid_checkpoint(tempfile.mkdtemp()) is None
        True
    """
    skipped: list[str] = []
    for path in checkpoint_folders(root):
        reason = verify_checkpoint(path, only=(STATE_FILE,))
        if reason is not None:
            skipped.append(f"{path.name}: {reason}")
            continue
        if skipped:
            warnings.warn(
                f"checkpoints in {root} skipped ({'; '.join(skipped)}); using {path.name} instead.",
                CheckpointWarning,
                stacklevel=2,
            )
        return path
    if skipped:
        raise CheckpointError(
            f"no usable checkpoint in {root}: " + "; ".join(skipped) + ". Delete the folder to start the run "
            "again, or restore a copy."
        )
    return None
