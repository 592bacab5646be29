"""Verified, atomic checkpoints that load without running code.

Layout: ``<root>/checkpoint-<frames>[-r<n>]/{state.pt, buffer.pt, manifest.json}`` and a
``<root>/latest`` pointer holding the newest folder's name.

- **Atomic.** A checkpoint is written under a temporary name, every file and the folder are
  fsynced, ``manifest.json`` (each file's size and SHA-256) is written last, the folder is
  renamed, and only then is ``latest`` replaced (``os.replace``, then the folder is fsynced). A
  kill or power cut at any moment leaves the previous checkpoints intact.
- **Verified.** :meth:`CheckpointManager.load` checks the manifest before it reads a file. A
  checkpoint that fails (a truncated ``state.pt``, a damaged buffer, a missing file) is skipped
  with a :class:`CheckpointWarning` naming it and the reason, and the newest valid one of the
  last ``keep`` (default 2) is loaded; with none valid, a :class:`CheckpointError` lists them all.
- **No code runs on load.** Every file is read with ``torch.load(weights_only=True)``: the RNG
  states are stored as tensors and plain types (:func:`get_rng_state`), so nothing else is
  needed, and a crafted pickle is refused. Checkpoints written before this format (no
  manifest, numpy objects in the RNG state, a TorchRL ``buffer/`` dump whose ``prefetch.pkl``
  is a plain pickle) are refused with a message naming the one-off converter,
  ``python -m torchrl_robust.trainers.checkpoint --upgrade <run dir>``.
- **Small.** Only the filled rows of a ``TensorStorage`` buffer are saved (TorchRL's
  ``ReplayBuffer.dumps`` writes the whole capacity: 95 MB for 1,000 Hopper frames in a 5e5
  buffer), with the writer's cursor and the sampler's state; loading restores the same capacity.
  Files are written with ``torch.save`` (plain ``write`` calls), not through memory maps, so a
  full disk is an ``OSError`` that cleans up rather than a ``SIGBUS``; free space is also checked
  (``shutil.disk_usage``) before anything is written.
"""

from __future__ import annotations

import argparse
import errno
import hashlib
import json
import os
import random
import re
import shutil
import sys
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import ReplayBuffer
from torchrl.data.replay_buffers.storages import TensorStorage

__all__ = [
    "FORMAT_VERSION",
    "CheckpointError",
    "CheckpointManager",
    "CheckpointWarning",
    "get_rng_state",
    "load_buffer",
    "main",
    "run_complete",
    "save_buffer",
    "set_rng_state",
    "upgrade_checkpoints",
]

FORMAT_VERSION = 2
MANIFEST = "manifest.json"
STATE_FILE = "state.pt"
BUFFER_FILE = "buffer.pt"
UPGRADE_COMMAND = "python -m torchrl_robust.trainers.checkpoint --upgrade <run dir>"
_NAME = re.compile(r"^checkpoint-(\d+)(?:-r(\d+))?$")
_CHUNK = 1 << 20


class CheckpointError(RuntimeError):
    """A checkpoint that cannot be used: damaged, incomplete, of an old format, or unsafe to load."""


class CheckpointWarning(UserWarning):
    """A checkpoint was skipped (the message names it and why) and an older one loaded instead."""


def run_complete(run_dir: str | os.PathLike) -> bool:
    """Whether a training run finished: its ``result.json`` (written last) says ``complete``.

    Examples:
        >>> import tempfile
        >>> run_complete(tempfile.mkdtemp())
        False
    """
    result = Path(run_dir) / "result.json"
    return result.exists() and json.loads(result.read_text()).get("status") == "complete"


