"""Speed of the batched planner: env steps/s on N envs in lock-step vs the same episodes one at a time.

Same model, same seeds, one run. Also measured in the same run: the bound on that ratio (the
per-sequence cost of a forward pass at batch 1 vs at the batch a planning iteration really uses)
and the share of planning time spent inside model calls (proposal passes + energy passes), and
the batched planner against its earlier forms (every proposal scored on all T masked copies; then
also the map and mission encoded in every pass and random numbers in int64 torch ops), and the
planner's energy / accept options (Algorithm 2's window energy and update) against its defaults.

    python perf/planner.py [--ckpt PATH] [--env GoToLocalS8N7G2] [--envs 50] [--steps 8]

Without --ckpt a randomly initialised model of the default size is used (said in the output):
speed does not depend on the weights, but episode lengths do, so every episode is capped at
--steps actions so both modes do the same number of env steps.
"""

from __future__ import annotations

import argparse
import time

import torch


def build(args):
    from adaptformer.data.tokenizer import MissionTokenizer
    from adaptformer.model.transformer import EnergyTransformer, ModelConfig
    from adaptformer.planner import GibbsPlanner, PlannerConfig
    from plugins.goal_augmentation import GoalAugmentation

    overrides = dict(iterations=args.iterations, n_samples=args.samples, timing=True)
    if args.ckpt:
        from adaptformer.training.module import AdaptformerModule

        module = AdaptformerModule.load_from_checkpoint(args.ckpt, map_location="cpu").eval()
        print(f"model: checkpoint {args.ckpt}")
        return lambda **kw: module.make_planner(**overrides, **kw), module.model
    torch.manual_seed(0)
    tok = MissionTokenizer()
    model = EnergyTransformer(ModelConfig(vocab_size=tok.vocab_size)).eval()
    ga = GoalAugmentation(d_model=model.config.d_model).eval()
    n = sum(p.numel() for p in model.parameters())
    print(f"model: RANDOMLY INITIALISED default EnergyTransformer ({n / 1e6:.2f} M parameters), no --ckpt given")
    return lambda **kw: GibbsPlanner(model, PlannerConfig(**overrides, **kw), goal_augmentation=ga, lambda1=0.1,
                                     tokenizer=tok), model


