"""`adaptformer benchmark`: reproduce the paper's Table 1, Table 2, Figure 3 and Figure 4.

For each selected (row, method) the planner is trained with the real CLI (`adaptformer fit` in a
subprocess, row config + method/ablation overlay + a generated overlay that fixes the run folder)
and its checkpoint evaluated on the row's test env with the protocol API (`evaluate`). One training
per (training config, method, demonstrations, settings) is shared by every row of that config
(maze.yaml serves GoToObjMazeS4G2, G2Close and G1, deterministic and stochastic).

Work folder (``--work``, default runs/benchmark)::

    train/<config>__<method>[__demos<N>][__<settings hash>]/   checkpoints/, logs/, fit.log, overlay.yaml,
                                                              train.json (written when fit finished)
    rows/<table>/<env>__<method>__<det|stoch0.2>[__demos<N>].json   one finished (row, method, setting)
    rows/<table>/<same>@<settings hash>[-<configs digest>].json, eval/<table>/<same>@<same tag>/
                                                              the row as evaluated with other settings
                                                              or from other configs, set aside
    train/<same run>@<configs digest>/                        a training made from other configs text

A row file is written atomically as soon as its evaluation ends; a rerun skips the rows whose file
exists with the same settings, and skips training when train.json exists (an interrupted fit
resumes from its last.ckpt). Both are tied to the text of the row config and the overlay they were
made from (``configs.json`` in the run folder, ``configs`` in a row): after an edit of either, the run
folder is moved to ``train/<same>@<old digest>/``, its rows are set aside, and both are made again.
Evaluating a row with other settings (``--episodes``, ``--planner``, ...) sets the row evaluated
before aside instead of overwriting it; the tables merge each row's most recent evaluation, and
asking for the earlier settings again brings that one back. ``--force`` redoes both.
Tables go to ``--out`` (default results/).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import shlex
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from adaptformer.evaluation import paper
from adaptformer.evaluation.report import atomic_write_text

CONFIG_DIR = Path("configs")
STOCHASTIC_P = 0.2

# Table 1 row -> training config (configs/<name>.yaml); rows sharing a config share one training.
ROW_CONFIG = {
    "GoToLocalS8N7G2": "local",
    "GoToObjMazeS4G2": "maze",
    "GoToObjMazeS4G2Close": "maze",
    "GoToObjMazeS4G1": "maze",
    "GoToSeqS5R2": "seq",
    "KeyCorridorS3R3": "keycorridor",
    "MultiRoomN2S4": "multiroom",
}
TABLE1_ROWS = tuple(ROW_CONFIG)
STOCHASTIC_ROWS = ("GoToLocalS8N7G2", "GoToObjMazeS4G2")  # also evaluated with --stochastic 0.2
METHODS = ("adaptformer", "leap", "leap_no_gc")  # configs/methods/<name>.yaml
ABLATIONS = ("no_gc", "no_action_rtg", "no_entropy", "no_discriminator")  # configs/ablations/<name>.yaml
TABLE2_ROWS = ("GoToObjMazeS4G2", "GoToSeqS5R2")
DEMOS_ROW = "GoToObjMazeS4G2"
DEMOS_METHODS = ("adaptformer", "leap")
DEFAULT_DEMOS = (50, 100, 250, 500, 1000)
TABLES = ("1", "2", "demos", "landscape")
# the planner a row is evaluated with: "config", the checkpoint's own (its row config and method
# overlay, as validation used in training), or a preset configs/planners/<name>.yaml applied on top
OWN_PLANNER = "config"
PLANNER_DIR = CONFIG_DIR / "planners"

DESCRIPTION = """Train (adaptformer fit, in a subprocess) and evaluate (the paper's protocol) every selected
(row, method), caching each finished row under --work, then write the table with the paper's numbers
beside ours to --out. --table 1: Table 1; 2: the ablations of Table 2 (plus the full model as reference);
demos: Figure 3, success vs number of demonstrations on GoToObjMazeS4G2; landscape: Figure 4, the energy
landscape of one map. The full protocol takes hours on a CPU: --episodes/--starts/--epochs size it down
(what was used is recorded in every row)."""


class BenchmarkError(ValueError):
    """A user error (unknown row or method, failed training) reported in one line."""


# ------------------------------------------------------------------ jobs
@dataclass(frozen=True)
class TrainSpec:
    config: str  # configs/<config>.yaml
    method: str  # method or ablation name
    demos: int | None = None  # data.episodes override (Figure 3)

    @property
    def overlay(self) -> Path:
        sub = "ablations" if self.method in ABLATIONS else "methods"
        return CONFIG_DIR / sub / f"{self.method}.yaml"

    @property
    def row_config(self) -> Path:
        return CONFIG_DIR / f"{self.config}.yaml"

    def load_row_config(self) -> dict:
        import yaml

        return yaml.safe_load(self.row_config.read_text()) or {}

    def digest(self) -> str:
        """Short hash of the text of the row config and the overlay: a training, or a row evaluated
        from one, made from other text is stale."""
        h = hashlib.sha1()
        for path in (self.row_config, self.overlay):
            try:
                h.update(path.read_bytes() + b"\0")
            except OSError as e:
                raise BenchmarkError(f"cannot read {path} ({type(e).__name__}): run adaptformer benchmark from "
                                     "the repository root, where configs/ is") from None
        return h.hexdigest()[:8]


@dataclass(frozen=True)
class Job:
    table: str
    env: str
    method: str
    stochastic: bool
    train: TrainSpec
    planner: str = OWN_PLANNER  # the planner preset it is evaluated with

    @property
    def key(self) -> str:
        demos = f"__demos{self.train.demos}" if self.train.demos else ""
        preset = f"__planner-{self.planner}" if self.planner != OWN_PLANNER else ""
        return f"{self.env}__{self.method}__{f'stoch{STOCHASTIC_P:g}' if self.stochastic else 'det'}{demos}{preset}"


def planner_presets() -> tuple[str, ...]:
    return (OWN_PLANNER, *sorted(p.stem for p in PLANNER_DIR.glob("*.yaml")))


def planner_preset(name: str) -> dict:
    """The planner overrides of preset ``name`` ({} for the checkpoint's own planner), checked."""
    if name == OWN_PLANNER:
        return {}
    import yaml

    from adaptformer.planner import PlannerConfig, apply_overrides

    path = PLANNER_DIR / f"{name}.yaml"
    if not path.exists():
        raise BenchmarkError(f"unknown planner preset {name!r}; valid presets: {', '.join(planner_presets())} "
                             f"(the files of {PLANNER_DIR}/)")
    try:
        preset = yaml.safe_load(path.read_text()) or {}
        if not isinstance(preset, dict):
            raise ValueError("not a mapping of planner settings")
        PlannerConfig.from_dict(apply_overrides({}, preset))
    except (OSError, ValueError, yaml.YAMLError) as e:
        raise BenchmarkError(f"{path}: {' '.join(str(e).split())}: fix the preset or restore it") from None
    return preset


def valid_methods(table: str) -> tuple[str, ...]:
    if table == "2":
        return ("adaptformer",) + ABLATIONS
    if table == "demos":
        return DEMOS_METHODS
    if table == "landscape":
        return ("adaptformer",)
    return METHODS


def valid_rows(table: str) -> tuple[str, ...]:
    if table == "2":
        return TABLE2_ROWS
    if table == "demos":
        return (DEMOS_ROW,)
    return TABLE1_ROWS


def _check_names(kind: str, given, valid) -> list[str]:
    if given is None:
        return list(valid)
    bad = [g for g in given if g not in valid]
    if bad:
        raise BenchmarkError(f"unknown {kind} {', '.join(map(repr, bad))}; valid {kind}s: {', '.join(valid)}")
    return list(dict.fromkeys(given))


def plan_jobs(table: str, rows=None, methods=None, demos=DEFAULT_DEMOS, planners=(OWN_PLANNER,)) -> list[Job]:
    """The (row, method, stochastic, planner) entries of a table, in table order."""
    jobs = []
    for name in dict.fromkeys(planners or (OWN_PLANNER,)):
        planner_preset(name)  # an unknown or broken preset fails before any work
        jobs += [Job(j.table, j.env, j.method, j.stochastic, j.train, name)
                 for j in _plan_jobs(table, rows, methods, demos)]
    return jobs


def _plan_jobs(table: str, rows=None, methods=None, demos=DEFAULT_DEMOS) -> list[Job]:
    rows = _check_names("row", rows, valid_rows(table))
    methods = _check_names("method", methods, valid_methods(table))
    jobs = []
    if table == "1":
        for stochastic in (False, True):
            for env in rows:
                if stochastic and env not in STOCHASTIC_ROWS:
                    continue
                for m in methods:
                    jobs.append(Job("1", env, m, stochastic, TrainSpec(ROW_CONFIG[env], m)))
    elif table == "2":
        for env in rows:
            for m in methods:
                jobs.append(Job("2", env, m, False, TrainSpec(ROW_CONFIG[env], m)))
    elif table == "demos":
        for n in demos:
            if n < 1:
                raise BenchmarkError(f"--demos must be >= 1, got {n}")
            for m in methods:
                jobs.append(Job("demos", DEMOS_ROW, m, False, TrainSpec(ROW_CONFIG[DEMOS_ROW], m, int(n))))
    else:
        raise BenchmarkError(f"unknown table {table!r}; valid tables: {', '.join(TABLES)}")
    return jobs


# ------------------------------------------------------------------ settings
@dataclass
class Settings:
    episodes: int | None = None  # maps (trajectory) / initialisations per seed (instruction)
    starts: int | None = None
    seeds: int | None = None
    epochs: int | None = None
    overrides: tuple[str, ...] = ()  # "model.d_model=32" -> --model.d_model 32
    batch_envs: int = 50
    val_maps: int | None = None  # PlannerCallback n_maps (validation rollouts that pick the best checkpoint)
    planner: tuple[str, ...] = ()  # "warm_start=true": PlannerConfig overrides at evaluation (not training)

    def train_tag(self) -> str:
        """Short hash of what changes the trained weights beyond the configs ('' for the defaults)."""
        if self.epochs is None and not self.overrides and self.val_maps is None:
            return ""
        blob = {"epochs": self.epochs, "overrides": list(self.overrides)}
        if self.val_maps is not None:
            blob["val_maps"] = self.val_maps
        blob = json.dumps(blob, sort_keys=True)
        return hashlib.sha1(blob.encode()).hexdigest()[:8]

    def eval_settings(self) -> dict:
        out = {"episodes": self.episodes, "starts": self.starts, "seeds": self.seeds, "epochs": self.epochs,
               "overrides": list(self.overrides), "val_maps": self.val_maps}
        if self.planner:  # absent when unused, so rows cached before the option existed stay valid
            out["planner"] = list(self.planner)
        return out


def job_settings(settings: Settings, job: Job) -> dict:
    """What a row of job was evaluated with: the run's settings and the planner preset's text."""
    out = settings.eval_settings()
    if job.planner != OWN_PLANNER:
        out["planner_preset"] = {job.planner: planner_preset(job.planner)}
    return out


def parse_overrides(items) -> list[str]:
    out = []
    for item in items or []:
        if "=" not in item or item.startswith("="):
            raise BenchmarkError(f"--override takes KEY=VALUE (e.g. model.d_model=32), got {item!r}")
        out.append(item)
    return out


def _override_args(overrides) -> list[str]:
    args = []
    for item in overrides:
        k, v = item.split("=", 1)
        args += [f"--{k.lstrip('-')}", v]
    return args


# ------------------------------------------------------------------ training
def config_demos(spec: TrainSpec) -> int | None:
    """data.episodes of the row config (the number of demonstrations its plain training uses)."""
    return (spec.load_row_config().get("data") or {}).get("episodes")


def run_dir(work: Path, spec: TrainSpec, settings: Settings) -> Path:
    """train/<config>__<method>[__demos<N>][__<settings tag>]; a --demos count equal to the row
    config's own data.episodes is that config's plain training (Figure 3 reuses the Table 1 run)."""
    name = f"{spec.config}__{spec.method}"
    if spec.demos and spec.demos != config_demos(spec):
        name += f"__demos{spec.demos}"
    tag = settings.train_tag()
    return Path(work) / "train" / (name + (f"__{tag}" if tag else ""))


def make_overlay(spec: TrainSpec, rdir: Path, epochs: int | None, val_maps: int | None = None) -> dict:
    """Trainer settings that put every output of the fit under rdir (callbacks copied from the row
    config; validation and checkpoint every_n_epochs, and the rollouts' start_epoch, capped at the epoch
    budget so a short run still validates and saves)."""
    trainer = spec.load_row_config().get("trainer", {}) or {}
    max_epochs = epochs if epochs is not None else trainer.get("max_epochs")
    callbacks = []
    for cb in trainer.get("callbacks", []) or []:
        cb = json.loads(json.dumps(cb))
        args = cb.setdefault("init_args", {})
        if max_epochs and args.get("every_n_epochs", 1) > max_epochs:
            args["every_n_epochs"] = int(max_epochs)
        if max_epochs and args.get("start_epoch", 1) > max_epochs:  # the last epoch on the every_n schedule
            every = int(args.get("every_n_epochs", 1))
            args["start_epoch"] = int(max_epochs) - int(max_epochs) % every
        if val_maps is not None and cb.get("class_path", "").endswith("PlannerCallback"):
            args["n_maps"] = int(val_maps)
        if cb.get("class_path", "").endswith("ModelCheckpoint"):
            args["dirpath"] = str(rdir / "checkpoints")
        callbacks.append(cb)
    return {"trainer": {
        "default_root_dir": str(rdir),
        "logger": {"class_path": "lightning.pytorch.loggers.CSVLogger",
                   "init_args": {"save_dir": str(rdir), "name": "logs", "version": 0}},
        "callbacks": callbacks,
    }}


def select_checkpoint(rdir: Path) -> tuple[Path, str]:
    """The best-by-val/success checkpoint when one was saved, else last.ckpt."""
    ck = Path(rdir) / "checkpoints"
    best = sorted(ck.glob("best-*.ckpt"), key=lambda p: p.stat().st_mtime)
    if best:
        return best[-1], "best val/success"
    if (ck / "last.ckpt").exists():
        return ck / "last.ckpt", "last"
    others = sorted(ck.glob("*.ckpt"), key=lambda p: p.stat().st_mtime)
    if others:
        return others[-1], "last"
    raise BenchmarkError(f"training wrote no checkpoint under {ck}: see {Path(rdir) / 'fit.log'}")


def _tee(stream, log, echo) -> None:
    for chunk in iter(lambda: stream.read1(4096) if hasattr(stream, "read1") else stream.read(4096), b""):
        log.write(chunk)
        log.flush()
        if echo is not None:
            echo.write(chunk)
            echo.flush()


def train(spec: TrainSpec, rdir: Path, settings: Settings, progress: bool = True) -> dict:
    """Run `adaptformer fit` for spec in a subprocess (log in rdir/fit.log); returns train.json's dict.

    Resumes from rdir/checkpoints/last.ckpt when an earlier fit was interrupted."""
    import yaml

    rdir.mkdir(parents=True, exist_ok=True)
    overlay = rdir / "overlay.yaml"
    atomic_write_text(overlay, yaml.safe_dump(make_overlay(spec, rdir, settings.epochs, settings.val_maps), sort_keys=False))
    args = ["fit", "--config", str(spec.row_config), "--config", str(spec.overlay), "--config", str(overlay)]
    if settings.epochs is not None:
        args += ["--trainer.max_epochs", str(settings.epochs)]
    if spec.demos:
        args += ["--data.episodes", str(spec.demos)]
    args += _override_args(settings.overrides)
    last = resume_checkpoint(rdir)
    resumed = last.exists()
    if resumed:
        args += ["--ckpt_path", str(last)]
    cmd = [sys.executable, "-m", "adaptformer.cli", *args]
    t0 = time.perf_counter()
    with open(rdir / "fit.log", "ab") as log:
        log.write(f"$ adaptformer {shlex.join(args)}\n".encode())
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        echo = getattr(sys.stderr, "buffer", None) if progress else None
        t = threading.Thread(target=_tee, args=(proc.stdout, log, echo), daemon=True)
        t.start()
        try:
            code = proc.wait()
        except KeyboardInterrupt:
            proc.terminate()
            proc.wait()
            raise
        t.join()
    seconds = time.perf_counter() - t0
    if code:
        raise BenchmarkError(f"training {spec.config}/{spec.method} failed (exit {code}): see {rdir / 'fit.log'}")
    ckpt, kind = select_checkpoint(rdir)
    info = {"checkpoint": str(ckpt), "checkpoint_kind": kind, "seconds": seconds, "resumed": resumed,
            "fit_command": "adaptformer " + shlex.join(args)}
    prev = _read_json(rdir / "train.json")
    if resumed and prev is None:
        info["note"] = "resumed an interrupted fit: seconds cover the resumed part only"
    atomic_write_text(rdir / "train.json", json.dumps(info, indent=2) + "\n")
    return info


def made_from(rdir: Path) -> str | None:
    """The configs' digest a fit in rdir started from (None: none started, or one from before it was kept)."""
    return (_read_json(Path(rdir) / "configs.json") or {}).get("digest")


def stale_digest(rdir: Path, spec: TrainSpec) -> str | None:
    """The digest rdir's fit started from where it is not that of spec's configs now, else None."""
    made = made_from(rdir)
    return made if made is not None and made != spec.digest() else None


def resume_checkpoint(rdir: Path) -> Path:
    """The checkpoint an interrupted fit in rdir resumes from (train resumes when it exists)."""
    return Path(rdir) / "checkpoints" / "last.ckpt"


def finished_training(rdir: Path) -> dict | None:
    """train.json of rdir where it names a checkpoint that exists, else None."""
    info = _read_json(Path(rdir) / "train.json")
    return None if info is None or not Path(info.get("checkpoint", "")).exists() else info


def training_plan(rdir: Path, spec: TrainSpec, force: bool = False) -> tuple[bool, str]:
    """What a run would do with rdir's training, for --dry-run (moves and writes nothing): whether it
    trains, and a note: "" (a new training), or in brackets reused, resumed, or made from other configs."""
    rdir = Path(rdir)
    if force:
        return True, " (--force: trained again)" if rdir.exists() else ""
    made = stale_digest(rdir, spec)
    if made is not None:
        return True, f" (configs changed since it was trained: moved to {rdir.name}@{made}, trained again)"
    info = finished_training(rdir)
    if info is not None:
        return False, f" (cached: {info['checkpoint']})"
    if resume_checkpoint(rdir).exists():
        return True, f" (resumes from {resume_checkpoint(rdir).relative_to(rdir)})"
    return True, ""


def reusable_training(rdir: Path, spec: TrainSpec, log=None) -> dict | None:
    """train.json of rdir's finished training, or None where it must be trained (or resumed). A run
    folder made from other text of the row config or overlay (its configs.json) is first moved to
    ``<rdir>@<its digest>``, so the next fit starts afresh instead of reusing or resuming it; a folder
    from before configs.json was written is taken as it is."""
    made = stale_digest(rdir, spec)
    if made is not None:
        aside, n = Path(rdir).with_name(f"{Path(rdir).name}@{made}"), 1
        while aside.exists():  # an earlier copy made from the same text is kept too
            n += 1
            aside = Path(rdir).with_name(f"{Path(rdir).name}@{made}-{n}")
        (log or _log)(f"[benchmark] {spec.row_config} or {spec.overlay} changed since {rdir} was trained: "
                      f"moved it to {aside}, training again")
        Path(rdir).replace(aside)
        return None
    info = finished_training(rdir)
    if info is None:
        return None
    made = made_from(rdir)
    if made is not None:
        info["configs"] = made
    return info


def record_configs(rdir: Path, spec: TrainSpec) -> None:
    """Write configs.json (the digest of the text a fit in rdir starts from) unless a resumed fit's is there."""
    rdir = Path(rdir)
    if not (rdir / "configs.json").exists():
        rdir.mkdir(parents=True, exist_ok=True)
        atomic_write_text(rdir / "configs.json", json.dumps(
            {"digest": spec.digest(), "row_config": str(spec.row_config), "overlay": str(spec.overlay)}) + "\n")


# ------------------------------------------------------------------ evaluation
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
    from adaptformer.planner.config import parse_overrides as parse_planner_overrides

    planner = module.make_planner(seed=0, **(preset or {}), **parse_planner_overrides(list(settings.planner)))
    summaries = evaluate(planner, [env], stochastic=stochastic, out_dir=out_dir, n_maps=settings.episodes,
                         n_starts=settings.starts, n_seeds=settings.seeds, batch_envs=settings.batch_envs,
                         progress=progress, meta={"checkpoint": ckpt, "train_env": module.train_env})
    summary = dict(next(iter(summaries.values())))
    summary["goal_source"] = planner.goal_source
    summary["planner"] = {k: v for k, v in planner.config.__dict__.items() if k != "timing"}
    return summary


# ------------------------------------------------------------------ the run
def _read_json(path: Path):
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None


EXTRA_KEYS = ("spl", "stall_rate", "mean_length_success", "mean_optimal_success", "length_over_optimal",
              "mean_length", "success_episodes", "groups")


def _elapsed(t0: float) -> str:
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
    if job.planner != OWN_PLANNER:
        args += ["--planners", job.planner]
    return "adaptformer benchmark " + shlex.join(args + settings_args(settings, work, out))


def run_jobs(jobs: list[Job], work: Path, settings: Settings, out=None, force: bool = False,
             progress: bool = True, log=None) -> list[dict]:
    """Train and evaluate every job (skipping cached ones); returns one entry per job."""
    log = log or _log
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
        job = jobs[k]
        row_file, eval_dir = _row_paths(work, job)
        digest = job.train.digest()
        want = job_settings(settings, job)
        cached = None if force else cached_row(work, job, want, digest)
        if cached is not None:
            log(f"[benchmark {i}/{len(jobs)}] cached {job.key} ({row_file}) [{_elapsed(t0)}]")
            results[k] = cached
            continue
        set_aside(work, job, want, digest)  # a row evaluated otherwise is kept
        drop_aside(work, job, want, digest)  # (--force) an older copy of this one is redone
        rdir = run_dir(work, job.train, settings)
        info = trained.get(job.train)
        if info is None:
            info = None if force else reusable_training(rdir, job.train, log)
            if info is None:
                if force and rdir.exists():
                    _clear_run(rdir)
                record_configs(rdir, job.train)
                what = f"{job.train.config}.yaml + {job.train.overlay}" + (
                    f" ({job.train.demos} demos)" if job.train.demos else "")
                log(f"[benchmark {i}/{len(jobs)}] training {what} -> {rdir} [{_elapsed(t0)}]")
                info = {**train(job.train, rdir, settings, progress=progress), "configs": digest}
                log(f"[benchmark {i}/{len(jobs)}] trained in {info['seconds']:.0f} s, using {info['checkpoint']} "
                    f"({info['checkpoint_kind']}) [{_elapsed(t0)}]")
                info["fresh"] = True
            trained[job.train] = info
        p = STOCHASTIC_P if job.stochastic else 0.0
        log(f"[benchmark {i}/{len(jobs)}] evaluating {job.env} {job.method}"
            f"{f' stochastic {p:g}' if p else ''}{'' if job.planner == OWN_PLANNER else f' ({job.planner} planner)'}"
            f" [{_elapsed(t0)}]")
        te = time.perf_counter()
        summary = evaluate_checkpoint(info["checkpoint"], job.env, p, settings, out_dir=eval_dir,
                                      preset=planner_preset(job.planner), progress=progress)
        entry = make_entry(job, summary, info, time.perf_counter() - te, settings,
                           entry_command(job, settings, work, out))
        atomic_write_text(row_file, json.dumps(entry, indent=2, default=_json_default) + "\n")
        log(f"[benchmark {i}/{len(jobs)}] {job.key}: success {100 * entry['success_mean']:.1f} ± "
            f"{100 * entry['success_std']:.1f} % over {entry['episodes']} episodes"
            f"{_paper_note(entry)} [{_elapsed(t0)}]")
        results[k] = entry
    return [results[k] for k in range(len(jobs))]


# ------------------------------------------------------------------ row cache
def settings_tag(settings: dict) -> str:
    """Short hash of a row's evaluation settings (names the copy of a row set aside)."""
    return hashlib.sha1(json.dumps(settings, sort_keys=True, default=str).encode()).hexdigest()[:8]


def _row_tag(settings, configs: str | None) -> str:
    """The tag of a row set aside: its settings' hash, and the digest of the configs it was trained from."""
    return f"{settings_tag(settings)}-{configs}" if configs else settings_tag(settings)


def _is_row(entry, settings: dict, configs: str) -> bool:
    """entry is a finished row with these settings, trained from configs of this digest (a row from
    before rows recorded the digest is taken as it is)."""
    return isinstance(entry, dict) and entry.get("settings") == settings and entry.get("configs", configs) == configs


def _row_paths(work: Path, job: Job, tag: str = "") -> tuple[Path, Path]:
    """The job's row file and episodes folder under work (``<key>@<tag>``: a copy set aside)."""
    name = f"{job.key}@{tag}" if tag else job.key
    return Path(work) / "rows" / job.table / f"{name}.json", Path(work) / "eval" / job.table / name


def _move(src: Path, dst: Path) -> None:
    import shutil

    if not src.exists():
        return
    if dst.is_dir():
        shutil.rmtree(dst)
    dst.parent.mkdir(parents=True, exist_ok=True)
    src.replace(dst)


def set_aside(work: Path, job: Job, new: dict, configs: str) -> None:
    """Move the job's cached row and its episodes to ``<key>@<tag>`` (the tag of the settings it was
    evaluated with and the configs' digest it was trained from) unless they are the ``new`` settings
    and digest (--force redoes those in place), so evaluating the row otherwise does not overwrite
    them. The tables merge only ``<key>.json``, the row's most recent settings; asking for the
    set-aside settings again brings that row back (cached_row)."""
    row_file, eval_dir = _row_paths(work, job)
    entry = _read_json(row_file)
    if not isinstance(entry, dict) or _is_row(entry, new, configs):
        return
    tag = _row_tag(entry.get("settings"), entry.get("configs"))
    aside_file, aside_dir = _row_paths(work, job, tag)
    _move(eval_dir, aside_dir)
    _move(row_file, aside_file)  # last: an interrupted move leaves the row where it is found


def drop_aside(work: Path, job: Job, settings: dict, configs: str) -> None:
    """Remove the copy of the job's row set aside with these settings and configs (about to be evaluated anew)."""
    import shutil

    aside_file, aside_dir = _row_paths(work, job, _row_tag(settings, configs))
    aside_file.unlink(missing_ok=True)
    shutil.rmtree(aside_dir, ignore_errors=True)


def find_row(work: Path, job: Job, want: dict, configs: str) -> tuple[dict | None, str | None]:
    """The job's finished entry evaluated with settings ``want`` from a training of configs with this
    digest, and the tag it is kept under ("": the current row; else a copy set aside), or (None, None).
    Moves nothing."""
    # the last tag: a row set aside before rows recorded the configs' digest
    for tag in ("", _row_tag(want, configs), _row_tag(want, None)):
        entry = _read_json(_row_paths(work, job, tag)[0])
        if _is_row(entry, want, configs):
            return entry, tag
    return None, None


def cached_row(work: Path, job: Job, want: dict, configs: str) -> dict | None:
    """The job's finished entry evaluated with settings ``want`` from a training of configs with this
    digest: the current row, or one set aside by an evaluation with other settings or configs
    (swapped back in as the current row); None when neither."""
    entry, tag = find_row(work, job, want, configs)
    if not tag:
        return entry
    row_file, eval_dir = _row_paths(work, job)
    aside_file, aside_dir = _row_paths(work, job, tag)
    set_aside(work, job, want, configs)
    _move(aside_dir, eval_dir)
    _move(aside_file, row_file)
    return entry


# ------------------------------------------------------------------ --jobs N
def training_groups(jobs: list[Job]) -> list[tuple[TrainSpec, list[Job]]]:
    """The jobs grouped by the training they share, in order of first appearance."""
    groups: dict[TrainSpec, list[Job]] = {}
    for job in jobs:
        groups.setdefault(job.train, []).append(job)
    return list(groups.items())


def group_argv(args: argparse.Namespace, settings: Settings, spec: TrainSpec, jobs: list[Job]) -> list[str]:
    """`adaptformer benchmark` arguments that run exactly one training group (its rows, one method)."""
    argv = ["--table", args.table]
    if args.table == "demos":
        argv += ["--demos", str(spec.demos)]
    else:
        argv += ["--rows", *dict.fromkeys(j.env for j in jobs)]
    argv += ["--methods", spec.method, *settings_args(settings, args.work, args.out), "--no-progress"]
    argv += ["--planners", *dict.fromkeys(j.planner for j in jobs)]
    if args.force:
        argv.append("--force")
    return argv


def _group_name(spec: TrainSpec) -> str:
    return f"{spec.config}__{spec.method}" + (f"__demos{spec.demos}" if spec.demos else "")


def run_parallel(args: argparse.Namespace, groups, work: Path, settings: Settings,
                 log=None) -> tuple[list[dict], list[str]]:
    """Run each training group as its own `adaptformer benchmark` process, args.jobs at a time; returns
    the finished entries (read back from the row cache) in job order and one line per failed group
    (its last log line), reported after the others finished."""
    import os
    import signal

    log = log or _log
    work = Path(work)
    (work / "logs").mkdir(parents=True, exist_ok=True)
    env = dict(os.environ)
    if "OMP_NUM_THREADS" not in env:
        env["OMP_NUM_THREADS"] = str(max(1, (os.cpu_count() or 1) // args.jobs))
    t0 = time.perf_counter()
    pending = list(groups)
    running: dict[subprocess.Popen, tuple[str, Path, float, object]] = {}
    failed: list[str] = []
    n, started = len(groups), 0
    try:
        while pending or running:
            while pending and len(running) < args.jobs:
                spec, jobs = pending.pop(0)
                name = _group_name(spec)
                path = work / "logs" / f"{name}.log"
                f = open(path, "ab")
                cmd = [sys.executable, "-m", "adaptformer.cli", "benchmark", *group_argv(args, settings, spec, jobs)]
                f.write(f"$ adaptformer benchmark {shlex.join(cmd[4:])}\n".encode())
                f.flush()
                proc = subprocess.Popen(cmd, stdout=f, stderr=subprocess.STDOUT, env=env)
                running[proc] = (name, path, time.perf_counter(), f)
                started += 1
                log(f"[benchmark {started}/{n}] started {name} "
                    f"({len(jobs)} rows, {env['OMP_NUM_THREADS']} threads, log {path}) [{_elapsed(t0)}]")
            time.sleep(0.5)
            for proc in [p for p in running if p.poll() is not None]:
                name, path, ts, f = running.pop(proc)
                f.close()
                took = _dur(time.perf_counter() - ts)
                if proc.returncode:
                    tail = _last_line(path)
                    failed.append(f"{name}: {tail}" if ".log" in tail else f"{name}: {tail} (log {path})")
                    log(f"[benchmark] {name} FAILED after {took}: {tail} (log {path}) [{_elapsed(t0)}]")
                else:
                    log(f"[benchmark] {name} finished in {took} [{_elapsed(t0)}]")
    except KeyboardInterrupt:
        # each child stops its fit subprocess (train() terminates it) on SIGTERM; finished rows stay cached
        for proc in running:
            proc.send_signal(signal.SIGTERM)
        for proc, (_, _, _, f) in running.items():
            try:
                proc.wait(timeout=60)
            except subprocess.TimeoutExpired:
                proc.kill()
            f.close()
        raise
    entries = []
    for _, jobs in groups:
        for job in jobs:
            e = _read_json(_row_paths(work, job)[0])
            if _is_row(e, job_settings(settings, job), job.train.digest()):
                entries.append(e)
    return entries, failed


def _last_line(path: Path) -> str:
    try:
        lines = [ln for ln in Path(path).read_text(errors="replace").splitlines() if ln.strip()]
    except OSError:
        return "no log"
    return lines[-1][-300:].removeprefix("adaptformer: error: ") if lines else "no output"


def _entry_id(e: dict) -> tuple:
    return e["env"], e["method"], bool(e["stochastic"]), e.get("demos"), e.get("planner", OWN_PLANNER)


def _table_order(table: str, e: dict) -> tuple:
    methods = valid_methods(table)
    m = methods.index(e["method"]) if e["method"] in methods else len(methods)
    if table == "demos":
        return e.get("demos") or 0, m
    rows = valid_rows(table)
    r = rows.index(e["env"]) if e["env"] in rows else len(rows)
    order = ("paper", "extended", OWN_PLANNER)
    planner = e.get("planner", OWN_PLANNER)
    return bool(e["stochastic"]), r, order.index(planner) if planner in order else len(order), m


_OUTPUT_JSON = {"1": "table1.json", "2": "table2.json", "demos": "demos_vs_success.json"}


def read_output_rows(table: str, out: Path) -> list[dict]:
    """The rows of the table already written under out ([] when there is none). A file there that is
    not such a table is a BenchmarkError: writing the table would lose the rows it holds."""
    path = Path(out) / _OUTPUT_JSON[table]
    if not path.exists():
        return []
    try:
        payload = json.loads(path.read_text())
        problem = None if isinstance(payload, dict) and isinstance(payload.get("rows"), list) else "no list of rows"
    except (OSError, ValueError) as e:
        problem = str(e).splitlines()[0] if str(e) else type(e).__name__
    if problem:
        raise BenchmarkError(
            f"{path} is not a readable table ({problem}) and writing the new one would lose its rows: "
            f"restore it (git checkout -- {path}) or move it away, or write elsewhere with --out"
        )
    return payload["rows"]


def with_cached_rows(table: str, entries: list[dict], work: Path, out: Path | None = None) -> list[dict]:
    """This run's entries plus every other finished row of the table cached under work (rows run by
    earlier invocations, e.g. with other --rows or settings), then the rows of the table already
    written under out that neither has (a checkout's committed results, when work is empty), in
    table order: the written table is the union of what was run, each entry carrying its own command
    and settings, and rerunning some rows never drops the others."""
    have = {_entry_id(e) for e in entries}
    merged = list(entries)
    files = sorted(f for f in (Path(work) / "rows" / table).glob("*.json") if "@" not in f.name)
    cached = [_read_json(f) for f in files]  # <key>@<tag>.json: rows set aside (other settings)
    written = read_output_rows(table, Path(out)) if out is not None else []
    for e in cached + written:
        if not isinstance(e, dict) or not {"env", "method", "stochastic"} <= set(e):
            continue
        if _entry_id(e) not in have:
            have.add(_entry_id(e))
            merged.append(e)
    return sorted(merged, key=lambda e: _table_order(table, e))


def _clear_run(rdir: Path) -> None:
    import shutil

    for sub in ("checkpoints", "logs"):
        shutil.rmtree(rdir / sub, ignore_errors=True)
    for f in ("train.json", "fit.log", "configs.json"):
        (rdir / f).unlink(missing_ok=True)


def _log(msg: str) -> None:
    print(msg, flush=True)


def _paper_note(entry) -> str:
    return "" if entry.get("paper") is None else f" (paper {100 * entry['paper']:.0f} %)"


def _json_default(o):
    try:
        import numpy as np

        if isinstance(o, np.generic):
            return o.item()
    except ImportError:
        pass
    return str(o)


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
        "train_config": str(job.train.row_config),
        "overlay": str(job.train.overlay),
        "demos": job.train.demos,
        "checkpoint": info.get("checkpoint"),
        "checkpoint_kind": info.get("checkpoint_kind"),
        "goal_source": summary.get("goal_source"),
        "protocol": protocol_used(job.env, settings),
        "settings": job_settings(settings, job),
        "planner": job.planner,
    })
    if info.get("configs"):
        entry["configs"] = info["configs"]  # the digest of the configs' text it was trained from
    return entry


def protocol_used(env: str, settings: Settings) -> dict:
    from adaptformer.envs import ENV_INFO
    from adaptformer.evaluation.protocol import MAP_PROTOCOLS

    proto = ENV_INFO[env].protocol
    if proto in MAP_PROTOCOLS:
        maps, starts = MAP_PROTOCOLS[proto]
        return {"kind": proto, "maps": settings.episodes or maps, "starts": settings.starts or starts,
                "paper": "150 runs" if proto == "runs" else "50 maps x 5 starts, mean and std over maps"}
    return {"kind": proto, "seeds": settings.seeds or 3, "episodes_per_seed": settings.episodes or 50,
            "paper": "3 seeds x 50 initialisations, mean and std over seeds"}


# ------------------------------------------------------------------ tables
def _pct(x, std=None) -> str:
    if x is None or x != x:
        return "-"
    return f"{100 * x:.0f}" + ("" if std is None or std != std else f" ± {100 * std:.0f}") + " %"


def _cell(e: dict | None) -> str:
    if e is None:
        return "not run"
    ref = paper.paper_value(e["env"], e["method"], e["stochastic"])
    paper_s = "-" if ref is None else _pct(ref["mean"], ref["std"])
    return f"{_pct(e['success_mean'], e['success_std'])} (paper {paper_s})"


def _md_header(title: str, command: str, note: str) -> list[str]:
    return [f"# {title}", "", f"Written by: `{command}`", "", note, ""]


def _commands_section(entries: list[dict]) -> list[str]:
    """Each entry's own command (rerunning it reproduces that row alone), with its wall times."""
    lines = ["", "Commands (training time is of the shared training of the row's config and method):", ""]
    for e in entries:
        setting = " stochastic" if e.get("stochastic") else ""
        demos = f" {e['demos']} demos" if e.get("demos") else ""
        lines.append(f"- {e['env']} {e['method']}{setting}{demos}: `{e['command']}` "
                     f"(train {_dur(e.get('train_seconds'))}, eval {_dur(e.get('eval_seconds'))})")
    if entries:
        lines += ["", _totals(entries)]
    return lines


def _totals(entries: list[dict]) -> str:
    """Summed wall times: each training once (rows of one config and method share it), every evaluation."""
    trainings = {}
    for e in entries:
        key = str(Path(e["checkpoint"]).parent.parent) if e.get("checkpoint") else (e["env"], e["method"])
        trainings[key] = e.get("train_seconds") or 0.0
    evals = sum(e.get("eval_seconds") or 0.0 for e in entries)
    return (f"Totals: {len(trainings)} trainings, {_hours(sum(trainings.values()))} of training; "
            f"{len(entries)} evaluations, {_hours(evals)} of evaluation (wall times as recorded, each "
            f"with the other jobs that shared the cores then).")


def _hours(seconds: float) -> str:
    minutes = int(round(seconds / 60))
    return f"{minutes // 60} h {minutes % 60:02d} min"


def _dur(seconds) -> str:
    if seconds is None:
        return "-"
    seconds = int(round(seconds))
    return f"{seconds // 60} min {seconds % 60:02d} s" if seconds >= 60 else f"{seconds} s"


def table1_markdown(entries: list[dict], command: str) -> str:
    methods = [m for m in METHODS if any(e["method"] == m for e in entries)]
    by = {(e["env"], e["method"], e["stochastic"], e.get("planner", OWN_PLANNER)): e for e in entries}
    lines = _md_header(
        "Table 1: success rate, ours beside the paper's",
        command,
        "Each cell: our success (mean ± std over maps for trajectory rows, over seeds for instruction rows) "
        "and, in brackets, the paper's. Stochastic rows: 20% of the chosen left/right actions replaced by a "
        "uniform pick of the six actions, same checkpoint. `planner`: the planner every method of the row "
        "was evaluated with (paper: Algorithm 2 and no plug-in; extended: every planner plug-in; config: "
        "each checkpoint's own). `episodes` is what this run used (the paper: 50 maps x 5 starts, or 3 "
        "seeds x 50 initialisations).")
    labels = "/".join(paper.METHOD_LABELS[m] for m in methods)
    head = ("| env | setting | planner | " + " | ".join(paper.METHOD_LABELS[m] for m in methods)
            + f" | episodes | SPL ({labels}) | length / optimum | stall rate |")
    lines += [head, "|" + "---|" * (len(methods) + 7)]
    keys = list(dict.fromkeys((e["env"], e["stochastic"], e.get("planner", OWN_PLANNER)) for e in entries))
    for env, st, planner in keys:
        row = [by.get((env, m, st, planner)) for m in methods]
        eps = sorted({str(e["episodes"]) for e in row if e})
        spl, ratio, stall = ("/".join(_num(e.get(k)) if e else "-" for e in row)
                             for k in ("spl", "length_over_optimal", "stall_rate"))
        lines.append(f"| {env} | {'stochastic 0.2' if st else 'deterministic'} | {planner} | "
                     + " | ".join(_cell(e) for e in row) + f" | {', '.join(eps)} | {spl} | {ratio} | {stall} |")
    lines += ["", _settings_note(entries), *_commands_section(entries)]
    return "\n".join(lines) + "\n"


def _num(x) -> str:
    return "-" if x is None or x != x else f"{x:.2f}"


def _settings_note(entries) -> str:
    if not entries:
        return ""
    parts = []
    for s in (e.get("settings", {}) for e in entries):
        part = f"epochs {s.get('epochs') or 'of the config'}"
        if s.get("overrides"):
            part += ", overrides " + " ".join(s["overrides"])
        if s.get("val_maps"):
            part += f", {s['val_maps']} validation maps"
        if part not in parts:
            parts.append(part)
    lengths = [f"{e['env']}/{e['method']}{'/stoch' if e['stochastic'] else ''}"
               f"{'' if e.get('planner', OWN_PLANNER) == OWN_PLANNER else '/' + e['planner']}: "
               f"{_num(e.get('mean_length_success'))} vs {_num(e.get('mean_optimal_success'))}"
               for e in entries if e.get("mean_length_success") == e.get("mean_length_success")
               and e.get("mean_length_success") is not None]
    out = "Settings: " + "; ".join(parts) + ". Checkpoints: best by val/success where saved, else last."
    if lengths:
        out += "\n\nMean successful episode length vs the BFS optimum on the same maps: " + "; ".join(lengths) + "."
    return out


def _epochs(e: dict) -> str:
    """The training's epoch budget: --epochs where given, else the row config's trainer.max_epochs."""
    given = (e.get("settings") or {}).get("epochs")
    if given:
        return str(given)
    config = ROW_CONFIG.get(e["env"])
    if config is None:
        return "-"
    epochs = (TrainSpec(config, e["method"]).load_row_config().get("trainer") or {}).get("max_epochs")
    return str(epochs) if epochs else "-"


def table2_markdown(entries: list[dict], command: str) -> str:
    lines = _md_header(
        "Table 2: ablations of Adaptformer, ours beside the paper's",
        command,
        "Each ablation is an overlay in configs/ablations/ on the row's config; `full` is Adaptformer "
        "itself (Table 1). Drop: full minus ablation, ours and (in brackets) the paper's.")
    lines += ["| env | ablation | success (paper) | drop vs full (paper) | episodes | epochs | SPL | stall rate |",
              "|---|---|---|---|---|---|---|---|"]
    for env in dict.fromkeys(e["env"] for e in entries):
        full = next((e for e in entries if e["env"] == env and e["method"] == "adaptformer"), None)
        for e in [x for x in entries if x["env"] == env]:
            label = "full (Adaptformer)" if e["method"] == "adaptformer" else paper.ABLATION_LABELS[e["method"]]
            drop = "-"
            if e["method"] in paper.ABLATION_LABELS:
                ref = paper.TABLE2.get(env, {}).get(e["method"])
                ours = "-" if full is None else f"{100 * (full['success_mean'] - e['success_mean']):.0f} %"
                drop = f"{ours} (paper {_pct(ref['drop'], ref['drop_std']) if ref else '-'})"
            lines.append(f"| {env} | {label} | {_cell(e)} | {drop} | {e['episodes']} | {_epochs(e)} "
                         f"| {_num(e.get('spl'))} | {_num(e.get('stall_rate'))} |")
    lines += ["", _settings_note(entries), *_commands_section(entries)]
    return "\n".join(lines) + "\n"


def demos_markdown(entries: list[dict], command: str) -> str:
    lines = _md_header(
        f"Figure 3: success vs number of training demonstrations ({DEMOS_ROW})",
        command,
        "Mean ± std over maps. The paper gives no points for this figure, only that success grows steeply "
        "up to 500 demonstrations and then saturates, with Adaptformer above LEAP and with a smaller spread.")
    methods = list(dict.fromkeys(e["method"] for e in entries))
    lines += ["| demos | " + " | ".join(paper.METHOD_LABELS[m] for m in methods) + " |",
              "|---|" + "---|" * len(methods)]
    by = {(e["demos"], e["method"]): e for e in entries}
    for n in dict.fromkeys(e["demos"] for e in entries):
        lines.append(f"| {n} | " + " | ".join(
            _pct(by[(n, m)]["success_mean"], by[(n, m)]["success_std"]) if (n, m) in by else "not run"
            for m in methods) + " |")
    lines += _commands_section(entries)
    return "\n".join(lines) + "\n"


def plot_demos(entries: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, ax = plt.subplots(figsize=(5, 3.5))
    for m in dict.fromkeys(e["method"] for e in entries):
        pts = sorted((e["demos"], e["success_mean"], e["success_std"]) for e in entries if e["method"] == m)
        x, y, s = (np.array(v, dtype=float) for v in zip(*pts))
        ax.plot(x, 100 * y, marker="o", label=paper.METHOD_LABELS[m])
        ax.fill_between(x, 100 * np.clip(y - s, 0, 1), 100 * np.clip(y + s, 0, 1), alpha=0.2)
    ax.set_xscale("log")
    ticks = sorted({e["demos"] for e in entries})
    ax.set_xticks(ticks, [str(t) for t in ticks])  # the run counts themselves, not 2x10^2 labels
    ax.xaxis.set_minor_locator(matplotlib.ticker.NullLocator())
    ax.set_xlabel("training demonstrations")
    ax.set_ylabel(f"success on {DEMOS_ROW} (%)")
    ax.set_ylim(0, 100)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    _save_fig(fig, path)
    plt.close(fig)


def _save_fig(fig, path: Path) -> None:
    import os
    import tempfile

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    from adaptformer.evaluation.report import _umask_mode

    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=path.suffix, dir=path.parent)
    os.fchmod(fd, _umask_mode())
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=120)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_outputs(table: str, entries: list[dict], out: Path, command: str) -> list[Path]:
    out = Path(out)
    payload = json.dumps({"rows": entries, "command": command}, indent=2, default=_json_default) + "\n"
    if table == "1":
        paths = [out / _OUTPUT_JSON[table], out / "table1.md"]
        md = table1_markdown(entries, command)
    elif table == "2":
        paths = [out / _OUTPUT_JSON[table], out / "table2.md"]
        md = table2_markdown(entries, command)
    else:
        paths = [out / _OUTPUT_JSON[table], out / "demos_vs_success.md"]
        md = demos_markdown(entries, command)
    atomic_write_text(paths[0], payload)
    atomic_write_text(paths[1], md)
    if table == "demos":
        paths.append(out / "demos_vs_success.png")
        plot_demos(entries, paths[-1])
    return paths


# ------------------------------------------------------------------ CLI
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="adaptformer benchmark", description=DESCRIPTION)
    p.add_argument("--table", choices=TABLES, default="1", help="what to reproduce (default 1)")
    p.add_argument("--rows", nargs="+", default=None, metavar="ROW",
                   help=f"rows to run (Table 1: {', '.join(TABLE1_ROWS)}; Table 2: {', '.join(TABLE2_ROWS)})")
    p.add_argument("--methods", nargs="+", default=None, metavar="M",
                   help=f"methods (Table 1: {', '.join(METHODS)}; Table 2: adaptformer {' '.join(ABLATIONS)}; "
                        f"demos: {' '.join(DEMOS_METHODS)})")
    p.add_argument("--demos", nargs="+", type=int, default=list(DEFAULT_DEMOS), metavar="N",
                   help="--table demos: numbers of training demonstrations (default 50 100 250 500 1000)")
    p.add_argument("--episodes", type=int, default=None, metavar="N",
                   help="trajectory rows: maps (default 50); instruction rows: initialisations per seed (default 50)")
    p.add_argument("--starts", type=int, default=None, metavar="K", help="start positions per map (default 5)")
    p.add_argument("--seeds", type=int, default=None, metavar="S", help="seed blocks of instruction rows (default 3)")
    p.add_argument("--epochs", type=int, default=None, metavar="E", help="trainer.max_epochs (default: the config's)")
    p.add_argument("--val-maps", type=int, default=None, metavar="N",
                   help="validation maps of the checkpoint-selecting rollouts (default: the config's, 10)")
    p.add_argument("--override", action="append", default=[], metavar="KEY=VALUE",
                   help="extra fit option, e.g. model.d_model=32 (repeatable; changes the training cache key)")
    p.add_argument("--planner", action="append", default=[], metavar="KEY=VALUE",
                   help="planner setting at evaluation, e.g. iterations=2 or plugins.warm_start={} (repeatable; "
                        "trainings are reused)")
    p.add_argument("--planners", nargs="+", default=[OWN_PLANNER], metavar="NAME",
                   help="evaluate each row with each of these planners: config (the checkpoint's own, default) "
                        "or a preset of configs/planners/ (paper: Algorithm 2 and no plug-in; extended: every "
                        "planner plug-in), as separate rows")
    p.add_argument("--batch-envs", type=int, default=50, help="episodes planned together in one batch")
    p.add_argument("--jobs", type=int, default=1, metavar="N",
                   help="trainings run side by side, each with its rows' evaluations, in its own process "
                        "(threads: cores / N each unless OMP_NUM_THREADS is set; logs under --work/logs/)")
    p.add_argument("--out", default="results", help="folder of the tables and plots (default results)")
    p.add_argument("--work", default="runs/benchmark", help="training runs and cached rows (default runs/benchmark)")
    p.add_argument("--force", action="store_true", help="retrain and re-evaluate even when cached")
    p.add_argument("--dry-run", action="store_true", help="print the planned trainings and evaluations, run nothing")
    p.add_argument("--no-progress", action="store_true", help="no inner progress bars (phase lines only)")
    g = p.add_argument_group("--table landscape")
    g.add_argument("--ckpt", default=None, help="checkpoint to draw (default: train/reuse the row's Adaptformer)")
    g.add_argument("--map-seed", type=int, default=None, help="map seed (default: the first evaluation map)")
    return p


