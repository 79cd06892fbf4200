"""Online fine-tuning with hindsight replay: a trained checkpoint plans in a level, learns from what
its own episodes reached, and plans again (``adaptformer finetune``; docs/online.md).

One round r = 1, 2, ...:
  1. rollouts: the round's model plans ``episodes`` maps of the level (seeds from ``ONLINE_SEED_BASE``,
     disjoint from the demonstrations', validation and test maps) with the ``paper`` planner preset
     (Algorithm 2, no planner plug-in; sampling at ``temperature``);
  2. the replay buffer: the round's episodes, relabelled in hindsight (``online/hindsight.py``), are
     written as a dataset of the project's Minari format, ``<run>/buffer/<Level>-online-r<r>-v0``;
     the buffer is every round's dataset so far (the newest ``buffer`` episodes, if capped);
  3. fine-tuning: ``steps`` batches of the same LightningModule, losses and plug-ins, each batch
     ``online_fraction`` windows of the buffer and the rest of the offline demonstrations the
     checkpoint was trained on, a fresh AdamW at ``lr``; the entropy constraint stays on (its reading
     and bound can be switched for the online phase: ``entropy``, ``beta``);
  4. ``<run>/checkpoints/round-<r>.ckpt``, an ordinary checkpoint (``adaptformer test --ckpt``), and,
     when asked, the test maps under the paper's planner: ``<run>/eval/round-<r>/results.json``.

Every file is written whole or not at all (a temp file renamed into place), and each round starts from
the previous round's checkpoint file with its random streams seeded by (seed, round): a run stopped
anywhere (SIGTERM, Ctrl-C, a crash) and started again with the same command repeats the unfinished
round and ends with the same weights as one that was never stopped. The round's rollouts are read
back from its buffer dataset when that was written before the stop.
"""

from __future__ import annotations

import contextlib
import json
import os
import time
from pathlib import Path

import numpy as np
import torch

from adaptformer.online.runfiles import (
    STATE_FILE, FinetuneError, FinetuneSettings, _write_json, buffer_dataset, describe_model, open_run, read_state,
    round_checkpoint,
)

class FinetuneStopped(SystemExit):
    """SIGTERM between the fit's batches (rollouts, evaluations, writes): the unfinished round is dropped."""


STOP = {"requested": False}  # set by the command's SIGTERM handler


def stop_requested() -> bool:
    return STOP["requested"]


def check_stop() -> None:
    if STOP["requested"]:
        raise FinetuneStopped(143)


@contextlib.contextmanager
def _stoppable():
    """Rollouts that end when a stop is requested, as FinetuneStopped."""
    from adaptformer.planner.rollout import RolloutsStopped

    try:
        yield
    except RolloutsStopped:
        raise FinetuneStopped(143) from None


# ----------------------------------------------------------------------------- the model


def load_round_module(path: Path, settings: FinetuneSettings):
    """The module of a checkpoint with the online phase's settings applied (the entropy reading and bound,
    the learning rate), written into its hyperparameters so every round's checkpoint records them."""
    from adaptformer.training.checkpoint import load_module

    module = load_module(path)
    module.hparams["lr"] = float(settings.lr)
    entropy = module.plugin("entropy")
    if (settings.entropy is not None or settings.beta is not None) and entropy is None:
        raise FinetuneError("--entropy / --beta: the checkpoint was trained without the entropy plug-in")
    if entropy is not None:
        spec = dict(module.hparams.get("plugins") or {})
        args = dict(spec.get("entropy") or {})
        if settings.entropy is not None:
            entropy.measure = args["measure"] = settings.entropy
        if settings.beta is not None:
            entropy.beta = args["beta"] = float(settings.beta)
        spec["entropy"] = args
        module.hparams["plugins"] = spec
    return module


def check_level(module, env: str) -> str:
    """The suite level ``env`` resolved, when the checkpoint can plan there: one of its training level's
    rows or the level itself, on a grid the model covers; else one line."""
    from adaptformer.envs.registry import resolve_env
    from adaptformer.evaluation.test_command import check_env_fits, default_envs

    env_id = resolve_env(env)
    rows = default_envs(module.train_env)
    train = resolve_env(module.train_env)
    if env_id not in rows and env_id != train:
        raise FinetuneError(f"the checkpoint was trained on {train}; its rows are {', '.join([train, *rows])}: "
                            f"--env {env} is another level's, pass one of these or a checkpoint of that level")
    check_env_fits(module, env_id)
    return env_id


