"""stable-baselines3 on the batched SB1 vector env: `SB3VecEnv`.

    from stable_baselines3 import PPO
    from sbdata.integrations.sb3 import SB3VecEnv

    env = SB3VecEnv(num_envs=64, scenario="sb1-winter")   # B buildings in one batched step
    PPO("MlpPolicy", env, n_steps=288, seed=0).learn(20_000)

SB3 wants a `VecEnv` with same-step autoreset: the step that ends an episode returns the new
episode's first observation, and the last one in `infos[i]["terminal_observation"]`. `SB1VectorEnv`
uses Gymnasium's next-step autoreset; this adapter resets right away with the seeds the vector env
would have drawn, so episode for episode it runs the same buildings. Every episode ends by the time
limit, never by termination, so `infos[i]["TimeLimit.truncated"]` is True and SB3 bootstraps.
Single envs need no adapter: `make_vec_env("sbdata/SB1-v0", n_envs=8)` works as it is.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from sbdata.d3rlpy_support import import_gym_quietly

import_gym_quietly()  # stable-baselines3 imports gym 0.26 when it is installed (d3rlpy pulls it in)
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvStepReturn  # noqa: E402

from sbdata.env import SB1VectorEnv  # noqa: E402


class SB3VecEnv(VecEnv):
    """`SB1VectorEnv(num_envs, **env_kwargs)` as a stable-baselines3 `VecEnv` (see the module docstring)."""

    def __init__(self, num_envs: int = 1, **env_kwargs) -> None:
        self.venv = SB1VectorEnv(num_envs=num_envs, **env_kwargs)
        self._actions: np.ndarray | None = None
        super().__init__(num_envs, self.venv.single_observation_space, self.venv.single_action_space)

    def _indices(self, indices: VecEnvIndices) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        return [int(indices)] if isinstance(indices, int | np.integer) else [int(i) for i in indices]

    @staticmethod
    def _split(info: dict[str, np.ndarray], n: int) -> list[dict[str, Any]]:
        """Per-env info dicts from a vector info (the `_key` masks dropped)."""
        keys = [k for k in info if not k.startswith("_")]
        return [{k: info[k][i].item() if hasattr(info[k][i], "item") else info[k][i] for k in keys} for i in range(n)]

    def reset(self) -> np.ndarray:
        seeds = None if all(s is None for s in self._seeds) else list(self._seeds)
        obs, info = self.venv.reset(seed=seeds)
        self.reset_infos = self._split(info, self.num_envs)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_wait() without step_async()")
        obs, reward, terminated, truncated, info = self.venv.step(self._actions)
        self._actions = None
        dones = terminated | truncated
        infos = self._split(info, self.num_envs)
        if dones.any():  # every episode has the same length: they all end at this step
            for i in np.flatnonzero(dones):
                infos[i]["terminal_observation"] = obs[i]
                infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
            obs, reset_info = self.venv.reset()  # draws the seeds next-step autoreset would have drawn
            self.reset_infos = self._split(reset_info, self.num_envs)
        return obs, reward.astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """The vector env's attribute (shared by every building), once per index."""
        value = getattr(self.venv, attr_name)
        return [value for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set an attribute of the vector env; the buildings share it, so only all of them at once."""
        if self._indices(indices) != list(range(self.num_envs)):
            raise ValueError("the buildings of a batched env share their attributes: set them for all indices")
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        """Call a method of the vector env once; its result is returned for each index."""
        result = getattr(self.venv, method_name)(*method_args, **method_kwargs)
        return [result for _ in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        frames = self.venv.render()
        return list(frames) if frames is not None else [None] * self.num_envs
