"""Reliability: crash and resume, determinism, hostile inputs (one clear line, nothing saved lost)."""

from __future__ import annotations

import contextlib
import csv
import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import torch

from conftest import (ENV, EPISODES, PYTHON, checkpoint_callback, fixed_batch, live_processes, make_datamodule,
                      make_module, make_trainer, tiny_config, write_config)

CLI = [PYTHON, "-c", "from adaptformer.cli import main; main()"]

KILLER = textwrap.dedent('''
    import os, signal
    import lightning.pytorch as pl

    class KillAt(pl.Callback):
        """SIGKILL this process at the start of global batch `at` (mid-epoch: the work since the last checkpoint is lost)."""
        def __init__(self, at: int, batches_per_epoch: int):
            self.at, self.per = at, batches_per_epoch
        def on_train_batch_start(self, trainer, module, batch, batch_idx):
            if trainer.current_epoch * self.per + batch_idx == self.at:
                os.kill(os.getpid(), signal.SIGKILL)
''')


TERMINATOR = textwrap.dedent('''
    import os, signal
    import lightning.pytorch as pl

    class TermAt(pl.Callback):
        """Signal this process at the start of global batch `at` (SIGTERM: a scheduler or `kill`; SIGINT: Ctrl-C)."""
        def __init__(self, at: int, batches_per_epoch: int, sig: str = "SIGTERM"):
            self.at, self.per, self.sig = at, batches_per_epoch, getattr(signal, sig)
        def on_train_batch_start(self, trainer, module, batch, batch_idx):
            if trainer.current_epoch * self.per + batch_idx == self.at:
                os.kill(os.getpid(), self.sig)
''')


def _run_cli(args, env_extra=None, timeout=300):
    env = {**os.environ, **(env_extra or {})}
    return subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=timeout, env=env)


class _Started:
    """A CLI run started in the background (an independent reference run beside the one under test:
    on two cores the pair takes the time of one); ``result()`` waits for it like _run_cli."""

    def __init__(self, args, env_extra=None):
        self.args = [*CLI, *args]
        self.proc = subprocess.Popen(self.args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                     env={**os.environ, **(env_extra or {})})

    def result(self, timeout=300) -> subprocess.CompletedProcess:
        try:
            out, err = self.proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            raise
        return subprocess.CompletedProcess(self.args, self.proc.returncode, out, err)


def _resume_config(run: Path, data_root: Path, kill_at: int | None):
    callbacks = [checkpoint_callback(run / "ckpt", every_n_train_steps=4)]  # every 2 batches (2 optimizer steps each)
    if kill_at is not None:
        callbacks.append({"class_path": "killer.KillAt", "init_args": {"at": kill_at, "batches_per_epoch": 5}})
    cfg = tiny_config(run, data_root, callbacks=callbacks, logger=False,
                      trainer={"max_epochs": 2, "limit_train_batches": 5, "limit_val_batches": 1})
    return write_config(run / "cfg.yaml", cfg)


def _term_config(run: Path, data_root: Path, checkpoint: dict, term_at: int | None, sig: str = "SIGTERM",
                 max_epochs: int = 2) -> Path:
    """A tiny fit of 5 batches per epoch with one checkpoint callback, signalled with sig at the start
    of global batch term_at (None: never)."""
    callbacks = [checkpoint]
    if term_at is not None:
        callbacks.append({"class_path": "term.TermAt", "init_args": {"at": term_at, "batches_per_epoch": 5, "sig": sig}})
    cfg = tiny_config(run, data_root, callbacks=callbacks, logger=False,
                      trainer={"max_epochs": max_epochs, "limit_train_batches": 5, "limit_val_batches": 1})
    return write_config(run / "cfg.yaml", cfg)


def _final_state(run: Path) -> dict:
    return torch.load(run / "ckpt" / "last.ckpt", map_location="cpu", weights_only=True)


