"""Lock-step rollouts of a batched planner over many environments.

``run_episodes`` keeps up to ``batch_envs`` episodes in flight; every step asks the planner for
all their actions in one call (one batched replan), steps each env, and refills the slot of a
finished episode from the queue. Because the planner's random streams are keyed by episode,
results do not depend on batch_envs or on which episodes share a batch.
"""

from __future__ import annotations

import contextlib
import io
import sys
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from adaptformer import envs as envs_mod
from adaptformer import shorten
from adaptformer.envs.cells import stalling_actions, wasted_turns
from adaptformer.envs.cells import same_state

_OPTIMAL_CACHE: dict[tuple, tuple[int | None, str | None]] = {}


class RolloutsStopped(Exception):
    """``run_episodes`` ended early because its ``should_stop`` said so."""


@dataclass
class EpisodeResult:
    env_id: str
    seed: int
    start_index: int
    group: int  # map (trajectory rows) or seed block (instruction rows) the spread is taken over
    success: bool  # positive reward before the level's max_steps (all goals of an And-mission)
    length: int  # actions taken
    optimal_length: int | None  # BFS optimum on the same map, start and level arguments (None: unknown)
    stalls: int  # no-op steps + wasted turns in place
    noops: int  # steps that did not change (grid, pose, carrying)
    turns_wasted: int
    reward: float
    mission: str
    actions: list = field(default_factory=list)  # executed actions
    optimal_error: str | None = None  # why the search for the optimum failed (the episode has none then)
    frames: list | None = None  # (H, W, 3) uint8 frames, only for recorded episodes
    trace: object = None  # the episode as an EpisodeRecord (every state and goal set), only with trace=True

    def to_dict(self) -> dict:
        d = dict(self.__dict__)
        d.pop("frames")
        d.pop("trace")
        return d


def episode_key(seed: int, start_index: int) -> int:
    """The planner's random-stream key of an episode (32 bits)."""
    return (int(seed) * 1_000_003 + int(start_index)) & 0xFFFFFFFF


def optimal_length(env_id: str, seed: int, start_index: int, env_kwargs: dict | None = None) -> tuple[int | None, str | None]:
    """(BFS optimum, None), or (None, why) where the search failed; None, None where no plan exists.
    The level is made with the episode's own env_kwargs, so the optimum is of the task it ran."""
    kwargs = {k: v for k, v in (env_kwargs or {}).items() if k != "max_steps"}  # a cap changes no optimum
    k = (env_id, int(seed), int(start_index), tuple(sorted(kwargs.items())))
    if k not in _OPTIMAL_CACHE:
        try:
            with contextlib.redirect_stdout(io.StringIO()):
                _OPTIMAL_CACHE[k] = (envs_mod.bfs_optimal_length(env_id, int(seed), int(start_index), kwargs), None)
        except Exception as err:  # noqa: BLE001 - an unsupported mission: counted and reported, not hidden
            _OPTIMAL_CACHE[k] = (None, shorten(f"{type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''}", 200))
    return _OPTIMAL_CACHE[k]


def _spec(item):
    """(seed, start) | (seed, start, group) | object with seed/start_index/group -> tuple."""
    if hasattr(item, "seed"):
        return int(item.seed), int(getattr(item, "start_index", 0)), int(getattr(item, "group", item.seed))
    item = tuple(item)
    seed, start = int(item[0]), int(item[1]) if len(item) > 1 else 0
    return seed, start, int(item[2]) if len(item) > 2 else seed


def _frame(env):
    if getattr(env, "render_mode", None) == "rgb_array":
        return np.asarray(env.render())
    return np.asarray(env.unwrapped.get_frame())


class _Slot:
    def __init__(self, env, view: str = "full"):
        self.env = env
        self.observer = envs_mod.Observer(view)  # the whole grid, or the belief of the agent's view

    def start(self, env_id, spec, planner, record, trace=False):
        self.seed, self.start_index, self.group = spec
        with contextlib.redirect_stdout(io.StringIO()):  # level generation prints "Sampling rejected"
            envs_mod.reset_with_start(self.env, self.seed, self.start_index)
        self.observer.reset()
        self.state = self.observer.state(self.env)
        self.memory = planner.new_episode(episode_key(self.seed, self.start_index))
        self.actions, self.noops, self.reward, self.success = [], [], 0.0, False
        self.rewards: list[float] = []
        self.frames = [_frame(self.env)] if record else None
        self.states = [self.state] if trace else None
        self.goals = [envs_mod.padded_goals(self.env, envs_mod.G_MAX)] if trace else None

    def record(self, env_id):
        """The episode so far as an EpisodeRecord (its states, remaining goals and executed actions)."""
        from adaptformer.envs.experts import record_from_states

        return record_from_states(self.states, self.goals, self.actions, self.rewards, env_id, self.seed,
                                  self.success)


