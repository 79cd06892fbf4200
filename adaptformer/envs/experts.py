"""Experts that produce demonstrations: the BabyAI bot, an optimal planner, a random walk."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from adaptformer.envs.registry import ENV_INFO, G_MAX, make_env, short_name
from adaptformer.envs.search import UnsupportedMission, plan_env
from adaptformer.envs.state import extract_state, padded_goals

EXPERTS = ("bot", "bfs", "random")
RANDOM_WALK_STEPS = 100
RANDOM_WALK_ACTIONS = (0, 1, 2)  # left, right, forward
# "bot_noise0.1": the bot (or bfs) whose action is replaced, with probability 0.1 per step, by a uniform
# left / right / forward; the expert then goes on from the state that action led to, so the episode
# shows recoveries from states off the expert's own path (the executed actions are recorded, each
# flagged in EpisodeRecord.expert_action as the expert's own or the random one)
NOISE_TAG = "_noise"


def parse_expert(expert: str) -> tuple[str, float]:
    """``"bot"`` -> ("bot", 0.0); ``"bfs_noise0.2"`` -> ("bfs", 0.2); ExpertError for anything else."""
    base, tag, value = str(expert).partition(NOISE_TAG)
    if not tag:
        if base not in EXPERTS:
            raise ExpertError(f"unknown expert {expert!r}; choose one of {', '.join(EXPERTS)}, or bot_noiseP / "
                              f"bfs_noiseP (P in (0, 1): the chance per step of a random action)")
        return base, 0.0
    try:
        p = float(value)
    except ValueError:
        p = -1.0
    if base not in ("bot", "bfs") or not 0.0 < p < 1.0:
        raise ExpertError(f"expert {expert!r}: a perturbed expert is bot_noiseP or bfs_noiseP with P in (0, 1), "
                          f"e.g. bot_noise0.1")
    return base, p


class ExpertError(ValueError):
    """An expert that cannot run on the given level."""


@dataclass
class EpisodeRecord:
    grid: np.ndarray  # (T+1, W, H, 3) uint8
    pos: np.ndarray  # (T+1, 2) int64
    direction: np.ndarray  # (T+1,) int64
    carrying: np.ndarray  # (T+1,) int64
    goals: np.ndarray  # (T+1, G_MAX, 2) int64, -1 padded
    actions: np.ndarray  # (T,) int64 in 0..5
    rewards: np.ndarray  # (T,) float32
    mission: str
    env_id: str
    seed: int
    success: bool
    # (T,) bool: True where the action is the demonstrator's own, False where a perturbed expert
    # (bot_noiseP / bfs_noiseP) executed a random one instead; None: every action is the demonstrator's
    expert_action: np.ndarray | None = None
    # True where the goals and the success flag were relabelled in hindsight (online fine-tuning,
    # adaptformer/online/hindsight.py): the goal cells are what the episode reached, not what its mission
    # names, so goal augmentation does not learn them as the mission's goals
    hindsight: bool = False

    def __len__(self) -> int:
        return len(self.actions)


def record_from_states(states: list, goals: list, actions: list, rewards: list, env_id: str, seed: int,
                       success: bool, expert_action: np.ndarray | None = None) -> EpisodeRecord:
    """An EpisodeRecord of an episode's ``extract_state`` dicts (T+1), padded goal sets (T+1), actions and
    rewards (T): what the demonstrators' recorder and the planner's traced rollouts both keep."""
    return EpisodeRecord(
        grid=np.stack([x["grid"] for x in states]).astype(np.uint8),
        pos=np.stack([x["pos"] for x in states]).astype(np.int64),
        direction=np.array([x["direction"] for x in states], dtype=np.int64),
        carrying=np.array([x["carrying"] for x in states], dtype=np.int64),
        goals=np.stack(goals).astype(np.int64),
        actions=np.array(actions, dtype=np.int64),
        rewards=np.array(rewards, dtype=np.float32),
        mission=states[0]["mission"],
        env_id=env_id,
        seed=int(seed),
        success=bool(success),
        expert_action=expert_action,
    )


class _Recorder:
    """Records an episode as the datasets hold it: each step's state (the whole grid, or with ``view``
    agent the belief of what the agent has seen, envs/view.py), the mission's goal cells, the actions."""

    def __init__(self, env, view: str = "full"):
        from adaptformer.envs.view import Observer

        self.env = env
        self.observer = Observer(view)
        self.states, self.goals, self.actions, self.rewards, self.own = [], [], [], [], []
        self._snap()

    def _snap(self):
        self.states.append(self.observer.state(self.env))
        self.goals.append(padded_goals(self.env, G_MAX))

    def step(self, a, own: bool = True):
        """Execute action a (own: the demonstrator's own action, not a perturbation's)."""
        a = int(a)
        if not 0 <= a <= 5:
            raise ValueError(f"expert produced action {a} outside 0..5")
        _, r, term, trunc, _ = self.env.step(a)
        self.actions.append(a)
        self.own.append(bool(own))
        self.rewards.append(float(r))
        self._snap()
        return r, term, trunc

    def record(self, env_id, seed, success) -> EpisodeRecord:
        return record_from_states(self.states, self.goals, self.actions, self.rewards, env_id, seed, success,
                                  expert_action=np.array(self.own, dtype=bool))


