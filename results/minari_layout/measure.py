"""Same data, same model: the 500 bot demonstrations of GoToLocalS8N7 in adaptformer's layout and in the
BabyAI / MiniGrid layout of the community's Minari sets (FullyObsWrapper image, direction, mission; the
same seeds, written by Minari's create_dataset_from_buffers) give the same training windows, and a
training on each gives the same validation losses and weights.

    OMP_NUM_THREADS=1 python results/minari_layout/measure.py [--epochs 3] [--work runs/minari_layout]

Writes results/minari_layout/results.json. The trainings run the real CLI (configs/local.yaml, a few
epochs) one after the other on one thread.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import torch

from adaptformer.data.datamodule import AdaptformerDataModule
from adaptformer.data.demos import ensure_dataset
from adaptformer.data.external import write_babyai_dataset
from adaptformer.data.storage import load_dataset

HERE = Path(__file__).resolve().parent
ENV, GYM_ID, EPISODES = "GoToLocalS8N7", "BabyAI-GoToLocalS8N7-v0", 500
WINDOW_KEYS = ("_grid", "pos", "direction", "carrying", "actions", "rtg", "valid", "goals", "subgoal",
               "episode_index", "t0", "_mission", "_clauses")


def standard_dataset(ours: Path, work: Path) -> Path:
    """The standard-layout copy of our dataset: the BabyAI bot on BabyAI-GoToLocalS8N7-v0, on our kept seeds."""
    path = work / "minari" / "minigrid" / "BabyAI-GoToLocalS8N7" / "optimal-fullobs-v0"
    if not (path / "data" / "metadata.json").is_file():
        seeds = [e.seed for e in load_dataset(ours)[0]]
        write_babyai_dataset(GYM_ID, seeds, work / "minari")
    return path


def compare_windows(data_root: str | None, standard: Path) -> dict:
    kw = dict(horizon=8, batch_size=64)
    a = AdaptformerDataModule(ENV, episodes=EPISODES, data_root=data_root, **kw)
    b = AdaptformerDataModule(dataset=str(standard), **kw)
    a.setup("fit")
    b.setup("fit")
    out = {}
    for split in ("train_set", "val_set"):
        wa, wb = getattr(a, split), getattr(b, split)
        out[split] = {"windows": [len(wa), len(wb)], "episodes": [wa.n_episodes, wb.n_episodes],
                      "equal": {k: bool(torch.equal(getattr(wa, k), getattr(wb, k))) for k in WINDOW_KEYS}}
    out["all_equal"] = all(all(v["equal"].values()) for k, v in out.items() if k.endswith("_set"))
    return out


def train(name: str, work: Path, epochs: int, extra: list[str]) -> dict:
    run = work / name
    cmd = ["adaptformer", "fit", "--config", "configs/local.yaml", "--trainer.max_epochs", str(epochs),
           "--trainer.default_root_dir", str(run), "--trainer.logger.init_args.save_dir", str(run),
           "--trainer.enable_progress_bar", "false", *extra]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, "OMP_NUM_THREADS": "1"})
    if proc.returncode != 0:
        sys.exit(f"{name}: {' '.join(cmd)} failed:\n{proc.stderr[-3000:]}")
    metrics = sorted(run.rglob("metrics.csv"), key=lambda p: p.stat().st_mtime)[-1]
    rows = [r for r in csv.DictReader(open(metrics)) if r.get("val/nll")]
    last = sorted(run.rglob("last.ckpt"), key=lambda p: p.stat().st_mtime)[-1]
    keys = ("val/nll", "val/state_nll", "val/entropy", "val/goal_recall")
    return {"command": " ".join(cmd), "seconds": round(time.perf_counter() - t0, 1), "checkpoint": str(last),
            "val": [{"epoch": int(r["epoch"]), **{k: r[k] for k in keys if r.get(k)}} for r in rows]}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--epochs", type=int, default=3)
    p.add_argument("--work", default="runs/minari_layout", help="datasets and runs (not committed)")
    p.add_argument("--data-root", default=None, help="adaptformer dataset root (default $ADAPTFORMER_DATA or ./data/datasets)")
    args = p.parse_args()
    work = Path(args.work).absolute()
    ours = ensure_dataset(ENV, EPISODES, "bot", 0, args.data_root)
    standard = standard_dataset(ours, work)
    result = {"ours": str(ours), "standard": str(standard), "windows": compare_windows(args.data_root, standard)}
    print(json.dumps(result["windows"], indent=1))
    root = ["--data.data_root", args.data_root] if args.data_root else []
    result["train_ours"] = train("ours", work, args.epochs, root)
    result["train_standard"] = train("standard", work, args.epochs, ["--data.dataset", str(standard)])
    a = torch.load(result["train_ours"]["checkpoint"], map_location="cpu", weights_only=True)["state_dict"]
    b = torch.load(result["train_standard"]["checkpoint"], map_location="cpu", weights_only=True)["state_dict"]
    result["weights_equal"] = a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    result["max_weight_diff"] = max(float((a[k].float() - b[k].float()).abs().max()) for k in a if a[k].numel())
    result["val_equal"] = result["train_ours"]["val"] == result["train_standard"]["val"]
    result["threads"] = 1
    result["torch"] = torch.__version__
    (HERE / "results.json").write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps({k: result[k] for k in ("weights_equal", "max_weight_diff", "val_equal")}))
    for name in ("train_ours", "train_standard"):
        print(name, result[name]["val"])


if __name__ == "__main__":
    main()
