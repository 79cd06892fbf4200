"""Stochastic actions, the symbolic observations datasets record, and start-pose helpers."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from adaptformer import TURN_ACTIONS

MODEL_ACTIONS = (0, 1, 2, 3, 4, 5)  # left, right, forward, pickup, drop, toggle
MISSION_MAX_CHARS = 512
MISSION_CHARSET = "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789 ,.'-_"


def symbolic_observation_space(grid_shape, g_max: int) -> gym.spaces.Dict:
    """The observation space of adaptformer datasets (and of :class:`SymbolicObservation`)."""
    w, h = int(grid_shape[0]), int(grid_shape[1])
    big = np.iinfo(np.int64).max
    return gym.spaces.Dict({
        "grid": gym.spaces.Box(0, 255, shape=(w, h, 3), dtype=np.uint8),
        "pos": gym.spaces.Box(0, max(w, h), shape=(2,), dtype=np.int64),
        "direction": gym.spaces.Box(0, 3, shape=(), dtype=np.int64),
        "carrying": gym.spaces.Box(0, 255, shape=(), dtype=np.int64),
        "goals": gym.spaces.Box(-1, big, shape=(g_max, 2), dtype=np.int64),
        "mission": gym.spaces.Text(max_length=MISSION_MAX_CHARS, charset=MISSION_CHARSET),
    })


class SymbolicObservation(gym.ObservationWrapper):
    """Observations as adaptformer datasets record them: the full symbolic grid (agent cell (10, 0,
    dir)), pose, carried object type, the remaining goal cells (-1 padded to ``g_max``) and the mission.

    Datasets name it in their env spec, so Minari's ``dataset.recover_environment()`` gives an env
    whose observations match the recorded ones."""

    def __init__(self, env: gym.Env, g_max: int = 4):
        super().__init__(env)
        self.g_max = int(g_max)
        u = env.unwrapped
        self.observation_space = symbolic_observation_space((u.width, u.height), self.g_max)

    def observation(self, observation):
        from adaptformer.envs.state import extract_state, padded_goals

        st = extract_state(self.env)
        return {
            "grid": np.asarray(st["grid"], dtype=np.uint8),
            "pos": np.asarray(st["pos"], dtype=np.int64),
            "direction": np.int64(st["direction"]),
            "carrying": np.int64(st.get("carrying", 0)),
            "goals": np.asarray(padded_goals(self.env, self.g_max), dtype=np.int64),
            "mission": str(st["mission"]),
        }


class StochasticActionWrapper(gym.Wrapper):
    """With probability ``p`` a chosen left/right action is replaced by a uniform pick of the six
    model actions (left, right, forward, pickup, drop, toggle); other actions pass untouched.

    The RNG is re-seeded by ``reset(seed=...)`` (or from the constructor's ``seed``), so episodes
    are reproducible. Counters: ``n_turns`` (left/right actions received), ``n_replaced``
    (replacement draws, the pick may equal the original), ``n_changed`` (the executed action
    differs), ``n_steps``. ``info["executed_action"]`` and ``info["action_replaced"]`` report
    what happened on each step.
    """

    def __init__(self, env: gym.Env, p: float = 0.2, seed: int | None = None):
        super().__init__(env)
        p = float(p)
        if not 0.0 <= p <= 1.0:
            raise ValueError(f"stochastic probability must be in [0, 1], got {p}")
        self.p = p
        self._rng = np.random.default_rng(seed)
        self.n_steps = self.n_turns = self.n_replaced = self.n_changed = 0

    def reset(self, *, seed=None, options=None):
        if seed is not None:
            self._rng = np.random.default_rng([int(seed), 0x5EED])
        return self.env.reset(seed=seed, options=options)

    def step(self, action):
        action = int(action)
        executed, replaced = action, False
        self.n_steps += 1
        if action in TURN_ACTIONS:
            self.n_turns += 1
            if self._rng.random() < self.p:
                replaced = True
                self.n_replaced += 1
                executed = int(self._rng.integers(len(MODEL_ACTIONS)))
                self.n_changed += executed != action
        obs, reward, terminated, truncated, info = self.env.step(executed)
        info = dict(info)
        info["executed_action"] = executed
        info["action_replaced"] = replaced
        return obs, reward, terminated, truncated, info


def reset_with_start(env: gym.Env, seed: int, start_index: int = 0):
    """``env.reset(seed=seed)`` with the ``start_index``-th start pose on the same map.

    ``start_index=0`` is the level's own start; ``k >= 1`` picks, deterministically per
    ``(seed, k)``, an empty floor cell reachable from the level's start and a direction.
    Returns ``(obs, info)``.
    """
    return env.reset(seed=seed, options={"start_index": int(start_index)})
