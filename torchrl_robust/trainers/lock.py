"""An exclusive lock on a run folder, so two launches of one run cannot write it at once.

The lock is ``fcntl.flock`` on ``<run dir>/run.lock``. The kernel drops a dead process's
flocks, so a crashed or SIGKILLed run never leaves a stale lock behind: the file may still
hold the last holder's details, but the next launch takes the lock and overwrites them. The
file is never deleted (deleting it would let a third process lock a new file while a second
still holds the old one). POSIX only; on NFS, Linux maps ``flock`` to NFS locks.
"""

from __future__ import annotations

import fcntl
import json
import os
import socket
import sys
import time
from pathlib import Path
from typing import IO, Any

__all__ = ["LOCK_FILE", "RunLock", "RunLockedError"]

#: The lock file in a run folder while a process works in it.
LOCK_FILE = "run.lock"


class RunLockedError(RuntimeError):
    """The run folder is locked by another live process (the message names it)."""


class RunLock:
    """An exclusive, non-blocking lock on a run folder; a context manager.

    Args:
        run_dir: the run folder (created if missing); the lock file is ``run_dir / "run.lock"``.

    Raises:
        RunLockedError: on :meth:`acquire`, when another process holds the lock; the message
            names its pid, host, start time and command line.

    Examples:
        >>> import tempfile
        >>> run_dir = tempfile.mkdtemp()
        >>> with RunLock(run_dir) as lock:
        ...     try:
        ...         RunLock(run_dir).acquire()
        ...     except RunLockedError as err:
        ...         print("in use by pid" in str(err) and str(os.getpid()) in str(err))
        True
        >>> RunLock(run_dir).acquire().release()  # free again once released
    """

    def __init__(self, run_dir: str | os.PathLike) -> None:
        self.run_dir = Path(run_dir)
        self.path = self.run_dir / LOCK_FILE
        self._file: IO[str] | None = None

    @property
    def held(self) -> bool:
        """Whether this object holds the lock."""
        return self._file is not None

    def holder(self) -> dict[str, Any]:
        """What the lock file says about its last holder (empty when it says nothing readable)."""
        try:
            return json.loads(self.path.read_text() or "{}")
        except (OSError, ValueError):
            return {}

    def acquire(self) -> RunLock:
        """Takes the lock at once or raises :class:`RunLockedError`; returns ``self``."""
        if self._file is not None:
            raise RuntimeError(f"{self.path} is already held by this RunLock; release() it first.")
        self.run_dir.mkdir(parents=True, exist_ok=True)
        # "a+" opens without truncating: the holder's details stay readable until we own the lock
        file = open(self.path, "a+")
        try:
            fcntl.flock(file.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            file.close()
            raise RunLockedError(self._message(self.holder())) from None
        except BaseException:
            file.close()
            raise
        info = {
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "started_at": time.time(),
            "started": time.strftime("%Y-%m-%d %H:%M:%S %z"),
            "argv": sys.argv,
        }
        file.seek(0)
        file.truncate()
        file.write(json.dumps(info))
        file.flush()
        os.fsync(file.fileno())
        self._file = file
        return self

    def _message(self, info: dict[str, Any]) -> str:
        who = (
            f"pid {info.get('pid', '?')} on host {info.get('host', '?')}, started {info.get('started', '?')}"
            + (f" ({' '.join(map(str, info['argv']))})" if info.get("argv") else "")
        )
        return (
            f"{self.run_dir} is in use by {who}: another launch of this run is still running. Wait for it "
            f"to finish or stop it (kill {info.get('pid', '<pid>')} on {info.get('host', 'its host')}), "
            "or pick another hydra.run.dir."
        )

    def release(self) -> None:
        """Drops the lock (a no-op when not held); the file stays, see the module's notes."""
        if self._file is None:
            return
        file, self._file = self._file, None
        try:
            fcntl.flock(file.fileno(), fcntl.LOCK_UN)
        finally:
            file.close()

    def __enter__(self) -> RunLock:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()