def per_sequence_forward_ms(model, planner, batch_size, reps):
    """ms per sequence of one model.forward at this batch size (a real planning window)."""
    from adaptformer.envs import extract_state, make_env, reset_with_start
    from adaptformer.planner.window import base_batch

    env = make_env(planner._bench_env)
    reset_with_start(env, 1_000_000, 0)
    st = extract_state(env)
    base = base_batch([st] * batch_size, planner.config.horizon, planner.missions, None, torch.device("cpu"))
    base["goals"] = torch.full((batch_size, planner.max_goals, 2), -1)
    base["subgoal"] = torch.full((batch_size, 2), -1)
    mask = torch.zeros(batch_size, planner.config.horizon, dtype=torch.bool)
    mask[:, 1:] = True
    with torch.no_grad():
        model(base, mask)
        t = time.perf_counter()
        for _ in range(reps):
            model(base, mask)
    return (time.perf_counter() - t) / reps / batch_size * 1000


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ckpt", default=None)
    ap.add_argument("--env", default="GoToLocalS8N7G2")
    ap.add_argument("--envs", type=int, default=50)
    ap.add_argument("--steps", type=int, default=8, help="actions per episode (cap)")
    ap.add_argument("--iterations", type=int, default=10)
    ap.add_argument("--samples", type=int, default=4)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    from adaptformer.planner.rollout import run_episodes

    make_planner, model = build(args)
    specs = [(1_000_000 + i, 0) for i in range(args.envs)]
    kw = dict(progress=False, optimal=False, env_kwargs={"max_steps": args.steps})

    def timed(batch_envs):
        planner = make_planner()
        t = time.perf_counter()
        res = run_episodes(planner, args.env, specs, batch_envs=batch_envs, **kw)
        return time.perf_counter() - t, sum(r.length for r in res), planner, res

    t_b, steps_b, pb, res_b = timed(args.envs)
    t_1, steps_1, p1, res_1 = timed(1)
    same = [r.actions for r in res_b] == [r.actions for r in res_1]
    cfg = pb.config
    print(f"env {args.env}, {args.envs} episodes x <= {args.steps} steps, horizon {cfg.horizon}, "
          f"K={cfg.iterations}, samples={cfg.n_samples}, torch threads {args.threads}")
    print(f"batched ({args.envs} envs): {steps_b / t_b:8.1f} env steps/s  ({t_b:.1f} s)")
    print(f"one at a time:           {steps_1 / t_1:8.1f} env steps/s  ({t_1:.1f} s)")
    speedup = (steps_b / t_b) / (steps_1 / t_1)
    print(f"speed-up batched / one at a time: {speedup:.2f}x   (same actions in both modes: {same})")

    # the bound: per-sequence forward cost at batch 1 vs the batch of one iteration's passes
    pb._bench_env = args.env
    S, T = cfg.n_samples, cfg.horizon
    c1 = per_sequence_forward_ms(model, pb, S, 20)  # one env alone: S chains per proposal pass
    cap = cfg.max_rows or 10**9  # the planner splits passes into calls of at most max_rows sequences
    cN = per_sequence_forward_ms(model, pb, min(args.envs * S, cap), 3)
    e1 = per_sequence_forward_ms(model, pb, S * T, 10)  # energy pass: S*T masked copies
    eN = per_sequence_forward_ms(model, pb, min(args.envs * S * T, cap), 2)
    big = per_sequence_forward_ms(model, pb, args.envs * S * T, 1)
    print(f"forward ms/sequence in one call of all {args.envs * S * T} energy rows: {big:.3f} "
          f"(why passes are split into calls of <= max_rows={cfg.max_rows})")
    b1 = per_sequence_forward_ms(model, pb, 1, 20)
    print(f"forward ms/sequence at batch 1: {b1:.3f} vs batch {min(args.envs * S * T, cap)}: {eN:.3f} -> "
          f"ratio {b1 / eN:.2f}x (the per-sequence bound if every pass ran at batch 1)")
    bound = (c1 + T * e1) / (cN + T * eN)  # ms of model work per replan, one env vs per env in a batch
    print(f"forward ms/sequence: proposal pass batch {S}: {c1:.3f}, batch {min(args.envs * S, cap)}: {cN:.3f}; "
          f"energy pass batch {S * T}: {e1:.3f}, batch {min(args.envs * S * T, cap)}: {eN:.3f}")
    print(f"bound on the speed-up (per-sequence model cost one env vs batched): {bound:.2f}x; "
          f"planner reaches {speedup / bound:.0%} of it")
    # the planner's own savings, against its earlier forms in the same run: every chain's proposal
    # scored on all T masked copies (not only changed chains, only planned steps); then also the map
    # and mission encoded in every pass (not once per replan) and the random numbers in int64 torch ops
    import adaptformer.planner.gibbs as gibbs
    import adaptformer.streams as streams

    def uncached(self, states, memories, oracle_goals=None):
        with torch.no_grad():
            return self._plan(states, memories, oracle_goals)

    def earlier(encodings_per_pass, torch_hash, all_copies, rows):
        """A batched run of an earlier form; rows collects the energy rows it runs."""
        real = gibbs.GibbsPlanner.plan, gibbs.hash_uniform, model.energy
        if encodings_per_pass:
            gibbs.GibbsPlanner.plan = uncached
        if torch_hash:
            gibbs.hash_uniform = streams.hash_uniform_torch
        if all_copies:  # every chain scored at every iteration, on all T copies (padding included)
            gibbs.GibbsPlanner.skip_unchanged = False

            def energy(batch, *a, **k):
                rows.append(batch["valid"].numel())
                return real[2](batch, *a, **k, all_copies=True)

            model.energy = energy
        try:
            return timed(args.envs)
        finally:
            gibbs.GibbsPlanner.plan, gibbs.hash_uniform = real[:2]
            gibbs.GibbsPlanner.skip_unchanged = True
            del model.energy

    for label, flags in (("all copies of every chain scored", (False, False, True)),
                         ("+ encodings per pass + torch hash (the first form)", (True, True, True))):
        rows = []
        t_o, steps_o, p_o, res_o = earlier(*flags, rows)
        same_o = [r.actions for r in res_b] == [r.actions for r in res_o]
        print(f"batched, {label}: {steps_o / t_o:8.1f} env steps/s ({t_o:.1f} s, "
              f"{sum(rows)} energy rows vs {pb.stats['n_energy_rows']}); "
              f"this planner is {(steps_b / t_b) / (steps_o / t_o):.2f}x faster (same actions: {same_o})")
    # the energy and accept options of the planner (docs/planner.md), batched, on the same episodes
    print("planner options, batched, against the defaults (energy per_step, accept lower) in this run:")
    for energy, accept in (("per_step", "always"), ("window", "lower"), ("window", "always")):
        planner = make_planner(energy=energy, accept=accept)
        t = time.perf_counter()
        res = run_episodes(planner, args.env, specs, batch_envs=args.envs, **kw)
        t = time.perf_counter() - t
        steps = sum(r.length for r in res)
        print(f"  energy={energy:8s} accept={accept:6s}: {steps / t:8.1f} env steps/s, "
              f"{planner.stats['n_plans'] / t:8.1f} plans/s ({(steps / t) / (steps_b / t_b):.2f}x the defaults; "
              f"{planner.stats['n_energy_rows']} energy rows vs {pb.stats['n_energy_rows']})")
    for name, p, t in (("batched", pb, t_b), ("one at a time", p1, t_1)):
        st = p.stats
        model_s = st["forward_s"] + st["energy_s"] + st["context_s"]
        print(f"{name}: model calls {model_s / st['plan_s']:.0%} of planning time "
              f"(proposal {st['forward_s']:.1f} s, energy {st['energy_s']:.1f} s, goal proposals "
              f"{st['context_s']:.1f} s), planning {st['plan_s'] / t:.0%} of the rollout wall time")


if __name__ == "__main__":
    main()
