"""`adaptformer replay`: step the recorded actions of saved episodes through their envs again, with a trace.

The envs are deterministic given the map seed and the start, so the same actions give the same run and
no model is loaded. Reads the per-episode records of an `adaptformer test` results.json (a benchmark
evaluation writes the same file), or of a folder holding one. Traces:

  key    KeyCorridor: when the key was picked up, the locked door unlocked and the ball faced (with the
         key still in hand), one line per failed episode, then the counts over all episodes
  doors  the failed runs at closed doors: faced one, opened one, passed a doorway; one line per run that
         faced a closed door and never opened it, with the actions taken facing it
  rooms  where each run ended: success; failed with the door closed (faced or never faced), opened and
         never passed, or in another room without reaching the goal
  loops  the in-place turn loops of the noop_explore plug-in's turn_loops rule (facing again, by turns
         alone, a direction already faced in the cell), of failed and of successful runs
  progress  of successful and of failed runs: the steps that shorten the remaining shortest plan (BFS
         from the state the step left, to what is left of the mission) by one, and the steps into a
         pose (cell, direction) the run had already been in
  distance  of successful and of failed runs, by the remaining shortest plan before a step (0-3, 4-8,
         9 or more steps to go): the steps that shorten it, keep it and lengthen it
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import io
from pathlib import Path

ACTIONS = "0 left, 1 right, 2 forward, 3 pick up, 4 drop, 5 toggle"
STAGES = ("success", "failed: door closed, never faced", "failed: door closed, faced",
          "failed: door opened, never passed", "failed: in the second room, goal not reached")


class ReplayError(ValueError):
    """Episodes that cannot be replayed as asked: one line naming the problem and the fix."""


def load_episodes(path, env_id: str | None = None) -> tuple[str, list[dict]]:
    """(env, its per-episode records) of a results.json, or of a folder holding one."""
    from adaptformer.evaluation.compare import read_json

    path = Path(path)
    file = path / "results.json" if path.is_dir() else path
    episodes = read_json(file).get("episodes")
    if not episodes:
        raise ReplayError(f"{file} holds no per-episode records: pass the results.json of `adaptformer test`")
    if env_id is None:
        if len(episodes) > 1:
            raise ReplayError(f"{file} holds episodes of {', '.join(episodes)}: pass --env with one of them")
        env_id = next(iter(episodes))
    if env_id not in episodes:
        raise ReplayError(f"{file} holds no episodes of {env_id}, only of {', '.join(episodes)}: pass --env "
                          "with one of them")
    return env_id, episodes[env_id]


def start(episode: dict):
    """The episode's env reset to its map and start: (env to step, its unwrapped MiniGrid env to read)."""
    from adaptformer.envs import make_env, reset_with_start

    env = make_env(episode["env_id"])
    with contextlib.redirect_stdout(io.StringIO()):  # level generation's "Sampling rejected" chatter
        reset_with_start(env, episode["seed"], episode["start_index"])
    return env, env.unwrapped


def cells(u, keep) -> list[tuple]:
    """(x, y) of every grid object for which keep(obj) holds."""
    return [(x, y) for x in range(u.width) for y in range(u.height)
            if (c := u.grid.get(x, y)) is not None and keep(c)]


def key_trace(episode: dict) -> dict:
    """Steps (from 0) at which the key was first carried, a locked door first unlocked, the ball first
    faced and first faced with the key in hand (None: never), and what was carried at the end."""
    env, u = start(episode)
    locked = cells(u, lambda c: c.type == "door" and c.is_locked)
    seen = dict.fromkeys(("key", "unlocked", "faced_ball", "faced_ball_with_key"))
    for t, action in enumerate(episode["actions"]):
        ahead = u.grid.get(*u.front_pos)
        carrying = u.carrying.type if u.carrying is not None else None
        if carrying == "key" and seen["key"] is None:
            seen["key"] = t
        if ahead is not None and ahead.type == "ball":
            seen["faced_ball"] = seen["faced_ball"] if seen["faced_ball"] is not None else t
            if carrying == "key" and seen["faced_ball_with_key"] is None:
                seen["faced_ball_with_key"] = t
        env.step(action)
        if seen["unlocked"] is None and any(not u.grid.get(*c).is_locked for c in locked):
            seen["unlocked"] = t
    seen["carrying_at_end"] = u.carrying.type if u.carrying is not None else None
    env.close()
    return seen


def key_report(episodes: list[dict]) -> list[str]:
    counts, lines = collections.Counter(), []
    for e in episodes:
        if e["success"]:
            continue
        s = key_trace(e)
        counts["failed"] += 1
        for k in ("key", "unlocked", "faced_ball", "faced_ball_with_key"):
            counts[f"failed, {k}"] += s[k] is not None
        counts["failed, key carried at the end"] += s["carrying_at_end"] == "key"
        lines.append(f"seed {e['seed']}: {e['length']} steps, key at {s['key']}, unlocked at {s['unlocked']}, "
                     f"faced the ball at {s['faced_ball']} (with the key at {s['faced_ball_with_key']}), "
                     f"carrying {s['carrying_at_end']} at the end")
    return lines + [f"{len(episodes)} episodes; " + ", ".join(f"{k}: {v}" for k, v in counts.items())]


