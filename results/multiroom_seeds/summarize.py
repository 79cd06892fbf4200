"""MultiRoomN2S4, Adaptformer: success over several trainings (training seeds), Table 1's settings.

    python results/multiroom_seeds/summarize.py      # prints the tables, writes summary.md beside it

One section per training budget:

* pickedN/seed*/: configs/multiroom.yaml now: trained N = 30 epochs, the checkpoint picked by the
  validation runs logged at epochs 20, 25 and 30 (seed*/metrics.csv, the fit's CSV log); seed 0 is
  Table 1's row;
* epochsN/seed*/: trained N epochs with `--epochs N`, the last checkpoint (20 and 50, the configs
  before);
* epochs300/: trained 300 epochs, an earlier config: seed 0 from Table 1 then
  (epochs300/table1_seed0.json) and again (results/table1_rerun/table1.json, and epochs300/seed0/, a
  third run not counted twice), seeds 1-6 in epochs300/seed*/.

For each, the success of every training, the mean and spread, and where the failed runs stopped,
from replaying each evaluation's runs (seed*/episodes.json): the door (closed; the agent faced it
or never did), the door opened but never passed, or the second room reached without the goal within
the 40 steps. Then, per seed, the picked checkpoint's test success against the fixed 20 epochs
(picked_vs_fixed). Then the validation runs by epoch: three 50-epoch trainings (seeds 0, 2, 4)
checkpointed every 5 epochs (epoch_val50/seedS/epochN/results.json), what the 20 epochs were picked
on, and one 300-epoch training (seed 2) checkpointed every 50 epochs (epoch_val/epoch*/results.json),
what the 50 epochs were picked on.
"""

from __future__ import annotations

import json
import statistics
from pathlib import Path

from adaptformer.evaluation.replay import STAGES, load_episodes, room_counts

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]


def config_schedule() -> tuple[int, tuple[int, ...]]:
    """configs/multiroom.yaml's trainer.max_epochs (the budget Table 1's row uses) and the epochs (counted
    from 1) at which its PlannerCallback rolls out, the candidates of the checkpoint pick."""
    from omegaconf import OmegaConf

    from adaptformer.training.planner_callback import PlannerCallback

    trainer = OmegaConf.to_container(OmegaConf.load(ROOT / "configs/multiroom.yaml").trainer)
    args = next(c.get("init_args", {}) for c in trainer.get("callbacks", []) if c["class_path"].endswith("PlannerCallback"))
    due = PlannerCallback(**args).due
    return int(trainer["max_epochs"]), tuple(e + 1 for e in range(trainer["max_epochs"]) if due(e))


def val_success(path: Path) -> float:
    """Success % of one `adaptformer test` evaluation (its results.json)."""
    return 100 * json.loads(path.read_text())["summaries"]["MultiRoomN2S4"]["success_mean"]


def row(path: Path) -> dict | None:
    rows = json.loads(path.read_text())["rows"]
    for r in rows:
        if r["env"] == "MultiRoomN2S4" and r["method"] == "adaptformer" and not r["stochastic"]:
            return r
    return None


def stages(path: Path) -> dict:
    """Runs per end stage of one evaluation, from replaying its actions (`adaptformer replay --trace rooms`)."""
    return room_counts(load_episodes(path, "MultiRoomN2S4")[1])


KEYS = list(STAGES)


def logged_val(metrics: Path) -> dict[int, float]:
    """Epoch (counted from 1) -> val/success % from a fit's CSV log (the PlannerCallback's rounds)."""
    import csv

    with open(metrics, newline="") as f:
        return {int(r["epoch"]) + 1: 100 * float(r["val/success"]) for r in csv.DictReader(f) if r.get("val/success")}


def picked_epoch(r: dict) -> int | None:
    """Epoch (counted from 1) of the row's best-epoch=E checkpoint; None for last.ckpt."""
    name = Path(r.get("checkpoint") or "").stem
    return int(name.removeprefix("best-epoch=")) + 1 if name.startswith("best-epoch=") else None


def checkpoint_name(r: dict) -> str:
    """How the row's checkpoint was chosen: 'last', or 'best val/success, epoch N'."""
    epoch = picked_epoch(r)
    return r["checkpoint_kind"] if epoch is None else f"{r['checkpoint_kind']}, epoch {epoch}"


