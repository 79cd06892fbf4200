"""Speed of the planner: env steps/s and plans/s of today's planner and of each option, batched and
one at a time, and a row in the public LEAP code's settings, all in one run.

    python perf/planner.py [--ckpt PATH] [--env GoToLocalS8N7G2] [--envs 50] [--steps 8] [--device cpu]
                           [--options default,window,...] [--sections options,leap,bound] [--repeats 1]
                           [--val-maps 50]   (--sections ...,evaluation with --ckpt)

options: today's planner (``default``) and each planner option beside it (docs/planner.md "Speed"),
on the same episodes, batched (--envs in lock-step) and one at a time, the rows taken in turn
--repeats times and the fastest kept; it says whether each row executed the first row's actions and
whether batched and one at a time executed the same, and planning's share of the rollout. leap: GoToLocalS8N7, H=5, K=10, one chain, argmax, the
5 planned steps executed open loop (LEAP's code), against that code's 16 plans/s (82 env steps/s)
on one CPU thread; target: batched plans/s at least 10x that. bound: the per-sequence cost of a
forward pass at batch 1 vs at the batches a replan really uses, the share of planning time in model
calls, and the batched planner against its earlier forms (every proposal scored on all T masked
copies; also the map and mission encoded in every pass and random numbers in int64 torch ops).

models: the cost of one planning pass for randomly initialised models that differ in one model
option (the value_iteration forms), per sequence at batch 8 and 64, against the paper's model; and of
one whole replan (--iterations, --samples chains, oracle goals, the whole horizon, 8 envs) per env, with the value maps
computed once per replan (today) and in every pass (before), against the paper's model.

evaluation (with --ckpt): perf/evaluation.py in the same run, the paper's protocol on --val-maps
validation maps x 5 starts with the evaluation as it ran before (``today``) and the extended preset,
their wall and CPU time and the success of each, paired over maps.

Rates are per wall-clock second and, in brackets, per second of this process's CPU time: on a shared
CPU the second is what the run would reach on a core of its own (one thread). The header prints the
load average. Without --ckpt a randomly initialised model of the default size is used (said in the
output): speed does not depend on the weights, but episode lengths do, so every episode is capped at
--steps actions. The LEAP row always uses a randomly initialised model of LEAP's size (3 layers, 4
heads, width 128) with a categorical head. --device cuda runs the same script on a GPU (rates per
wall second; --max-rows none lets a pass take all its rows in one call).
"""

from __future__ import annotations

import argparse
import os
import time

import torch

OPTIONS = {  # name -> planner overrides, each beside today's planner
    "default": {},
    "window": {"energy": "window"},
    "always": {"accept": "always"},
    "window+always": {"energy": "window", "accept": "always"},
    "sdpa": {"attention": "sdpa"},
    "trim": {"trim_padding": True},
    "compile": {"compile": True},
    "bf16": {"precision": "bfloat16"},
    "window+always+trim": {"energy": "window", "accept": "always", "trim_padding": True},
    "window+always+trim+compile": {"energy": "window", "accept": "always", "trim_padding": True, "compile": True},
    # the belief of the agent's 7x7 view updated every step (envs/view.py), the model reading it; target:
    # at most 1.5x the full grid's time per step (its actions differ: it plans from another map)
    "view agent": {"view": "agent"},
}
MODELS = {  # name -> ModelConfig overrides of the model options that add work to every pass
    "paper's model": {},
    "value_iteration 20 (configs/variants/value_map.yaml)": {"value_iteration": 20},
}
CPU_OPTIONS = [k for k in OPTIONS if k != "bf16"]  # a CPU without bf16 units runs bf16 slower
LEAP = dict(horizon=5, iterations=10, n_samples=1, argmax=True, execute="horizon", plan_length="horizon",
            goal_source="oracle")
LEAP_PLANS_S, LEAP_STEPS_S = 16.0, 82.0  # the public LEAP code in these settings, one CPU thread
LEAP_OPTIONS = ["default", "window+always", "trim", "compile", "bf16", "window+always+trim",
                "window+always+trim+compile"]