def _raise_interrupt(signum, frame):
    raise KeyboardInterrupt


def benchmark_main(argv: list[str]) -> list[dict]:
    """Run `adaptformer benchmark`. SIGTERM stops it like Ctrl-C: the running fit is stopped after its
    batch (its last.ckpt resumes it), --jobs children are stopped too, finished rows stay cached."""
    import signal

    if threading.current_thread() is not threading.main_thread():
        return _benchmark_main(argv)
    old = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        return _benchmark_main(argv)
    finally:
        signal.signal(signal.SIGTERM, old)


def _benchmark_main(argv: list[str]) -> list[dict]:
    args = build_parser().parse_args(argv)
    for flag in ("episodes", "starts", "seeds", "epochs", "batch_envs", "val_maps", "jobs"):
        v = getattr(args, flag)
        if v is not None and v < 1:
            raise BenchmarkError(f"--{flag.replace('_', '-')} must be >= 1, got {v}")
    settings = Settings(episodes=args.episodes, starts=args.starts, seeds=args.seeds, epochs=args.epochs,
                        overrides=tuple(parse_overrides(args.override)), batch_envs=args.batch_envs,
                        val_maps=args.val_maps, planner=tuple(args.planner))
    if settings.planner:
        from adaptformer.planner.config import parse_overrides as parse_planner_overrides

        parse_planner_overrides(list(settings.planner))  # a bad key or value fails here, before any training
    command = "adaptformer benchmark " + shlex.join(argv) if argv else "adaptformer benchmark"
    command = command.strip()
    if args.table == "landscape":
        from adaptformer.evaluation.landscape import landscape_main

        return landscape_main(args, settings, command)
    jobs = plan_jobs(args.table, args.rows, args.methods, args.demos, args.planners)
    read_output_rows(args.table, Path(args.out))  # an unreadable table there fails now, not after the runs
    if args.dry_run:  # moves and writes nothing: says what a run would reuse
        groups, n_train, n_eval = training_groups(jobs), 0, 0
        work = Path(args.work)
        for spec, group in groups:  # in the order run_jobs runs them
            digest = spec.digest()
            found = [(None, None) if args.force else find_row(work, j, job_settings(settings, j), digest)
                     for j in group]
            todo = sum(entry is None for entry, _ in found)
            rdir = run_dir(work, spec, settings)
            trains, plan = training_plan(rdir, spec, args.force) if todo else (
                False, " (not needed: its rows are cached)")
            n_train += trains
            n_eval += todo
            print(f"train {spec.row_config} + {spec.overlay}"
                  f"{f' (demos {spec.demos})' if spec.demos else ''} -> {rdir}{plan}")
            for j, (entry, tag) in zip(group, found):
                note = "" if entry is None else (
                    " (cached)" if not tag else f" (cached as {j.key}@{tag}.json: brought back)")
                print(f"  evaluate {j.key} -> {_row_paths(work, j)[0]}{note}")
        print(f"{len(groups)} trainings ({n_train} to run), {len(jobs)} evaluations ({n_eval} to run); "
              f"outputs under {args.out}")
        return []
    groups, failed = training_groups(jobs), []
    if args.jobs > 1 and len(groups) > 1:
        entries, failed = run_parallel(args, groups, Path(args.work), settings)
    else:
        entries = run_jobs(jobs, Path(args.work), settings, out=args.out, force=args.force,
                           progress=not args.no_progress)
    entries = with_cached_rows(args.table, entries, Path(args.work), Path(args.out))
    paths = write_outputs(args.table, entries, Path(args.out), command)
    if failed:  # the rows that did finish are written above
        raise BenchmarkError(f"{len(failed)} of {len(groups)} trainings failed: " + "; ".join(failed))
    print(Path(paths[1]).read_text(), end="")
    print("wrote " + ", ".join(map(str, paths)))
    return entries
