"""Wall time and success of a whole evaluation, today's planner against faster settings, in one run.

    python perf/evaluation.py --ckpt PATH [--ckpt PATH2 ...] [--env GoToObjMazeS4G2] [--preset extended]
                              [--split val] [--maps 50] [--starts 5] [--options today,window+always,...]
                              [--out F.json]

Each option plans the same episodes (the paper's protocol: --maps maps x --starts starts, or 3 seeds x
--maps initialisations for instruction rows) of the --split maps (val: the validation seeds, where
settings are chosen) with the --preset planner (a name of configs/planners/, a preset file, or config:
the checkpoint's own settings) plus the option's settings, and the script prints its wall and CPU time,
its speed-up over the first option, success, SPL, length over the BFS optimum, and the success
difference to the first option paired over maps (mean and standard error). ``today`` is the evaluation
as it ran before the faster settings: the per-step energy with keep-if-lower (the extended preset before
it became Algorithm 2), every condition token in every pass, and MiniGrid rendering the agent view after
every step; ``preset`` is the preset as it is now. Rates are per wall second and per second of this
process's CPU time (on a shared CPU the second is what a core of its own would reach).
With several --ckpt (e.g. a model without and with an option that changes its passes or its episodes'
lengths), every option runs with each checkpoint in turn and the first checkpoint's first option is the
reference; the CPU seconds per episode and per env step show what the model costs per episode.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np
import torch

FAST = {"energy": "window", "accept": "always"}
BEFORE = {"energy": "per_step", "accept": "lower", "trim_padding": False}  # the extended preset before it became Algorithm 2
OPTIONS = {  # name -> planner overrides over the preset, whether MiniGrid renders the agent view, batch_envs
    "today": dict(planner=BEFORE, view=True),  # evaluations as they ran before the faster settings
    "view": dict(planner=BEFORE),  # the same planner without the agent view
    "preset": dict(planner={}),  # the preset as it is
    "window+always": dict(planner={**FAST, "trim_padding": False}),
    "window+lower": dict(planner={"energy": "window", "accept": "lower", "trim_padding": False}),
    "window+always+trim": dict(planner={**FAST, "trim_padding": True}),
    "window+always+trim+batch125": dict(planner={**FAST, "trim_padding": True}, batch_envs=125),
    "window+always+trim+batch250": dict(planner={**FAST, "trim_padding": True}, batch_envs=250),
}


def paired(a: list[float], b: list[float]) -> tuple[float, float]:
    """Mean and standard error of b - a over the groups (maps or seed blocks)."""
    d = np.asarray(b, dtype=float) - np.asarray(a, dtype=float)
    se = float(d.std(ddof=1) / math.sqrt(len(d))) if len(d) > 1 else float("nan")
    return float(d.mean()), se


def option_settings(name: str) -> dict:
    """The named option of OPTIONS, or planner settings written KEY=VALUE[+KEY=VALUE...] (read and checked
    as `adaptformer test --planner`, e.g. ``oracle_pick=episode`` or ``energy=window+accept=always``) over
    the preset."""
    if name in OPTIONS:
        return OPTIONS[name]
    if "=" not in name:
        raise SystemExit(f"unknown option {name!r}; known: {', '.join(OPTIONS)}, or planner settings KEY=VALUE[+KEY=VALUE]")
    from adaptformer.planner.config import parse_overrides

    try:
        return dict(planner=parse_overrides(name.split("+")))
    except ValueError as e:
        raise SystemExit(f"option {name!r}: {e}") from None


def run_option(module, preset: dict, name: str, env: str, specs, batch_envs: int) -> dict:
    from adaptformer import envs as envs_mod
    from adaptformer.evaluation.metrics import group_mean_std, summarize
    from adaptformer.planner.config import apply_overrides
    from adaptformer.planner import rollout

    option = option_settings(name)
    overrides, view, batch_envs = option["planner"], option.get("view", False), option.get("batch_envs", batch_envs)
    planner = module.make_planner(**apply_overrides(preset, overrides))
    skip = envs_mod.skip_view
    if view:  # the agent view rendered after every step, as evaluations ran before skip_view
        envs_mod.skip_view = lambda e: e
    try:
        wall, cpu = time.perf_counter(), time.process_time()
        res = rollout.run_episodes(planner, env, specs, batch_envs=batch_envs, progress=False)
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    finally:
        envs_mod.skip_view = skip
    s = summarize(res)
    return dict(option=name, overrides=overrides, view=view, batch_envs=batch_envs, wall_s=wall, cpu_s=cpu,
                steps=sum(r.length for r in res), success=s["success_mean"], spl=s["spl"],
                length_over_optimal=s["length_over_optimal"], stall_rate=s["stall_rate"],
                groups=group_mean_std([r.success for r in res], [r.group for r in res])[2],  # per map, in order
                actions=[r.actions for r in res])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ckpt", required=True, action="append",
                    help="checkpoint (repeatable: every option with each, the first is the reference)")
    ap.add_argument("--env", default="GoToObjMazeS4G2")
    ap.add_argument("--preset", default="extended", help="planner preset of configs/planners/ (or a preset file), "
                    "or config: the checkpoint's own planner (what `adaptformer test` runs without --preset)")
    ap.add_argument("--split", choices=("val", "test"), default="val")
    ap.add_argument("--maps", type=int, default=None, help="maps (instruction rows: initialisations per seed)")
    ap.add_argument("--starts", type=int, default=None)
    ap.add_argument("--options", default="today,preset",
                    help=f"comma-separated, of {', '.join(OPTIONS)} or planner settings KEY=VALUE[+KEY=VALUE] "
                    "over the preset; the first is the reference")
    ap.add_argument("--batch-envs", type=int, default=50, help="episodes in lock-step (an option may set its own)")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", default=None, help="also write the rows as JSON here")
    args = ap.parse_args(argv)
    names = args.options.split(",")
    for n in names:
        option_settings(n)  # an unknown name or a bad setting: one line before any checkpoint loads
    missing = [c for c in args.ckpt if not Path(c).is_file()]
    if missing:
        raise SystemExit(f"no checkpoint {missing[0]!r}: pass the path of a .ckpt file")
    torch.set_num_threads(args.threads)
    from adaptformer.envs import EVAL_SEED_BASE, VAL_SEED_BASE
    from adaptformer.evaluation.protocol import protocol_specs
    from adaptformer.planner.build import PresetError, load_preset
    from adaptformer.training.module import AdaptformerModule

    try:
        preset = load_preset(args.preset)  # config: {}, the settings the checkpoint was trained with
    except PresetError as e:
        raise SystemExit(str(e)) from None
    modules = [AdaptformerModule.load_from_checkpoint(c, map_location="cpu").eval() for c in args.ckpt]
    specs = protocol_specs(args.env, args.maps, args.starts,
                           seed_base=VAL_SEED_BASE if args.split == "val" else EVAL_SEED_BASE)
    print(f"torch {torch.__version__}, {args.threads} thread(s), {os.cpu_count()} CPUs, load average "
          f"{os.getloadavg()[0]:.1f}; {args.env}, {len(specs)} episodes of the {args.split} maps, preset "
          f"{args.preset} ({preset}), checkpoint(s) {', '.join(args.ckpt)}")
    rows = []
    for (k, module), name in itertools.product(enumerate(modules), names):
        r = run_option(module, preset, name, args.env, specs, args.batch_envs)
        r["checkpoint"] = args.ckpt[k]
        label = f"ckpt {k} {name}" if len(modules) > 1 else name
        rows.append(r)
        ref = rows[0]
        d, se = paired(ref["groups"], r["groups"])
        same = sum(a == b for a, b in zip(ref["actions"], r["actions"]))
        print(f"{label:>22}: {r['wall_s']:7.1f} s wall ({ref['wall_s'] / r['wall_s']:5.2f}x), {r['cpu_s']:7.1f} s CPU "
              f"({ref['cpu_s'] / r['cpu_s']:5.2f}x), {r['steps'] / r['wall_s']:6.1f} env steps/s | success "
              f"{100 * r['success']:5.1f} % ({100 * d:+5.1f} +- {100 * se:4.1f} paired over {len(r['groups'])} "
              f"groups), SPL {r['spl']:.3f}, length/optimum {r['length_over_optimal']:.2f}, stalls "
              f"{r['stall_rate']:.3f}; {same}/{len(specs)} episodes as the first; {r['cpu_s'] / len(specs):.3f} s CPU per "
              f"episode ({r['cpu_s'] / ref['cpu_s']:.2f}x), "
              f"{1000 * r['cpu_s'] / r['steps']:.1f} ms CPU per env step", flush=True)
    if args.out:
        for r in rows:
            r.pop("actions")
        meta = dict(env=args.env, split=args.split, episodes=len(specs), preset=args.preset, checkpoints=args.ckpt,
                    threads=args.threads, command="python perf/evaluation.py " + " ".join(argv or sys.argv[1:]))
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(dict(meta, rows=rows), indent=1) + "\n")
    print(f"load average at the end: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
