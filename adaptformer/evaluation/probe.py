"""`adaptformer probe`: what a checkpoint's planner conditions on at every replan, against the env.

Runs the first --maps test maps (start 0, the episodes of `adaptformer test --episodes N`) one at a
time with the checkpoint's planner (with --planner overrides) and, at every replan that set goal
tokens, measures them against the env. Prints one line.

  goals     the share of replans whose slot-0 goal is a remaining goal of the env (`remaining_goals`),
            and whose goals hold one at all
  subgoals  where the sub-goal lies (BFS over cells; walls, closed doors and objects block): on a
            shortest path from the agent to the slot-0 goal, off it but nearer the goal than the agent,
            the agent's own cell, or farther / unreachable; and the share of replans with a sub-goal
  actions   the action distribution the planner samples step 0 of its first proposal from at every
            replan (softmax of z ~ N(mu, sigma^2) for the Gaussian head, averaged over 256 draws of z;
            softmax(mu) for the categorical head): its entropy in nats (ln 6 = 1.79 is uniform), the
            mean probability of each action, and the share of replans giving pick up, drop or toggle
            (the actions the demonstrations use rarely or never) more than 1 %
  plans     whether the plan chosen at every replan is a sequence the env could produce: the share of its
            planned transitions (pose t, action t) -> pose t+1 that follow MiniGrid's dynamics on the
            replan's grid (left / right turn, forward moves onto an empty, floor, goal or open-door cell
            and is blocked otherwise, the other actions keep the pose), and of plans with every
            transition so (the state discriminator's aim: generated state sequences like real ones)
  values    (a model with value maps) the map toward the slot-0 goal token at every replan: the share of
            replans whose slot-0 goal completes a clause the mission can take next (envs.next_goals), whose map rises toward
            the goal at the agent (its best neighbour is one BFS step nearer, every door passable), split by
            whether the goal is reachable now or behind a closed door, the map's rank correlation with
            minus that distance, and the same rise for the sub-goal's map toward the sub-goal
  training  no planning: the run's logged curves (metrics.csv of the run folder holding --ckpt), per
            epoch: the discriminator's accuracy and mean D(real), D(fake), lambda1 and the policy
            entropy the entropy plug-in bounds, the state NLL and validation success (--env not needed)
"""

from __future__ import annotations

import argparse
import contextlib
import io
from collections import deque

import numpy as np

PASSABLE = {1, 3, 8, 10}  # object ids: empty, floor, goal square, the agent's own cell
DOOR = 4


def replan_episodes(ckpt: str, env_id: str, maps: int, planner_flags, on_replan, setup=None, need_goals=True):
    """Run the first `maps` test maps (start 0) one at a time with the checkpoint's planner and call
    on_replan(env, state, mem) after every replan that set goal tokens: `state` is the one the replan
    saw, `env` has not stepped yet, mem.goals / mem.subgoal are the tokens conditioned on (need_goals
    False: after every replan). Returns (planner, episodes, successes)."""
    import torch

    from adaptformer import envs
    from adaptformer.evaluation.protocol import protocol_specs
    from adaptformer.evaluation import episode_key
    from adaptformer.planner.build import build_planner
    from adaptformer.planner.config import parse_overrides
    from adaptformer.planner.rollout import oracle_goals
    from adaptformer.training.checkpoint import load_module, resolve_checkpoint

    torch.set_num_threads(1)
    module = load_module(resolve_checkpoint(ckpt))
    planner = build_planner(module, overrides=parse_overrides(planner_flags))
    if setup is not None:
        setup(planner)
    specs = protocol_specs(env_id, n_maps=maps, n_starts=1)[:maps]
    use_oracle, successes = planner.goal_source == "oracle", 0
    observer = envs.Observer(planner.config.view)  # the whole grid, or the belief of the agent's view
    for spec in specs:
        env = envs.make_env(env_id)
        with contextlib.redirect_stdout(io.StringIO()):
            envs.reset_with_start(env, spec.seed, spec.start_index)
        observer.reset()
        state, mem = observer.state(env), planner.new_episode(episode_key(spec.seed, spec.start_index))
        while True:
            before = mem.replans
            oracle = [oracle_goals(planner, env)] if use_oracle else None  # as the rollouts give it
            action = int(planner.act([state], [mem], oracle)[0])
            if mem.replans > before and (mem.goals is not None or not need_goals):
                on_replan(env, state, mem)
            _, reward, term, trunc, _ = env.step(action)
            state = observer.state(env)
            if term or trunc:
                successes += int(reward > 0)
                break
        env.close()
    return planner, len(specs), successes