# ---------------------------------------------------------------------- RNG states
def get_rng_state() -> dict[str, Any]:
    """Python, numpy and torch RNG states, as tensors and plain types (they load under ``weights_only``).

    Examples:
        >>> import random
        >>> state = get_rng_state()
        >>> first = random.random()
        >>> set_rng_state(state)
        >>> random.random() == first
        True
    """
    version, internal, gauss = random.getstate()
    np_state = np.random.get_state(legacy=False)  # noqa: NPY002 - the legacy global RNG other libraries use
    state: dict[str, Any] = {
        # python's Mersenne Twister: 625 ints below 2**32, exact in int64
        "python": {"version": version, "state": torch.tensor(internal, dtype=torch.int64), "gauss": gauss},
        "numpy": {
            "bit_generator": np_state["bit_generator"],
            "key": torch.from_numpy(np_state["state"]["key"].astype(np.int64)),
            "pos": int(np_state["state"]["pos"]),
            "has_gauss": int(np_state["has_gauss"]),
            "gauss": float(np_state["gauss"]),
        },
        "torch": torch.get_rng_state(),
    }
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def _numpy_state(state: Any) -> Any:
    """The argument ``np.random.set_state`` takes, from :func:`get_rng_state`'s ``numpy`` entry."""
    if not isinstance(state, dict):  # the pre-2 format: np.random.get_state()'s tuple
        return state
    return {
        "bit_generator": state["bit_generator"],
        "state": {"key": state["key"].numpy().astype(np.uint32), "pos": state["pos"]},
        "has_gauss": state["has_gauss"],
        "gauss": state["gauss"],
    }


def set_rng_state(state: dict[str, Any]) -> None:
    """Restores what :func:`get_rng_state` returned."""
    python = state["python"]
    if isinstance(python, dict):
        random.setstate((python["version"], tuple(python["state"].tolist()), python["gauss"]))
    else:  # the pre-2 format: random.getstate()'s tuple
        random.setstate(python)
    np.random.set_state(_numpy_state(state["numpy"]))  # noqa: NPY002
    torch.set_rng_state(state["torch"])
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


# ---------------------------------------------------------------------- replay buffers
def _storage(buffer: ReplayBuffer) -> TensorStorage:
    storage = buffer.storage
    if not isinstance(storage, TensorStorage):
        raise TypeError(
            f"checkpoints save a replay buffer's TensorStorage (LazyTensorStorage, LazyMemmapStorage); "
            f"this buffer has a {type(storage).__name__}: use one of those, or save it yourself with "
            "buffer.dumps(path) and pass buffer=None."
        )
    return storage


def _buffer_payload(buffer: ReplayBuffer) -> dict[str, Any]:
    """What :func:`save_buffer` writes: the filled rows, the capacity and the write/sample state."""
    storage = _storage(buffer)
    n = len(storage)
    # a RoundRobinWriter fills rows 0..n-1 (all of them once it wraps): slicing keeps exactly those;
    # clone() so torch.save writes n rows, not the whole capacity the slice is a view of
    data = storage._storage[:n].clone().to_dict() if n else None
    rng = getattr(buffer, "_rng", None)
    return {
        "format": FORMAT_VERSION,
        "capacity": int(storage.max_size),
        "len": n,
        "data": data,
        "writer": buffer._writer.state_dict(),
        "sampler": buffer._sampler.state_dict(),
        "rng": None if rng is None else rng.get_state(),
    }


def save_buffer(buffer: ReplayBuffer, path: str | os.PathLike) -> None:
    """Writes a replay buffer's filled rows and write/sample state to ``path`` (one ``torch.save`` file).

    Args:
        buffer: a replay buffer on a ``TensorStorage`` (``LazyTensorStorage``, ``LazyMemmapStorage``).
        path: the file to write.

    Examples:
        >>> import tempfile
        >>> from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
        >>> rb = TensorDictReplayBuffer(storage=LazyTensorStorage(1000), batch_size=4)
        >>> _ = rb.extend(TensorDict({"obs": torch.arange(10.0)}, [10]))
        >>> path = Path(tempfile.mkdtemp()) / "buffer.pt"
        >>> save_buffer(rb, path)
        >>> again = TensorDictReplayBuffer(storage=LazyTensorStorage(1000), batch_size=4)
        >>> load_buffer(again, path)
        >>> len(again), again.storage.max_size, again._writer._cursor
        (10, 1000, 10)
    """
    _write(Path(path), _buffer_payload(buffer))


def load_buffer(buffer: ReplayBuffer, path: str | os.PathLike) -> None:
    """Fills ``buffer`` (emptied first) from a :func:`save_buffer` file; its capacity must match.

    Raises:
        CheckpointError: the file was saved from a buffer of another capacity, or holds
            objects ``weights_only`` refuses.
    """
    path = Path(path)
    payload = _torch_load(path)
    storage = _storage(buffer)
    if payload["capacity"] != storage.max_size:
        raise CheckpointError(
            f"{path} holds a replay buffer of capacity {payload['capacity']}, this one has "
            f"{storage.max_size}: build the buffer with the saved capacity (optim.buffer_size="
            f"{payload['capacity']})."
        )
    if len(buffer):
        buffer.empty()
    if payload["len"]:
        data = TensorDict(payload["data"], batch_size=[payload["len"]])
        storage.set(torch.arange(payload["len"]), data)
    buffer._writer.load_state_dict(payload["writer"])
    buffer._sampler.load_state_dict(payload["sampler"])
    if payload["rng"] is not None:
        rng = torch.Generator()
        rng.set_state(payload["rng"])
        buffer.set_rng(rng)