def door_trace(episode: dict) -> dict:
    """The actions taken facing a closed door, and the steps at which a door was first open and the
    agent first stood in a doorway (None: never)."""
    env, u = start(episode)
    doors = cells(u, lambda c: c.type == "door")
    at_door, opened, passed = [], None, None
    for t, action in enumerate(episode["actions"]):
        front = tuple(int(v) for v in u.front_pos)
        if front in doors and not u.grid.get(*front).is_open:
            at_door.append(int(action))
        env.step(action)
        if opened is None and any(u.grid.get(*d).is_open for d in doors):
            opened = t
        if passed is None and (int(u.agent_pos[0]), int(u.agent_pos[1])) in doors:
            passed = t
    env.close()
    return {"at_door": at_door, "opened": opened, "passed": passed}


def doors_report(episodes: list[dict]) -> list[str]:
    counts, lines = collections.Counter(), []
    for e in episodes:
        if e["success"]:
            continue
        s = door_trace(e)
        counts["failed"] += 1
        counts["faced the closed door"] += bool(s["at_door"])
        counts["opened it"] += s["opened"] is not None
        counts["passed the doorway"] += s["passed"] is not None
        if s["at_door"] and s["opened"] is None:
            counts["faced it, never opened"] += 1
            counts["... and never tried forward into it"] += 2 not in s["at_door"]
            lines.append(f"seed {e['seed']}: actions facing the closed door {s['at_door']}")
    return [f"{len(episodes)} runs; " + ", ".join(f"{k}: {v}" for k, v in counts.items()),
            *lines, f"(actions: {ACTIONS})"]


def room_stage(episode: dict) -> str:
    """Where one run ended: one of STAGES."""
    from minigrid.core.world_object import Door

    env, u = start(episode)
    if not getattr(u, "rooms", None):
        env.close()
        raise ReplayError(f"the rooms trace needs an env made of rooms (MultiRoom); {episode['env_id']} is not")
    doors = cells(u, lambda c: isinstance(c, Door))

    def room(p):
        for k, r in enumerate(u.rooms):
            (x, y), (w, h) = r.top, r.size
            if x < p[0] < x + w - 1 and y < p[1] < y + h - 1:
                return k
        return None

    first, opened, through, faced = room(u.agent_pos), False, False, False
    for a in episode["actions"]:
        faced |= isinstance(u.grid.get(*u.front_pos), Door)
        env.step(a)
        opened |= any(u.grid.get(*d).is_open for d in doors)
        here = room(u.agent_pos)
        through |= here is not None and here != first
    env.close()
    if episode["success"]:
        return STAGES[0]
    if through:
        return STAGES[4]
    return STAGES[3] if opened else STAGES[2] if faced else STAGES[1]


def room_counts(episodes: list[dict]) -> dict[str, int]:
    """Runs per stage (STAGES order, stages no run ended in left out)."""
    counts = collections.Counter(room_stage(e) for e in episodes)
    return {k: counts[k] for k in STAGES if counts[k]}


def rooms_report(episodes: list[dict]) -> list[str]:
    return [f"{len(episodes)} runs; " + ", ".join(f"{k}: {v}" for k, v in room_counts(episodes).items())]


def loops_report(episodes: list[dict]) -> list[str]:
    from adaptformer.envs import extract_state
    from plugins.planner import NoopMemory

    stats = {True: [0, 0, 0], False: [0, 0, 0]}  # runs, runs with a loop, loops
    longest = (0, None, None)  # steps in one cell, seed, cell
    for e in episodes:
        env, _ = start(e)
        mem, state = NoopMemory(), extract_state(env)
        loops = stay = 0
        for action in e["actions"]:
            env.step(action)
            new = extract_state(env)
            mem.last = (state, action)
            loops += mem.note_loop(new)
            stay = stay + 1 if tuple(new["pos"]) == tuple(state["pos"]) else 0
            if not e["success"] and stay > longest[0]:
                longest = (stay, e["seed"], tuple(int(v) for v in new["pos"]))
            state = new
        env.close()
        s = stats[bool(e["success"])]
        s[0], s[1], s[2] = s[0] + 1, s[1] + (loops > 0), s[2] + loops
    lines = [f"{'successful' if ok else 'failed'} runs: {n}, {with_loop} with a loop, {loops / n:.1f} loops per run"
             for ok, (n, with_loop, loops) in stats.items() if n]
    if longest[1] is not None:
        lines.append(f"longest stay in one cell of a failed run: {longest[0]} steps (seed {longest[1]}, "
                     f"cell {longest[2]})")
    return lines


