"""Shared tiny-config fixtures: one small demonstration dataset per test session, tiny models and configs."""

from __future__ import annotations

import os
import sys
import threading
from pathlib import Path

import lightning.pytorch  # noqa: F401  (its log handler binds stderr now, not the stream of a test's capsys,
import pytest               # which is closed after that test: "I/O operation on closed file" in later ones)
import yaml

ENV = "GoToLocalS8N7"
EPISODES = 12
PYTHON = sys.executable

TINY_MODEL = {"d_model": 32, "n_layers": 1, "n_heads": 2, "masked_copies": 2, "max_goals": 2,
              "planner": {"iterations": 1, "n_samples": 1}}
TINY_PLUGINS = {"goal_augmentation": {}, "discriminator": {"lambda2": 0.1, "hidden": 32}, "entropy": {"beta": 1.0}}


# A test still running after this many seconds is hung (the slowest takes about 25 s on 2 cores):
# pytest's faulthandler_timeout (pyproject.toml, half of this) has printed every thread's stack by
# then, and the run ends with exit code 3 instead of waiting for CI's own time limit.
TEST_TIME_LIMIT = float(os.environ.get("ADAPTFORMER_TEST_TIME_LIMIT", 600))


def _abort(nodeid: str, config) -> None:
    try:
        capman = config.pluginmanager.getplugin("capturemanager")
        if capman is not None:
            capman.suspend_global_capture(in_=True)
        print(f"\n{nodeid} ran past {TEST_TIME_LIMIT:.0f} s (ADAPTFORMER_TEST_TIME_LIMIT): hung; "
              f"ending the test run (the stacks printed above show where)", file=sys.stderr, flush=True)
    finally:
        os._exit(3)


@pytest.fixture(autouse=True)
def _time_limit(request):
    timer = threading.Timer(TEST_TIME_LIMIT, _abort, args=(request.node.nodeid, request.config))
    timer.daemon = True
    timer.start()
    yield
    timer.cancel()


def live_processes() -> dict[int, int]:
    """pid -> parent pid of every process on this machine that has not exited (Linux /proc)."""
    out = {}
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
        except OSError:  # exited meanwhile
            continue
        state, ppid = stat[stat.rindex(")") + 2:].split()[:2]
        if state != "Z":
            out[int(d.name)] = int(ppid)
    return out


@pytest.fixture(scope="session")
def data_root(tmp_path_factory) -> Path:
    """A session-wide dataset root holding 12 bot demonstrations of GoToLocalS8N7; ADAPTFORMER_DATA points there."""
    from adaptformer.data.demos import ensure_dataset

    root = tmp_path_factory.mktemp("datasets")
    old = os.environ.get("ADAPTFORMER_DATA")
    os.environ["ADAPTFORMER_DATA"] = str(root)
    ensure_dataset(ENV, EPISODES, "bot", 0, root, workers=1, progress=False)
    yield root
    if old is None:
        os.environ.pop("ADAPTFORMER_DATA", None)
    else:
        os.environ["ADAPTFORMER_DATA"] = old


def tiny_config(run_dir: Path, data_root: Path, *, plugins=None, model=None, data=None, trainer=None,
                callbacks=None, logger=True) -> dict:
    """A fit config for the real CLI: d_model 32, 1 layer, 2 heads, 4 batches of 8 windows, 1 epoch."""
    cfg = {
        "seed_everything": 0,
        "trainer": {
            "max_epochs": 1, "accelerator": "cpu", "devices": 1, "limit_train_batches": 4, "limit_val_batches": 1,
            "num_sanity_val_steps": 0, "enable_progress_bar": False, "enable_model_summary": False,
            "log_every_n_steps": 1, "default_root_dir": str(run_dir),
            "logger": ({"class_path": "lightning.pytorch.loggers.CSVLogger",
                        "init_args": {"save_dir": str(run_dir), "name": "tiny"}} if logger else False),
            "callbacks": list(callbacks or []),
        },
        "model": {**TINY_MODEL, "plugins": dict(TINY_PLUGINS if plugins is None else plugins), **(model or {})},
        "data": {"env": ENV, "episodes": EPISODES, "horizon": 4, "batch_size": 8, "data_root": str(data_root),
                 **(data or {})},
    }
    cfg["trainer"].update(trainer or {})
    return cfg


def write_config(path: Path, cfg: dict) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(cfg, sort_keys=False))
    return path


def checkpoint_callback(dirpath: Path, **kw) -> dict:
    return {"class_path": "lightning.pytorch.callbacks.ModelCheckpoint",
            "init_args": {"dirpath": str(dirpath), "save_last": True, **kw}}


def make_module(plugins=None, **kw):
    from adaptformer.training.module import AdaptformerModule

    args = {"grid_size": 8, "horizon": 4, **TINY_MODEL, "plugins": dict(TINY_PLUGINS if plugins is None else plugins)}
    args.update(kw)
    return AdaptformerModule(**args)


def make_datamodule(data_root: Path, **kw):
    from adaptformer.data.datamodule import AdaptformerDataModule

    args = {"env": ENV, "episodes": EPISODES, "horizon": 4, "batch_size": 8, "data_root": str(data_root)}
    args.update(kw)
    dm = AdaptformerDataModule(**args)
    dm.setup("fit")
    return dm


def make_trainer(**kw):
    import lightning.pytorch as pl

    args = dict(max_epochs=1, accelerator="cpu", devices=1, limit_train_batches=3, limit_val_batches=1,
                num_sanity_val_steps=0, logger=False, enable_checkpointing=False, enable_progress_bar=False,
                enable_model_summary=False)
    args.update(kw)
    return pl.Trainer(**args)


def fixed_batch(dm, n: int = 8) -> dict:
    return dm.train_set.batch(list(range(n)))


def run_cli(argv, capsys):
    """`adaptformer ARGV` in this process: (exit code, stdout, stderr)."""
    from adaptformer.cli import main

    old_argv = sys.argv
    sys.argv = ["adaptformer"]  # as from the console script (LightningCLI warns about pytest's own argv)
    code = 0
    try:
        main(argv)
    except SystemExit as e:
        code = e.code if isinstance(e.code, int) else 1
    finally:
        sys.argv = old_argv
    out = capsys.readouterr()
    return code, out.out, out.err