def _legacy_buffer_payload(folder: Path) -> dict[str, Any]:
    """A pre-2 ``buffer/`` (TorchRL's ``dumps``) as :func:`save_buffer`'s payload; never unpickles."""
    meta = json.loads((folder / "storage" / "storage_metadata.json").read_text())
    if meta.get("is_pytree"):
        raise CheckpointError(f"{folder} holds a pytree storage, which the converter does not read.")
    n = int(meta["len"])
    # allow_pickle=False: only the memmap'd tensors are read, never a pickled entry
    full = TensorDict.load_memmap(folder / "storage", allow_pickle=False)
    writer = json.loads((folder / "writer" / "metadata.json").read_text())
    return {
        "format": FORMAT_VERSION,
        "capacity": int(full.batch_size[0]),
        "len": n,
        "data": full[:n].clone().to_dict() if n else None,
        "writer": {"_cursor": writer["cursor"], "_write_count": writer.get("write_count", n)},
        "sampler": {},  # the trainer's RandomSampler keeps no state
        "rng": None,
    }


# ---------------------------------------------------------------------- files
def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _write(path: Path, obj: Any) -> None:
    """``torch.save`` through ordinary writes, then fsync (so a full disk raises, never SIGBUS)."""
    with open(path, "wb") as f:
        torch.save(obj, f)
        f.flush()
        os.fsync(f.fileno())


def _os_error(err: BaseException | None) -> OSError | None:
    """The disk-full ``OSError`` behind ``err``: ``torch.save`` re-raises ENOSPC as a zip RuntimeError."""
    while err is not None:
        if isinstance(err, OSError) and err.errno in (errno.ENOSPC, errno.EDQUOT):
            return err
        err = err.__cause__ or err.__context__
    return None


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(_CHUNK):
            digest.update(chunk)
    return digest.hexdigest()


def _torch_load(path: Path) -> Any:
    try:
        return torch.load(path, weights_only=True)
    except Exception as err:  # UnpicklingError for refused globals, RuntimeError for a bad zip
        raise CheckpointError(
            f"{path} cannot be loaded safely (torch.load(weights_only=True) refused it: "
            f"{str(err).splitlines()[0]}). A checkpoint from an older torchrl_robust is converted once "
            f"with `{UPGRADE_COMMAND}`; anything else did not come from this package: do not load it."
        ) from err


def _nbytes(obj: Any) -> int:
    if isinstance(obj, torch.Tensor):
        return obj.numel() * obj.element_size()
    if isinstance(obj, TensorDictBase):
        return int(obj.bytes())
    if isinstance(obj, dict):
        return sum(_nbytes(v) for v in obj.values())
    if isinstance(obj, (list, tuple)):
        return sum(_nbytes(v) for v in obj)
    return 64  # a python scalar or string: pickled in a few bytes


def _sort_key(path: Path) -> tuple[int, int]:
    match = _NAME.match(path.name)
    return (int(match.group(1)), int(match.group(2) or 0)) if match else (-1, -1)


def _manifest(path: Path) -> dict[str, Any] | str:
    """The folder's manifest, or why there is none usable."""
    manifest = path / MANIFEST
    if not manifest.exists():
        if (path / STATE_FILE).exists():
            return (
                f"no {MANIFEST}: written by an older torchrl_robust (format 1); convert it once with "
                f"`{UPGRADE_COMMAND}`"
            )
        return f"incomplete (no {MANIFEST}, no {STATE_FILE})"
    try:
        content = json.loads(manifest.read_text())
        files = content["files"]
    except (ValueError, KeyError, TypeError) as err:
        return f"{MANIFEST} is unreadable ({err})"
    if content.get("format") != FORMAT_VERSION:
        return f"{MANIFEST} is format {content.get('format')}, this torchrl_robust reads {FORMAT_VERSION}"
    return files


