"""Figure 4: the energy landscape of a trained checkpoint over one map.

Definition (kept simple on purpose):

* For every free cell (x, y) of the map (empty floor, open door, goal square) and each of the four
  directions, the agent is placed there (the rest of the map unchanged) and a window of ``horizon``
  steps is built exactly as the planner builds it: step 0 is that pose, steps 1..T-1 are masked.
* Goal tokens and the sub-goal token come from the goal-augmentation plug-in for that pose.
  "with sub-goal": goals + sub-goal as proposed; "without sub-goal": the same goals, sub-goal -1.
* The window is decoded greedily in ONE pass (argmax action and state at every masked step, step 0
  kept), then scored by the model energy ``E = sum_t -log pi(a_t | tau \\ t)`` (no entropy term),
  divided by the horizon: the mean per-step energy of the argmax plan from that cell.
* Per cell the BEST (lowest) energy over the four directions is drawn.

Low energy = the model is confident about how to continue from there (drawn white, as in the paper).
Walls are drawn brown, objects as coloured letters, the mission's goal cells with a star, the
level's own start with a triangle.
"""

from __future__ import annotations

import contextlib
import io
import json
import time
from pathlib import Path

import numpy as np

DIRS = 4


def free_cells(env) -> list[tuple[int, int]]:
    u = env.unwrapped
    cells = []
    for x in range(u.width):
        for y in range(u.height):
            c = u.grid.get(x, y)
            if c is None or c.can_overlap():
                cells.append((x, y))
    return cells


def _states_at(env, cells) -> list[dict]:
    """extract_state with the agent moved to each (cell, direction); the env is restored after."""
    from adaptformer.envs import extract_state

    u = env.unwrapped
    pos0, dir0 = tuple(u.agent_pos), int(u.agent_dir)
    out = []
    try:
        for x, y in cells:
            for d in range(DIRS):
                u.agent_pos, u.agent_dir = (x, y), d
                out.append(extract_state(env))
    finally:
        u.agent_pos, u.agent_dir = pos0, dir0
    return out


def _batch(module, states, horizon: int):
    import torch

    mcfg = module.model.config
    L, C, T = int(mcfg.max_mission_len), int(mcfg.max_clauses), horizon
    N = len(states)
    tok = module.tokenizer
    pos0 = torch.as_tensor(np.stack([s["pos"] for s in states]), dtype=torch.long)  # (N, 2)
    dir0 = torch.tensor([int(s["direction"]) for s in states])  # (N,)
    carry0 = torch.tensor([int(s["carrying"]) for s in states])  # (N,)
    rtg = (2.0 - T + torch.arange(T, dtype=torch.float32)).clamp(max=1.0)  # as the planner's default
    G = int(getattr(mcfg, "max_goals", 4))
    return {
        "grid": torch.as_tensor(np.stack([s["grid"] for s in states]), dtype=torch.long),  # (N, W, H, 3)
        "pos": pos0[:, None].expand(N, T, 2).clone(),
        "direction": dir0[:, None].expand(N, T).clone(),
        "carrying": carry0[:, None].expand(N, T).clone(),
        "actions": torch.zeros(N, T, dtype=torch.long),
        "rtg": rtg[None].expand(N, T).clone(),
        "valid": torch.ones(N, T, dtype=torch.bool),
        "mission": torch.as_tensor(np.stack([tok.encode(s["mission"], L) for s in states]), dtype=torch.long),
        "mission_clauses": torch.as_tensor(np.stack([tok.encode_clauses(s["mission"], C, L) for s in states]),
                                           dtype=torch.long),
        "goals": torch.full((N, G, 2), -1, dtype=torch.long),
        "subgoal": torch.full((N, 2), -1, dtype=torch.long),
    }


def argmax_plan_energy(model, batch) -> "torch.Tensor":
    """One all-masked pass, argmax at every step (step 0's pose kept), then E / T -> (N,)."""
    import torch

    N, T = batch["valid"].shape
    out = model(batch, torch.ones(N, T, dtype=torch.bool))
    b = dict(batch)
    b["actions"] = out.action_mean[..., :6].argmax(-1)
    pos = torch.stack([out.x_logits.argmax(-1), out.y_logits.argmax(-1)], -1)
    d = out.dir_logits.argmax(-1)
    pos[:, 0], d[:, 0] = batch["pos"][:, 0], batch["direction"][:, 0]
    b["pos"], b["direction"] = pos, d
    return model.energy(b, 0.0) / T


