"""Registered gymnasium MiniGrid / BabyAI levels (``BabyAI-GoToLocal-v0``, ...) as the suite's levels are.

:class:`ExternalLevel` gives any MiniGrid level what the suite's level classes add to BabyAI's
(``levels.SuiteLevelMixin``): quiet generation, ``reset(options={"start_index": k})`` for the k-th
start pose on the same map, and the ``mission_done`` flag the goal oracle reads. ``make_env`` makes
such an id through :func:`make_external`.
"""

from __future__ import annotations

import contextlib
import difflib
import io

import gymnasium as gym
import numpy as np

_IS_MINIGRID: dict[str, bool] = {}


def _registry() -> None:
    with contextlib.suppress(Exception):
        import minigrid  # noqa: F401  (registers the MiniGrid / BabyAI ids)


def is_minigrid_id(env_id: str) -> bool:
    """Whether ``env_id`` is a registered gymnasium id whose environment is a MiniGrid level."""
    from minigrid.minigrid_env import MiniGridEnv

    _registry()
    if env_id not in _IS_MINIGRID:
        ok = False
        if env_id in gym.registry:
            try:
                with contextlib.redirect_stdout(io.StringIO()):
                    env = gym.make(env_id, disable_env_checker=True)
                ok = isinstance(env.unwrapped, MiniGridEnv)
                env.close()
            except Exception:  # noqa: BLE001 - an id that cannot be made is not a level to plan in
                ok = False
        _IS_MINIGRID[env_id] = ok
    return _IS_MINIGRID[env_id]


def close_minigrid_ids(env_id: str, n: int = 3) -> list[str]:
    """The registered MiniGrid / BabyAI ids closest to ``env_id`` (for an unknown-id message)."""
    _registry()
    ids = [k for k in gym.registry if k.startswith(("BabyAI-", "MiniGrid-"))]
    return difflib.get_close_matches(str(env_id), ids, n=n, cutoff=0.6)


class ExternalLevel(gym.Wrapper):
    """A MiniGrid level with the suite's start-pose option, quiet resets and ``mission_done``."""

    def reset(self, *, seed=None, options=None):
        from adaptformer.envs.levels import sample_start

        options = dict(options or {})
        k = int(options.pop("start_index", 0))
        if k < 0:
            raise ValueError(f"start_index must be >= 0, got {k}")
        with contextlib.redirect_stdout(io.StringIO()):  # BabyAI prints "Sampling rejected: ..."
            obs, info = self.env.reset(seed=seed, options=options or None)
        u = self.env.unwrapped
        u.mission_done = False
        u.start_index = 0
        if k > 0:
            pose = sample_start(u, seed, k)
            if pose is not None:
                u.agent_pos = np.array(pose[0])
                u.agent_dir = pose[1]
                u.start_index = k
                if hasattr(u, "instrs"):
                    u.instrs.reset_verifier(u)
                obs = u.gen_obs()
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        if terminated and reward > 0:
            self.env.unwrapped.mission_done = True
        return obs, reward, terminated, truncated, info


def make_external(env_id: str, stochastic: float = 0.0, **kwargs) -> gym.Env:
    """``gymnasium.make(env_id, **kwargs)`` as an :class:`ExternalLevel`, in the noisy-action wrapper when
    ``stochastic`` > 0 (as ``make_env`` does for the suite)."""
    from adaptformer.envs.wrappers import StochasticActionWrapper

    with contextlib.redirect_stdout(io.StringIO()):
        env = ExternalLevel(gym.make(env_id, disable_env_checker=True, **kwargs))
    return StochasticActionWrapper(env, p=stochastic) if stochastic > 0 else env


__all__ = ["ExternalLevel", "close_minigrid_ids", "is_minigrid_id", "make_external"]