def offline_episodes(ckpt: Path, raw: dict, progress: bool = True) -> tuple[list, tuple[int, int]]:
    """The training episodes the checkpoint (``raw``, its dict, read from ``ckpt``) was fit on (its
    datamodule's own split; generated on first use like `fit`) and their grid size."""
    from adaptformer.data.datamodule import AdaptformerDataModule
    from adaptformer.data.storage import load_dataset
    from adaptformer.data.windows import split_episodes

    hp = {k: v for k, v in (raw.get("datamodule_hyper_parameters") or {}).items() if not str(k).startswith("_")}
    if not hp:
        raise FinetuneError(f"{ckpt} does not record the data it was trained on (no datamodule hyperparameters): "
                            "fine-tune a checkpoint written by `adaptformer fit`")
    if hp.pop("random_action_targets", False):  # retired (docs/retired.md); false is what the code does
        raise FinetuneError(f"{ckpt} was trained with data.random_action_targets=true, a retired option (its "
                            "perturbed expert's random actions taught as targets; docs/retired.md): fine-tune it "
                            "with adaptformer at commit 2cff537 (git checkout 2cff537), or retrain without it")
    dm = AdaptformerDataModule(**hp)
    if dm.source is not None:
        episodes, meta = dm.source.load()
    else:
        dm.prepare_data(progress=progress)
        episodes, meta = load_dataset(dm.dataset_path, dm.env_name,
                                      expected={"expert": dm.expert, "seed": dm.seed, "episodes": dm.episodes, "view": dm.view})
    train, _ = split_episodes(len(episodes), dm.val_fraction, dm.seed)
    return [episodes[i] for i in train], (int(meta["grid_size"][0]), int(meta["grid_size"][1]))


# ----------------------------------------------------------------------------- one round


def make_planner(module, preset: str, overrides: dict):
    """The rollouts' planner: the preset (configs/planners/) over the checkpoint's, these overrides over it."""
    from adaptformer.planner.build import build_planner

    return build_planner(module, overrides=overrides, preset=preset)


def collect(module, env_id: str, settings: FinetuneSettings, round_: int, batch_envs: int, progress: bool):
    """The round's rollouts -> (EpisodeResults with their traces)."""
    from adaptformer.planner.rollout import run_episodes

    planner = make_planner(module, settings.preset, {
        "seed": settings.seed * 1_000 + round_, "temperature": settings.temperature, **settings.planner})
    kwargs = {"max_steps": int(settings.max_steps)} if settings.max_steps else None
    with torch.no_grad(), _stoppable():
        return run_episodes(planner, env_id, [(s, 0) for s in settings.online_seeds(round_)], batch_envs=batch_envs,
                            progress=progress, optimal=False, env_kwargs=kwargs, trace=True,
                            should_stop=stop_requested)


class MixedBatches:
    """``steps`` batches of window indices: ``round(fraction * B)`` drawn from the online windows
    (indices ``n_demo`` on), the rest from the demonstrations', with replacement, from a generator
    seeded by ``seed`` (with no online window yet, all from the demonstrations)."""

    def __init__(self, n_demo: int, n_online: int, batch_size: int, fraction: float, steps: int, seed: int):
        self.n_demo, self.n_online, self.batch_size = int(n_demo), int(n_online), int(batch_size)
        self.fraction, self.steps, self.seed = float(fraction), int(steps), int(seed)

    def __len__(self) -> int:
        return self.steps

    def __iter__(self):
        g = torch.Generator()
        g.manual_seed(self.seed)
        k = int(round(self.fraction * self.batch_size)) if self.n_online else 0
        if not self.n_demo:
            k = self.batch_size
        for _ in range(self.steps):
            online = self.n_demo + torch.randint(self.n_online, (k,), generator=g) if k else torch.zeros(0, dtype=torch.long)
            demo = torch.randint(self.n_demo, (self.batch_size - k,), generator=g) if self.batch_size > k else \
                torch.zeros(0, dtype=torch.long)
            yield torch.cat([demo, online])


@contextlib.contextmanager
def _quiet_lightning():
    """A round's fit without Lightning's per-fit notices (devices, tips, the missing val loop): the
    round's own line says what ran."""
    import logging
    import warnings

    names = ("lightning.pytorch", "lightning.pytorch.utilities.rank_zero", "lightning.fabric")
    levels = {n: logging.getLogger(n).level for n in names}
    for n in names:
        logging.getLogger(n).setLevel(logging.WARNING)
    try:
        with warnings.catch_warnings():
            for text in ("You defined a `validation_step`", "The number of training batches", "Found .* module",
                         "`weights_only` was not set"):
                warnings.filterwarnings("ignore", message=f".*{text}")
            yield
    finally:
        for n, level in levels.items():
            logging.getLogger(n).setLevel(level)