class CheckpointManager:
    """Saves and loads verified checkpoints ``<root>/checkpoint-<frames>/`` with a ``latest`` pointer.

    Args:
        root: the folder holding the checkpoints (inside the run directory).
        keep: how many valid checkpoints to keep (at least 1; 2 leaves one to fall back to).

    Examples:
        >>> import tempfile
        >>> root = Path(tempfile.mkdtemp())
        >>> ckpt = CheckpointManager(root)
        >>> _ = ckpt.save({"frames": 10}, frames=10)
        >>> _ = ckpt.save({"frames": 20}, frames=20)
        >>> ckpt.load()[0]["frames"]
        20
        >>> _ = (root / "checkpoint-000000000020" / "state.pt").write_bytes(b"truncated")
        >>> with warnings.catch_warnings(record=True) as caught:
        ...     warnings.simplefilter("always")
        ...     state, path = ckpt.load()
        >>> state["frames"], path.name, "state.pt is 9 bytes" in str(caught[0].message)
        (10, 'checkpoint-000000000010', True)
    """

    def __init__(self, root: str | os.PathLike, keep: int = 2) -> None:
        if keep < 1:
            raise ValueError(f"keep={keep}: keep at least 1 checkpoint (2 leaves one to fall back to).")
        self.root = Path(root)
        self.keep = keep

    # ------------------------------------------------------------------ listing
    def folders(self) -> list[Path]:
        """Checkpoint folders, newest first: the one ``latest`` names, then by frames and revision."""
        found = sorted(
            (p for p in self.root.glob("checkpoint-*") if p.is_dir() and _NAME.match(p.name)),
            key=_sort_key,
            reverse=True,
        )
        pointer = self.root / "latest"
        named = self.root / pointer.read_text().strip() if pointer.is_file() else None
        if named in found:
            found.remove(named)
            found.insert(0, named)
        return found

    @property
    def latest_path(self) -> Path | None:
        """The newest checkpoint folder, or ``None`` when there is none (not verified: see :meth:`load`)."""
        folders = self.folders()
        return folders[0] if folders else None

    def verify(
        self, path: str | os.PathLike, *, hashes: bool = True, only: tuple[str, ...] | None = None
    ) -> str | None:
        """Why the checkpoint in ``path`` cannot be used, or ``None`` when it matches its manifest.

        Args:
            path: a checkpoint folder.
            hashes: also compare SHA-256 digests (sizes alone catch truncation and are free).
            only: check just these files (they must be in the manifest); default: all of them.
        """
        path = Path(path)
        files = _manifest(path)
        if isinstance(files, str):
            return files
        if only is not None:
            if missing := [name for name in only if name not in files]:
                return f"{MANIFEST} does not list {', '.join(missing)}"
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

    # ------------------------------------------------------------------ save
    def save(
        self,
        state: dict[str, Any],
        frames: int,
        buffer: ReplayBuffer | None = None,
        *,
        name: str | None = None,
    ) -> Path:
        """Writes ``state`` (and the replay buffer's filled rows) atomically; returns the checkpoint folder.

        Args:
            state: tensors and plain python types (what loads under ``weights_only=True``).
            frames: the frame count, which names the folder (``checkpoint-<frames>``).
            buffer: a replay buffer on a ``TensorStorage``, saved beside the state.
            name: the folder's name instead of ``checkpoint-<frames>`` (it must match that pattern).

        Raises:
            CheckpointError: not enough free space, or the write failed; the temporary folder is
                removed and the previous checkpoints are intact.
        """
        self.root.mkdir(parents=True, exist_ok=True)
        if name is None:
            name = f"checkpoint-{frames:012d}"
            revision = 0
            while (self.root / name).exists():  # same frame count saved again (resume, signal): new name
                revision += 1
                name = f"checkpoint-{frames:012d}-r{revision}"
        elif not _NAME.match(name) or (self.root / name).exists():
            raise ValueError(f"name={name!r}: use a new folder name of the form checkpoint-<frames>[-r<n>].")
        payload = None if buffer is None else _buffer_payload(buffer)
        self._check_free_space(_nbytes(state) + _nbytes(payload))
        final, tmp = self.root / name, self.root / f".{name}.tmp"
        pointer_tmp = self.root / ".latest.tmp"
        shutil.rmtree(tmp, ignore_errors=True)
        try:
            tmp.mkdir()
            _write(tmp / STATE_FILE, state)
            if payload is not None:
                _write(tmp / BUFFER_FILE, payload)
            files = {p.name: {"size": p.stat().st_size, "sha256": _sha256(p)} for p in sorted(tmp.iterdir())}
            manifest = {"format": FORMAT_VERSION, "frames": int(frames), "files": files}
            with open(tmp / MANIFEST, "w") as f:  # last: its presence means every file is complete
                json.dump(manifest, f, indent=1)
                f.flush()
                os.fsync(f.fileno())
            _fsync_dir(tmp)
            os.replace(tmp, final)
            _fsync_dir(self.root)  # the rename is durable before the pointer names the folder
            with open(pointer_tmp, "w") as f:
                f.write(name)
                f.flush()
                os.fsync(f.fileno())
            os.replace(pointer_tmp, self.root / "latest")
            _fsync_dir(self.root)
        except BaseException as err:
            shutil.rmtree(tmp, ignore_errors=True)
            pointer_tmp.unlink(missing_ok=True)
            if not isinstance(err, Exception):  # KeyboardInterrupt, SystemExit: not ours to reword
                raise
            cause = _os_error(err)
            hint = " The disk is full: free some space (or move the run) and resume." if cause else ""
            raise CheckpointError(
                f"writing checkpoint {final} failed ({cause or err}); the temporary files were removed "
                f"and the previous checkpoints in {self.root} are intact.{hint}"
            ) from err
        self._prune(keep_name=name)  # only once `latest` points at the new, complete folder
        return final

    def _check_free_space(self, needed: int) -> None:
        needed = int(needed * 1.1) + (1 << 20)  # zip headers, the manifest; a margin for other writers
        free = shutil.disk_usage(self.root).free
        if free < needed:
            raise CheckpointError(
                f"not enough disk space for a checkpoint in {self.root}: it needs about "
                f"{needed / 1e6:.1f} MB and {free / 1e6:.1f} MB are free. Nothing was written and the "
                "previous checkpoints are intact: free some space (or move the run) and resume."
            )

    def _prune(self, keep_name: str) -> None:
        """Keeps the new checkpoint and the newest ``keep - 1`` others that pass a size check."""
        kept = 1
        for path in self.folders():
            if path.name == keep_name:
                continue
            if kept < self.keep and self.verify(path, hashes=False) is None:
                kept += 1
            else:  # older than the kept ones, or damaged: it can never be loaded
                shutil.rmtree(path, ignore_errors=True)
        for stale in self.root.glob(".checkpoint-*.tmp"):  # left by a process killed mid-save
            shutil.rmtree(stale, ignore_errors=True)

    # ------------------------------------------------------------------ load
    def load(self, buffer: ReplayBuffer | None = None) -> tuple[dict[str, Any], Path] | None:
        """Loads the newest valid checkpoint (filling ``buffer``); ``None`` when there is none.

        Each candidate is checked against its manifest (sizes and SHA-256) before any file is
        read (``buffer.pt`` only when ``buffer`` is given); a failing one is skipped with a
        :class:`CheckpointWarning` naming it and why.

        Raises:
            CheckpointError: checkpoints exist but none is valid (each one's reason is listed).
        """
        skipped: list[str] = []
        # without a buffer to fill, the buffer file is not read, so its damage does not matter here
        only = None if buffer is not None else (STATE_FILE,)
        for path in self.folders():
            reason = self.verify(path, only=only)
            if reason is None:
                try:
                    state = _torch_load(path / STATE_FILE)
                    if buffer is not None and (path / BUFFER_FILE).exists():
                        load_buffer(buffer, path / BUFFER_FILE)
                except CheckpointError as err:
                    reason = str(err)
            if reason is not None:
                skipped.append(f"{path.name}: {reason}")
                continue
            if skipped:
                warnings.warn(
                    f"checkpoints in {self.root} skipped ({'; '.join(skipped)}); loaded {path.name} instead.",
                    CheckpointWarning,
                    stacklevel=2,
                )
            return state, path
        if skipped:
            raise CheckpointError(
                f"no usable checkpoint in {self.root}: " + "; ".join(skipped) + ". Delete the folder to "
                "start the run again, or restore a copy."
            )
        return None


