"""Verified, atomic checkpoints that load without running code.

Layout: ``<root>/checkpoint-<frames>[-r<n>]/{state.pt, buffer.pt, manifest.json}`` and a
``<root>/latest`` pointer holding the newest folder's name.

- **Atomic.** A checkpoint is written under a temporary name, every file and the folder are
  fsynced, ``manifest.json`` (each file's size and SHA-256) is written last, the folder is
  renamed, and only then is ``latest`` replaced (``os.replace``, then the folder is fsynced). A
  kill or power cut at any moment leaves the previous checkpoints intact; a kill between the
  rename and the pointer swap leaves a complete folder newer than ``latest``, which is used
  (folders are ordered by frames and revision; ``latest`` is the record, not the authority).
- **Verified.** :meth:`CheckpointManager.load` checks the manifest before it reads a file, and
  reads only files the manifest lists (a file left out of it is never read unchecked; a
  manifest naming a path outside its folder is refused). A checkpoint that fails (a truncated
  ``state.pt``, a damaged buffer, a missing or unlisted file; for a resume, no replay buffer)
  is skipped with a :class:`CheckpointWarning` naming it and the reason, and the newest valid
  one of the last ``keep`` (default 2) is loaded; with none valid, a :class:`CheckpointError`
  lists them all.
- **No code runs on load.** Every file is read with ``torch.load(weights_only=True)``: the RNG
  states are stored as tensors and plain types (:func:`get_rng_state`), so nothing else is
  needed, and a crafted pickle is refused. Checkpoints written before this format (no
  manifest, numpy objects in the RNG state, a TorchRL ``buffer/`` dump whose ``prefetch.pkl``
  is a plain pickle) are refused with a message naming the one-off converter,
  ``python -m torchrl_robust.trainers.checkpoint --upgrade <run dir>``. The converter never
  drops a file it cannot convert: a current-format checkpoint that only lost its manifest is
  re-manifested once its files pass their own checks (safe load, zip CRC-32), and a folder
  holding anything else it does not know is refused, naming the file, with nothing changed.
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
import json
import os
import random
import shutil
import sys
import warnings
import zipfile
from collections.abc import Collection, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import ReplayBuffer
from torchrl.data.replay_buffers.storages import TensorStorage

from torchrl_robust.trainers.checkpoint_files import (  # the torch-free half, re-exported here
    _NAME,
    BUFFER_FILE,
    FORMAT_VERSION,
    MANIFEST,
    STATE_FILE,
    UPGRADE_COMMAND,
    CheckpointError,
    CheckpointWarning,
    _manifest,
    _sha256,
    _sort_key,
    checkpoint_folders,
    checkpoint_frames,
    read_result,
    run_complete,
    verify_checkpoint,
)

__all__ = [
    "FORMAT_VERSION",
    "CheckpointError",
    "CheckpointManager",
    "CheckpointWarning",
    "checkpoint_frames",
    "get_rng_state",
    "load_buffer",
    "main",
    "read_result",
    "run_complete",
    "save_buffer",
    "set_rng_state",
    "upgrade_checkpoints",
]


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
        """Checkpoint folders, newest first: by frames, then revision (:func:`.checkpoint_folders`)."""
        return checkpoint_folders(self.root)

    @property
    def latest_path(self) -> Path | None:
        """The newest checkpoint folder, or ``None`` when there is none (not verified: see :meth:`load`)."""
        folders = self.folders()
        return folders[0] if folders else None

    def verify(
        self, path: str | os.PathLike, *, hashes: bool = True, only: tuple[str, ...] | None = None
    ) -> str | None:
        """Why the checkpoint in ``path`` cannot be used, or ``None`` (:func:`.verify_checkpoint`)."""
        return verify_checkpoint(path, hashes=hashes, only=only)

    # ------------------------------------------------------------------ save
    def save(
        self,
        state: dict[str, Any],
        frames: int,
        buffer: ReplayBuffer | None = None,
        *,
        name: str | None = None,
        prune: bool = True,
    ) -> Path:
        """Writes ``state`` (and the replay buffer's filled rows) atomically; returns the checkpoint folder.

        Args:
            state: tensors and plain python types (what loads under ``weights_only=True``).
            frames: the frame count, which names the folder (``checkpoint-<frames>``).
            buffer: a replay buffer on a ``TensorStorage``, saved beside the state.
            name: the folder's name instead of ``checkpoint-<frames>`` (it must match that pattern).
            prune: remove the checkpoints beyond ``keep`` now. A caller that saves several
                managers as one step (a seed-stacked job) passes ``False`` and calls
                :meth:`retain` once every one is written, so the previous common checkpoint
                outlives a kill between two of the saves.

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
        if prune:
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

    def _remove(self, path: Path) -> None:
        # renamed away first: a folder half deleted (its manifest gone, state.pt left) would look
        # like an old-format checkpoint to a reader, and the converter would be suggested for it
        trash = self.root / f".{path.name}.tmp"
        shutil.rmtree(trash, ignore_errors=True)
        try:
            os.replace(path, trash)
        except OSError:
            trash = path
        shutil.rmtree(trash, ignore_errors=True)

    def _remove_stale_temporaries(self) -> None:
        # left by a process killed mid-save, mid-removal, or (a file) mid-upgrade
        for stale in self.root.glob(".checkpoint-*.tmp"):
            if stale.is_dir():
                shutil.rmtree(stale, ignore_errors=True)
            else:
                stale.unlink(missing_ok=True)

    def _prune(self, keep_name: str) -> None:
        """Keeps the new checkpoint and the newest ``keep - 1`` older ones that pass a size check."""
        kept = 1
        new = _sort_key(self.root / keep_name)
        for path in self.folders():
            if path.name == keep_name:
                continue
            # newer than the one just written: the run resumed from an older checkpoint, so this
            # one was unusable (or abandoned); as a fallback it would never be the right one
            if _sort_key(path) < new and kept < self.keep and self.verify(path, hashes=False) is None:
                kept += 1
            else:  # older than the kept ones, damaged, or abandoned: it can never be loaded
                self._remove(path)
        self._remove_stale_temporaries()

    def retain(self, names: Collection[str]) -> None:
        """Removes every checkpoint folder but ``names`` (and temporaries of killed saves).

        The retention step of a caller that saved with ``prune=False``: it knows which
        checkpoints belong together, which the folder alone does not.
        """
        keep = set(names)
        for path in self.folders():
            if path.name not in keep:
                self._remove(path)
        self._remove_stale_temporaries()

    # ------------------------------------------------------------------ load
    def read(
        self,
        path: str | os.PathLike,
        buffer: ReplayBuffer | None = None,
        *,
        allow_missing_buffer: bool = False,
    ) -> dict[str, Any]:
        """Verifies one checkpoint folder against its manifest and loads it (filling ``buffer``).

        Args:
            path: a checkpoint folder.
            buffer: the replay buffer to fill (a resume); ``None`` reads the state only.
            allow_missing_buffer: with ``buffer``, load a checkpoint that holds none (its
                manifest lists no ``buffer.pt``) instead of refusing it, with a
                :class:`CheckpointWarning`: the run then continues on an empty buffer.

        Returns:
            The state dict.

        Raises:
            CheckpointError: why the checkpoint cannot be used (the reason, without the folder).
        """
        path = Path(path)
        names: tuple[str, ...] = (STATE_FILE,)
        empty_buffer = False
        if buffer is not None:
            files = _manifest(path)
            listed = isinstance(files, dict) and BUFFER_FILE in files
            if isinstance(files, dict) and not listed and not (path / BUFFER_FILE).exists():
                if not allow_missing_buffer:
                    # a resume on an empty buffer trains differently from the run it continues,
                    # and nothing would show it: refused, as a damaged buffer is
                    raise CheckpointError(
                        f"it holds no replay buffer ({MANIFEST} lists no {BUFFER_FILE}), and a resume "
                        "without the run's buffer would silently train another run"
                    )
                empty_buffer = True
            else:
                names = (STATE_FILE, BUFFER_FILE)
        reason = self.verify(path, only=names)
        if reason is not None:
            raise CheckpointError(reason)
        state = _torch_load(path / STATE_FILE)
        if empty_buffer:
            if len(buffer):
                buffer.empty()
            warnings.warn(
                f"{path} holds no replay buffer ({MANIFEST} lists no {BUFFER_FILE}): resuming with an "
                "EMPTY buffer, as asked (allow_missing_buffer=True); training does not continue as the "
                "run did.",
                CheckpointWarning,
                stacklevel=2,
            )
        elif buffer is not None:
            load_buffer(buffer, path / BUFFER_FILE)
        return state

    def load(
        self, buffer: ReplayBuffer | None = None, *, allow_missing_buffer: bool = False
    ) -> tuple[dict[str, Any], Path] | None:
        """Loads the newest valid checkpoint (filling ``buffer``); ``None`` when there is none.

        Each candidate is checked against its manifest (sizes and SHA-256) before any file is
        read (``buffer.pt`` only when ``buffer`` is given), and only files its manifest lists
        are read; a failing one is skipped with a :class:`CheckpointWarning` naming it and why.
        With ``buffer``, a checkpoint without a replay buffer fails too (a resume needs it),
        unless ``allow_missing_buffer`` (see :meth:`read`).

        Raises:
            CheckpointError: checkpoints exist but none is valid (each one's reason is listed).
        """
        skipped: list[str] = []
        for path in self.folders():
            try:
                state = self.read(path, buffer, allow_missing_buffer=allow_missing_buffer)
            except CheckpointError as err:
                skipped.append(f"{path.name}: {err}")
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


def _first_line(err: BaseException) -> str:
    lines = str(err).strip().splitlines()
    return lines[0] if lines else type(err).__name__


def _zip_damage(path: Path) -> str | None:
    """Why a ``torch.save`` file fails its own zip CRC-32 checks, or ``None`` when it passes.

    ``torch.load`` does not check them, so without a manifest this is the one test of whether a
    file's bytes are still the ones written.
    """
    try:
        with zipfile.ZipFile(path) as archive:
            bad = archive.testzip()
    except (zipfile.BadZipFile, OSError, EOFError) as err:
        return f"{path} is not a complete torch.save file ({_first_line(err)}; truncated?)"
    return None if bad is None else f"{path} fails its zip CRC-32 check (in {bad}: damaged)"


def _load_state_for_upgrade(folder: Path) -> tuple[Any, bool]:
    """``state.pt`` read without running code, and whether it is already the current format.

    Tried first with plain ``weights_only`` (the current format), then with exactly the numpy
    globals format 1's RNG state needs.

    Raises:
        CheckpointError: neither reads it (a crafted or foreign file), naming it.
    """
    path = folder / STATE_FILE
    try:
        return torch.load(path, weights_only=True), True
    except Exception:  # any refusal: try it as format 1 next
        pass
    with torch.serialization.safe_globals(_legacy_safe_globals()):
        try:
            return torch.load(path, weights_only=True), False
        except Exception as err:
            raise CheckpointError(
                f"{path} is not a format-1 torchrl_robust checkpoint ({_first_line(err)}): refusing to "
                "convert it; nothing was changed. If it did not come from this package, do not load it."
            ) from err


def _plan_upgrade(folder: Path) -> str:
    """What ``--upgrade`` does to a folder without a manifest: ``"convert"`` or ``"remanifest"``.

    Every check happens here, before anything is changed; the converter drops nothing it
    cannot convert.

    Raises:
        CheckpointError: the folder holds a file the converter does not know, misses
            ``state.pt``, mixes the two formats, or a file fails its checks; the message names it.
    """
    entries = sorted(p.name for p in folder.iterdir())
    unchanged = "nothing was changed"
    if unknown := [name for name in entries if name not in (STATE_FILE, BUFFER_FILE, "buffer")]:
        raise CheckpointError(
            f"{folder / unknown[0]} is not a checkpoint file the converter knows ({', '.join(unknown)} in "
            f"{folder}): refusing to convert the folder, which would drop it; {unchanged}. Move it out of "
            "the folder and rerun."
        )
    if STATE_FILE not in entries:
        raise CheckpointError(
            f"{folder / STATE_FILE} is missing: {folder} is not a checkpoint the converter can rebuild (an "
            f"interrupted save or deletion?); {unchanged}. Delete the folder, or restore a copy."
        )
    if BUFFER_FILE in entries and "buffer" in entries:
        raise CheckpointError(
            f"{folder} holds both {BUFFER_FILE} (the current format) and buffer/ (format 1): refusing to "
            f"pick one; {unchanged}. Keep the right one and rerun."
        )
    for name in (STATE_FILE, BUFFER_FILE):
        if name in entries and (reason := _zip_damage(folder / name)):
            raise CheckpointError(f"{reason}: refusing to convert {folder}; {unchanged}. Restore a copy.")
    state, current = _load_state_for_upgrade(folder)
    if not isinstance(state, dict):
        raise CheckpointError(
            f"{folder / STATE_FILE} holds a {type(state).__name__}, not a torchrl_robust checkpoint's dict: "
            f"refusing to convert it; {unchanged}."
        )
    if BUFFER_FILE in entries:  # only the current format writes buffer.pt: the manifest was lost
        try:
            payload = torch.load(folder / BUFFER_FILE, weights_only=True)
        except Exception as err:
            raise CheckpointError(
                f"{folder / BUFFER_FILE} cannot be loaded safely (torch.load(weights_only=True) refused it: "
                f"{_first_line(err)}): refusing to convert {folder}; {unchanged}. Restore a copy."
            ) from err
        keys = {"format", "capacity", "len", "data", "writer", "sampler", "rng"}
        if (
            not current
            or not isinstance(payload, dict)
            or payload.get("format") != FORMAT_VERSION
            or not (keys <= payload.keys())
        ):
            raise CheckpointError(
                f"{folder / BUFFER_FILE} is not the replay buffer of a current-format checkpoint beside "
                f"its {STATE_FILE}: refusing to convert {folder}; {unchanged}. Restore a copy."
            )
        return "remanifest"
    if current and "buffer" not in entries:
        return "remanifest"  # nothing to convert (a current one that lost its manifest, or a slim one)
    return "convert"


def _write_manifest(folder: Path, target: Path, **extra: Any) -> None:
    """Writes ``folder``'s manifest (every file in it) to ``target``, synced."""
    files = {p.name: {"size": p.stat().st_size, "sha256": _sha256(p)} for p in sorted(folder.iterdir())}
    frames = _sort_key(folder)[0]
    with open(target, "w") as f:
        json.dump({"format": FORMAT_VERSION, "frames": frames, "files": files, **extra}, f, indent=1)
        f.flush()
        os.fsync(f.fileno())


def _remanifest(folder: Path) -> None:
    """Writes the manifest of a current-format folder that lost it; its files are kept as they are."""
    tmp = folder.with_name(f".{folder.name}.manifest.tmp")  # beside: the folder holds only its files
    # the record that these digests were taken as found, after the checks, not at the save
    _write_manifest(folder, tmp, recreated_by="upgrade")
    os.replace(tmp, folder / MANIFEST)
    _fsync_dir(folder)


def _convert(folder: Path) -> None:
    """Rebuilds a format-1 folder beside itself in the current format and swaps it in."""
    state, _ = _load_state_for_upgrade(folder)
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
    _write_manifest(tmp, tmp / MANIFEST)
    _fsync_dir(tmp)
    old = folder.with_name(f".{folder.name}.old")
    shutil.rmtree(old, ignore_errors=True)
    os.replace(folder, old)
    os.replace(tmp, folder)
    _fsync_dir(folder.parent)
    shutil.rmtree(old)


def _plan_upgrades(path: Path) -> list[tuple[Path, str]]:
    return [
        (folder, _plan_upgrade(folder))
        for root in _checkpoint_roots(path)
        for folder in CheckpointManager(root).folders()
        if not (folder / MANIFEST).exists()
    ]


def _apply_upgrades(plans: list[tuple[Path, str]]) -> None:
    for folder, action in plans:
        (_remanifest if action == "remanifest" else _convert)(folder)


def upgrade_checkpoints(path: str | os.PathLike) -> list[Path]:
    """Makes every checkpoint without a manifest under ``path`` loadable (a run, its ``checkpoints/``, runs).

    A format-1 folder is rebuilt beside itself (``state.pt`` with the RNG states as tensors,
    kept byte for byte when there is nothing to convert; ``buffer/`` becomes ``buffer.pt``
    holding its filled rows; a manifest) and swapped in. A current-format folder that only lost
    its ``manifest.json`` (its ``buffer.pt`` says so) keeps its files as they are and gets the
    manifest again, once both files pass their zip CRC-32 checks and load under
    ``weights_only``. Old files are read without running code: ``state.pt`` with
    ``weights_only=True`` plus exactly the numpy globals format 1's RNG state needs, the
    buffer's memmaps without pickles (its ``prefetch.pkl`` is not read).

    Every folder is checked before any is changed, and nothing the converter cannot convert
    is dropped: a folder with a file it does not know, or one failing a check, is refused.

    Returns:
        The folders converted or re-manifested.

    Raises:
        CheckpointError: a folder the converter refuses, naming the file; nothing was changed.
    """
    plans = _plan_upgrades(Path(path))
    _apply_upgrades(plans)
    return [folder for folder, _ in plans]


def main(argv: list[str] | None = None) -> int:
    """``python -m torchrl_robust.trainers.checkpoint --upgrade <run dir> [...]``.

    Returns 0, or 1 after a one-line error (the refused file and why) when a folder is refused,
    in which case nothing was changed.
    """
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
    try:  # every path is checked before any folder is changed
        plans = {path: _plan_upgrades(Path(path)) for path in args.upgrade}
    except CheckpointError as err:
        print(f"error: {str(err).replace(chr(10), ' ')}", file=sys.stderr)
        return 1
    for path, done in plans.items():
        _apply_upgrades(done)
        converted = [folder for folder, action in done if action == "convert"]
        remanifested = [folder for folder, action in done if action == "remanifest"]
        print(
            f"{path}: {len(converted)} checkpoint(s) converted, {len(remanifested)} re-manifested (current "
            "format, manifest.json lost: files checked and kept as they are)"
            + "".join(f"\n  converted {p}" for p in converted)
            + "".join(f"\n  re-manifested {p}" for p in remanifested)
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