def distances(grid: np.ndarray, source: tuple[int, int], doors: str = "open") -> np.ndarray:
    """BFS steps from source to every cell over passable cells (open doors pass; doors="all": every
    door, closed and locked too); -1 unreachable. grid: (W, H, 3) object, colour, state ids."""
    W, H = grid.shape[:2]
    door = (grid[..., 0] == DOOR) & ((grid[..., 2] == 0) if doors == "open" else True)
    free = np.isin(grid[..., 0], list(PASSABLE)) | door
    dist = np.full((W, H), -1, dtype=np.int64)
    dist[source] = 0
    queue = deque([source])
    while queue:
        x, y = queue.popleft()
        for nx, ny in ((x + 1, y), (x - 1, y), (x, y + 1), (x, y - 1)):
            if 0 <= nx < W and 0 <= ny < H and dist[nx, ny] < 0 and free[nx, ny]:
                dist[nx, ny] = dist[x, y] + 1
                queue.append((nx, ny))
    return dist


def classify(grid: np.ndarray, agent, goal, sub) -> str:
    """'own' | 'path' | 'nearer' | 'farther': where one replan's sub-goal lies (module docstring)."""
    agent, goal, sub = (tuple(int(v) for v in c) for c in (agent, goal, sub))
    if sub == agent:
        return "own"
    to_goal = distances(grid, goal)
    d_ag, d_sg = int(to_goal[agent]), int(to_goal[sub])
    if d_ag < 0 or d_sg < 0:
        return "farther"
    d_as = int(distances(grid, agent)[sub])
    if d_as >= 0 and d_as + d_sg == d_ag:
        return "path"
    return "nearer" if d_sg < d_ag else "farther"


def probe_goals(args) -> str:
    from adaptformer import envs

    counts = {"replans": 0, "slot0": 0, "anywhere": 0}

    def on_replan(env, state, mem):
        true = {tuple(int(v) for v in g) for g in envs.remaining_goals(env)}
        goals = [tuple(int(v) for v in g) for g in mem.goals if g[0] >= 0]
        counts["replans"] += 1
        counts["slot0"] += int(bool(goals) and goals[0] in true)
        counts["anywhere"] += int(any(g in true for g in goals))

    planner, episodes, successes = replan_episodes(args.ckpt, args.env, args.maps, args.planner, on_replan)
    n = counts["replans"]
    if not n:
        return f"{args.env}: no replans with goals (goal_source {planner.goal_source!r})"
    return (f"{args.env}: {episodes} episodes, {successes} successes, {n} replans; slot-0 goal is a remaining "
            f"goal in {counts['slot0'] / n:.1%}, some goal is in {counts['anywhere'] / n:.1%}")


def probe_subgoals(args) -> str:
    counts = {"own": 0, "path": 0, "nearer": 0, "farther": 0}
    seen = {"replans": 0, "with_sub": 0}

    def on_replan(env, state, mem):
        goals = [g for g in mem.goals if g[0] >= 0]  # the tokens the replan conditioned on
        seen["replans"] += 1
        sub = mem.subgoal
        if goals and sub is not None and sub[0] >= 0:
            seen["with_sub"] += 1
            counts[classify(state["grid"], state["pos"], goals[0], sub)] += 1

    planner, episodes, successes = replan_episodes(args.ckpt, args.env, args.maps, args.planner, on_replan)
    n, k = seen["replans"], seen["with_sub"]
    if not k:
        return f"{args.env}: {n} replans, none with a goal and a sub-goal (goal_source {planner.goal_source!r})"
    share = {c: v / k for c, v in counts.items()}
    return (f"{args.env}: {episodes} episodes, {successes} successes, {n} replans, {k / n:.1%} with a sub-goal; "
            f"of those the sub-goal is on a shortest path to the slot-0 goal in {share['path']:.1%}, off it but "
            f"nearer the goal than the agent in {share['nearer']:.1%}, the agent's own cell in {share['own']:.1%}, "
            f"farther or unreachable in {share['farther']:.1%}")