def bfs_plan(env) -> list[int] | None:
    """Shortest action list from the env's current state, or None (see ``search.plan``)."""
    try:
        return plan_env(env)
    except UnsupportedMission:
        return None


def bfs_optimal_length(env_id: str, seed: int, start_index: int = 0, env_kwargs: dict | None = None) -> int | None:
    """Length of a shortest successful action sequence on (env_id, seed, start_index), on the level made
    with env_kwargs (``num_goals``, ``blockers``, ...: the very task an episode was run on)."""
    env = make_env(env_id, **(env_kwargs or {}))
    try:
        env.reset(seed=seed, options={"start_index": start_index})
        p = bfs_plan(env)
        return None if p is None else len(p)
    finally:
        env.close()


def _perturbed(suggest, rng, p: float, own: list | None = None):
    """Executed actions from an expert's suggestions: ``suggest(taken)`` returns its next action (None: it
    gave up or is done), told the last executed action where that was not its own suggestion (else
    None); with probability p the executed action is a uniform left / right / forward instead.
    ``own``: a list that gets, per yielded action, whether it is the expert's suggestion (a random draw
    equal to the suggestion counts as the expert's)."""
    taken = None
    while True:
        a = suggest(taken)
        if a is None:
            yield None
            return
        taken = None
        if p and rng.random() < p:
            b = RANDOM_WALK_ACTIONS[int(rng.integers(len(RANDOM_WALK_ACTIONS)))]
            taken, a = (b if b != a else None), b
        if own is not None:
            own.append(taken is None)
        yield a


def _check_bot(env, name: str) -> None:
    if not hasattr(env.unwrapped, "instrs"):
        raise ExpertError(
            f"the 'bot' expert needs a BabyAI level; {name} has no BabyAI instruction (use expert='bfs')"
        )


def check_expert(env_id: str, expert: str) -> None:
    """Raise ``ExpertError`` when ``expert`` cannot run on ``env_id`` at all (the bot on a level that
    is not BabyAI's), so a request fails before any worker starts."""
    name = short_name(env_id)
    expert, _ = parse_expert(expert)
    if expert != "bot":
        return
    env = make_env(name)
    try:
        env.reset(seed=0)
        _check_bot(env, name)
    finally:
        env.close()