def energy_landscape(module, env, batch_size: int = 256) -> dict:
    """{"with_subgoal", "without_subgoal"}: (W, H) float arrays (nan where not free), plus proposals."""
    import torch

    ga = module.plugin("goal_augmentation")
    if ga is None or not module.config.use_goal_conditioning:
        raise ValueError("the energy landscape needs a checkpoint with goal augmentation (an Adaptformer run, "
                         "not LEAP or an ablation without it)")
    u = env.unwrapped
    W, H = u.width, u.height
    cells = free_cells(env)
    states = _states_at(env, cells)
    T = module.config.horizon
    e_with, e_without, subgoals = [], [], []
    with torch.no_grad():
        for i in range(0, len(states), batch_size):
            b = _batch(module, states[i:i + batch_size], T)
            goals, sub = ga.propose(module.model.encode_context(b), module.config.max_goals)
            b["goals"] = goals[:, : b["goals"].shape[1]]
            b["subgoal"] = sub
            e_with.append(argmax_plan_energy(module.model, b))
            e_without.append(argmax_plan_energy(module.model, dict(b, subgoal=torch.full_like(sub, -1))))
            subgoals.append(sub)
    e_with = torch.cat(e_with).view(len(cells), DIRS).min(1).values.numpy()
    e_without = torch.cat(e_without).view(len(cells), DIRS).min(1).values.numpy()
    subgoals = torch.cat(subgoals).view(len(cells), DIRS, 2)[:, 0].numpy()
    grids = {}
    for name, vals in (("with_subgoal", e_with), ("without_subgoal", e_without)):
        g = np.full((W, H), np.nan)
        for (x, y), v in zip(cells, vals):
            g[x, y] = v
        grids[name] = g
    sub_counts = {}
    for s in subgoals:
        k = (int(s[0]), int(s[1]))
        sub_counts[k] = sub_counts.get(k, 0) + 1
    return {**grids, "subgoal_counts": sub_counts, "cells": cells}


def draw(result: dict, env, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from minigrid.core.constants import COLORS

    from adaptformer.envs import remaining_goals
    from adaptformer.evaluation.figures import save_fig

    u = env.unwrapped
    goals = {(int(g[0]), int(g[1])) for g in np.asarray(remaining_goals(env)).reshape(-1, 2) if g[0] >= 0}
    lo = np.nanmin([np.nanmin(result["with_subgoal"]), np.nanmin(result["without_subgoal"])])
    hi = np.nanmax([np.nanmax(result["with_subgoal"]), np.nanmax(result["without_subgoal"])])
    cmap = matplotlib.colormaps["gray_r"].copy()  # low energy white, as in the paper
    cmap.set_bad("#7a5230")  # walls and objects the agent cannot stand on
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.8))
    for ax, key, label in zip(axes, ("with_subgoal", "without_subgoal"),
                              ("with sub-goal conditioning", "without sub-goal (token -1)")):
        im = ax.imshow(np.ma.masked_invalid(result[key].T), cmap=cmap, vmin=lo, vmax=hi, origin="upper")
        for x in range(u.width):
            for y in range(u.height):
                c = u.grid.get(x, y)
                if c is not None and c.type not in ("wall",):
                    ax.text(x, y, c.type[0].upper() if c.type != "door" else ("D" if not c.is_open else "d"),
                            ha="center", va="center", fontsize=9, fontweight="bold",
                            color=np.array(COLORS.get(c.color, (0, 0, 0))) / 255.0)
                if (x, y) in goals:
                    ax.plot(x, y, marker="*", color="red", markersize=14, markerfacecolor="none")
        ax.plot(u.agent_pos[0], u.agent_pos[1], marker=">", color="tab:blue", markersize=8)
        if key == "with_subgoal":
            for (x, y), n in result["subgoal_counts"].items():
                ax.plot(x, y, marker="s", color="tab:green", markersize=3 + 10 * n / len(result["cells"]),
                        markerfacecolor="none")
        ax.set_title(label, fontsize=10)
        ax.set_xticks(range(u.width))
        ax.set_yticks(range(u.height))
        ax.tick_params(labelsize=7)
    fig.colorbar(im, ax=axes, shrink=0.8, label="mean per-step energy of the argmax plan (best direction)")
    fig.suptitle(title, fontsize=9)
    save_fig(fig, path)
    plt.close(fig)