def build(args, device):
    from adaptformer.data.tokenizer import MissionTokenizer
    from adaptformer.model.transformer import EnergyTransformer, ModelConfig
    from adaptformer.planner import GibbsPlanner, PlannerConfig
    from plugins.goal_augmentation import GoalAugmentation

    base = dict(iterations=args.iterations, n_samples=args.samples, timing=True, **args.rows_kw)
    if args.ckpt:
        from adaptformer.training.module import AdaptformerModule

        module = AdaptformerModule.load_from_checkpoint(args.ckpt, map_location=device).eval()
        print(f"model: checkpoint {args.ckpt}")
        return lambda **kw: module.make_planner(**{**base, **kw}), module.model
    torch.manual_seed(0)
    tok = MissionTokenizer()
    model = EnergyTransformer(ModelConfig(vocab_size=tok.vocab_size)).eval().to(device)
    ga = GoalAugmentation(d_model=model.config.d_model).eval().to(device)
    n = sum(p.numel() for p in model.parameters())
    print(f"model: RANDOMLY INITIALISED default EnergyTransformer ({n / 1e6:.2f} M parameters), no --ckpt given")
    return lambda **kw: GibbsPlanner(model, PlannerConfig(**{**base, **kw}), goal_augmentation=ga, lambda1=0.1,
                                     tokenizer=tok), model


def sync():
    if torch.cuda.is_available():
        torch.cuda.synchronize()


def run(make_planner, env, specs, steps, batch_envs, **kw):
    """One rollout of the episodes -> {wall, cpu (s), steps, plans, actions, planner}."""
    from adaptformer.planner.rollout import run_episodes

    planner = make_planner(**kw)
    sync()
    wall, cpu = time.perf_counter(), time.process_time()
    res = run_episodes(planner, env, specs, batch_envs=batch_envs, progress=False, optimal=False,
                       env_kwargs={"max_steps": steps})
    sync()
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    return dict(wall=wall, cpu=cpu, steps=sum(x.length for x in res), plans=planner.stats["n_plans"],
                share=planner.stats["plan_s"] / wall, actions=[x.actions for x in res], planner=planner)


def fastest(runs: list[dict]) -> dict:
    """The repeats of one measurement: the least wall and the least CPU time, each on its own."""
    return dict(runs[0], wall=min(r["wall"] for r in runs), cpu=min(r["cpu"] for r in runs),
                share=sum(r["share"] for r in runs) / len(runs))


def rates(r) -> str:
    return (f"{r['steps'] / r['wall']:7.1f} {r['plans'] / r['wall']:7.1f} "
            f"[{r['steps'] / r['cpu']:6.1f} {r['plans'] / r['cpu']:6.1f}]")


def warm_up(make_planner, env, kw, n_envs) -> float:
    """Seconds of a short batched and a one-env rollout: with compile, the compile time."""
    t = time.perf_counter()
    specs = [(1_000_000 + i, 0) for i in range(min(2, n_envs))]
    run(make_planner, env, specs, 1, len(specs), **kw)
    run(make_planner, env, specs[:1], 1, 1, **kw)
    return time.perf_counter() - t