def value_descent(grid: np.ndarray, values: np.ndarray, agent, target) -> tuple[bool, bool, float] | None:
    """One replan's value map toward ``target``: (whether the agent's neighbour with the highest value
    is one BFS step nearer the target, every door passable; whether the target is reachable now, closed
    doors blocking; Spearman correlation of the map with minus that BFS distance over the cells that
    reach the target), or None where the target is walled off or the agent is on it."""
    agent, target = tuple(int(v) for v in agent), tuple(int(v) for v in target)
    d = distances(grid, target, doors="all")
    if d[agent] <= 0:
        return None
    W, H = grid.shape[:2]
    near = [(x, y) for x, y in ((agent[0] + 1, agent[1]), (agent[0] - 1, agent[1]), (agent[0], agent[1] + 1),
                                (agent[0], agent[1] - 1)) if 0 <= x < W and 0 <= y < H and d[x, y] >= 0]
    best = max(near, key=lambda c: values[c]) if near else agent
    reach = d >= 0
    rank = lambda a: np.argsort(np.argsort(a)).astype(np.float64)  # noqa: E731  ties broken by position
    rv, rd = rank(values[reach]), rank(-d[reach].astype(np.float64))
    corr = float(np.corrcoef(rv, rd)[0, 1]) if reach.sum() > 2 and rv.std() > 0 else float("nan")
    return bool(d[best] == d[agent] - 1), bool(distances(grid, target)[agent] >= 0), corr


def probe_values(args) -> str:
    import torch

    from adaptformer import envs
    from adaptformer.planner.window import base_batch

    seen = {"replans": 0, "next": 0, "down": 0, "corr": [], "now": [0, 0], "closed": [0, 0], "sub": [0, 0]}
    hold = {}

    def setup(planner):
        if getattr(planner.model, "value_iteration", None) is None:
            raise ValueError(f"{args.ckpt}: this model has no value maps (trained without model.value_iteration); "
                             "--measure values reads them")
        hold["planner"] = planner

    def on_replan(env, state, mem):
        planner = hold["planner"]
        goals = [g for g in mem.goals if g[0] >= 0]
        if not goals:
            return
        batch = base_batch([state], planner.config.horizon, planner.missions, planner._device())
        batch["goals"] = torch.as_tensor(np.asarray(mem.goals)[None], device=batch["grid"].device)
        batch["subgoal"] = torch.as_tensor(np.asarray(mem.subgoal)[None], device=batch["grid"].device)
        with torch.inference_mode():
            maps = planner.model.value_maps(batch)[0].cpu().numpy()  # (2, W, H) toward the slot-0 goal, sub-goal
        if mem.subgoal is not None and mem.subgoal[0] >= 0:
            to_sub = value_descent(state["grid"], maps[1], state["pos"], mem.subgoal)
            if to_sub is not None:
                seen["sub"][0], seen["sub"][1] = seen["sub"][0] + int(to_sub[0]), seen["sub"][1] + 1
        got = value_descent(state["grid"], maps[0], state["pos"], goals[0])
        if got is None:
            return
        down, now, corr = got
        seen["replans"] += 1
        seen["next"] += int(tuple(int(v) for v in goals[0]) in {tuple(int(v) for v in c) for c in envs.next_goals(env)})
        seen["down"] += int(down)
        seen["corr"].append(corr)
        part = seen["now" if now else "closed"]
        part[0], part[1] = part[0] + int(down), part[1] + 1

    planner, episodes, successes = replan_episodes(args.ckpt, args.env, args.maps, args.planner, on_replan,
                                                   setup=setup)
    n = seen["replans"]
    if not n:
        return f"{args.env}: {episodes} episodes, no replans with a goal token the agent is not on"
    share = lambda part: f"{part[0] / part[1]:.1%} of {part[1]}" if part[1] else "none"  # noqa: E731
    return (f"{args.env}: {episodes} episodes, {successes} successes, {n} replans; slot-0 goal is a target the "
            f"mission can take next in {seen['next'] / n:.1%}; the map's best neighbour is one step nearer the "
            f"slot-0 goal in {seen['down'] / n:.1%} (goal reachable now: {share(seen['now'])}; behind a closed "
            f"door: {share(seen['closed'])}); rank correlation of the map with minus the distance "
            f"{np.nanmean(seen['corr']):.2f}; the sub-goal map's best neighbour is one step nearer the sub-goal in "
            f"{share(seen['sub'])} replans with a sub-goal off the agent's cell")