def _bot_actions(env, limit: int, rng=None, p: float = 0.0, own: list | None = None):
    """BabyAI's bot, replanned before every step (told the action taken when it was not its own);
    yields None when it fails or says done. ``own``: see ``_perturbed``."""
    from minigrid.utils.baby_ai_bot import BabyAIBot

    bot = BabyAIBot(env)
    done = int(env.unwrapped.actions.done)
    left = int(limit)

    def suggest(taken):
        nonlocal left
        if left <= 0:
            return None
        left -= 1
        try:
            a = int(bot.replan(taken))
        except Exception:
            return None
        return None if a == done else a

    return _perturbed(suggest, rng, p, own)


def _bfs_actions(env, plan: list[int], rng, p: float, own: list | None = None):
    """``plan`` (the shortest from the start) executed, planned again from where a random action led."""
    queue = list(plan)

    def suggest(taken):
        nonlocal queue
        if taken is not None:
            queue = bfs_plan(env) or []
        return queue.pop(0) if queue else None

    return _perturbed(suggest, rng, p, own)


def expert_episode(
    env_id: str,
    seed: int,
    expert: str,
    max_steps: int | None = None,
    start_index: int = 0,
    view: str = "full",
) -> EpisodeRecord | None:
    """Run one expert episode; None when the bot / planner fails (never for ``random``).

    ``bot``: BabyAI's ``BabyAIBot`` replanned every step (BabyAI levels only).
    ``bfs``: the optimal planner of ``adaptformer.envs.search``, executed open loop.
    ``random``: exactly ``RANDOM_WALK_STEPS`` (100) uniform left/right/forward actions (seeded by
    ``(seed, start_index)``; the level's step limit is raised to 100 for it), stopping early only
    if the mission completes; kept whether or not it succeeds.
    ``bot_noiseP`` / ``bfs_noiseP``: that expert with a random left / right / forward executed instead of
    its action with probability P per step (seeded by ``(seed, start_index)``; see ``parse_expert``).
    ``max_steps`` caps the episode (default: the level's own limit). ``view``: what the recorded states
    hold (``full``: the whole grid; ``agent``: what the agent has seen, envs/view.py). The experts act
    alike under both: the bot plans from its own view whatever is recorded, BFS and the walk see nothing.
    """
    name = short_name(env_id)
    expert, noise = parse_expert(expert)
    rng = np.random.default_rng([int(seed), int(start_index), 0xD1A7]) if noise else None
    env = make_env(name)
    try:
        env.reset(seed=seed, options={"start_index": start_index})
        u = env.unwrapped
        limit = u.max_steps if max_steps is None else min(int(max_steps), u.max_steps)
        rec = _Recorder(env, view)
        own: list[bool] = []  # per executed action of a perturbed expert: its own, or the random one
        if expert == "bot":
            _check_bot(env, name)
            actions = _bot_actions(env, limit, rng, noise, own)
        elif expert == "bfs":
            plan = bfs_plan(env)
            if plan is None or (not noise and len(plan) > limit):
                return None
            actions = _bfs_actions(env, plan, rng, noise, own) if noise else iter(plan)
        else:
            rng = np.random.default_rng([int(seed), int(start_index), 0xA11])
            n = RANDOM_WALK_STEPS if max_steps is None else min(RANDOM_WALK_STEPS, int(max_steps))
            # the walk has a fixed length: lift a shorter level limit (MultiRoom-N2 has 40 steps)
            u.max_steps = max(int(u.max_steps), n)
            actions = (RANDOM_WALK_ACTIONS[int(rng.integers(3))] for _ in range(n))
        success = False
        for a in actions:
            if a is None:  # the bot gave up
                return None
            r, term, trunc = rec.step(a, own=own[-1] if own else True)  # own[-1]: this action's flag
            if term or trunc:
                success = bool(term and r > 0)
                break
        if not success and expert != "random":  # a random walk is kept whether or not it succeeds
            return None
        return rec.record(name, seed, success)
    finally:
        env.close()


def default_expert(env_id: str) -> str:
    return ENV_INFO[short_name(env_id)].expert