def options_table(make_planner, env, names, args, title):
    """Each option batched and one at a time on the same episodes, the rows taken in turn --repeats
    times (so a change of the machine's load falls on every row); ratios to the first row."""
    specs = [(1_000_000 + i, 0) for i in range(args.envs)]
    warm_up(make_planner, env, OPTIONS[names[0]], args.envs)  # one-time costs (env classes, caches) go first
    compile_s = {n: warm_up(make_planner, env, OPTIONS[n], args.envs) for n in names if OPTIONS[n].get("compile")}
    runs = {n: ([], []) for n in names}
    for _ in range(args.repeats):
        for name in names:
            runs[name][0].append(run(make_planner, env, specs, args.steps, args.envs, **OPTIONS[name]))
            runs[name][1].append(run(make_planner, env, specs, args.steps, 1, **OPTIONS[name]))
    print(f"\n{title} ({args.envs} episodes x <= {args.steps} steps, fastest of {args.repeats})\n"
          f"{'':26s} batched ({args.envs} envs)              one at a time{'':22s}batched plans/s x first row\n"
          f"{'option':26s} steps/s plans/s [per CPU s]  steps/s plans/s [per CPU s]  wall    CPU s   same actions "
          "as the first row, batched = one at a time, planning's share of the batched rollout")
    rows = {}
    for name in names:
        b, one = fastest(runs[name][0]), fastest(runs[name][1])
        first = rows[names[0]] if rows else b
        rows[name] = b
        extra = f"   (compile, first replans: {compile_s[name]:.0f} s)" if name in compile_s else ""
        x_wall = first["wall"] / b["wall"] * b["plans"] / first["plans"]
        x_cpu = first["cpu"] / b["cpu"] * b["plans"] / first["plans"]
        print(f"{name:26s} {rates(b)}  {rates(one)}  {x_wall:5.2f}x  {x_cpu:5.2f}x  "
              f"{b['actions'] == first['actions']!s:5s}  {one['actions'] == b['actions']!s:5s}  {b['share']:4.0%}{extra}")
    return rows


def models_table(args, device):
    """The cost of one planning pass (model.forward over a real planning window: s_0 known, the rest
    masked) for randomly initialised default-size models that differ in one model option (MODELS),
    at batch 8 and 64 sequences, the models taken in turn --repeats times, the fastest kept; ratios
    to the paper's model. Per pass, not per plan: with other weights the planner would plan other
    lengths, and a pass over fewer valid steps costs less."""
    from adaptformer.data.tokenizer import MissionTokenizer
    from adaptformer.model.transformer import EnergyTransformer, ModelConfig
    from adaptformer.planner import GibbsPlanner, PlannerConfig

    tok = MissionTokenizer()
    models = {}
    for name, opts in MODELS.items():
        torch.manual_seed(0)
        models[name] = EnergyTransformer(ModelConfig(vocab_size=tok.vocab_size, **opts)).eval().to(device)
    planner = GibbsPlanner(models["paper's model"], PlannerConfig(iterations=args.iterations, n_samples=args.samples,
                                                                   goal_source="oracle"),
                           tokenizer=tok)
    batches = (8, 64)
    ms = {(n, b): [] for n in models for b in batches}
    replan = {(n, c): [] for n in models for c in (True, False)}
    for _ in range(args.repeats):
        for name, model in models.items():
            for b in batches:
                ms[name, b].append(per_sequence_forward_ms(model, planner, args.env, b, reps=20))
            for cache in (True, False) if model.value_iteration is not None else (True,):
                replan[name, cache].append(replan_ms(model, args, cache))
    print(f"\nmodel options: one planning pass, RANDOMLY INITIALISED default-size models, {args.env} "
          f"(fastest of {args.repeats})\n{'model':36s} " + "  ".join(f"ms/sequence at {b:3d}  x first" for b in batches)
          + f"  one replan (K={args.iterations}, {args.samples} chains) {'CPU ' if args.device == 'cpu' else ''}ms/env, "
          "x first: value maps once  in every pass")
    first = {b: min(ms[next(iter(models)), b]) for b in batches}
    first_replan = min(replan[next(iter(models)), True])
    for name in models:
        once = min(replan[name, True])
        every = f"{min(replan[name, False]):8.1f}  {min(replan[name, False]) / first_replan:5.2f}x" \
            if replan[name, False] else f"{'-':>8s}  {'':6s}"
        print(f"{name:36s} " + "  ".join(f"{min(ms[name, b]):17.3f}  {min(ms[name, b]) / first[b]:6.2f}x" for b in batches)
              + f"  {'':20s}{once:8.1f}  {once / first_replan:5.2f}x  {every}")