def optimum_steps(episode: dict, before_step=None):
    """Step one run's actions again and yield, per step, (pose before, pose after, remaining BFS optimum
    before, after): the optimum from the state to what is left of the mission, 0 once it is complete,
    None where it is unknown (no plan found, or the run ended without success). ``before_step(env)``,
    if given, is called with the env before each step is taken (to read the state a step starts from)."""
    from adaptformer.envs.experts import bfs_plan

    env, u = start(episode)

    def optimum():
        with contextlib.redirect_stdout(io.StringIO()):
            plan = bfs_plan(env)
        return None if plan is None else len(plan)

    def pose():
        return tuple(int(v) for v in u.agent_pos), int(u.agent_dir)

    try:
        before = optimum()
        for action in episode["actions"]:
            was = pose()
            if before_step is not None:
                before_step(env)
            _, reward, term, _, _ = env.step(action)
            after = 0 if (term and reward > 0) else (None if term else optimum())
            yield was, pose(), before, after
            before = after
            if term:
                return
    finally:
        env.close()


def progress_trace(episode: dict) -> dict:
    """Steps of one run that shorten the remaining BFS optimum by one (of those where it is known, the
    step completing the mission included) and steps into a pose visited before."""
    seen, shorter, known, revisits = set(), 0, 0, 0
    for was, here, before, after in optimum_steps(episode):
        seen.add(was)
        revisits += here in seen
        if before is not None and after is not None:
            known += 1
            shorter += after == before - 1
    return {"steps": len(episode["actions"]), "shorter": shorter, "known": known, "revisits": revisits}


def progress_report(episodes: list[dict]) -> list[str]:
    lines = []
    for ok in (True, False):
        runs = [progress_trace(e) for e in episodes if bool(e["success"]) == ok]
        if not runs:
            continue
        steps, known = sum(r["steps"] for r in runs), sum(r["known"] for r in runs)
        shorter, revisits = sum(r["shorter"] for r in runs), sum(r["revisits"] for r in runs)
        lines.append(f"{'successful' if ok else 'failed'} runs: {len(runs)}, {steps} steps; shortening the "
                     f"remaining optimum by one: {100 * shorter / max(known, 1):.1f} % (of {known} steps where "
                     f"it is known); into a pose visited before: {100 * revisits / max(steps, 1):.1f} %")
    return lines


DISTANCE_BANDS = ((0, 3), (4, 8), (9, None))  # remaining optimum before a step: near, within a window, beyond


def distance_trace(episode: dict) -> list[tuple[int, int]]:
    """(remaining BFS optimum before the step, its change by the step) for every step of one run where
    both are known: -1 a step on a shortest path, 0 one that keeps the distance, > 0 one away from it."""
    return [(before, after - before) for _, _, before, after in optimum_steps(episode)
            if before is not None and after is not None]


def distance_report(episodes: list[dict]) -> list[str]:
    """Per outcome, the steps taken at each band of remaining optimum and how many shorten it, keep it
    or lengthen it: where in a run the steps off the shortest path are."""
    lines = []
    for ok in (True, False):
        steps = [d for e in episodes if bool(e["success"]) == ok for d in distance_trace(e)]
        if not steps:
            continue
        parts = []
        for lo, hi in DISTANCE_BANDS:
            band = [c for b, c in steps if b >= lo and (hi is None or b <= hi)]
            if not band:
                continue
            n = len(band)
            name = f"{lo}-{hi}" if hi is not None else f">= {lo}"
            parts.append(f"{name} to go: {n} steps, {100 * sum(c < 0 for c in band) / n:.1f} % shorten, "
                         f"{100 * sum(c == 0 for c in band) / n:.1f} % keep, {100 * sum(c > 0 for c in band) / n:.1f} % "
                         "lengthen")
        lines.append(f"{'successful' if ok else 'failed'} runs, by the remaining optimum before a step: "
                     + "; ".join(parts))
    return lines


TRACES = {"key": key_report, "doors": doors_report, "rooms": rooms_report, "loops": loops_report,
          "progress": progress_report, "distance": distance_report}


def replay_main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="adaptformer replay", description=__doc__.split("\n\n")[0],
                                epilog=__doc__.split("\n\n", 2)[2],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("path", metavar="PATH", help="results.json of `adaptformer test`, or the folder holding it")
    p.add_argument("--trace", required=True, choices=sorted(TRACES), help="what to trace (below)")
    p.add_argument("--env", default=None, metavar="ID", help="whose episodes (default: the file's only env)")
    args = p.parse_args(argv)
    env_id, episodes = load_episodes(args.path, args.env)
    print("\n".join(TRACES[args.trace](episodes)))
