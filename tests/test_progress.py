"""Progress of a fit whose output is not a terminal: one line per epoch instead of the bar."""

from __future__ import annotations

import io
import os
import re
import subprocess
from pathlib import Path

import pytest

from conftest import PYTHON, make_datamodule, make_module, make_trainer, tiny_config, write_config

REPO = Path(__file__).resolve().parents[1]
LINE = re.compile(r"^epoch (\d+)/(\d+): (\d+) batches, train/loss [-\d.e+]+, train/nll [-\d.e+]+(.*), elapsed [\d.]+ s$")
ROLLOUTS = {"class_path": "adaptformer.training.planner_callback.PlannerCallback",
            "init_args": {"env_ids": ["GoToLocalS8N7G2"], "n_maps": 1, "every_n_epochs": 2, "max_steps": 5}}


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def _epoch_lines(text: str) -> list[re.Match]:
    return [m for m in map(LINE.match, text.splitlines()) if m]


@pytest.mark.parametrize("bar", [True, False])
def test_a_fit_into_a_file_prints_one_line_per_epoch_and_no_bar(data_root, tmp_path, bar):
    """`adaptformer fit > log`: stdout is not a terminal, so each epoch is one line there (its batches,
    train/loss, train/nll, val/nll, val/success in the epochs the rollouts ran, the seconds since the
    start) and Lightning's bar is left out; the same with --trainer.enable_progress_bar false."""
    cfg = tiny_config(tmp_path / "run", data_root, callbacks=[ROLLOUTS], logger=False,
                      trainer={"max_epochs": 3, "limit_train_batches": 3, "enable_checkpointing": False,
                               "enable_progress_bar": bar})
    path = write_config(tmp_path / "cfg.yaml", cfg)
    proc = subprocess.run([PYTHON, "-c", "from adaptformer.cli import main; main()", "fit", "--config", str(path)],
                          capture_output=True, text=True, timeout=300, cwd=REPO,
                          env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert proc.returncode == 0, proc.stderr[-3000:]
    lines = _epoch_lines(proc.stdout)
    assert [(m[1], m[2], m[3]) for m in lines] == [("1", "3", "3"), ("2", "3", "3"), ("3", "3", "3")], proc.stdout
    val = [m[4] for m in lines]
    assert all(v.startswith(", val/nll ") for v in val), val
    assert ["val/success" in v for v in val] == [False, True, False]  # measured every 2 epochs only
    assert "\r" not in proc.stdout and "Epoch 1" not in proc.stdout + proc.stderr  # no bar
    elapsed = [float(m[0].rsplit(" ", 2)[1]) for m in lines]
    assert elapsed == sorted(elapsed)


def _fit(data_root, stream, **trainer_kw):
    from adaptformer.training.progress import EpochLines, add_epoch_lines

    trainer = make_trainer(max_epochs=2, **trainer_kw)
    added = add_epoch_lines(trainer, stream)
    bars = [type(cb).__name__ for cb in trainer.callbacks if "ProgressBar" in type(cb).__name__]
    if added is not None:
        assert isinstance(added, EpochLines) and added in trainer.callbacks
        trainer.fit(make_module(), datamodule=make_datamodule(data_root))
    return added, bars


def test_a_terminal_keeps_the_bar_and_a_file_or_no_bar_gets_the_lines(data_root):
    """The bar stays where its stream is a terminal and it is on; a terminal without the bar, or a
    stream that is not a terminal, gets one line per epoch (and the bar is taken out of the second)."""
    added, bars = _fit(data_root, _Terminal(), enable_progress_bar=True)
    assert added is None and bars
    for stream, on in ((_Terminal(), False), (io.StringIO(), True), (io.StringIO(), False)):
        added, bars = _fit(data_root, stream, enable_progress_bar=on)
        assert added is not None and not bars
        lines = _epoch_lines(stream.getvalue())
        assert [m[1] for m in lines] == ["1", "2"] and all(m[3] == "3" for m in lines), stream.getvalue()


@pytest.mark.parametrize("bar", [True, False])
def test_demos_made_on_first_use_follow_the_trainer_bar(tmp_path, bar, capfd):
    """The demonstrations a fit generates on first use show their bar only where the fit shows its own
    (`--trainer.enable_progress_bar false` and `finetune --no-progress` leave both out)."""
    from adaptformer.data.datamodule import AdaptformerDataModule

    dm = AdaptformerDataModule("GoToLocalS8N7G2", episodes=2, horizon=6, batch_size=4, val_fraction=0.5,
                               data_root=str(tmp_path / ("bar" if bar else "none")))
    dm.trainer = make_trainer(enable_progress_bar=bar)
    dm.prepare_data()
    assert ("demos GoToLocalS8N7G2" in capfd.readouterr().err) is bar
    dm.data_root = str(tmp_path / "explicit")  # an explicit False wins over a trainer with its bar
    dm.prepare_data(progress=False)
    assert "demos" not in capfd.readouterr().err


def test_fit_no_progress_is_the_trainer_without_its_bar():
    """`adaptformer fit --no-progress`, spelled as for test, demos, benchmark and finetune, is
    `--trainer.enable_progress_bar false` (one line per epoch, no bar in a terminal either)."""
    def printed(*extra):
        proc = subprocess.run([PYTHON, "-c", "from adaptformer.cli import main; main()", "fit", "--config", "local",
                               *extra, "--print_config"], capture_output=True, text=True, timeout=120, cwd=REPO)
        assert proc.returncode == 0, proc.stderr[-2000:]
        return re.findall(r"^  enable_progress_bar: (\S+)$", proc.stdout, re.M)

    assert printed("--no-progress") == ["false"]
    assert printed() == ["null"]
