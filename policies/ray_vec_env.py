"""`RayVecEnv`: an SB3 ``VecEnv`` whose sub-environments live in Ray actors.

It behaves exactly like SB3's ``SubprocVecEnv`` — the same auto-reset (a finished episode's
last observation in ``info["terminal_observation"]``, ``info["TimeLimit.truncated"]``, the next
episode's reset info in ``reset_infos``), the same seeding (``seed()`` / ``reset()`` use each
seed once), ``get_attr`` / ``set_attr`` / ``env_method`` / ``env_is_wrapped`` — with each
environment built and stepped inside an actor (`EnvActor`, one CPU each), so the N environments
of `policies.sac.train` can run on the machines of a Ray cluster. ``step_async`` sends every
action at once; ``step_wait`` gathers the results in environment order, so the transitions the
learner sees are the same as with the local vector envs for the same seeds.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvObs, VecEnvStepReturn


class EnvActor:
    """One environment inside a Ray actor (the body of SB3's subprocess worker)."""

    def __init__(self, env_fn: Callable[[], gym.Env]) -> None:
        from stable_baselines3.common.vec_env.patch_gym import _patch_env

        self.env = _patch_env(env_fn())

    def spaces(self) -> tuple[gym.Space, gym.Space]:
        return self.env.observation_space, self.env.action_space

    def step(self, action: np.ndarray) -> tuple[Any, float, bool, dict[str, Any], dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        done = terminated or truncated
        info["TimeLimit.truncated"] = truncated and not terminated
        reset_info: dict[str, Any] = {}
        if done:
            info["terminal_observation"] = obs
            obs, reset_info = self.env.reset()
        return obs, float(reward), bool(done), info, reset_info

    def reset(self, seed: int | None, options: dict[str, Any] | None) -> tuple[Any, dict[str, Any]]:
        return self.env.reset(seed=seed, **({"options": options} if options else {}))

    def get_attr(self, name: str) -> Any:
        return self.env.get_wrapper_attr(name)

    def has_attr(self, name: str) -> bool:
        try:
            self.env.get_wrapper_attr(name)
            return True
        except AttributeError:
            return False

    def set_attr(self, name: str, value: Any) -> None:
        setattr(self.env, name, value)

    def env_method(self, name: str, args: Sequence[Any], kwargs: dict[str, Any]) -> Any:
        return self.env.get_wrapper_attr(name)(*args, **kwargs)

    def is_wrapped(self, wrapper_class: type[gym.Wrapper]) -> bool:
        from stable_baselines3.common.env_util import is_wrapped

        return is_wrapped(self.env, wrapper_class)

    def close(self) -> None:
        self.env.close()


class RayVecEnv(VecEnv):
    """``len(env_fns)`` environments, each in its own Ray actor (Ray must be initialised)."""

    def __init__(self, env_fns: list[Callable[[], gym.Env]], num_cpus: float = 1.0) -> None:
        import ray

        actor: Any = ray.remote(num_cpus=num_cpus)(EnvActor)
        self._ray = ray
        self.actors: list[Any] = [actor.remote(fn) for fn in env_fns]
        self._pending: list[Any] | None = None
        self.closed = False
        obs_space, act_space = ray.get(self.actors[0].spaces.remote())
        super().__init__(len(env_fns), obs_space, act_space)

    def _all(self, calls: list[Any]) -> list[Any]:
        return list(self._ray.get(calls))

    def step_async(self, actions: np.ndarray) -> None:
        self._pending = [a.step.remote(act) for a, act in zip(self.actors, actions, strict=True)]

    def step_wait(self) -> VecEnvStepReturn:
        assert self._pending is not None, "step_wait without step_async"
        results, self._pending = self._all(self._pending), None
        obs, rews, dones, infos, self.reset_infos = zip(*results, strict=True)  # type: ignore[assignment]
        return np.stack(obs), np.stack(rews), np.stack(dones), list(infos)

    def reset(self) -> VecEnvObs:
        results = self._all([a.reset.remote(self._seeds[i], self._options[i]) for i, a in enumerate(self.actors)])
        obs, self.reset_infos = zip(*results, strict=True)  # type: ignore[assignment]
        self._reset_seeds()
        self._reset_options()
        return np.stack(obs)

    def close(self) -> None:
        if self.closed:
            return
        if self._pending is not None:
            self._all(self._pending)
        self._all([a.close.remote() for a in self.actors])
        for a in self.actors:
            self._ray.kill(a)
        self.closed = True

    def _targets(self, indices: VecEnvIndices) -> list[Any]:
        return [self.actors[i] for i in self._get_indices(indices)]

    def has_attr(self, attr_name: str) -> bool:
        return all(self._all([a.has_attr.remote(attr_name) for a in self.actors]))

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return self._all([a.get_attr.remote(attr_name) for a in self._targets(indices)])

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        self._all([a.set_attr.remote(attr_name, value) for a in self._targets(indices)])

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None,
                   **method_kwargs: Any) -> list[Any]:
        return self._all([a.env_method.remote(method_name, method_args, method_kwargs)
                          for a in self._targets(indices)])

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return self._all([a.is_wrapped.remote(wrapper_class) for a in self._targets(indices)])

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None for _ in self.actors]