def oracle_goals(planner, env) -> np.ndarray:
    """The oracle's goals for one env, (G, 2): every remaining goal (``remaining_goals``; the planner
    conditions on the nearest) or, with the planner's ``oracle_goals: next``, only those the mission can
    take now (``next_goals``: a "then" mission's second clause once its first is done)."""
    kind = getattr(getattr(planner, "config", None), "oracle_goals", "remaining")
    return envs_mod.next_goals(env) if kind == "next" else envs_mod.remaining_goals(env)


def run_episodes(planner, env_id: str, seeds_and_starts, stochastic: float = 0.0, batch_envs: int = 50,
                 record: int | list[bool] = 0, progress: bool = True, optimal: bool = True,
                 env_kwargs: dict | None = None, trace: bool = False, should_stop=None) -> list[EpisodeResult]:
    """Run one episode per (seed, start_index[, group]) with the planner, batch_envs in lock-step.

    record: the first `record` episodes keep their frames (for GIFs); or one flag per episode. optimal: compute the BFS
    optimum per episode (cached). env_kwargs go to ``make_env`` (e.g. ``max_steps``). The oracle (:func:`oracle_goals`) is read only when the planner's
    goal_source is "oracle". trace: keep each episode's states and goal sets as ``EpisodeResult.trace``
    (an EpisodeRecord, the dataset format). should_stop: a callable asked before every lock-step; True
    ends the rollouts with ``RolloutsStopped`` (a signal handler sets a flag, the loop raises: an
    exception raised inside a handler can be lost). Results come back in the order of seeds_and_starts.
    """
    specs = [_spec(s) for s in seeds_and_starts]
    keep = [i < record for i in range(len(specs))] if isinstance(record, int) else [bool(f) for f in record]
    queue = deque(enumerate(specs))
    n_slots = max(1, min(batch_envs, len(specs)))
    # the planner reads the full grid (extract_state) or the belief of the agent's view (envs/view.py,
    # planner view "agent"); neither needs MiniGrid's rendered agent view
    view = getattr(getattr(planner, "config", None), "view", "full")
    slots = [_Slot(envs_mod.skip_view(envs_mod.make_env(env_id, stochastic=stochastic, **(env_kwargs or {}))), view)
             for _ in range(n_slots)]
    free = list(range(n_slots))
    active: dict[int, tuple[int, _Slot]] = {}  # slot id -> (episode index, slot)
    results: list[EpisodeResult | None] = [None] * len(specs)
    use_oracle = planner.goal_source == "oracle"
    bar = None
    if progress:
        try:
            from tqdm import tqdm

            bar = tqdm(total=len(specs), desc=f"rollouts {env_id}", file=sys.stderr, leave=False)
        except ImportError:
            bar = None
    try:
        while queue or active:
            if should_stop is not None and should_stop():
                raise RolloutsStopped("rollouts stopped on request")
            while queue and free:
                sid = free.pop()
                idx, spec = queue.popleft()
                slots[sid].start(env_id, spec, planner, keep[idx], trace)
                active[sid] = (idx, slots[sid])
            order = sorted(active)
            live = [active[s][1] for s in order]
            oracle = [oracle_goals(planner, sl.env) for sl in live] if use_oracle else None
            acts = planner.act([sl.state for sl in live], [sl.memory for sl in live], oracle)  # (n,)
            for sid, sl, a in zip(order, live, acts):
                _, r, term, trunc, info = sl.env.step(int(a))
                new = sl.observer.state(sl.env)
                # the record keeps what the noisy wrapper executed; the planner learns only what it
                # observes (the next state), as a real agent does
                sl.actions.append(int(info.get("executed_action", a)))
                sl.noops.append(same_state(sl.state, new))
                sl.state = new
                sl.reward += float(r)
                sl.rewards.append(float(r))
                if sl.states is not None:
                    sl.states.append(new)
                    sl.goals.append(envs_mod.padded_goals(sl.env, envs_mod.G_MAX))
                sl.success = sl.success or r > 0
                if sl.frames is not None:
                    sl.frames.append(_frame(sl.env))
                if term or trunc:
                    idx, _ = active.pop(sid)
                    free.append(sid)
                    best, why = (optimal_length(env_id, sl.seed, sl.start_index, env_kwargs) if optimal
                                 else (None, None))
                    results[idx] = EpisodeResult(
                        env_id=env_id, seed=sl.seed, start_index=sl.start_index, group=sl.group,
                        success=bool(sl.success), length=len(sl.actions), optimal_length=best, optimal_error=why,
                        stalls=stalling_actions(sl.actions, sl.noops), noops=int(sum(sl.noops)),
                        turns_wasted=wasted_turns(sl.actions), reward=sl.reward,
                        mission=sl.state["mission"], actions=sl.actions, frames=sl.frames,
                        trace=sl.record(env_id) if sl.states is not None else None,
                    )
                    if bar is not None:
                        bar.update(1)
    finally:
        if bar is not None:
            bar.close()
        for sl in slots:
            sl.env.close()
    return results