def replan_ms(model, args, cache_value_maps: bool, n_envs: int = 8, reps: int = 3) -> float:
    """ms per env of one whole replan of n_envs envs (oracle goals, the whole horizon planned), the
    fastest of reps; on a CPU in this process's CPU time (a shared CPU's waits left out)."""
    from adaptformer.data.tokenizer import MissionTokenizer
    from adaptformer.envs import extract_state, make_env, remaining_goals, reset_with_start
    from adaptformer.planner import EpisodeMemory, GibbsPlanner, PlannerConfig

    # the whole horizon planned: with random weights the model would size plans differently per model
    planner = GibbsPlanner(model, PlannerConfig(iterations=args.iterations, n_samples=args.samples,
                                                goal_source="oracle", plan_length="horizon"),
                           tokenizer=MissionTokenizer())
    planner.cache_value_maps = cache_value_maps
    states, goals = [], []
    for i in range(n_envs):
        env = make_env(args.env)
        reset_with_start(env, 1_000_000 + i, 0)
        states.append(extract_state(env))
        goals.append(remaining_goals(env))
    clock = time.process_time if args.device == "cpu" else time.perf_counter
    best = float("inf")
    for _ in range(reps):
        memories = [EpisodeMemory(i) for i in range(n_envs)]
        sync()
        t = clock()
        planner.plan(states, memories, oracle_goals=goals)
        sync()
        best = min(best, clock() - t)
    return best / n_envs * 1000


def leap_row(args, device):
    """The public LEAP code's settings on a randomly initialised model of its size (categorical head)."""
    from adaptformer.data.tokenizer import MissionTokenizer
    from adaptformer.model.transformer import EnergyTransformer, ModelConfig
    from adaptformer.planner import GibbsPlanner, PlannerConfig

    torch.manual_seed(0)
    tok = MissionTokenizer()
    model = EnergyTransformer(ModelConfig(vocab_size=tok.vocab_size, horizon=5, policy_head="categorical")).eval()
    model = model.to(device)
    print(f"\nLEAP's settings: GoToLocalS8N7, H=5, K=10, 1 chain, argmax, 5 steps open loop, oracle goal; model "
          f"RANDOMLY INITIALISED, LEAP's size (3 layers, 4 heads, width 128), categorical head; "
          f"{args.leap_envs} episodes x {args.leap_steps} steps")
    def make(**kw):
        return GibbsPlanner(model, PlannerConfig(**{**LEAP, "timing": True, **args.rows_kw, **kw}), tokenizer=tok,
                            use_subgoal=False)

    leap_args = argparse.Namespace(**{**vars(args), "envs": args.leap_envs, "steps": args.leap_steps})
    names = ["default"] + [n for n in args.options if n in LEAP_OPTIONS and n != "default"]
    rows = options_table(make, "GoToLocalS8N7", names, leap_args, "LEAP's settings, each option:")
    print(f"against LEAP's code ({LEAP_PLANS_S:.0f} plans/s, {LEAP_STEPS_S:.0f} env steps/s, one thread; "
          f"target: batched >= {10 * LEAP_PLANS_S:.0f} plans/s):")
    for name, r in rows.items():
        wall, cpu = r["plans"] / r["wall"], r["plans"] / r["cpu"]
        alone = cpu / r["share"]  # per CPU s of planning, the env's steps and resets left out
        print(f"  {name:26s} batched {wall:7.1f} plans/s = {wall / LEAP_PLANS_S:5.1f}x "
              f"[per CPU s {cpu:7.1f} = {cpu / LEAP_PLANS_S:5.1f}x; planning alone {alone:7.1f} = "
              f"{alone / LEAP_PLANS_S:5.1f}x]")


def per_sequence_forward_ms(model, planner, env_id, batch_size, reps):
    """ms per sequence of one model.forward at this batch size (a real planning window)."""
    from adaptformer.envs import extract_state, make_env, reset_with_start
    from adaptformer.planner.window import base_batch

    env = make_env(env_id)
    reset_with_start(env, 1_000_000, 0)
    dev = next(model.parameters()).device
    base = base_batch([extract_state(env)] * batch_size, planner.config.horizon, planner.missions, dev)
    base["goals"] = torch.full((batch_size, planner.max_goals, 2), -1, device=dev)
    base["subgoal"] = torch.full((batch_size, 2), -1, device=dev)
    mask = torch.zeros(batch_size, planner.config.horizon, dtype=torch.bool, device=dev)
    mask[:, 1:] = True
    with torch.inference_mode():
        model(base, mask)
        sync()
        t = time.perf_counter()
        for _ in range(reps):
            model(base, mask)
        sync()
    return (time.perf_counter() - t) / reps / batch_size * 1000


