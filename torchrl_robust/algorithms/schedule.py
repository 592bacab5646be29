"""AR-DDPG's update schedules: which players take a gradient step at each update."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["UpdateSchedule"]


@dataclass(frozen=True)
class UpdateSchedule:
    """Decides, per gradient step, whether the protagonist and the adversary update.

    The critic updates at every step. With ``K = update_ratio``:

    - ``alternate`` (Tessler et al.'s code): exactly one player per step, the
      adversary when ``step % (K + 1) == 0``, else the protagonist. Over ``K + 1``
      steps: ``K`` protagonist updates, 1 adversary update.
    - ``extra``: the protagonist every step, and the adversary on top of it when
      ``step % K == 0``. This is the extra cost the EAR-DDPG paper's Table 1 implies
      for AR-DDPG(1:1).
    - without an adversary network (DDPG, EAR-DDPG): the protagonist every step.

    Examples:
        >>> s = UpdateSchedule(has_adversary=True, update_ratio=2, schedule="alternate")
        >>> [s.players(t) for t in range(3)]
        [(False, True), (True, False), (True, False)]
        >>> s = UpdateSchedule(has_adversary=True, update_ratio=2, schedule="extra")
        >>> [s.players(t) for t in range(3)]
        [(True, True), (True, False), (True, True)]
    """

    has_adversary: bool
    update_ratio: int = 1
    schedule: str = "extra"

    def players(self, step: int) -> tuple[bool, bool]:
        """Returns ``(update_protagonist, update_adversary)`` for gradient step ``step``."""
        if not self.has_adversary:
            return True, False
        if self.schedule == "alternate":
            adversary = step % (self.update_ratio + 1) == 0
            return not adversary, adversary
        return True, step % self.update_ratio == 0

    def update_targets(self, step: int) -> bool:
        """Whether the target networks are soft-updated after gradient step ``step`` (here: always)."""
        return True
