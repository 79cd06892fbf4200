"""Count the in-place turn loops of the episodes of an `adaptformer test` (or benchmark) results.json.

    python results/turn_loops_val/loops.py runs/benchmark/eval/1/MultiRoomN2S4__adaptformer__det [ENV]

Replays the recorded actions on the same maps (no model is run) and applies the turn_loops rule of the
planner (the noop_explore plug-in's `NoopMemory.note_loop`): a loop closes when the agent faces again, by turns alone, a direction
it already faced in the same cell. Prints, for failed and successful runs, how many had a loop and the
loops per run, and the failed run with the most consecutive steps in one cell.
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent.parent))
from replay import episodes, start  # noqa: E402


def main(folder: str, env_id: str) -> None:
    from adaptformer import envs
    from plugins.planner import NoopMemory

    stats = {True: [0, 0, 0], False: [0, 0, 0]}  # runs, runs with a loop, loops
    longest = (0, None, None)  # steps in one cell, seed, cell
    for e in episodes(folder, env_id):
        env, u = start(e)
        mem, state = NoopMemory(), envs.extract_state(env)
        loops = stay = 0
        for action in e["actions"]:
            env.step(action)
            new = envs.extract_state(env)
            mem.last = (state, action)
            loops += mem.note_loop(new)
            stay = stay + 1 if tuple(new["pos"]) == tuple(state["pos"]) else 0
            if not e["success"] and stay > longest[0]:
                longest = (stay, e["seed"], tuple(int(v) for v in new["pos"]))
            state = new
        s = stats[bool(e["success"])]
        s[0], s[1], s[2] = s[0] + 1, s[1] + (loops > 0), s[2] + loops
    for ok, (n, with_loop, loops) in stats.items():
        if n:
            print(f"{'successful' if ok else 'failed'} runs: {n}, {with_loop} with a loop, "
                  f"{loops / n:.1f} loops per run")
    if longest[1] is not None:
        print(f"longest stay in one cell of a failed run: {longest[0]} steps (seed {longest[1]}, cell {longest[2]})")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "runs/benchmark/eval/1/MultiRoomN2S4__adaptformer__det",
         sys.argv[2] if len(sys.argv) > 2 else "MultiRoomN2S4")
