"""The limited-view table of docs/view.md from the two benchmark tables of results/view/run.sh.

    python results/view/table.py results/view/full/table1.json results/view/agent/table1.json > results/view/table.md

Per (row, method, actions): success under the full grid and under the agent's view, mean ± standard error
over the training seeds each side holds (named where they are not the seeds both hold, the `seeds`
column), the paired change (agent - full, per seed both hold), SPL and
successful length ÷ BFS optimum (mean over each side's seeds) (the full-grid optimum, so the price of not knowing the map shows); and the BabyAI bot on the same
test episodes as a reference row (it plans from its own 7x7 view by itself).
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import sys
from collections import defaultdict


def _rows(path):
    out = defaultdict(dict)
    for r in json.load(open(path))["rows"]:
        if r.get("planner") != "paper":
            continue
        seed = r.get("train_seed")
        key = (r["env"], r["method"], "stoch" if r.get("stochastic") else "det")
        out[key][0 if seed is None else int(seed)] = r
    return out


def _mse(values, one="1 seed"):
    values = [v for v in values if v is not None]
    if not values:
        return "-"
    m = sum(values) / len(values)
    if len(values) < 2:
        return f"{m:.1f} ({one})"
    se = math.sqrt(sum((v - m) ** 2 for v in values) / (len(values) - 1) / len(values))
    return f"{m:.1f} ± {se:.1f}"


def _num(values, fmt="{:.2f}"):
    values = [v for v in values if v is not None]
    return fmt.format(sum(values) / len(values)) if values else "-"


def bot_reference(env_id: str) -> dict:
    """The BabyAI bot on the row's deterministic test episodes (the paper's protocol)."""
    from adaptformer.envs import make_env, reset_with_start
    from adaptformer.envs.experts import _bot_actions
    from adaptformer.evaluation.metrics import spl
    from adaptformer.evaluation.protocol import protocol_specs
    from adaptformer.planner.rollout import optimal_length

    wins, spls, ratios = [], [], []
    for spec in protocol_specs(env_id):
        env = make_env(env_id)
        with contextlib.redirect_stdout(io.StringIO()):
            reset_with_start(env, spec.seed, spec.start_index)
        steps, won = 0, False
        for a in _bot_actions(env, env.unwrapped.max_steps):
            if a is None:
                break
            _, r, term, trunc, _ = env.step(a)
            steps += 1
            if term or trunc:
                won = bool(term and r > 0)
                break
        env.close()
        best, _ = optimal_length(env_id, spec.seed, spec.start_index)
        wins.append(won)
        if best:
            spls.append(spl([won], [best], [steps]))
            if won:
                ratios.append(steps / best)
    return {"success": 100 * sum(wins) / len(wins), "episodes": len(wins), "spl": sum(spls) / max(1, len(spls)),
            "ratio": sum(ratios) / max(1, len(ratios))}


def main(full_path: str, agent_path: str) -> None:
    full, agent = _rows(full_path), _rows(agent_path)
    print("| row | method | actions | seeds | full grid: success % | agent's view: success % | paired change (agent - full) "
          "| SPL full → agent | successful length ÷ optimum, full → agent |")
    print("|---|---|---|---|---|---|---|---|---|")
    envs = []
    for key in sorted(set(full) | set(agent)):
        env, method, actions = key
        envs.append(env)
        f, a = full.get(key, {}), agent.get(key, {})
        seeds = sorted(set(f) & set(a))
        diff = [100 * (a[s]["success_mean"] - f[s]["success_mean"]) for s in seeds]
        def side(rows):  # a side's mean over its own seeds, which it names where they are not the paired ones
            paired = sorted(rows) == seeds
            cell = _mse([100 * rows[s]["success_mean"] for s in sorted(rows)],
                        one="1 seed" if paired else f"seed {next(iter(rows), '-')}")
            return cell if paired or len(rows) < 2 else f"{cell} (seeds {','.join(map(str, sorted(rows)))})"

        print(f"| {env} | {method} | {actions} | {','.join(map(str, seeds)) or '-'} "
              f"| {side(f)} | {side(a)} "
              f"| {_mse(diff)} | {_num([f[s].get('spl') for s in f])} → {_num([a[s].get('spl') for s in a])} "
              f"| {_num([f[s].get('length_over_optimal') for s in f])} → {_num([a[s].get('length_over_optimal') for s in a])} |")
    for env in sorted(set(envs)):
        ref = bot_reference(env)
        print(f"| {env} | BabyAI bot (its own 7x7 view) | det | - | - | {ref['success']:.1f} ({ref['episodes']} episodes) "
              f"| - | {ref['spl']:.2f} | {ref['ratio']:.2f} |")


if __name__ == "__main__":
    main(*sys.argv[1:3])