# ---------------------------------------------------------------------- the converter
def _legacy_safe_globals() -> list[Any]:
    """Exactly what format 1's ``np.random.get_state()`` tuple pickles (numpy 1 and 2 paths)."""
    core = getattr(np, "_core", None) or np.core
    return [core.multiarray._reconstruct, np.ndarray, np.dtype, type(np.dtype(np.uint32))]


def _upgrade_state(state: dict[str, Any]) -> dict[str, Any]:
    rng = state.get("rng")
    if rng is None or isinstance(rng.get("numpy"), dict):
        return state
    version, internal, gauss = rng["python"]
    name, key, pos, has_gauss, cached = rng["numpy"]
    rng = {
        **rng,
        "python": {"version": version, "state": torch.tensor(internal, dtype=torch.int64), "gauss": gauss},
        "numpy": {
            "bit_generator": str(name),
            "key": torch.from_numpy(np.asarray(key).astype(np.int64)),
            "pos": int(pos),
            "has_gauss": int(has_gauss),
            "gauss": float(cached),
        },
    }
    return {**state, "rng": rng}


def _checkpoint_roots(path: Path) -> Iterator[Path]:
    if path.name == "checkpoints" or (path / "latest").exists():
        yield path
        return
    yield from sorted({p.parent for p in path.rglob("checkpoint-*") if p.is_dir() and _NAME.match(p.name)})


