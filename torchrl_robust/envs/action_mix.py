"""An env transform that makes any continuous-action env an NR-MDP."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey
from torchrl.data import Composite
from torchrl.envs.transforms import Transform
from torchrl.envs.utils import ExplorationType, exploration_type

from torchrl_robust._specs import bounded_action_spec
from torchrl_robust.modules.alpha import AlphaReader, AlphaSchedule, as_alpha_schedule
from torchrl_robust.modules.mixing import mix_actions

__all__ = ["ActionMixTransform"]

_NOISE_FREE = (ExplorationType.DETERMINISTIC, ExplorationType.MEAN, ExplorationType.MODE)


class ActionMixTransform(AlphaReader, Transform):
    """Executes ``(1-α)·action + α·adversary_action`` in the wrapped env (the NR-MDP).

    The transform adds ``adversary_action_key`` to the env's ``full_action_spec``
    (same box as the protagonist's action), so ``env.rand_action()`` and a
    collector's ``init_random_frames`` draw both actions and the executed action is
    the mix of the two stored ones in every frame, random or not.

    What lands in the collected data:

    - ``action_key``: the protagonist's action (unchanged: the inverse transform
      works on a shallow copy). The mix uses it clipped into the box, as the env
      would run it, so an exploration module that steps out of the box (TorchRL's
      OU or Gaussian modules at ``safe=False``) executes the mix the vertex search
      scored;
    - ``adversary_action_key``: the adversary's action;
    - ``("next", executed_action_key)``: the action the base env actually
      received, for the critic to train on. It is registered as an observation,
      so after ``step_mdp`` the root ``executed_action_key`` of a step holds the
      *previous* executed action (zeros right after a reset).

    α is read from an :class:`~torchrl_robust.AlphaSchedule` at every step: pass the
    schedule the losses and the adversary read too, and one ``schedule.step(frames)``
    moves them all. Setting ``alpha`` to ``0`` turns mixing off without rebuilding the env: the
    protagonist then acts alone and ``adversary_action_key`` may be absent. With
    ``alpha > 0`` a step without ``adversary_action_key`` raises, it is never
    silently executed unmixed.

    Args:
        alpha: the NR-MDP mixing coefficient in ``[0, 1]``, or the run's shared
            :class:`~torchrl_robust.AlphaSchedule`.

    Keyword Args:
        noise_std: standard deviation of Gaussian exploration noise added to the
            mixed action (then clipped to the box), as the EAR-DDPG author does.
            The recorded executed action includes the noise. Applied while
            ``transform.explore`` is ``True`` (the default) unless the exploration type
            is ``DETERMINISTIC``, ``MEAN`` or ``MODE``. Worker processes of a
            ``ParallelEnv`` do not see the parent's exploration type, so set
            ``explore = False`` (or ``noise_std = 0``) on an evaluation env rather than
            relying on it. Defaults to ``0``.
        action_key: the protagonist's action key, also the base env's action key.
        adversary_action_key: the adversary's action key, added to the action spec.
        executed_action_key: the observation key recording what the base env ran.

    Examples:
        >>> import torch
        >>> from torchrl.envs import TransformedEnv
        >>> from torchrl.envs.utils import check_env_specs
        >>> from torchrl.testing.mocking_classes import ContinuousActionVecMockEnv
        >>> from torchrl_robust import ActionMixTransform
        >>> env = TransformedEnv(ContinuousActionVecMockEnv(), ActionMixTransform(alpha=0.1))
        >>> check_env_specs(env)
        >>> td = env.rand_step(env.reset())
        >>> executed = 0.9 * td["action"] + 0.1 * td["adversary_action"]
        >>> torch.allclose(td["next", "executed_action"], executed)
        True
    """

    def __init__(
        self,
        alpha: float | AlphaSchedule = 0.1,
        *,
        action_key: NestedKey = "action",
        adversary_action_key: NestedKey = "adversary_action",
        executed_action_key: NestedKey = "executed_action",
        noise_std: float = 0.0,
    ) -> None:
        super().__init__(
            in_keys=[],
            out_keys=[executed_action_key],
            in_keys_inv=[action_key],
            out_keys_inv=[action_key, adversary_action_key],
        )
        self.action_key = action_key
        self.adversary_action_key = adversary_action_key
        self.executed_action_key = executed_action_key
        if noise_std < 0:
            raise ValueError(f"noise_std={noise_std} must be >= 0.")
        self.noise_std = float(noise_std)
        self.explore = True
        self._box = None
        self.alpha_schedule = as_alpha_schedule(alpha)

    def _bounds(self) -> tuple[torch.Tensor, torch.Tensor]:
        if self._box is None:
            spec = self._base_action_spec()
            self._box = (spec.space.low, spec.space.high)
        return self._box

    def _executed(self, tensordict: TensorDictBase):
        low, high = self._bounds()
        action = tensordict.get(self.action_key)
        # An exploration module without clipping (TorchRL's OU or Gaussian at safe=False) can step
        # out of the box. The env would clamp it; clipping it here, before the mix, makes the
        # executed action the mix the vertex search scored (VertexAdversaryModule clips alike).
        action = torch.clamp(action, low.to(action), high.to(action))
        adversary = tensordict.get(self.adversary_action_key, None)
        if adversary is None:
            if self._alpha != 0:
                raise KeyError(
                    f"ActionMixTransform(alpha={self._alpha}) got a step without "
                    f"{self.adversary_action_key!r}: add an adversary to the policy (e.g. a "
                    "VertexAdversaryModule after the actor), or set transform.alpha = 0 to let the "
                    "protagonist act alone."
                )
            adversary = action  # alpha == 0: the protagonist acts alone
        executed = mix_actions(action, adversary, self._alpha)
        if self.noise_std > 0 and self.explore and exploration_type() not in _NOISE_FREE:
            noisy = executed + self.noise_std * torch.randn_like(executed)
            executed = torch.clamp(noisy, low.to(executed), high.to(executed))
        return executed

    def _inv_call(self, tensordict: TensorDictBase) -> TensorDictBase:
        # ``tensordict`` is a shallow copy: the collected data keeps the protagonist's action.
        # The mix is also stashed under the executed key, so ``_step`` records exactly what
        # this transform sent, whatever inner transforms do to the action afterwards.
        executed = self._executed(tensordict)
        tensordict.set(self.action_key, executed)
        tensordict.set(self.executed_action_key, executed)
        return tensordict

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        # ``tensordict`` is the inverse-transformed input of the base env (see _inv_call)
        next_tensordict.set(self.executed_action_key, tensordict.get(self.executed_action_key))
        return next_tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        # no action has run yet: zeros (spec.zero), whatever the box
        tensordict_reset.set(self.executed_action_key, self._base_action_spec().zero())
        return tensordict_reset

    def _base_action_spec(self):
        return bounded_action_spec(self.parent.full_action_spec, self.action_key)

    def transform_input_spec(self, input_spec: Composite) -> Composite:
        """Adds the adversary's action, in the protagonist's box, to ``full_action_spec``."""
        action_spec = bounded_action_spec(input_spec["full_action_spec"], self.action_key)
        input_spec["full_action_spec"][self.adversary_action_key] = action_spec.clone()
        return input_spec

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        """Registers the executed action as an observation (same box)."""
        observation_spec[self.executed_action_key] = self._base_action_spec().clone()
        return observation_spec

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(alpha={self._alpha}, action_key={self.action_key!r}, "
            f"adversary_action_key={self.adversary_action_key!r}, "
            f"executed_action_key={self.executed_action_key!r}, noise_std={self.noise_std})"
        )