def fine_tune(module, demos: list, buffer: list, grid_size: tuple[int, int], settings: FinetuneSettings,
              round_: int, run: Path, progress: bool, accelerator: str = "auto") -> dict:
    """``settings.steps`` batches of the module's own training step on demonstrations and buffer."""
    import lightning.pytorch as pl
    from lightning.pytorch.loggers import CSVLogger
    from torch.utils.data import DataLoader

    from adaptformer.data.datamodule import _Batched
    from adaptformer.data.windows import WindowDataset

    windows = WindowDataset(list(demos) + list(buffer), horizon=module.config.horizon, tokenizer=module.tokenizer,
                            max_mission_len=int(module.hparams.max_mission_len),
                            max_clauses=int(module.hparams.max_clauses), grid_size=grid_size)
    n_demo = int(sum(len(e.actions) for e in demos if len(e.actions)))
    n_online = len(windows) - n_demo
    seed = settings.seed * 1_000 + round_
    pl.seed_everything(seed, verbose=False)
    sampler = MixedBatches(n_demo, n_online, settings.batch_size, settings.online_fraction, settings.steps, seed)
    loader = DataLoader(_Batched(windows), batch_size=None, sampler=sampler)
    with _quiet_lightning():
        trainer = pl.Trainer(
            max_epochs=1, limit_val_batches=0, num_sanity_val_steps=0, accelerator=accelerator, devices=1,
            logger=CSVLogger(str(run), name="logs", version=f"round-{round_:03d}"), enable_checkpointing=False,
            enable_model_summary=False, enable_progress_bar=progress, log_every_n_steps=10,
        )
    module.train()
    with _quiet_lightning():
        trainer.fit(module, train_dataloaders=loader)
    check_stop()  # a stop asked before the fit's own handler was in place: the round is dropped, not saved
    tmp = round_checkpoint(run, round_).with_name(f".round-{round_:03d}.ckpt.tmp-{os.getpid()}")
    tmp.parent.mkdir(parents=True, exist_ok=True)
    trainer.save_checkpoint(tmp, weights_only=False)
    os.replace(tmp, round_checkpoint(run, round_))
    entropy = module.plugin("entropy")
    return {"windows_demo": n_demo, "windows_online": n_online,
            "lambda1": float(entropy.lambda1) if entropy is not None else None}


def eval_folder(run: Path, split: str, round_: int) -> Path:
    return Path(run) / ("eval" if split == "test" else f"eval-{split}") / f"round-{round_:03d}"


def evaluate_round(ckpt: Path, run: Path, round_: int, settings: FinetuneSettings, envs: list[str],
                   batch_envs: int, progress: bool) -> Path:
    """The test (or validation) maps under the paper's planner (as `adaptformer test --preset paper`), cached
    per row: rows added to ``envs`` since the round was evaluated are evaluated and merged into its results."""
    from adaptformer.envs import EVAL_SEED_BASE, VAL_SEED_BASE
    from adaptformer.envs.registry import resolve_env
    from adaptformer.evaluation.protocol import evaluate
    from adaptformer.evaluation.report import code_version
    from adaptformer.training.checkpoint import load_module

    out = eval_folder(run, settings.eval_split, round_)
    done = set(json.loads((out / "results.json").read_text())["summaries"]) if (out / "results.json").exists() else None
    todo = [e for e in envs if done is None or resolve_env(e) not in done]
    if not todo:
        return out
    target = out if done is None else out.parent / f".{out.name}.added"  # merged below, so a stop loses nothing
    module = load_module(ckpt)
    planner = make_planner(module, "paper", {"seed": 0})
    with torch.no_grad(), _stoppable():
        evaluate(planner, todo, out_dir=target, should_stop=stop_requested, n_maps=settings.eval_episodes, n_starts=settings.eval_starts,
                 batch_envs=batch_envs, progress=progress,
                 seed_base=VAL_SEED_BASE if settings.eval_split == "val" else EVAL_SEED_BASE,
                 meta={"checkpoint": str(ckpt), "train_env": module.train_env, "goal_source": planner.goal_source,
                       "command": "adaptformer finetune (round evaluation)", "code": code_version(),
                       "split": settings.eval_split,
                       "preset": "paper", "round": round_, "online_episodes": round_ * settings.episodes})
    if done is not None:
        merge_results(out, target)
    return out


def merge_results(out: Path, added: Path) -> None:
    """Add the rows of ``added/results.json`` to ``out/results.json`` (and its table), then drop ``added``."""
    import shutil

    from adaptformer.evaluation.report import atomic_write_text, json_default, markdown_table

    old, new = (json.loads((p / "results.json").read_text()) for p in (out, added))
    for key in ("summaries", "episodes"):
        old[key] = {**old.get(key, {}), **new.get(key, {})}
    old["meta"].setdefault("rows_added", []).append({"rows": sorted(new["summaries"]), "code": new["meta"].get("code")})
    atomic_write_text(out / "results.json", json.dumps(old, indent=2, default=json_default) + "\n")
    atomic_write_text(out / "results.md", markdown_table(old["summaries"]))
    shutil.rmtree(added)