def upgrade_checkpoints(path: str | os.PathLike) -> list[Path]:
    """Converts format-1 checkpoints under ``path`` (a run, its ``checkpoints/``, or a folder of runs).

    Each old folder is rebuilt beside itself (``state.pt`` with the RNG states as tensors, kept
    byte for byte when there is nothing to convert; ``buffer/`` becomes ``buffer.pt`` holding its
    filled rows; a manifest) and swapped in. Old files are read without running code: ``state.pt``
    with ``weights_only=True`` plus exactly the numpy globals format 1's RNG state needs, the
    buffer's memmaps without pickles (its ``prefetch.pkl`` is not read). Returns the converted folders.
    """
    converted = []
    for root in _checkpoint_roots(Path(path)):
        for folder in CheckpointManager(root).folders():
            if (folder / MANIFEST).exists():
                continue
            with torch.serialization.safe_globals(_legacy_safe_globals()):
                try:
                    state = torch.load(folder / STATE_FILE, weights_only=True)
                except Exception as err:
                    raise CheckpointError(
                        f"{folder / STATE_FILE} is not a format-1 torchrl_robust checkpoint "
                        f"({str(err).splitlines()[0]}): refusing to convert it."
                    ) from err
            new = _upgrade_state(state)
            tmp = folder.with_name(f".{folder.name}.upgrade")
            shutil.rmtree(tmp, ignore_errors=True)
            tmp.mkdir()
            if new is state:  # nothing to convert: keep the bytes (and the record's git history)
                shutil.copy2(folder / STATE_FILE, tmp / STATE_FILE)
            else:
                _write(tmp / STATE_FILE, new)
            if (folder / "buffer").is_dir():
                _write(tmp / BUFFER_FILE, _legacy_buffer_payload(folder / "buffer"))
            files = {p.name: {"size": p.stat().st_size, "sha256": _sha256(p)} for p in sorted(tmp.iterdir())}
            frames = _sort_key(folder)[0]
            (tmp / MANIFEST).write_text(
                json.dumps({"format": FORMAT_VERSION, "frames": frames, "files": files}, indent=1)
            )
            _fsync_dir(tmp)
            old = folder.with_name(f".{folder.name}.old")
            shutil.rmtree(old, ignore_errors=True)
            os.replace(folder, old)
            os.replace(tmp, folder)
            _fsync_dir(folder.parent)
            shutil.rmtree(old)
            converted.append(folder)
    return converted


def main(argv: list[str] | None = None) -> int:
    """``python -m torchrl_robust.trainers.checkpoint --upgrade <run dir> [...]``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--upgrade",
        nargs="+",
        required=True,
        metavar="DIR",
        help="run folders, checkpoints/ folders or folders of runs whose old checkpoints to convert",
    )
    args = parser.parse_args(argv)
    for path in args.upgrade:
        if not Path(path).exists():
            parser.error(f"{path} does not exist")
        done = upgrade_checkpoints(path)
        print(f"{path}: {len(done)} checkpoint(s) converted" + "".join(f"\n  {p}" for p in done))
    return 0


if __name__ == "__main__":
    sys.exit(main())
