"""MuJoCo model perturbations (body mass, friction) as ``nominal × factor``, for robustness tests.

MuJoCo caveats this module handles (see the project notes):

- values are always written as ``nominal × factor`` from values cached when the
  env is first seen, never by multiplying the live model again, so repeated resets
  never compound;
- contact friction is the element-wise *max* of the two geoms in contact; Hopper's
  foot has 2.0 against the floor's 1.0, so scaling the floor alone does nothing
  below 2.0: by default all geoms are scaled (as the AR papers do);
- mass-only scaling (the default) is what the AR papers do; ``scale_inertia=True``
  scales ``body_inertia`` by the same factor, which keeps the bodies' shapes
  physically consistent;
- the model is reached through ``env.unwrapped.model`` (gymnasium ≥ 1.0), through
  any gymnasium wrappers; in a gymnasium ``SyncVectorEnv`` every sub-env's model is
  set (an ``AsyncVectorEnv``'s models live in other processes and are refused).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from tensordict import TensorDictBase
from torchrl.envs import EnvBase
from torchrl.envs.transforms import Transform

__all__ = ["MujocoParams", "MujocoPerturbation", "set_mujoco_scales"]


def _check_factor(name: str, value: float) -> float:
    value = float(value)
    if not np.isfinite(value) or value <= 0:
        raise ValueError(f"{name}={value} must be a positive factor (1.0 = nominal).")
    return value


class MujocoParams:
    """Reads and sets a gymnasium MuJoCo env's parameters relative to cached nominal values.

    Args:
        gym_env: a gymnasium env (wrappers allowed) whose ``unwrapped`` has a
            MuJoCo ``model``.

    Examples:
        >>> import gymnasium as gym
        >>> params = MujocoParams(gym.make("Hopper-v4"))
        >>> params.apply(mass_scale=2.0, bodies=["torso"])
        >>> float(params.model.body_mass[1] / params.nominal_mass[1])
        2.0
        >>> params.apply()  # back to nominal, exactly
        >>> bool((params.model.body_mass == params.nominal_mass).all())
        True
    """

    def __init__(self, gym_env) -> None:
        model = getattr(getattr(gym_env, "unwrapped", gym_env), "model", None)
        if model is None or not hasattr(model, "body_mass"):
            raise TypeError(
                f"{type(getattr(gym_env, 'unwrapped', gym_env)).__name__} is not a MuJoCo env (no "
                "unwrapped.model.body_mass): mass/friction perturbations need a gymnasium MuJoCo env."
            )
        import mujoco

        self.model = model
        self.nominal_mass = model.body_mass.copy()
        self.nominal_inertia = model.body_inertia.copy()
        self.nominal_friction = model.geom_friction.copy()
        self.body_names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, i) for i in range(model.nbody)]
        self.geom_names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, i) for i in range(model.ngeom)]

    @staticmethod
    def _indices(names: Sequence[str] | None, known: list[str], kind: str) -> np.ndarray | slice:
        if names is None:
            return slice(None)
        unknown = [n for n in names if n not in known]
        if unknown:
            raise KeyError(f"unknown {kind} name(s) {unknown}; this model has {kind}s {known}.")
        return np.array([known.index(n) for n in names], dtype=np.int64)

    def apply(
        self,
        mass_scale: float = 1.0,
        friction_scale: float = 1.0,
        *,
        bodies: Sequence[str] | None = None,
        geoms: Sequence[str] | None = None,
        scale_inertia: bool = False,
    ) -> None:
        """Sets ``body_mass`` (and optionally ``body_inertia``) and ``geom_friction`` to nominal × factor.

        Args:
            mass_scale: factor for the masses of ``bodies`` (all bodies if ``None``).
            friction_scale: factor for all three friction coefficients of ``geoms``
                (all geoms if ``None``).
            bodies: body names to scale; the others are reset to nominal.
            geoms: geom names to scale; the others are reset to nominal.
            scale_inertia: scale ``body_inertia`` with the mass.

        Raises:
            ValueError: a non-positive or non-finite factor.
            KeyError: an unknown body or geom name.
        """
        mass_scale = _check_factor("mass_scale", mass_scale)
        friction_scale = _check_factor("friction_scale", friction_scale)
        b = self._indices(bodies, self.body_names, "body")
        g = self._indices(geoms, self.geom_names, "geom")
        m = self.model
        m.body_mass[:] = self.nominal_mass
        m.body_mass[b] = self.nominal_mass[b] * mass_scale
        m.body_inertia[:] = self.nominal_inertia
        if scale_inertia:
            m.body_inertia[b] = self.nominal_inertia[b] * mass_scale
        m.geom_friction[:] = self.nominal_friction
        m.geom_friction[g] = self.nominal_friction[g] * friction_scale


def _gym_envs_of(env: EnvBase) -> list:
    """The gymnasium env(s) a TorchRL env wraps: the sub-envs of a ``SyncVectorEnv``, else ``[env]``."""
    base = env
    while hasattr(base, "base_env"):
        base = base.base_env
    gym_env = getattr(base, "_env", None)
    if gym_env is None:
        raise TypeError(f"{type(base).__name__} does not wrap a gymnasium env: use GymEnv or GymWrapper.")
    if hasattr(gym_env, "num_envs"):
        if not hasattr(gym_env, "envs"):
            raise TypeError(
                f"{type(gym_env).__name__} runs its MuJoCo models in other processes, where they cannot be "
                "perturbed: wrap a gymnasium SyncVectorEnv instead (GymWrapper(SyncVectorEnv(...)))."
            )
        return list(gym_env.envs)
    return [gym_env]


class MujocoPerturbation(Transform):
    """Applies MuJoCo parameter factors at every reset, from the env's nominal values.

    Put it in the ``TransformedEnv`` of a ``GymEnv``/``GymWrapper`` (also as the
    sub-env of a ``SerialEnv`` or ``ParallelEnv``). Change the factors between
    episodes with :meth:`set_scales` (or :func:`set_mujoco_scales` on an env):
    they take effect immediately and at every later reset, without rebuilding
    the env; ``set_scales()`` with no arguments restores the nominal model exactly.

    Args:
        mass_scale: factor for ``body_mass``.
        friction_scale: factor for ``geom_friction``.

    Keyword Args:
        bodies: body names to scale (default: all).
        geoms: geom names to scale (default: all).
        scale_inertia: scale ``body_inertia`` with the mass (default: ``False``, as the AR papers).

    Examples:
        >>> from torchrl.envs import GymEnv, TransformedEnv
        >>> env = TransformedEnv(GymEnv("Hopper-v4"), MujocoPerturbation(mass_scale=1.5))
        >>> _ = env.reset()
        >>> params = env.transform.params
        >>> round(float(params.model.body_mass[1] / params.nominal_mass[1]), 6)
        1.5
    """

    def __init__(
        self,
        mass_scale: float = 1.0,
        friction_scale: float = 1.0,
        *,
        bodies: Sequence[str] | None = None,
        geoms: Sequence[str] | None = None,
        scale_inertia: bool = False,
    ) -> None:
        super().__init__(in_keys=[], out_keys=[])
        self._params: list[MujocoParams] | None = None
        self._scales = {}
        self.set_scales(mass_scale, friction_scale, bodies=bodies, geoms=geoms, scale_inertia=scale_inertia)

    @property
    def all_params(self) -> list[MujocoParams]:
        """One :class:`MujocoParams` per MuJoCo model the env steps (found and cached on first use)."""
        if self._params is None:
            if self.parent is None:
                raise RuntimeError("MujocoPerturbation is not attached to an env yet.")
            self._params = [MujocoParams(gym_env) for gym_env in _gym_envs_of(self.parent)]
        return self._params

    @property
    def params(self) -> MujocoParams:
        """The :class:`MujocoParams` of the wrapped env (of its first sub-env for a vector env)."""
        return self.all_params[0]

    @property
    def scales(self) -> dict:
        """The current factors and selections."""
        return dict(self._scales)

    def set_scales(
        self,
        mass_scale: float = 1.0,
        friction_scale: float = 1.0,
        *,
        bodies: Sequence[str] | None = None,
        geoms: Sequence[str] | None = None,
        scale_inertia: bool = False,
    ) -> None:
        """Sets new factors (validated now); applied at once if attached, and at every reset."""
        self._scales = {
            "mass_scale": _check_factor("mass_scale", mass_scale),
            "friction_scale": _check_factor("friction_scale", friction_scale),
            "bodies": None if bodies is None else list(bodies),
            "geoms": None if geoms is None else list(geoms),
            "scale_inertia": bool(scale_inertia),
        }
        if self.parent is not None:
            self._apply_scales()

    def _apply_scales(self) -> None:
        s = self._scales
        for params in self.all_params:
            params.apply(
                s["mass_scale"],
                s["friction_scale"],
                bodies=s["bodies"],
                geoms=s["geoms"],
                scale_inertia=s["scale_inertia"],
            )

    def set_container(self, container) -> None:
        """Attaches to an env; applies (and validates names) at once when the env is reachable."""
        super().set_container(container)
        if self.parent is not None:  # inside a Compose not yet attached: applied at the first reset
            self._apply_scales()

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        self._apply_scales()
        return tensordict_reset

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        return next_tensordict

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self._scales})"


def set_mujoco_scales(env: EnvBase, **scales) -> int:
    """Calls :meth:`MujocoPerturbation.set_scales` on every such transform in ``env``.

    Works on a ``TransformedEnv``, on a ``SerialEnv`` of them, and on a
    ``ParallelEnv`` whose sub-envs are ``TransformedEnv(base, MujocoPerturbation(...))``
    (the call is dispatched to the workers; with a ``Compose`` in the workers, give
    each sub-env its factors when building it instead). Returns the number of
    transforms updated.

    Raises:
        LookupError: the env has no ``MujocoPerturbation``.
    """
    from torchrl.envs import ParallelEnv

    if isinstance(env, ParallelEnv):
        if env.is_closed:
            env.start()
        return len(env.transform.set_scales(**scales))
    count = 0
    for sub in getattr(env, "_envs", None) or [env]:
        transforms = getattr(sub, "transform", None)
        for t in [] if transforms is None else list(getattr(transforms, "transforms", [transforms])):
            if isinstance(t, MujocoPerturbation):
                t.set_scales(**scales)
                count += 1
        if isinstance(getattr(sub, "base_env", None), EnvBase) and hasattr(sub.base_env, "_envs"):
            count += set_mujoco_scales(sub.base_env, **scales)
    if count == 0:
        raise LookupError(f"no MujocoPerturbation in {type(env).__name__}: add one to the env's transforms.")
    return count