# ----------------------------------------------------------------------------- the run


def finetune(ckpt: Path, run: Path, settings: FinetuneSettings, train_seed: int | None = None,
             batch_envs: int = 50, progress: bool = True, accelerator: str = "auto", log=print) -> dict:
    """Run (or resume) the rounds of a fine-tuning run in folder ``run``; returns its state."""
    from adaptformer.data.storage import is_complete, load_dataset, write_dataset
    from adaptformer.online.hindsight import reached_goals_step, relabel
    from adaptformer.training.checkpoint import load_module, read_checkpoint, resolve_checkpoint

    settings.check()
    ckpt = resolve_checkpoint(ckpt)
    raw = read_checkpoint(ckpt)
    start = load_module(ckpt)
    env_id = check_level(start, settings.env)
    eval_envs = [check_level(start, e) for e in (settings.eval_envs or [settings.env])]
    del start
    from adaptformer.evaluation.benchmark.jobs import planner_preset

    planner_preset(settings.preset)  # an unknown preset: one line, before the run folder is made
    run = Path(run)
    open_run(run, ckpt, settings, train_seed, describe_model(raw))
    state = read_state(run)
    demos, grid_size = offline_episodes(ckpt, raw, progress)
    del raw
    # round 0 (the offline model), every eval_every-th round and the last; none with eval_every 0
    evaluated = [r for r in range(1, settings.rounds + 1)
                 if settings.eval_every and (r % settings.eval_every == 0 or r == settings.rounds)]
    if settings.eval_every:
        evaluate_round(ckpt, run, 0, settings, eval_envs, batch_envs, progress)

    buffer: list = []
    for r in range(1, state["rounds_done"] + 1):  # the buffer as the finished rounds left it
        if is_complete(buffer_dataset(run, env_id, r)):  # (a round that kept no episode wrote none)
            buffer.extend(load_dataset(buffer_dataset(run, env_id, r))[0])
    for r in range(state["rounds_done"] + 1, settings.rounds + 1):
        check_stop()
        t0 = time.perf_counter()
        prev = ckpt if r == 1 else round_checkpoint(run, r - 1)
        module = load_round_module(prev, settings)
        path = buffer_dataset(run, env_id, r)
        if is_complete(path):  # collected before a stop: read back, not planned again
            episodes, meta = load_dataset(path)
            stats = meta["rollouts"]
        else:
            results = collect(module, env_id, settings, r, batch_envs, progress)
            kept = [k for k in (relabel(res.trace, settings.cut_loops) for res in results) if k is not None]
            stats = {"episodes": len(results), "successes": int(sum(res.success for res in results)),
                     "success_rate": float(np.mean([res.success for res in results])),
                     "mean_length": float(np.mean([res.length for res in results])),
                     "relabelled": int(sum(k.hindsight for k in kept)), "kept": len(kept),
                     "kept_steps": int(sum(len(k) for k in kept)),
                     "reached_goals": int(sum(not res.success and reached_goals_step(res.trace) > 0
                                              for res in results)),
                     "seconds": time.perf_counter() - t0}
            episodes = []
            if kept:  # read back, so a resumed run trains on exactly what an unstopped one does
                write_dataset(kept, path, env_id=env_id, expert="online", seed=settings.online_seeds(r)[0],
                              tokenizer=module.tokenizer, extra={"rollouts": stats, "round": r, "view": module.train_view})
                episodes = load_dataset(path)[0]
        buffer.extend(episodes)
        if settings.buffer is not None:
            buffer = buffer[-int(settings.buffer):]
        check_stop()
        t1 = time.perf_counter()
        train = fine_tune(module, demos, buffer, grid_size, settings, r, run, progress, accelerator)
        done = {"round": r, "online_episodes": r * settings.episodes, "rollouts": stats, **train,
                "train_seconds": time.perf_counter() - t1, "seconds": time.perf_counter() - t0}
        state = {"rounds_done": r, "rounds": [*state["rounds"][: r - 1], done]}
        _write_json(run / STATE_FILE, state)
        log(f"round {r}/{settings.rounds}: online success {stats['success_rate']:.1%} over {stats['episodes']} "
            f"episodes ({stats['relabelled']} relabelled), {settings.steps} batches, "
            f"{done['seconds']:.0f} s -> {round_checkpoint(run, r)}")
        if r in evaluated:
            evaluate_round(round_checkpoint(run, r), run, r, settings, eval_envs, batch_envs, progress)
    for r in evaluated:  # the evaluations a stop left undone (each is cached)
        evaluate_round(round_checkpoint(run, r), run, r, settings, eval_envs, batch_envs, progress)
    return state


__all__ = ["FinetuneError", "FinetuneSettings", "MixedBatches", "finetune", "open_run", "read_state",
           "round_checkpoint", "buffer_dataset"]