def bound(make_planner, model, args):
    """The per-sequence forward cost one env alone vs batched, and the planner's share in model calls."""
    b = run(make_planner, args.env, [(1_000_000 + i, 0) for i in range(args.envs)], args.steps, args.envs)
    one = run(make_planner, args.env, [(1_000_000 + i, 0) for i in range(args.envs)], args.steps, 1)
    pb = b["planner"]
    cfg, S, T = pb.config, pb.config.n_samples, pb.config.horizon
    cap = cfg.max_rows or 10**9  # the planner splits passes into calls of at most max_rows sequences
    ms = lambda n, reps: per_sequence_forward_ms(model, pb, args.env, n, reps)  # noqa: E731
    c1, cN, e1, eN = ms(S, 20), ms(min(args.envs * S, cap), 3), ms(S * T, 10), ms(min(args.envs * S * T, cap), 2)
    print(f"\nforward ms/sequence in one call of all {args.envs * S * T} energy rows: {ms(args.envs * S * T, 1):.3f} "
          f"(why passes are split into calls of <= max_rows={cfg.max_rows})")
    b1 = ms(1, 20)
    print(f"forward ms/sequence at batch 1: {b1:.3f} vs batch {min(args.envs * S * T, cap)}: {eN:.3f} -> "
          f"ratio {b1 / eN:.2f}x (the per-sequence bound if every pass ran at batch 1)")
    limit = (c1 + T * e1) / (cN + T * eN)  # ms of model work per replan, one env vs per env in a batch
    speedup = (b["steps"] / b["wall"]) / (one["steps"] / one["wall"])
    print(f"forward ms/sequence: proposal pass batch {S}: {c1:.3f}, batch {min(args.envs * S, cap)}: {cN:.3f}; "
          f"energy pass batch {S * T}: {e1:.3f}, batch {min(args.envs * S * T, cap)}: {eN:.3f}")
    print(f"speed-up batched / one at a time {speedup:.2f}x; bound (per-sequence model cost one env vs batched) "
          f"{limit:.2f}x: the planner reaches {speedup / limit:.0%} of it")
    for name, r in (("batched", b), ("one at a time", one)):
        st = r["planner"].stats
        model_s = st["forward_s"] + st["energy_s"] + st["context_s"]
        print(f"{name}: model calls {model_s / st['plan_s']:.0%} of planning time (proposal {st['forward_s']:.1f} s, "
              f"energy {st['energy_s']:.1f} s, goal proposals {st['context_s']:.1f} s), "
              f"planning {st['plan_s'] / r['wall']:.0%} of the rollout wall time")
    return b


def history(make_planner, model, args, now):
    """The batched planner against its earlier forms, in the same run."""
    import adaptformer.planner.gibbs as gibbs
    import adaptformer.streams as streams

    def uncached(self, states, memories, oracle_goals=None):
        with torch.no_grad():
            return self._plan(states, memories, oracle_goals)

    specs = [(1_000_000 + i, 0) for i in range(args.envs)]
    print()
    for label, first_form in (("all copies of every chain scored", False),
                              ("+ encodings per pass + torch hash (the first form)", True)):
        rows, real = [], (gibbs.GibbsPlanner.plan, gibbs.hash_uniform, model.energy)
        if first_form:
            gibbs.GibbsPlanner.plan, gibbs.hash_uniform = uncached, streams.hash_uniform_torch
        gibbs.GibbsPlanner.skip_unchanged = False  # every chain scored at every iteration, on all T copies

        def energy(batch, *a, **k):
            rows.append(batch["valid"].numel())
            return real[2](batch, *a, **k, all_copies=True)

        model.energy = energy
        try:
            r = run(make_planner, args.env, specs, args.steps, args.envs)
        finally:
            gibbs.GibbsPlanner.plan, gibbs.hash_uniform = real[:2]
            gibbs.GibbsPlanner.skip_unchanged = True
            del model.energy
        print(f"batched, {label}: {r['steps'] / r['wall']:8.1f} env steps/s ({sum(rows)} energy rows vs "
              f"{now['planner'].stats['n_energy_rows']}); today's planner is "
              f"{(now['steps'] / now['wall']) / (r['steps'] / r['wall']):.2f}x faster "
              f"(same actions: {r['actions'] == now['actions']})")


