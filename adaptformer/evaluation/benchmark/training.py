"""One training of the benchmark: `adaptformer fit` in a subprocess with the row config, the method
overlay, the --profile overlay where one is given, and a generated overlay that puts every output
under its run folder, and the rules that reuse, resume or set aside a run folder (tied to the
configs' text through configs.json)."""

from __future__ import annotations

import json
import shlex
import subprocess
import sys
import threading
import time
from pathlib import Path

from adaptformer.configs import shown
from adaptformer.evaluation.benchmark.cache import read_json as _read_json
from adaptformer.evaluation.benchmark.jobs import BenchmarkError, Settings, TrainSpec, _override_args, config_demos
from adaptformer.evaluation.report import atomic_write_text, code_version


def log_line(msg: str) -> None:
    print(msg, flush=True)


def run_dir(work: Path, spec: TrainSpec, settings: Settings) -> Path:
    """train/<config>__<method>[__demos<N>][__<settings tag>]; a --demos count equal to the row
    config's own data.episodes is that config's plain training (Figure 3 reuses the Table 1 run)."""
    name = f"{spec.config}__{spec.method}"
    if spec.demos and spec.demos != config_demos(spec):
        name += f"__demos{spec.demos}"
    if spec.seed is not None:
        name += f"__seed{spec.seed}"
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
    last = resume_checkpoint(rdir)
    if last.exists():
        return last, "last"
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
    args = ["fit"]
    for path in (*spec.configs, overlay):  # row config, method overlay, --profile (if any), run folder
        args += ["--config", shown(path) if path != overlay else str(path)]
    if settings.epochs is not None:
        args += ["--trainer.max_epochs", str(settings.epochs)]
    if spec.demos:
        args += ["--data.episodes", str(spec.demos)]
    if spec.seed is not None:
        args += ["--seed_everything", str(spec.seed)]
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
            "fit_command": "adaptformer " + shlex.join(args), "code": code_version()}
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
    """The checkpoint an interrupted fit in rdir resumes from (train resumes when it exists): the
    newest of its last.ckpt and last-vN.ckpt."""
    from adaptformer.training.interrupt import newest_last_checkpoint

    ck = Path(rdir) / "checkpoints"
    return newest_last_checkpoint(ck) or ck / "last.ckpt"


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
        (log or log_line)(f"[benchmark] {' or '.join(shown(p) for p in spec.configs)} changed since {rdir} "
                          f"was trained: moved it to {aside}, training again")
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
        made = {"digest": spec.digest(), "row_config": shown(spec.row_config), "overlay": shown(spec.overlay)}
        if spec.profile is not None:
            made["profile"] = shown(spec.profile)
        atomic_write_text(rdir / "configs.json", json.dumps(made) + "\n")


def clear_run(rdir: Path) -> None:
    """Remove what a fit wrote in rdir (--force trains it again from nothing)."""
    import shutil

    for sub in ("checkpoints", "logs"):
        shutil.rmtree(rdir / sub, ignore_errors=True)
    for f in ("train.json", "fit.log", "configs.json"):
        (rdir / f).unlink(missing_ok=True)