def landscape_main(args, settings, command: str) -> list[dict]:
    """`adaptformer benchmark --table landscape`: train/reuse the row's Adaptformer (or --ckpt) and draw."""
    from adaptformer.configs import shown
    from adaptformer.envs import EVAL_SEED_BASE, make_env
    from adaptformer.evaluation.benchmark import jobs, training
    from adaptformer.evaluation.report import atomic_write_text
    from adaptformer.training.checkpoint import load_module

    rows = jobs._check_names("row", args.rows, jobs.TABLE1_ROWS) if args.rows else ["GoToObjMazeS4G2Close"]
    if len(rows) != 1:
        raise jobs.BenchmarkError("--table landscape draws one map: pass one row with --rows")
    env_id = rows[0]
    jobs._check_names("method", args.methods, jobs.valid_methods("landscape"))
    t0 = time.perf_counter()
    if args.ckpt:
        ckpt = args.ckpt
    else:
        spec = jobs.TrainSpec(jobs.ROW_CONFIG[env_id], "adaptformer", profile=settings.profile)
        rdir = training.run_dir(Path(args.work), spec, settings)
        if args.dry_run:  # moves nothing: a run made from other configs is only reported
            print(f"train {' + '.join(shown(p) for p in spec.configs)} -> {rdir}"
                  f"{training.training_plan(rdir, spec, args.force)[1]}")
            print(f"draw {env_id} -> {Path(args.out) / 'energy_landscape.png'}")
            return []
        info = None if args.force else training.reusable_training(rdir, spec)
        if info is None:
            print(f"[benchmark] training {' + '.join(shown(p) for p in spec.configs)} -> {rdir}", flush=True)
            training.record_configs(rdir, spec)
            info = training.train(spec, rdir, settings, progress=not args.no_progress)
        ckpt = info["checkpoint"]
    module = load_module(ckpt)
    seed = EVAL_SEED_BASE if args.map_seed is None else args.map_seed
    print(f"[benchmark] energy landscape of {ckpt} on {env_id} map {seed}", flush=True)
    with contextlib.redirect_stdout(io.StringIO()):
        env = make_env(env_id)
        env.reset(seed=seed)
    result = energy_landscape(module, env)
    out = Path(args.out)
    png = out / "energy_landscape.png"
    draw(result, env, png, f"{env_id} map {seed}: \"{env.unwrapped.mission}\"  ({Path(ckpt).name})")

    def grid_list(g):
        return [[None if np.isnan(v) else round(float(v), 4) for v in col] for col in g]

    payload = {
        "env": env_id, "map_seed": seed, "mission": str(env.unwrapped.mission), "checkpoint": str(ckpt),
        "definition": "per free cell: min over the 4 directions of the mean per-step model energy of the "
                      "one-pass argmax plan from that pose; goals from goal augmentation; sub-goal from goal "
                      "augmentation (with_subgoal) or -1 (without_subgoal); indexed [x][y], null = not free",
        "with_subgoal": grid_list(result["with_subgoal"]),
        "without_subgoal": grid_list(result["without_subgoal"]),
        "subgoal_counts": [{"cell": list(k), "count": n} for k, n in result["subgoal_counts"].items()],
        "seconds": time.perf_counter() - t0,
        "command": command,
    }
    atomic_write_text(out / "energy_landscape.json", json.dumps(payload, indent=2) + "\n")
    w, wo = result["with_subgoal"], result["without_subgoal"]
    print(f"energy per step: with sub-goal {np.nanmin(w):.3f}..{np.nanmax(w):.3f} (mean {np.nanmean(w):.3f}), "
          f"without {np.nanmin(wo):.3f}..{np.nanmax(wo):.3f} (mean {np.nanmean(wo):.3f})")
    print(f"wrote {png} and {out / 'energy_landscape.json'}")
    env.close()
    return [payload]
