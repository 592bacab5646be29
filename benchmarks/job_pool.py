"""The benchmarks' process pools, whose workers end with the command that started them (stdlib only)."""

from __future__ import annotations

import ctypes
import os
import signal
import sys

__all__ = ["die_with_parent"]


def die_with_parent() -> None:
    """A job pool's worker initializer: the worker gets SIGTERM when the pool's process dies.

    Killing a ``train`` command (its PID, not its process group) otherwise leaves its running workers
    training on, unseen, beside whatever runs next: a worker of ``ProcessPoolExecutor`` notices its
    parent is gone only when its hours-long job returns. Linux only (``prctl``); elsewhere a no-op.
    """
    if sys.platform.startswith("linux"):
        pr_set_pdeathsig = 1
        ctypes.CDLL(None, use_errno=True).prctl(pr_set_pdeathsig, signal.SIGTERM)
        if os.getppid() == 1:  # the parent died before prctl took effect
            os.kill(os.getpid(), signal.SIGTERM)