def step0_action_probs(out, draws: int = 256, seed: int = 0):
    """(B, 6) probabilities a step-0 action is drawn with from one model pass: E_z softmax(z) over
    z ~ N(mu, sigma^2) (Gaussian head, `draws` draws), softmax(mu) for the categorical head."""
    import torch

    from adaptformer import N_ACTIONS

    mu = out.action_mean[:, 0, :N_ACTIONS].double()  # (B, 6)
    if getattr(out, "action_logvar", None) is None:
        return torch.softmax(mu, -1)
    std = (0.5 * out.action_logvar[:, 0, :N_ACTIONS].double()).exp()
    g = torch.Generator(device=mu.device).manual_seed(seed)
    eps = torch.randn((draws, *mu.shape), generator=g, dtype=mu.dtype, device=mu.device)
    return torch.softmax(mu + std * eps, -1).mean(0)


def probe_actions(args) -> str:
    import torch

    from adaptformer import ACTION_NAMES

    probs = []

    def setup(planner):  # record the first pass of every replan (all of its chains see the same input)
        inner = planner._propose

        def propose(batch, mask, rp, it):
            out = inner(batch, mask, rp, it)
            if it == 0:
                probs.append(step0_action_probs(out)[:1].cpu())
            return out

        planner._propose = propose

    planner, episodes, successes = replan_episodes(args.ckpt, args.env, args.maps, args.planner,
                                                   lambda env, state, mem: None, setup=setup)
    if not probs:
        return f"{args.env}: {episodes} episodes, no replans"
    p = torch.cat(probs)  # (R, 6)
    entropy = -(p * p.clamp_min(1e-12).log()).sum(-1)
    mean = p.mean(0)
    rare = (p[:, 3:] > 0.01).any(-1).double().mean()
    per_action = ", ".join(f"{name} {100 * float(v):.2f}" for name, v in zip(ACTION_NAMES, mean))
    return (f"{args.env}: {episodes} episodes, {successes} successes, {len(p)} replans; step-0 action entropy "
            f"{float(entropy.mean()):.3f} nats (min {float(entropy.min()):.3f}, max {float(entropy.max()):.3f}); "
            f"mean probability %: {per_action}; pick up, drop or toggle above 1 % in {float(rare):.1%} of replans")


_VEC = ((1, 0), (0, 1), (-1, 0), (0, -1))  # MiniGrid's DIR_TO_VEC: right, down, left, up


def next_pose(grid: np.ndarray, pos, direction: int, action: int) -> tuple[tuple[int, int], int]:
    """The pose MiniGrid's step gives (pos, direction) under `action` on `grid` (W, H, 3)."""
    x, y, d = int(pos[0]), int(pos[1]), int(direction)
    if action == 0:
        return (x, y), (d - 1) % 4
    if action == 1:
        return (x, y), (d + 1) % 4
    if action == 2:
        nx, ny = x + _VEC[d][0], y + _VEC[d][1]
        W, H = grid.shape[:2]
        if 0 <= nx < W and 0 <= ny < H:
            obj, state = int(grid[nx, ny, 0]), int(grid[nx, ny, 2])
            if obj in PASSABLE or (obj == DOOR and state == 0):
                return (nx, ny), d
    return (x, y), d


def plan_transitions(grid: np.ndarray, plan) -> tuple[int, int]:
    """(transitions that follow the dynamics, planned transitions) of one plan (acts, pos, dirs, length)."""
    acts, pos, dirs, length = plan
    ok = 0
    for t in range(int(length) - 1):
        want = next_pose(grid, pos[t], int(dirs[t]), int(acts[t]))
        ok += int(want == ((int(pos[t + 1][0]), int(pos[t + 1][1])), int(dirs[t + 1])))
    return ok, max(0, int(length) - 1)