def study(title: str, sources: list, folder: Path) -> list[str]:
    """One section: success per training (sources: (name, table1.json, counted)), mean, failure stages;
    with the validation rounds where the trainings logged them (seed*/metrics.csv)."""
    val = {p.parent.name.removeprefix("seed"): logged_val(p) for p in sorted(folder.glob("seed*/metrics.csv"))}
    epochs = sorted({e for v in val.values() for e in v})
    head = "".join(f" validation % epoch {e} |" for e in epochs)
    lines = [f"## {title}", "", f"| training seed |{head} success % (150 runs) | stall rate | train s | eval s | checkpoint |",
             "|---" * (6 + len(epochs)) + "|"]
    values = []
    for name, path, counted in sources:
        r = row(path)
        if r is None:
            continue
        if counted:
            values.append(100 * r["success_mean"])
        cells = "".join(f" {val[name][e]:.1f} |" if e in val.get(name, {}) else " |" for e in epochs)
        lines.append(f"| {name} |{cells} {100 * r['success_mean']:.1f} | {r.get('stall_rate', float('nan')):.2f} | "
                     f"{r['train_seconds']:.0f} | {r['eval_seconds']:.0f} | {checkpoint_name(r)} |")
    mean = statistics.mean(values)
    sd = statistics.stdev(values) if len(values) > 1 else 0.0
    not_counted = len(sources) - len(values)
    lines += ["", f"{len(values)} trainings{f' ({not_counted} repeat not counted)' if not_counted else ''}: mean "
              f"{mean:.1f} %, standard deviation {sd:.1f} points, standard error of the mean "
              f"{sd / len(values) ** 0.5:.1f} (paper 71 %)"]
    runs = [(p.parent.name.removeprefix("seed"), stages(p)) for p in sorted(folder.glob("seed*/episodes.json"))]
    if runs:
        lines += ["", "Where the 150 runs ended (replayed from each evaluation's actions):", "",
                  "| training seed | " + " | ".join(KEYS) + " |", "|---" * (len(KEYS) + 1) + "|"]
        lines += [f"| {name} | " + " | ".join(str(c.get(k, 0)) for k in KEYS) + " |" for name, c in runs]
    return lines + [""]


def val_curve(title: str, trainings: dict[str, Path]) -> list[str]:
    """Validation success by epoch (folder/epochN/results.json) for each training, one column per
    training, with the mean over trainings where every training has that epoch and there are several."""
    found: dict[int, dict[str, float]] = {}
    for label, folder in trainings.items():
        for p in folder.glob("epoch*/results.json"):
            found.setdefault(int(p.parent.name.removeprefix("epoch")), {})[label] = val_success(p)
    if not found:
        return []
    labels = [label for label in trainings if any(label in by for by in found.values())]
    several = len(labels) > 1
    lines = [f"## Validation runs by training epoch ({title})", "",
             "| epochs trained | " + " | ".join(labels) + (" | mean |" if several else " |"),
             "|---" * (len(labels) + 1 + several) + "|"]
    for epoch in sorted(found):
        by = found[epoch]
        cells = [f"{by[label]:.1f}" if label in by else "" for label in labels]
        if several:
            cells.append(f"{statistics.mean(by.values()):.1f}" if len(by) == len(labels) else "")
        lines.append(f"| {epoch} | " + " | ".join(cells) + " |")
    return lines + [""]


