"""The benchmark's jobs run in this process: each training once (reused, resumed or trained), then
every row it serves evaluated under the paper's protocol and written to the row cache at once."""

from __future__ import annotations

import json
import shlex
import time
from pathlib import Path

from adaptformer.configs import shown
from adaptformer.evaluation import paper
from adaptformer.evaluation.benchmark import training
from adaptformer.evaluation.benchmark.cache import cached_row, drop_aside, row_paths, set_aside, written_row
from adaptformer.evaluation.benchmark.jobs import (OWN_PLANNER, STOCHASTIC_P, Job, Settings, TrainSpec,
                                                   config_seed, job_settings, planner_preset, profile_label,
                                                   protocol_used)
from adaptformer.evaluation.report import atomic_write_text, json_default

_MODULES: dict[str, object] = {}


def evaluate_checkpoint(ckpt: str, env: str, stochastic: float, settings: Settings, out_dir: Path, preset=None,
                        progress: bool = True) -> dict:
    """Summary dict (metrics.summarize) of one row: the checkpoint's planner on env under the protocol."""
    from adaptformer.evaluation.protocol import evaluate
    from adaptformer.evaluation.test_command import check_env_fits
    from adaptformer.training.checkpoint import load_module

    if ckpt not in _MODULES:
        _MODULES.clear()
        _MODULES[ckpt] = load_module(ckpt)
    module = _MODULES[ckpt]
    check_env_fits(module, env)
    from adaptformer.planner.build import build_planner
    from adaptformer.planner.config import parse_overrides as parse_planner_overrides

    # the preset's fields and the run's --planner overrides, each set over the checkpoint's planner
    planner = build_planner(module, overrides={"seed": 0, **(preset or {}),
                                               **parse_planner_overrides(list(settings.planner))})
    summaries = evaluate(planner, [env], stochastic=stochastic, out_dir=out_dir, n_maps=settings.episodes,
                         n_starts=settings.starts, n_seeds=settings.seeds, batch_envs=settings.batch_envs,
                         progress=progress, meta={"checkpoint": ckpt, "train_env": module.train_env})
    summary = dict(next(iter(summaries.values())))
    summary["goal_source"] = planner.goal_source
    summary["planner"] = {k: v for k, v in planner.config.__dict__.items() if k != "timing"}
    return summary


EXTRA_KEYS = ("spl", "stall_rate", "mean_length_success", "mean_optimal_success", "length_over_optimal",
              "mean_length", "success_episodes", "groups")


def elapsed(t0: float) -> str:
    s = int(time.perf_counter() - t0)
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"


def settings_args(settings: Settings, work=None, out=None) -> list[str]:
    """The `adaptformer benchmark` options that reproduce settings (and non-default --work / --out)."""
    args = []
    for flag, v in (("--episodes", settings.episodes), ("--starts", settings.starts), ("--seeds", settings.seeds),
                    ("--epochs", settings.epochs), ("--val-maps", settings.val_maps)):
        if v is not None:
            args += [flag, str(v)]
    for o in settings.overrides:
        args += ["--override", o]
    for o in settings.planner:
        args += ["--planner", o]
    if settings.profile is not None:
        args += ["--profile", profile_label(settings.profile)]
    if settings.batch_envs != 50:
        args += ["--batch-envs", str(settings.batch_envs)]
    if work is not None and str(work) != "runs/benchmark":
        args += ["--work", str(work)]
    if out is not None and str(out) != "results":
        args += ["--out", str(out)]
    return args


def entry_command(job: Job, settings: Settings, work=None, out=None) -> str:
    """The shell command that reproduces one entry (it reruns only that row and method)."""
    args = ["--table", job.table, "--rows", job.env, "--methods", job.method]
    if job.train.demos:
        args += ["--demos", str(job.train.demos)]
    args += ["--planners", job.planner, "--train-seeds", str(train_seed(job.train))]
    return "adaptformer benchmark " + shlex.join(args + settings_args(settings, work, out))


