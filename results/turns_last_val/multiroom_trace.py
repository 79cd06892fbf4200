"""Replay the MultiRoomN2S4 episodes of an `adaptformer test` (or benchmark) results.json and say where
the failed runs stopped: did the agent face the closed door, try forward into it, open it, pass it.

    python results/turns_last_val/multiroom_trace.py runs/benchmark/eval/1/MultiRoomN2S4__adaptformer__det

The recorded actions are replayed on the same map and start (deterministic env), so no model is run.
Prints the counts over the failed runs, then one line per run that faced the closed door and never
opened it, with the actions taken while facing it (0 left, 1 right, 2 forward, 3 pick up, 4 drop,
5 toggle).
"""

import collections
import json
import sys
from pathlib import Path

from adaptformer.envs.registry import make_env

DIR_VEC = [(1, 0), (0, 1), (-1, 0), (0, -1)]


def trace(episode: dict) -> dict:
    env = make_env(episode["env_id"])
    env.reset(seed=episode["seed"], options={"start_index": episode["start_index"]})
    u = env.unwrapped
    doors = [(x, y) for x in range(u.width) for y in range(u.height)
             if (c := u.grid.get(x, y)) is not None and c.type == "door"]
    at_door, opened, passed = [], None, None
    for t, action in enumerate(episode["actions"]):
        pos = (int(u.agent_pos[0]), int(u.agent_pos[1]))
        dx, dy = DIR_VEC[u.agent_dir]
        front = (pos[0] + dx, pos[1] + dy)
        if front in doors and not u.grid.get(*front).is_open:
            at_door.append(int(action))
        env.step(action)
        if opened is None and any(u.grid.get(*d).is_open for d in doors):
            opened = t
        if passed is None and (int(u.agent_pos[0]), int(u.agent_pos[1])) in doors:
            passed = t
    return {"at_door": at_door, "opened": opened, "passed": passed}


def main(folder: str) -> None:
    episodes = json.loads((Path(folder) / "results.json").read_text())["episodes"]["MultiRoomN2S4"]
    counts, lines = collections.Counter(), []
    for e in episodes:
        if e["success"]:
            continue
        s = trace(e)
        counts["failed"] += 1
        counts["faced the closed door"] += bool(s["at_door"])
        counts["opened it"] += s["opened"] is not None
        counts["passed the doorway"] += s["passed"] is not None
        if s["at_door"] and s["opened"] is None:
            counts["faced it, never opened"] += 1
            counts["... and never tried forward into it"] += 2 not in s["at_door"]
            lines.append(f"seed {e['seed']}: actions facing the closed door {s['at_door']}")
    print(f"{len(episodes)} runs; " + ", ".join(f"{k}: {v}" for k, v in counts.items()))
    print("\n".join(lines))


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "runs/benchmark/eval/1/MultiRoomN2S4__adaptformer__det")