def picked_vs_fixed(rounds: tuple[int, ...]) -> list[str]:
    """Per training seed: the test success of the checkpoint picked by validation among the config's
    rounds (epochs 20/25/30) against the fixed 20 epochs of the config before. A seed run with the config has picked30/seedS/;
    for the others the pick is read off their validation curve (epoch_val50/seedS/epochN, the same
    trainings) and tested as epoch_val50/seedS/testN/ (epoch 20: the epochs20/ row, the same weights)."""
    fixed = {p.parent.name.removeprefix("seed"): 100 * row(p)["success_mean"]
             for p in (HERE / "epochs20").glob("seed*/table1.json")}
    lines = ["## Checkpoint picked by validation against a fixed 20 epochs, by training seed", "",
             "| training seed | validation % at epochs " + "/".join(map(str, rounds)) + " | picked epoch | "
             "test % picked | test % 20 epochs | from |", "|---|---|---|---|---|---|"]
    pairs = []
    for seed in sorted(fixed, key=int):
        run = HERE / "picked30" / f"seed{seed}"
        if (run / "table1.json").exists():
            val = logged_val(run / "metrics.csv")
            r = row(run / "table1.json")
            test, picked = 100 * r["success_mean"], picked_epoch(r)
            source = f"picked30/seed{seed}"
        else:
            curve = HERE / "epoch_val50" / f"seed{seed}"
            val = {e: val_success(curve / f"epoch{e}" / "results.json") for e in rounds
                   if (curve / f"epoch{e}" / "results.json").exists()}
            if len(val) < len(rounds):
                continue
            picked = max(rounds, key=lambda e: (val[e], -e))  # the earliest best, as ModelCheckpoint
            tested = curve / f"test{picked}" / "results.json"
            if picked == 20:
                test = fixed[seed]
            elif tested.exists():
                test = val_success(tested)
            else:
                continue
            source = f"epoch_val50/seed{seed}" + ("" if picked == 20 else f"/test{picked}")
        pairs.append((test, fixed[seed]))
        cells = "/".join(f"{val[e]:.1f}" for e in rounds if e in val)
        lines.append(f"| {seed} | {cells} | {picked} | {test:.1f} | {fixed[seed]:.1f} | {source} |")
    if pairs:
        gains = [a - b for a, b in pairs]
        sd = statistics.stdev(gains) if len(gains) > 1 else 0.0
        lines += ["", f"{len(pairs)} trainings: picked {statistics.mean(a for a, _ in pairs):.1f} %, fixed 20 epochs "
                  f"{statistics.mean(b for _, b in pairs):.1f} %; paired gain {statistics.mean(gains):.1f} points "
                  f"(standard error {sd / len(gains) ** 0.5:.1f}), {sum(g > 0 for g in gains)} gain, "
                  f"{sum(g == 0 for g in gains)} equal (paper 71 %)"]
    return lines + [""]


def main() -> int:
    lines, (config, rounds) = [], config_schedule()

    def seeds(folder: Path) -> list:
        return [(p.parent.name.removeprefix("seed"), p, True) for p in sorted(folder.glob("seed*/table1.json"))]

    # the config: N epochs, checkpoint picked by validation rounds (pickedN/seed*/)
    for folder in sorted(HERE.glob("picked*"), key=lambda f: int(f.name.removeprefix("picked"))):
        n = int(folder.name.removeprefix("picked"))
        title = f"{n} epochs, checkpoint picked by the validation runs" + (
            " (configs/multiroom.yaml; seed 0 is Table 1's row)" if n == config else "")
        lines += study(title, seeds(folder), folder)
    lines += picked_vs_fixed(rounds)
    # fixed budgets other than the 300 epochs of before, longest last: epochsN/seed*/table1.json
    for folder in sorted((f for f in HERE.glob("epochs*") if f.name != "epochs300"),
                         key=lambda f: int(f.name.removeprefix("epochs"))):
        lines += study(f"{int(folder.name.removeprefix('epochs'))} epochs, last checkpoint", seeds(folder), folder)
    e300 = HERE / "epochs300"
    # epochs300/seed0 is seed 0 trained a third time, with 1 thread as the second run: the same
    # training again (same success), listed but not counted twice in the mean
    sources = [("0 (Table 1 then)", e300 / "table1_seed0.json", True),
               ("0 (second run)", ROOT / "results/table1_rerun/table1.json", True)]
    sources += [(p.parent.name.removeprefix("seed") + (" (third run)" if p.parent.name == "seed0" else ""), p,
                 p.parent.name != "seed0") for p in sorted(e300.glob("seed*/table1.json"))]
    lines += study("300 epochs (an earlier config)", sources, e300)
    curves = {f"seed {int(f.name.removeprefix('seed'))}": f
              for f in sorted((HERE / "epoch_val50").glob("seed*"), key=lambda f: int(f.name.removeprefix("seed")))}
    lines += val_curve("seeds " + ", ".join(c.removeprefix("seed ") for c in curves) + ", 50-epoch trainings", curves)
    lines += val_curve("seed 2, one 300-epoch training", {"validation success % (60 runs)": HERE / "epoch_val"})
    text = "\n".join(["# MultiRoomN2S4, Adaptformer over training seeds", "", *lines])
    print(text, end="")
    (HERE / "summary.md").write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
