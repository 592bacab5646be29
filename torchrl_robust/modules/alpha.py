"""The one owner of a run's NR-MDP α: a schedule object every component reads.

The env transform, the losses and a vertex adversary all need the same α at the same
frame. Before this module each kept its own float and a trainer copied the value into
every one of them by hand, so a curriculum (or a user wiring the components into
TorchRL's sota script) could let them drift apart. Pass one :class:`AlphaSchedule` to
all of them instead: they read ``schedule.value`` at every call, and ``schedule.step``
(like TorchRL's exploration modules' ``step(frames)``) moves them together.
"""

from __future__ import annotations

from typing import Any

import torch

from torchrl_robust.modules.mixing import check_alpha

__all__ = ["AlphaReader", "AlphaSchedule", "as_alpha_schedule"]


class AlphaSchedule:
    """A mixing coefficient α that may grow with the frames collected (the EAR author's curriculum).

    Without a curriculum (``step_size == 0``) α is constant. With one,
    ``α(frames) = min(alpha, step_size · ⌊frames / every⌋)``. Components built with the
    same schedule object always agree on α; setting ``component.alpha = x`` on any of
    them sets it for all (``schedule.value = x``) until the next :meth:`step`
    recomputes a curriculum.

    It is a plain Python object (not an ``nn.Module``): α enters the computation as a
    Python float, so ``torch.compile`` guards on its value instead of breaking the graph.
    It is copied, not shared, when a component is pickled into another process (e.g. a
    ``ParallelEnv`` worker): step the schedule in the process that uses it.

    Args:
        alpha: the (final) mixing coefficient in ``[0, 1]``.

    Keyword Args:
        step_size: α increment of the curriculum; ``0`` (default) keeps α constant.
        every: frames between curriculum increments (needed when ``step_size > 0``).

    Examples:
        >>> from torchrl_robust import AlphaSchedule
        >>> alpha = AlphaSchedule(0.1, step_size=0.05, every=1000)
        >>> alpha.value
        0.0
        >>> alpha.step(2500)
        >>> alpha.value, alpha.frames
        (0.1, 2500)
        >>> constant = AlphaSchedule(0.1)
        >>> constant.step(10_000)
        >>> float(constant)
        0.1
    """

    def __init__(self, alpha: float, *, step_size: float = 0.0, every: int = 0) -> None:
        self.alpha_end = float(check_alpha(alpha))
        if step_size < 0 or (step_size > 0 and not every > 0):
            raise ValueError(
                f"AlphaSchedule(step_size={step_size}, every={every}): a curriculum needs step_size > 0 "
                "and every > 0 frames (or step_size=0 for a constant α)."
            )
        self.step_size = float(step_size)
        self.every = int(every)
        self.frames = 0
        self._value = self._at(0)

    @property
    def curriculum(self) -> bool:
        """Whether α changes with the frames."""
        return self.step_size > 0

    def _at(self, frames: int) -> float:
        if not self.curriculum:
            return self.alpha_end
        # rounded so that 0.1 is reached exactly (0.001 · 100 is 0.10000000000000002)
        return min(self.alpha_end, round(self.step_size * (frames // self.every), 10))

    @property
    def value(self) -> float:
        """The current α."""
        return self._value

    @value.setter
    def value(self, alpha: float) -> None:
        self._value = float(check_alpha(alpha))

    def __float__(self) -> float:
        return self._value

    def step(self, frames: int = 1) -> None:
        """Advances the schedule by ``frames`` collected frames (and updates α)."""
        self.set_frames(self.frames + int(frames))

    def set_frames(self, frames: int) -> None:
        """Moves the schedule to an absolute frame count (e.g. when a run resumes)."""
        if frames < 0:
            raise ValueError(f"frames={frames} must be >= 0.")
        self.frames = int(frames)
        self._value = self._at(self.frames)

    def state_dict(self) -> dict[str, Any]:
        """The frame count and the current value (plain types: loads under ``weights_only``)."""
        return {"frames": self.frames, "value": self._value}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restores :meth:`state_dict`."""
        self.frames = int(state["frames"])
        self.value = state["value"]

    def __repr__(self) -> str:
        extra = f", step_size={self.step_size}, every={self.every}" if self.curriculum else ""
        return (
            f"{type(self).__name__}(value={self._value}, alpha={self.alpha_end}{extra}, frames={self.frames})"
        )


def as_alpha_schedule(alpha: float | torch.Tensor | AlphaSchedule, name: str = "alpha") -> AlphaSchedule:
    """``alpha`` itself if it is an :class:`AlphaSchedule`, else a constant schedule at that value.

    Examples:
        >>> s = AlphaSchedule(0.2)
        >>> as_alpha_schedule(s) is s, as_alpha_schedule(0.3).value
        (True, 0.3)
    """
    if isinstance(alpha, AlphaSchedule):
        return alpha
    return AlphaSchedule(float(check_alpha(alpha, name)))


class AlphaReader:
    """Mixin for components that read α from an :class:`AlphaSchedule` (``self.alpha_schedule``).

    ``component.alpha`` is the schedule's current value; assigning a number sets the
    (possibly shared) schedule's value, assigning an :class:`AlphaSchedule` rebinds the
    component to that owner. ``_alpha`` is the read-only float the computations use.
    """

    #: the schedule this component reads α from (shared with the run's other components)
    alpha_schedule: AlphaSchedule

    @property
    def alpha(self) -> float:
        """The current mixing coefficient, read from :attr:`alpha_schedule`."""
        return self.alpha_schedule.value

    @alpha.setter
    def alpha(self, value: float | AlphaSchedule) -> None:
        if isinstance(value, AlphaSchedule):
            self.alpha_schedule = value
        else:
            self.alpha_schedule.value = value

    @property
    def _alpha(self) -> float:
        return self.alpha_schedule.value
