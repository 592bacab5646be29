"""Env construction without the notices a user cannot act on.

Building the project's envs prints three notices about TorchRL's, gymnasium's and MuJoCo's
own internals, none of which a user of this package can change:

- TorchRL's ``GymWrapper`` of a gymnasium vector env (seed-stacked training) logs "The
  info_dict_reader does not have specs ..." and then learns the specs itself with a dummy
  rollout (and logs "check_env_specs succeeded!"). The reader is TorchRL's own
  ``terminal_obs_reader``, built inside the wrapper;
- the same wrapper returns a ``TransformedEnv``, so wrapping it again warns "Nested
  TransformedEnvs are automatically unwrapped". :func:`~torchrl_robust.trainers.factories.make_env`
  asks for the unwrapping explicitly (``auto_unwrap=True``, TorchRL's default), which silences it;
- MuJoCo warns that gymnasium's ``half_cheetah.xml`` uses the deprecated ``settotalmass``
  compiler attribute, each time the model is compiled.

:func:`quiet_env_construction` drops exactly those messages while an env is built and
passes every other one on: a MuJoCo warning about the simulation (``Nan, Inf or huge value
in QACC``, say) still reaches stderr as MuJoCo would print it.
"""

from __future__ import annotations

import logging
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import mujoco

__all__ = ["QUIETED_MUJOCO_WARNINGS", "QUIETED_TORCHRL_LOGS", "quiet_env_construction"]

#: substrings of the TorchRL log messages dropped while an env is built
QUIETED_TORCHRL_LOGS: tuple[str, ...] = (
    "The info_dict_reader does not have specs",
    "check_env_specs succeeded",  # the wrapper's own check after that dummy rollout
)
#: substrings of the MuJoCo warnings dropped while an env is built
QUIETED_MUJOCO_WARNINGS: tuple[str, ...] = ("compiler attribute 'settotalmass' is deprecated",)


class _DropMessages(logging.Filter):
    def __init__(self, substrings: tuple[str, ...]) -> None:
        super().__init__()
        self.substrings = substrings

    def filter(self, record: logging.LogRecord) -> bool:
        message = record.getMessage()
        return not any(s in message for s in self.substrings)


def _mujoco_handler(previous: Callable[[str], None] | None) -> Callable[[str], None]:
    def handle(message: str) -> None:
        if any(s in message for s in QUIETED_MUJOCO_WARNINGS):
            return
        if previous is not None:
            previous(message)
        else:  # MuJoCo's default handler prints this line (and appends to MUJOCO_LOG.TXT)
            print(f"WARNING: {message}", file=sys.stderr, flush=True)

    return handle


@contextmanager
def quiet_env_construction() -> Iterator[None]:
    """Drops the notices in :data:`QUIETED_TORCHRL_LOGS` and :data:`QUIETED_MUJOCO_WARNINGS`.

    Every other TorchRL log record and MuJoCo warning passes through; the previous MuJoCo
    warning handler (``None``: MuJoCo's default) is restored on exit.

    Examples:
        >>> import gymnasium as gym
        >>> with quiet_env_construction():
        ...     env = gym.make("HalfCheetah-v5")  # no settotalmass line
        >>> env.action_space.shape
        (6,)
    """
    torchrl_logger = logging.getLogger("torchrl")
    log_filter = _DropMessages(QUIETED_TORCHRL_LOGS)
    previous = mujoco.get_mju_user_warning()
    torchrl_logger.addFilter(log_filter)
    mujoco.set_mju_user_warning(_mujoco_handler(previous))
    try:
        yield
    finally:
        mujoco.set_mju_user_warning(previous)
        torchrl_logger.removeFilter(log_filter)