def evaluation_section(args):
    """perf/evaluation.py's today and preset rows on the validation maps, in this run."""
    import importlib.util
    from pathlib import Path

    if not args.ckpt:
        raise SystemExit("--sections evaluation plans whole episodes with a trained model: give --ckpt")
    spec = importlib.util.spec_from_file_location("perf_evaluation", Path(__file__).with_name("evaluation.py"))
    ev = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ev)
    print(f"\nwhole evaluation, {args.env}: the evaluation as it ran before against the extended preset")
    ev.main(["--ckpt", args.ckpt, "--env", args.env, "--maps", str(args.val_maps), "--options", "today,preset",
             "--threads", str(args.threads)])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ckpt", default=None)
    ap.add_argument("--env", default="GoToLocalS8N7G2")
    ap.add_argument("--envs", type=int, default=50)
    ap.add_argument("--steps", type=int, default=8, help="actions per episode (cap)")
    ap.add_argument("--iterations", type=int, default=10)
    ap.add_argument("--samples", type=int, default=4)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--max-rows", default=None, help="planner max_rows (an int or none; default: the config's)")
    ap.add_argument("--options", default=None, help=f"comma-separated, of {', '.join(OPTIONS)} "
                    "(default: all; bf16 only on a GPU)")
    ap.add_argument("--sections", default="options,leap,bound", help="of options, models, leap, bound, evaluation")
    ap.add_argument("--val-maps", type=int, default=50, help="evaluation: validation maps (x 5 starts)")
    ap.add_argument("--repeats", type=int, default=1, help="runs per measurement; the fastest is reported")
    ap.add_argument("--leap-envs", type=int, default=50)
    ap.add_argument("--leap-steps", type=int, default=20, help="actions per LEAP episode (4 plans of 5)")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    device = torch.device(args.device)
    args.rows_kw = {} if args.max_rows is None else {
        "max_rows": None if args.max_rows.lower() in ("none", "null") else int(args.max_rows)}
    default_options = CPU_OPTIONS if device.type == "cpu" else list(OPTIONS)
    args.options = default_options if args.options is None else args.options.split(",")
    unknown = [o for o in args.options if o not in OPTIONS]
    if unknown:
        raise SystemExit(f"unknown option {unknown[0]!r}; known: {', '.join(OPTIONS)}")
    if "default" not in args.options:
        args.options = ["default"] + args.options
    sections = args.sections.split(",")
    print(f"torch {torch.__version__}, device {device}"
          + (f" ({torch.cuda.get_device_name(device)})" if device.type == "cuda" else "")
          + f", torch threads {args.threads}, {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f} "
            "(processes wanting a CPU, including this one)")
    make_planner, model = build(args, device)
    cfg = make_planner().config
    print(f"env {args.env}, {args.envs} episodes x <= {args.steps} steps, horizon {cfg.horizon}, K={cfg.iterations}, "
          f"samples={cfg.n_samples}, max_rows={cfg.max_rows}")
    if "options" in sections:
        options_table(make_planner, args.env, args.options, args, "today's planner and each option:")
    if "models" in sections:
        models_table(args, device)
    if "leap" in sections:
        leap_row(args, device)
    if "bound" in sections:
        history(make_planner, model, args, bound(make_planner, model, args))
    if "evaluation" in sections:
        evaluation_section(args)
    print(f"\nload average at the end: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