def run_jobs(jobs: list[Job], work: Path, settings: Settings, out=None, force: bool = False,
             progress: bool = True, log=None) -> list[dict]:
    """Train and evaluate every job (skipping cached ones); returns one entry per job."""
    log = log or training.log_line
    work = Path(work)
    t0 = time.perf_counter()
    trained: dict[TrainSpec, dict] = {}
    # run the rows of one training together (one checkpoint load), report them in table order
    first = {}
    for k, job in enumerate(jobs):
        first.setdefault(job.train, k)
    order = sorted(range(len(jobs)), key=lambda k: (first[jobs[k].train], k))
    results: dict[int, dict] = {}
    for i, k in enumerate(order, 1):
        job, tag = jobs[k], f"[benchmark {i}/{len(jobs)}]"
        row_file, eval_dir = row_paths(work, job)
        digest, want = job.train.digest(), job_settings(settings, job)
        cached = None if force else cached_row(work, job, want, digest)
        if cached is None and not force:
            cached = written_row(out, job, want, digest, train_seed(job.train))
            if cached is not None:  # the row as written to --out (committed), now in the cache too
                set_aside(work, job, want, digest)  # a current row of other settings is kept
                atomic_write_text(row_file, json.dumps(cached, indent=2, default=json_default) + "\n")
        if cached is not None:
            log(f"{tag} cached {job.key} ({row_file}) [{elapsed(t0)}]")
            results[k] = cached
            continue
        set_aside(work, job, want, digest)  # a row evaluated otherwise is kept
        drop_aside(work, job, want, digest)  # (--force) an older copy of this one is redone
        if job.train not in trained:
            trained[job.train] = _training(job.train, work, settings, force, progress, log, tag, t0)
        info = trained[job.train]
        p = STOCHASTIC_P if job.stochastic else 0.0
        log(f"{tag} evaluating {job.env} {job.method}{f' stochastic {p:g}' if p else ''}"
            f"{'' if job.planner == OWN_PLANNER else f' ({job.planner} planner)'} [{elapsed(t0)}]")
        te = time.perf_counter()
        summary = evaluate_checkpoint(info["checkpoint"], job.env, p, settings, out_dir=eval_dir,
                                      preset=planner_preset(job.planner), progress=progress)
        entry = make_entry(job, summary, info, time.perf_counter() - te, settings,
                           entry_command(job, settings, work, out))
        atomic_write_text(row_file, json.dumps(entry, indent=2, default=json_default) + "\n")
        log(f"{tag} {job.key}: success {100 * entry['success_mean']:.1f} ± {100 * entry['success_std']:.1f} % "
            f"over {entry['episodes']} episodes{_paper_note(entry)} [{elapsed(t0)}]")
        results[k] = entry
    return [results[k] for k in range(len(jobs))]


def _training(spec: TrainSpec, work: Path, settings: Settings, force: bool, progress: bool, log, tag: str,
              t0: float) -> dict:
    """train.json's dict of spec's training: the finished one reused, else trained (or resumed) now."""
    rdir = training.run_dir(work, spec, settings)
    info = None if force else training.reusable_training(rdir, spec, log)
    if info is not None:
        return info
    if force and rdir.exists():
        training.clear_run(rdir)
    training.record_configs(rdir, spec)
    what = " + ".join([f"{spec.config}.yaml"] + [shown(p) for p in spec.configs[1:]]) + (
        f" ({spec.demos} demos)" if spec.demos else "") + (
        f" (seed {spec.seed})" if spec.seed is not None else "")
    log(f"{tag} training {what} -> {rdir} [{elapsed(t0)}]")
    info = {**training.train(spec, rdir, settings, progress=progress), "configs": spec.digest(), "fresh": True}
    log(f"{tag} trained in {info['seconds']:.0f} s, using {info['checkpoint']} ({info['checkpoint_kind']}) "
        f"[{elapsed(t0)}]")
    return info


def train_seed(spec: TrainSpec) -> int:
    """The seed_everything spec's training ran with."""
    return config_seed(spec) if spec.seed is None else spec.seed


def _paper_note(entry) -> str:
    return "" if entry.get("paper") is None else f" (paper {100 * entry['paper']:.0f} %)"


def make_entry(job: Job, summary: dict, info: dict, eval_seconds: float, settings: Settings, command: str) -> dict:
    # Figure 3 gives no points: the Table 1 value (500 demonstrations) would be mislabelled as one
    ref = None if job.table == "demos" else paper.paper_value(job.env, job.method, job.stochastic)
    entry = {
        "env": job.env,
        "method": job.method,
        "stochastic": bool(job.stochastic),
        "success_mean": summary.get("success_mean"),
        "success_std": summary.get("success_std"),
        "episodes": summary.get("episodes"),
        "paper": None if ref is None else ref["mean"],
        "train_seconds": info.get("seconds"),  # of the shared training (reused across its rows)
        "eval_seconds": eval_seconds,
        "command": command,
    }
    entry.update({k: summary.get(k) for k in EXTRA_KEYS})
    entry.update({
        "paper_std": None if ref is None else ref["std"],
        "stochastic_p": STOCHASTIC_P if job.stochastic else 0.0,
        "train_config": shown(job.train.row_config),
        "overlay": shown(job.train.overlay),
        "profile": None if job.train.profile is None else shown(job.train.profile),  # given after the overlay
        "demos": job.train.demos,
        "checkpoint": info.get("checkpoint"),
        "checkpoint_kind": info.get("checkpoint_kind"),
        "goal_source": summary.get("goal_source"),
        "protocol": protocol_used(job.env, settings),
        "settings": job_settings(settings, job),
        "planner": job.planner,
        "train_seed": train_seed(job.train),
        # the commits that trained (None: a training from before it was recorded) and evaluated the row
        "train_code": info.get("code"),
        "eval_code": training.code_version(),
    })
    if info.get("configs"):
        entry["configs"] = info["configs"]  # the digest of the configs' text it was trained from
    return entry