def probe_plans(args) -> str:
    seen = {"replans": 0, "plans_ok": 0, "ok": 0, "transitions": 0}

    def on_replan(env, state, mem):
        if mem.plan is None:  # a plug-in's action replaced the plan
            return
        ok, n = plan_transitions(state["grid"], mem.plan)
        seen["replans"] += 1
        seen["ok"] += ok
        seen["transitions"] += n
        seen["plans_ok"] += int(ok == n)

    planner, episodes, successes = replan_episodes(args.ckpt, args.env, args.maps, args.planner, on_replan,
                                                   need_goals=False)
    n, k = seen["replans"], seen["transitions"]
    if not n or not k:
        return f"{args.env}: {episodes} episodes, no plans of two steps or more"
    return (f"{args.env}: {episodes} episodes, {successes} successes, {n} plans, {k} planned transitions; "
            f"{seen['ok'] / k:.1%} of the transitions follow the dynamics, {seen['plans_ok'] / n:.1%} of the plans "
            f"in every transition")


CURVES = (("train/d_accuracy_epoch", "D acc"), ("train/d_real_epoch", "D(real)"), ("train/d_fake_epoch", "D(fake)"),
          ("train/lambda1_epoch", "lambda1"), ("train/entropy_epoch", "entropy"), ("val/state_nll", "val state NLL"),
          ("val/success", "val success"))


def run_metrics(ckpt: str):
    """(metrics.csv path, {column: {epoch: last value}}) of the run folder holding a checkpoint."""
    import csv
    from pathlib import Path

    from adaptformer.training.checkpoint import CheckpointError, resolve_checkpoint

    path = resolve_checkpoint(ckpt)
    for folder in [path.parent, *path.parents][:4]:
        found = sorted(folder.glob("logs/version_*/metrics*.csv")) or sorted(folder.glob("version_*/metrics*.csv"))
        if found:
            break
    else:
        raise CheckpointError(f"no logs/version_*/metrics.csv beside {path}: --measure training reads the curves "
                              "`adaptformer fit` logs (its CSV logger) in the run folder")
    from adaptformer.training.resume import metrics_files

    curves: dict[str, dict[int, float]] = {}
    folder = found[-1].parent
    for part in metrics_files(folder):  # a resumed fit's earlier parts first, if not yet merged
        with open(part, newline="") as f:
            for row in csv.DictReader(f):
                for k, v in row.items():
                    if v not in ("", None) and row.get("epoch") not in ("", None):
                        curves.setdefault(k, {})[int(float(row["epoch"]))] = float(v)
    return folder / "metrics.csv", curves


def probe_training(args) -> str:
    path, curves = run_metrics(args.ckpt)
    epochs = sorted({e for k, _ in CURVES for e in curves.get(k, {})})
    lines = [f"{path}: " + ", ".join(f"{name} {'logged' if key in curves else 'not logged'}" for key, name in CURVES)]
    lines.append("epoch | " + " | ".join(name for key, name in CURVES if key in curves))
    for e in epochs:
        cells = [f"{curves[key][e]:.4g}" if e in curves[key] else "" for key, _ in CURVES if key in curves]
        lines.append(f"{e} | " + " | ".join(cells))
    return "\n".join(lines)


MEASURES = {"training": probe_training, "goals": probe_goals, "subgoals": probe_subgoals, "actions": probe_actions,
            "plans": probe_plans, "values": probe_values}


def probe_main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="adaptformer probe", description=__doc__.split("\n\n")[0],
                                epilog=__doc__.split("\n\n", 2)[2],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--ckpt", required=True, help="checkpoint file (.ckpt) or a run folder holding one")
    p.add_argument("--env", metavar="ID", help="env to plan in (every measure but training)")
    p.add_argument("--measure", required=True, choices=sorted(MEASURES), help="what to measure (below)")
    p.add_argument("--maps", type=int, default=10, help="test maps, one start each (default 10)")
    p.add_argument("--planner", action="append", default=[], metavar="KEY=VALUE",
                   help="any PlannerConfig field, as in `adaptformer test` (repeatable)")
    args = p.parse_args(argv)
    if args.maps < 1:
        raise ValueError(f"--maps must be >= 1, got {args.maps}")
    from adaptformer.envs import short_name

    if args.measure != "training" and not args.env:
        raise ValueError(f"--measure {args.measure} plans episodes: give the env with --env ID")
    if args.env:
        short_name(args.env)  # an unknown env: one line with the closest names, before the checkpoint is read
    print(MEASURES[args.measure](args))