@pytest.mark.slow
def test_sigkill_mid_epoch_then_resume_gives_identical_weights(data_root, tmp_path):
    """Killed at the start of batch 8 (epoch 1, batch 3; last checkpoint after batch 7) and resumed with
    `--ckpt_path last`: the final weights, optimizer states, λ1 and discriminator equal an uninterrupted run's."""
    (tmp_path / "killer.py").write_text(KILLER)
    pp = {"PYTHONPATH": f"{tmp_path}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    ref, crash = tmp_path / "ref", tmp_path / "crash"
    ref.mkdir(), crash.mkdir()
    ref_run = _Started(["fit", "--config", str(_resume_config(ref, data_root, None))], pp)

    cfg = _resume_config(crash, data_root, kill_at=8)
    proc = _run_cli(["fit", "--config", str(cfg)], pp)
    assert proc.returncode == -9, proc.stderr[-2000:]  # SIGKILL
    killed = _final_state(crash)
    assert killed["epoch"] == 1 and killed["global_step"] == 16  # 8 batches x 2 optimizers

    resume_cfg = _resume_config(crash, data_root, kill_at=None)
    proc = _run_cli(["fit", "--config", str(resume_cfg), "--ckpt_path", "last"], pp)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "not resumable" not in proc.stderr
    proc = ref_run.result()
    assert proc.returncode == 0, proc.stderr[-2000:]

    a, b = _final_state(ref), _final_state(crash)
    assert a["global_step"] == b["global_step"] == 20
    assert a["state_dict"].keys() == b["state_dict"].keys()
    for k in a["state_dict"]:
        assert torch.equal(a["state_dict"][k], b["state_dict"][k]), k  # exact (atol 0)
    assert torch.equal(a["state_dict"]["plugins.entropy.lambda1"], b["state_dict"]["plugins.entropy.lambda1"])
    for oa, ob in zip(a["optimizer_states"], b["optimizer_states"]):
        for (ka, sa), (kb, sb) in zip(oa["state"].items(), ob["state"].items()):
            assert all(torch.equal(sa[n], sb[n]) for n in sa)


@pytest.mark.slow
@pytest.mark.parametrize("sig, rc, word", [("SIGTERM", 143, "SIGTERM"), ("SIGINT", 130, "Ctrl-C")])
def test_sigterm_mid_epoch_saves_last_and_resumes_exactly(data_root, tmp_path, sig, rc, word):
    """SIGTERM (or Ctrl-C) at the start of batch 7 (epoch 1, batch 2) with no checkpoint due mid-epoch: the fit stops
    after that batch and writes last.ckpt there (global step 16), so nothing since the last checkpoint
    is lost, and the resumed run ends with exactly the weights of an uninterrupted one."""
    (tmp_path / "term.py").write_text(TERMINATOR)
    pp = {"PYTHONPATH": f"{tmp_path}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}

    def config(run, term_at):
        # last.ckpt at epoch ends only
        return _term_config(run, data_root, checkpoint_callback(run / "ckpt"), term_at, sig=sig, max_epochs=2)

    ref, stop = tmp_path / "ref", tmp_path / "stop"
    ref.mkdir(), stop.mkdir()
    ref_run = _Started(["fit", "--config", str(config(ref, None))], pp)
    proc = _run_cli(["fit", "--config", str(config(stop, 7))], pp)
    assert proc.returncode == rc, proc.stderr[-2000:]
    assert proc.stderr.strip().splitlines()[-1] == f"adaptformer: stopped by {word}; resume with --ckpt_path last"
    saved = _final_state(stop)
    assert saved["epoch"] == 1 and saved["global_step"] == 16  # batches 0..7 done, 2 optimizer steps each
    proc = _run_cli(["fit", "--config", str(config(stop, None)), "--ckpt_path", "last"], pp)
    assert proc.returncode == 0, proc.stderr[-2000:]
    proc = ref_run.result()
    assert proc.returncode == 0, proc.stderr[-2000:]
    a, b = _final_state(ref), _final_state(stop)
    assert a["global_step"] == b["global_step"] == 20
    for k in a["state_dict"]:
        assert torch.equal(a["state_dict"][k], b["state_dict"][k]), k  # the same computation: exact
    assert not list((stop / "ckpt").glob(".*interrupt*"))  # no temp file left


@pytest.mark.slow
@pytest.mark.parametrize("style", ["named_last", "save_last"])
def test_a_fit_stopped_before_its_first_checkpoint_resumes_into_the_same_last_ckpt(data_root, tmp_path, style):
    """SIGTERM in epoch 0, before the checkpoint callback saved anything: the last.ckpt written at the
    stop is the callback's own, so the resumed fit overwrites it (no last-v1.ckpt beside a stale
    last.ckpt) and a second stop and resume continue from the newest state, ending with exactly the
    weights of an uninterrupted run. `named_last` is the row configs' ModelCheckpoint(filename=last)."""
    (tmp_path / "term.py").write_text(TERMINATOR)
    pp = {"PYTHONPATH": f"{tmp_path}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}

    def config(run, term_at):
        ck = run / "ckpt"
        cb = ({"class_path": "lightning.pytorch.callbacks.ModelCheckpoint",
               "init_args": {"dirpath": str(ck), "filename": "last"}} if style == "named_last"
              else checkpoint_callback(ck))
        return _term_config(run, data_root, cb, term_at, max_epochs=3)

    ref, stop = tmp_path / "ref", tmp_path / "stop"
    ref.mkdir(), stop.mkdir()
    ref_run = _Started(["fit", "--config", str(config(ref, None))], pp)
    proc = _run_cli(["fit", "--config", str(config(stop, 2))], pp)  # epoch 0, batch 2: nothing saved yet
    assert proc.returncode == 143, proc.stderr[-2000:]
    assert _final_state(stop)["global_step"] == 6
    proc = _run_cli(["fit", "--config", str(config(stop, 8)), "--ckpt_path", "last"], pp)  # epoch 1, batch 3
    assert proc.returncode == 143, proc.stderr[-2000:]
    assert sorted(p.name for p in (stop / "ckpt").glob("last*.ckpt")) == ["last.ckpt"]
    assert _final_state(stop)["global_step"] == 18
    proc = _run_cli(["fit", "--config", str(config(stop, None)), "--ckpt_path", "last"], pp)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert sorted(p.name for p in (stop / "ckpt").glob("last*.ckpt")) == ["last.ckpt"]
    proc = ref_run.result()
    assert proc.returncode == 0, proc.stderr[-2000:]
    a, b = _final_state(ref), _final_state(stop)
    assert a["global_step"] == b["global_step"] == 30
    for k in a["state_dict"]:
        assert torch.equal(a["state_dict"][k], b["state_dict"][k]), k  # the same computation: exact


def test_resume_takes_the_newest_last_checkpoint_of_a_folder(tmp_path):
    """A folder an older version left with last.ckpt and a newer last-v1.ckpt resumes from the newer
    one, in the CLI's --ckpt_path last and the benchmark's resume alike; other names are not resumed."""
    from adaptformer.evaluation.benchmark.training import resume_checkpoint, select_checkpoint
    from adaptformer.training.interrupt import newest_last_checkpoint

    ck = tmp_path / "run" / "checkpoints"
    ck.mkdir(parents=True)
    assert newest_last_checkpoint(ck) is None and resume_checkpoint(tmp_path / "run") == ck / "last.ckpt"
    for i, name in enumerate(["last.ckpt", "last-v1.ckpt", "lastly.ckpt", "last-v1.ckpt.tmp"]):
        (ck / name).write_text(name)
        os.utime(ck / name, (1000 + i, 1000 + i))
    assert newest_last_checkpoint(ck) == ck / "last-v1.ckpt"
    assert newest_last_checkpoint(tmp_path, recursive=True) == ck / "last-v1.ckpt"
    assert resume_checkpoint(tmp_path / "run") == ck / "last-v1.ckpt"
    assert select_checkpoint(tmp_path / "run") == (ck / "last-v1.ckpt", "last")


@pytest.mark.slow
def test_sigterm_stops_fit_with_one_line_and_resumable_checkpoint(data_root, tmp_path):
    """SIGTERM (what a scheduler or `kill` sends) stops a fit after its current batch: exit 143, one line saying
    how to resume, and the last checkpoint loads and resumes."""
    import signal
    import time

    run = tmp_path / "run"
    cfg = tiny_config(run, data_root, callbacks=[checkpoint_callback(run / "ckpt", every_n_train_steps=2)],
                      logger=False, trainer={"max_epochs": 10_000, "limit_train_batches": 4})
    path = write_config(run / "cfg.yaml", cfg)
    proc = subprocess.Popen([*CLI, "fit", "--config", str(path)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env={**os.environ, "OMP_NUM_THREADS": "1"})
    deadline = time.time() + 240
    while not (run / "ckpt" / "last.ckpt").exists() and time.time() < deadline and proc.poll() is None:
        time.sleep(0.5)
    time.sleep(2)
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err[-2000:]
    assert err.strip().splitlines()[-1] == "adaptformer: stopped by SIGTERM; resume with --ckpt_path last"
    assert "Traceback" not in err
    state = _final_state(run)
    assert state["global_step"] > 0
    resumed = _run_cli(["fit", "--config", str(path), "--ckpt_path", "last",
                        "--trainer.max_epochs", str(state["epoch"] + 2)])
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    assert _final_state(run)["global_step"] > state["global_step"]


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="reads /proc/PID/status")
def test_every_demos_worker_starts_with_ctrl_c_blocked():
    """Each spawned worker, the first included, comes up with SIGINT blocked, so a Ctrl-C while it
    imports gives no traceback from it (launching multiprocessing's resource tracker unblocks SIGINT
    in the parent: it must not happen while the first worker is made)."""
    from adaptformer.data.demos import _Pool

    pool = _Pool(2, stall_timeout=60)
    try:
        pool.start()
        for p, _ in pool.workers:
            status = dict(line.split(":", 1) for line in Path(f"/proc/{p.pid}/status").read_text().splitlines())
            assert int(status["SigBlk"], 16) & (1 << (signal.SIGINT - 1)), (p.pid, status["SigBlk"])
    finally:
        pool.close(now=True)


def _default_sigint() -> None:
    """In the child before exec: Ctrl-C at its default, as in a terminal's foreground job. A test run
    started in the background by a shell without job control inherits SIGINT ignored, and Python
    keeps an ignored SIGINT ignored: the CLI would then never see the Ctrl-C this test sends."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _hang_report(pids: list[int]) -> str:
    """Per process: its command line, state, kernel wait channel and threads, and its Python stacks
    where py-spy is installed: what a test that timed out waiting for a process tree needs to say."""
    lines = []
    for pid in pids:
        status = {}
        with contextlib.suppress(OSError):
            for line in Path(f"/proc/{pid}/status").read_text().splitlines():
                key, _, value = line.partition(":")
                status[key] = value.strip()
        wchan = ""
        with contextlib.suppress(OSError):
            wchan = Path(f"/proc/{pid}/wchan").read_text()
        cmd = _cmdline(pid).replace(b"\0", b" ").decode(errors="replace")[:160]
        lines.append(f"pid {pid} state {status.get('State')} wchan {wchan} threads {status.get('Threads')} "
                     f"SigBlk {status.get('SigBlk')} SigIgn {status.get('SigIgn')} ShdPnd {status.get('ShdPnd')}: {cmd}")
        spy = shutil.which("py-spy") or shutil.which("py-spy", path=str(Path(sys.executable).parent))
        if spy:
            dump = subprocess.run([spy, "dump", "--pid", str(pid)], capture_output=True, text=True, timeout=30)
            lines.append(dump.stdout[-3000:] or dump.stderr[-500:])
    return "\n".join(lines)


def _cmdline(pid: int) -> bytes:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return b""


@pytest.mark.slow
@pytest.mark.parametrize("command", ["demos", "fit", "demos-ctrl-c"])
def test_sigterm_while_generating_demos_stops_the_workers_too(tmp_path, command):
    """SIGTERM while demonstrations are generated (`adaptformer demos`, or a fit's first use of a dataset)
    stops the worker processes with their parent: exit 143, one line, no traceback, no process left, no
    dataset written. Killed outright, the parent would leave its workers behind. Ctrl-C (SIGINT to the
    whole process group, workers included) is the same with exit 130: no traceback from a worker."""
    import signal
    import time

    data = tmp_path / "data"
    if command == "fit":
        argv = ["fit", "--config", "configs/maze.yaml", "--data.episodes", "50000",
                "--trainer.default_root_dir", str(tmp_path / "run")]
        last = ("adaptformer: stopped by SIGTERM while generating demonstrations; none were written, "
                "the same command generates them")
    else:
        argv = ["demos", "--env", "GoToObjMazeS4", "--episodes", "50000", "--workers", "2", "--out", str(data)]
        last = "adaptformer demos: stopped by SIGTERM; no dataset was written"
    ctrl_c = command == "demos-ctrl-c"
    if ctrl_c:
        last = "adaptformer demos: interrupted; no dataset was written"
    proc = subprocess.Popen([*CLI, *argv], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "OMP_NUM_THREADS": "1", "ADAPTFORMER_DATA": str(data)},
                            cwd=Path(__file__).resolve().parents[1], start_new_session=ctrl_c,
                            preexec_fn=_default_sigint if ctrl_c else None)

    def descendants(root: int) -> list[int]:
        parent = live_processes()
        out, frontier = [], {root}
        while frontier:
            frontier = {p for p, pp in parent.items() if pp in frontier}
            out += sorted(frontier)
        return out

    def workers_of(pids: list[int]) -> list[int]:  # multiprocessing's resource tracker left out
        return [p for p in pids if b"multiprocessing.resource_tracker" not in _cmdline(p)]

    deadline = time.time() + 180
    while len(workers_of(descendants(proc.pid))) < 2 and time.time() < deadline and proc.poll() is None:
        time.sleep(0.5)
    workers = descendants(proc.pid)  # the resource tracker too: it must end with them
    assert len(workers_of(workers)) >= 2, "the demonstration workers did not start"
    time.sleep(1)
    if ctrl_c:
        os.killpg(proc.pid, signal.SIGINT)  # as a terminal does
    else:
        proc.send_signal(signal.SIGTERM)
    try:
        out, err = proc.communicate(timeout=120)
    except subprocess.TimeoutExpired as e:  # say where each process of the tree waits, then clean up
        tree = [proc.pid, *descendants(proc.pid)]
        report = _hang_report(tree)
        tail = (e.stderr or b"")[-1500:]
        for pid in tree:
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)
        proc.communicate()
        pytest.fail(f"no exit 120 s after the signal; stderr tail {tail!r}\n{report}")
    time.sleep(0.5)
    left = [pid for pid in workers if pid in live_processes()]
    for pid in left:  # do not leave them running after a failure
        os.kill(pid, signal.SIGKILL)
    assert proc.returncode == (130 if ctrl_c else 143), err[-2000:]
    assert err.replace("\r", "\n").strip().splitlines()[-1] == last
    assert "Traceback" not in err
    assert not left, left
    assert not any(p.is_file() for p in data.rglob("*")), "nothing is written"


def test_sampler_skips_trained_batches_and_shards():
    from adaptformer.data.datamodule import ResumableBatchSampler

    s = ResumableBatchSampler(20, 4, shuffle=True, seed=3)
    s.set_epoch(1)
    full = list(s)
    s.skip = (1, 2)
    assert list(s) == full[2:] and s.skip is None and list(s) == full  # the skip applies once
    s.set_epoch(2)
    assert list(s) != full  # a new order each epoch
    # two ranks with batch 2 see the global batches of one process with batch 4
    s.set_epoch(1)
    r0, r1 = (ResumableBatchSampler(20, 2, True, seed=3, num_replicas=2, rank=r) for r in (0, 1))
    for r in (r0, r1):
        r.set_epoch(1)
    for g, a, b in zip(full, r0, r1):
        assert sorted(a + b) == sorted(g)


# ------------------------------------------------------------------ determinism


def _metrics(run: Path) -> list[dict]:
    rows = list(csv.DictReader(open(next(run.rglob("metrics.csv")))))
    assert rows
    return rows


@pytest.mark.slow
def test_same_seed_same_losses_and_test_results(data_root, tmp_path):
    """Two tiny fits with seed 0 log identical metrics; `adaptformer test` on the checkpoint is reproducible."""
    runs, started = [], []
    for name in ("a", "b"):  # side by side: the same computation whatever else runs
        run = tmp_path / name
        run.mkdir()
        cfg = tiny_config(run, data_root, callbacks=[checkpoint_callback(run / "ckpt")])
        started.append(_Started(["fit", "--config", str(write_config(run / "cfg.yaml", cfg))]))
        runs.append(run)
    for run in started:
        proc = run.result()
        assert proc.returncode == 0, proc.stderr[-2000:]
    ma, mb = (_metrics(r) for r in runs)
    assert ma == mb and any(r.get("train/nll_step") for r in ma)
    wa, wb = (_final_state(r)["state_dict"] for r in runs)
    assert all(torch.equal(wa[k], wb[k]) for k in wa)

    outs, tests = [], []
    for i in range(2):
        tests.append(_Started(["test", "--ckpt", str(runs[0] / "ckpt" / "last.ckpt"), "--env", "GoToLocalS8N7G2",
                               "--episodes", "2", "--starts", "1", "--iterations", "1", "--samples", "1",
                               "--no-progress", "--out", str(tmp_path / f"test{i}")]))
    for i, run in enumerate(tests):
        proc = run.result(timeout=200)
        assert proc.returncode == 0, proc.stderr[-2000:]
        data = json.loads((tmp_path / f"test{i}" / "results.json").read_text())
        data["meta"].pop("command", None)
        outs.append((data["summaries"], data["episodes"]))
    assert outs[0] == outs[1]


# ------------------------------------------------------------------ hostile inputs


def _one_line(text: str) -> str:
    """The single error line: no traceback, one `adaptformer: error:` line, and it is the last line
    (Lightning's own start-up lines, e.g. "GPU available: ...", may come before it once the Trainer exists)."""
    lines = [ln for ln in text.splitlines() if ln.strip()]
    errors = [ln for ln in lines if "error" in ln.lower()]
    assert "Traceback" not in text and len(errors) == 1 and lines[-1] == errors[0], text
    return errors[0]


def _copy_dataset(data_root: Path, dst_root: Path) -> Path:
    from adaptformer.data.storage import dataset_path

    src = dataset_path(ENV, "bot", EPISODES, 0, data_root)
    dst = dataset_path(ENV, "bot", EPISODES, 0, dst_root)
    shutil.copytree(src, dst)
    return dst


def _fit_cli(tmp_path, data_root_used, **kw):
    cfg = tiny_config(tmp_path / "run", data_root_used, logger=False, **kw)
    return _run_cli(["fit", "--config", str(write_config(tmp_path / "cfg.yaml", cfg))], timeout=200)


@pytest.mark.parametrize("damage", ["truncate", "garbage", "sidecar", "bytes_0xff"])
def test_corrupt_dataset_one_line(data_root, tmp_path, damage):
    from adaptformer.data.storage import DatasetError, load_dataset

    root = tmp_path / "data"
    ds = _copy_dataset(data_root, root)
    h5 = ds / "data" / "main_data.hdf5"
    if damage == "truncate":
        h5.write_bytes(h5.read_bytes()[: h5.stat().st_size // 2])
    elif damage == "garbage":
        h5.write_bytes(b"\x00not hdf5" * 100)
    elif damage == "bytes_0xff":  # 4 KB of 0xff inside the data: still a readable HDF5 file
        data = bytearray(h5.read_bytes())
        mid = len(data) // 2
        data[mid:mid + 4096] = b"\xff" * 4096
        h5.write_bytes(bytes(data))
    else:
        (ds / "adaptformer.json").write_text('{"schema_version": 1, "env_id": ')
    before = sorted(p.name for p in ds.rglob("*"))
    with pytest.raises(DatasetError) as err:
        load_dataset(ds, ENV)
    assert "\n" not in str(err.value) and ("regenerate" in str(err.value) or "delete" in str(err.value))
    if damage == "bytes_0xff":
        assert "does not match the checksum" in str(err.value)
    if damage != "truncate":  # the CLI path is the same for every damage; run it once
        return
    proc = _fit_cli(tmp_path, root)
    line = _one_line(proc.stderr.replace("Seed set to 0", ""))
    assert proc.returncode == 2 and line.startswith("adaptformer: error:") and str(ds.name) in line
    assert sorted(p.name for p in ds.rglob("*")) == before  # the damaged dataset is left for the user to inspect


def test_values_out_of_range_are_refused_at_load(data_root, tmp_path):
    """A dataset whose values are out of their range (an object type, a position off the grid, an
    action id) is refused at load in one line, even without a checksum to catch it."""
    from adaptformer.data import storage

    ds = _copy_dataset(data_root, tmp_path / "data")
    meta = storage.read_metadata(ds)
    episodes = storage._read_episodes(ds, {**meta, "data_sha256": None})
    e = episodes[0]
    for field, change, needle in (("grid", lambda a: a.__setitem__((0, 0, 0, 0), 200), "grid channel 0 value 200"),
                                  ("pos", lambda a: a.__setitem__((0, 0), 99), "position off the grid"),
                                  ("actions", lambda a: a.__setitem__(0, 7), "an action outside 0-5")):
        arr = getattr(e, field).copy()
        change(arr)
        with pytest.raises(storage.DatasetError, match=needle):
            storage._check_values(ds, 0, type(e)(**{**e.__dict__, field: arr}))
    storage._check_values(ds, 0, e)  # the real episode passes


def test_dataset_of_another_env_one_line(data_root, tmp_path):
    root = tmp_path / "data"
    ds = _copy_dataset(data_root, root)
    side = json.loads((ds / "adaptformer.json").read_text())
    side["env_id"] = "GoToObjMazeS4"
    (ds / "adaptformer.json").write_text(json.dumps(side))
    proc = _fit_cli(tmp_path, root)
    line = _one_line(proc.stderr.replace("Seed set to 0", ""))
    assert proc.returncode == 2 and "GoToObjMazeS4" in line and ENV in line


@pytest.fixture(scope="module")
def tiny_ckpt(data_root, tmp_path_factory) -> Path:
    import lightning.pytorch as pl

    dm = make_datamodule(data_root)
    m = make_module(vocab_size=dm.vocab_size)
    run = tmp_path_factory.mktemp("ckpt")
    trainer = make_trainer(limit_train_batches=2, default_root_dir=str(run))
    trainer.fit(m, datamodule=dm)
    path = run / "tiny.ckpt"
    trainer.save_checkpoint(path)
    assert isinstance(trainer, pl.Trainer)
    return path


@pytest.mark.parametrize("version,word", [(0, "schema version 0"), (2, "schema version 2"), (None, "no schema version")])
def test_checkpoint_of_another_schema_version(tiny_ckpt, tmp_path, version, word):
    from adaptformer.training.checkpoint import CheckpointError, load_module

    raw = torch.load(tiny_ckpt, map_location="cpu", weights_only=True)
    if version is None:
        raw.pop("adaptformer_schema_version")
    else:
        raw["adaptformer_schema_version"] = version
    bad = tmp_path / "other.ckpt"
    torch.save(raw, bad)
    with pytest.raises(CheckpointError) as err:
        load_module(bad)
    msg = str(err.value)
    assert "\n" not in msg and word in msg and "reads schema version 1" in msg
    if version != 2:
        return
    proc = _run_cli(["test", "--ckpt", str(bad), "--env", "GoToLocalS8N7G2", "--out", str(tmp_path / "o")], timeout=120)
    assert proc.returncode == 2 and word in _one_line(proc.stderr)


def test_fit_with_a_missing_or_damaged_ckpt_path_is_one_line(tmp_path):
    """`adaptformer fit --ckpt_path FILE`: LightningCLI reads FILE before our hooks; a damaged one
    used to end in an unpickler traceback."""
    bad = tmp_path / "bad.ckpt"
    bad.write_bytes(np.random.default_rng(5).integers(0, 256, 2048, dtype=np.uint8).tobytes())
    for path, word in ((bad, "is corrupt or not a checkpoint"), (tmp_path / "none.ckpt", "is not a file")):
        proc = _run_cli(["fit", "--config", "configs/maze.yaml", "--ckpt_path", str(path),
                         "--trainer.default_root_dir", str(tmp_path / "run")], timeout=120)
        assert proc.returncode == 2 and word in _one_line(proc.stderr) and str(path) in proc.stderr
    assert not (tmp_path / "run").exists()
    # `--ckpt_path last` finds a damaged last.ckpt in the run folder: one line too, and it stays there
    last = tmp_path / "run2" / "ckpt" / "last.ckpt"
    last.parent.mkdir(parents=True)
    last.write_bytes(bad.read_bytes())
    proc = _run_cli(["fit", "--config", "configs/maze.yaml", "--ckpt_path", "last",
                     "--trainer.default_root_dir", str(tmp_path / "run2")], timeout=120)
    assert proc.returncode == 2 and "is corrupt or not a checkpoint" in _one_line(proc.stderr), proc.stderr[-1500:]
    assert last.read_bytes() == bad.read_bytes()


@pytest.mark.parametrize("damage", ["truncate", "garbage", "not_a_dict"])
def test_corrupt_checkpoint_one_line(tiny_ckpt, tmp_path, damage):
    from adaptformer.training.checkpoint import CheckpointError, load_module

    bad = tmp_path / "bad.ckpt"
    data = tiny_ckpt.read_bytes()
    if damage == "truncate":
        bad.write_bytes(data[: len(data) // 2])
    elif damage == "garbage":
        # random bytes fail anywhere in the unpickler (EOFError, UnpicklingError, IndexError,
        # KeyError, UnicodeDecodeError, ...): about 1 in 12 such files used to escape as a traceback
        rng = np.random.default_rng(0)
        for _ in range(300):
            bad.write_bytes(rng.integers(0, 256, 2048, dtype=np.uint8).tobytes())
            with pytest.raises(CheckpointError) as err:
                load_module(bad)
            assert "\n" not in str(err.value) and str(bad) in str(err.value)
        return
    else:
        torch.save([1, 2, 3], bad)
    with pytest.raises(CheckpointError) as err:
        load_module(bad)
    assert "\n" not in str(err.value) and str(bad) in str(err.value)


def test_nan_batch_stops_with_clear_error_and_keeps_last_good_checkpoint(data_root, tmp_path):
    """A NaN in the data: NonFiniteLossError names the batch; no weight becomes NaN; the last good checkpoint stays."""
    import lightning.pytorch as pl
    from lightning.pytorch.callbacks import ModelCheckpoint

    from adaptformer.training.module import NonFiniteLossError

    dm = make_datamodule(data_root)
    m = make_module(vocab_size=dm.vocab_size)

    class PoisonThirdBatch(pl.Callback):
        def on_train_batch_start(self, trainer, module, batch, batch_idx):
            if batch_idx == 2:
                batch["rtg"][0, 0] = float("nan")

    ckpt = ModelCheckpoint(dirpath=tmp_path / "ckpt", every_n_train_steps=2, save_last=True)
    trainer = make_trainer(limit_train_batches=4, callbacks=[PoisonThirdBatch(), ckpt], enable_checkpointing=True)
    with pytest.raises(NonFiniteLossError) as err:
        trainer.fit(m, datamodule=dm)
    msg = str(err.value)
    assert "\n" not in msg and "batch 2" in msg and "nan" in msg.lower()
    assert all(torch.isfinite(v).all() for v in m.state_dict().values() if v.is_floating_point())
    assert int(m.batches_seen) == 2
    good = torch.load(tmp_path / "ckpt" / "last.ckpt", map_location="cpu", weights_only=True)
    assert good["global_step"] == 4 and all(torch.isfinite(v).all() for v in good["state_dict"].values()
                                            if v.is_floating_point())
    assert not list((tmp_path / "ckpt").glob("*.tmp*"))


def test_full_disk_while_writing_results_keeps_previous(tmp_path, monkeypatch):
    from adaptformer.evaluation import report

    target = tmp_path / "results.json"
    report.atomic_write_text(target, '{"old": true}\n')

    def no_space(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(report.os, "fsync", no_space)
    with pytest.raises(OSError) as err:
        report.atomic_write_text(target, '{"new": true}\n' * 1000)
    assert err.value.errno == errno.ENOSPC
    assert target.read_text() == '{"old": true}\n'
    assert [p.name for p in tmp_path.iterdir()] == ["results.json"]  # no temp file left


def test_full_disk_while_writing_a_dataset_keeps_previous(data_root, tmp_path, monkeypatch):
    from adaptformer.data import storage
    from adaptformer.data.storage import dataset_path, load_dataset, write_dataset
    from adaptformer.envs import make_env  # noqa: F401

    root = tmp_path / "data"
    ds = _copy_dataset(data_root, root)
    episodes, meta = load_dataset(ds, ENV)
    before = {p.relative_to(ds): p.read_bytes() for p in ds.rglob("*") if p.is_file()}

    def no_space(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(storage.os, "fsync", no_space)
    with pytest.raises(OSError) as err:
        write_dataset(episodes, ds, env_id=ENV, expert="bot", overwrite=True)
    assert getattr(err.value, "errno", None) == errno.ENOSPC or "space" in str(err.value).lower()
    after = {p.relative_to(ds): p.read_bytes() for p in ds.rglob("*") if p.is_file()}
    assert after == before
    assert [p.name for p in ds.parent.iterdir()] == [ds.name]  # no temp folder left
    assert ds == dataset_path(ENV, "bot", EPISODES, 0, root)


@pytest.mark.parametrize("key,value,needle", [
    ("model.d_model", "wide", "d_model"),
    ("data.episodes", [3], "episodes"),
    ("trainer.max_epochs", "many", "max_epochs"),
    ("trainer.max_epochs", -3, "max_epochs must be a non-negative integer or -1. You passed in -3: fix that trainer"),
    # the plug-in registry's message names the bad value but not the key (plugins/registry.py builds plug-ins)
    ("model.plugins", {"entropy": {"beta": "high"}}, "high"),
])
def test_config_with_wrong_types_one_line(data_root, tmp_path, key, value, needle):
    cfg = tiny_config(tmp_path / "run", data_root, logger=False)
    section, name = key.split(".")
    cfg[section][name] = value
    proc = _run_cli(["fit", "--config", str(write_config(tmp_path / "cfg.yaml", cfg))], timeout=120)
    line = _one_line(proc.stderr.replace("Seed set to 0", ""))
    assert proc.returncode == 2 and line.startswith("adaptformer: error:") and needle in line, line
    assert not (tmp_path / "run").exists() or not list((tmp_path / "run").rglob("*.ckpt"))


def test_test_out_is_checked_before_any_rollout(tmp_path, monkeypatch):
    """`adaptformer test --out` naming a file, a folder inside a file, or one holding results ends in
    one line before any rollout, and the saved results stay as they were; --overwrite replaces them."""
    import adaptformer.evaluation.protocol as protocol
    from adaptformer.evaluation.test_command import test_main

    ckpt = Path(__file__).parent / "data" / "maze_tiny.pt"
    monkeypatch.setattr(protocol, "evaluate", lambda *a, **k: pytest.fail("no rollout may run"))
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    done = tmp_path / "done"
    done.mkdir()
    (done / "results.json").write_text('{"rows": []}')
    for out, needle in ((a_file, "is a file, not a folder"), (a_file / "sub", "cannot be written"),
                        (done, "already holds results.json: pass another --out, or --overwrite")):
        with pytest.raises(ValueError, match=needle) as err:
            test_main(["--ckpt", str(ckpt), "--env", "GoToObjMazeS4G2", "--out", str(out), "--no-progress"])
        assert "\n" not in str(err.value)
    assert a_file.read_text() == "x" and (done / "results.json").read_text() == '{"rows": []}'
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file", "done"]  # nothing was created
    calls = []
    monkeypatch.setattr(protocol, "evaluate", lambda *a, **k: calls.append(k["out_dir"]) or {})
    monkeypatch.setattr("adaptformer.evaluation.report.markdown_table", lambda s: "")
    test_main(["--ckpt", str(ckpt), "--env", "GoToObjMazeS4G2", "--out", str(done), "--overwrite", "--no-progress"])
    assert calls == [done]


def test_test_default_out_is_unique_to_the_checkpoint(tmp_path):
    from adaptformer.evaluation.test_command import default_out

    a = tmp_path / "runs" / "maze" / "adaptformer" / "version_0" / "checkpoints" / "last.ckpt"
    b = tmp_path / "runs" / "local" / "adaptformer" / "version_0" / "checkpoints" / "last.ckpt"
    root = tmp_path / "test"
    assert default_out(a, root) == root / "maze__adaptformer__version_0__last"
    assert default_out(a, root) != default_out(b, root)
    (root / "maze__adaptformer__version_0__last").mkdir(parents=True)
    (root / "maze__adaptformer__version_0__last" / "results.json").write_text("{}")
    assert default_out(a, root) == root / "maze__adaptformer__version_0__last-2"  # never over earlier results


def test_a_reader_that_closed_stdout_ends_the_command_quietly():
    """`adaptformer envs | head -1`: once the reader is gone, writing raises BrokenPipeError; the
    command stops with status 1 and no traceback (it printed one before)."""
    read, write = os.pipe()
    os.close(read)  # the reader is gone before the first line: every write to the pipe fails
    try:
        proc = subprocess.run([*CLI, "envs"], stdout=write, stderr=subprocess.PIPE, text=True, timeout=120)
    finally:
        os.close(write)
    assert proc.returncode == 1 and "Traceback" not in proc.stderr and "BrokenPipe" not in proc.stderr, proc.stderr


def test_error_text_is_cut_at_a_word_not_inside_one():
    from adaptformer import shorten

    text = "the checkpoint could not be read because " + "something " * 30
    short = shorten(text, 60)
    assert short.endswith("...") and len(short) <= 63 and short[:-3] == text[:len(short) - 3].rstrip()
    assert not short[:-3].endswith("somethin") and shorten("a\nb  c", 60) == "a b c"


def test_a_logger_whose_package_is_missing_names_the_package():
    """jsonargparse reports a class_path that cannot be built as "Does not validate against any of the
    Union subtypes"; the line names the missing package and the extra that brings it."""
    pytest.importorskip("lightning")
    import importlib.util

    if importlib.util.find_spec("tensorboard") or importlib.util.find_spec("tensorboardX"):
        pytest.skip("tensorboard is installed here")
    proc = _run_cli(["fit", "--config", "configs/maze.yaml", "--trainer.logger",
                     "lightning.pytorch.loggers.TensorBoardLogger", "--trainer.logger.save_dir", "tb"], timeout=120)
    line = _one_line(proc.stderr)
    assert proc.returncode == 2 and "TensorBoardLogger" in line and "tensorboard" in line and ".[tensorboard]" in line


@pytest.mark.slow
def test_a_resumed_fit_with_a_fixed_logger_version_keeps_the_earlier_metrics(data_root, tmp_path):
    """The benchmark's fits log to a fixed version folder and resume from an explicit last.ckpt
    outside it; Lightning's CSV writer deletes the metrics.csv it finds there, so the rows of the
    epochs before the stop were lost. They are set aside and merged back: every epoch is in metrics.csv."""
    run = tmp_path / "run"
    cb = {"class_path": "lightning.pytorch.callbacks.ModelCheckpoint",
          "init_args": {"filename": "last", "dirpath": str(run / "checkpoints")}}
    logger = {"class_path": "lightning.pytorch.loggers.CSVLogger",
              "init_args": {"save_dir": str(run), "name": "logs", "version": 0}}
    cfg = write_config(tmp_path / "cfg.yaml", tiny_config(run, data_root, callbacks=[cb],
                                                          trainer={"max_epochs": 2, "logger": logger}))
    first = _run_cli(["fit", "--config", str(cfg)])
    assert first.returncode == 0, first.stderr[-2000:]
    resumed = _run_cli(["fit", "--config", str(cfg), "--ckpt_path", str(run / "checkpoints" / "last.ckpt"),
                        "--trainer.max_epochs", "3"])
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    with open(run / "logs" / "version_0" / "metrics.csv", newline="") as f:
        epochs = {r["epoch"] for r in csv.DictReader(f)}
    assert epochs == {"0", "1", "2"}
    assert not list((run / "logs" / "version_0").glob("metrics.part*"))


def test_probe_reads_the_set_aside_parts_of_a_fit_stopped_before_it_merged(tmp_path):
    from adaptformer.evaluation.probe import run_metrics

    logs = tmp_path / "run" / "logs" / "version_0"
    logs.mkdir(parents=True)
    (logs / "metrics.part0.csv").write_text("epoch,step,train/lambda1_epoch\n0,9,0.5\n1,19,0.25\n")
    (logs / "metrics.part1.csv").write_text("epoch,step,train/lambda1_epoch\n1,19,0.2\n")
    (logs / "metrics.csv").write_text("epoch,step,train/lambda1_epoch\n2,29,0.1\n")
    ckpt = tmp_path / "run" / "checkpoints" / "last.ckpt"
    ckpt.parent.mkdir()
    ckpt.write_bytes(b"")
    _, curves = run_metrics(str(ckpt))
    assert curves["train/lambda1_epoch"] == {0: 0.5, 1: 0.2, 2: 0.1}  # the later part wins for epoch 1


@pytest.mark.slow
def test_a_resumed_fit_continues_in_its_own_run_folder(data_root, tmp_path):
    """`--ckpt_path last` resumes in the version folder the checkpoint was written in: no new
    version_N, no "dirpath has changed" warning (which meant the best-checkpoint record was dropped),
    and metrics.csv holds the epochs of both fits."""
    run = tmp_path / "run"
    cb = {"class_path": "lightning.pytorch.callbacks.ModelCheckpoint", "init_args": {"filename": "last"}}
    cfg = write_config(tmp_path / "cfg.yaml", tiny_config(run, data_root, callbacks=[cb], trainer={"max_epochs": 2}))
    first = _run_cli(["fit", "--config", str(cfg)])
    assert first.returncode == 0, first.stderr[-2000:]
    resumed = _run_cli(["fit", "--config", str(cfg), "--ckpt_path", "last", "--trainer.max_epochs", "3"])
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    assert "dirpath has changed" not in resumed.stderr
    assert sorted(p.name for p in (run / "tiny").iterdir()) == ["version_0"]
    with open(run / "tiny" / "version_0" / "metrics.csv", newline="") as f:
        epochs = {r["epoch"] for r in csv.DictReader(f)}
    assert epochs == {"0", "1", "2"}
    assert not list((run / "tiny" / "version_0").glob("metrics.part*"))
