"""`adaptformer finetune report RUN ... --out DIR`: the learning curve of fine-tuning runs.

Each point is one evaluation of one run's round checkpoint on one row (``RUN/eval/round-K/results.json``,
the paper's planner), a row as in ``results/table1.json`` plus ``online_episodes`` and ``round``.
``curve.md`` gives mean ± standard error over training seeds per (row, method, variant, online
episodes), the paired change from round 0 (the offline model) per training seed, and the reference
rows (``--reference LABEL=RESULTS.json``: ``adaptformer test`` results on the same rows, e.g. the offline
checkpoint under the extended preset); ``curve.png`` plots success against online episodes.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from adaptformer.online.runfiles import ADDED_SETTINGS, RETIRED_SETTINGS, RUN_FILE, FinetuneError, FinetuneSettings

METHOD_OF_SOURCE = {"augmentation": "adaptformer", "oracle": "leap", "none": "leap_no_gc"}
KEYS = ("success_mean", "success_std", "spl", "length_over_optimal", "mean_length_success", "mean_optimal_success",
        "stall_rate", "episodes", "groups")


def variant_label(settings: dict) -> str:
    """"online" and the settings that differ from the defaults (the preset first: a run whose rollouts used
    the extended planner's rules is labelled so)."""
    parts = variant_parts(settings)
    return "online" + (f" ({'; '.join(parts)})" if parts else "")


def variant_parts(settings: dict) -> list[str]:
    """The settings of a run that differ from the defaults, each as ``key=value``."""
    d = FinetuneSettings(env="").__dict__
    parts = []
    if settings.get("preset", "paper") != "paper":
        parts.append(f"rollouts: {settings['preset']} preset")
    d.update({key: kept for key, (kept, _) in RETIRED_SETTINGS.items()})
    for key in ("entropy", "beta", "temperature", "online_fraction", "lr", "steps", "episodes", "max_steps", "buffer",
                "cut_loops", *RETIRED_SETTINGS):
        value = settings.get(key, ADDED_SETTINGS.get(key, d[key]))  # a run recorded before a setting had its old value
        if value != d[key]:
            parts.append(f"{key}={value}")
    if settings.get("planner"):
        parts.append("planner " + ",".join(f"{k}={v}" for k, v in sorted(settings["planner"].items())))
    return parts


def run_rows(run: Path) -> list[dict]:
    """The curve's rows of one run folder."""
    run = Path(run)
    p = run / RUN_FILE
    if not p.exists():
        raise FinetuneError(f"{run} is not a fine-tuning run (no {RUN_FILE}): pass the --out folder of `adaptformer finetune`")
    record = json.loads(p.read_text())
    settings = record.get("settings", {})
    rows = []
    for res in sorted([*(run / "eval").glob("round-*/results.json"), *(run / "eval-val").glob("round-*/results.json")]):
        data = json.loads(res.read_text())
        meta = data.get("meta", {})
        split = meta.get("split", "test")
        r = int(res.parent.name.split("-")[1])
        for env, summary in data.get("summaries", {}).items():
            rows.append({
                "env": env, "method": METHOD_OF_SOURCE.get(meta.get("goal_source"), str(meta.get("goal_source"))),
                "variant": variant_label(settings) + ("" if split == "test" else f" [{split} maps]"),
                "switches": variant_parts(settings),
                "split": split, "planner": "paper", "train_seed": record.get("train_seed"),
                "start_entropy": (record.get("start_model") or {}).get("entropy"),
                "online_seed": settings.get("seed"), "round": r, "online_episodes": r * int(settings.get("episodes", 0)),
                **{k: summary.get(k) for k in KEYS},
                "checkpoint": meta.get("checkpoint"), "run": str(run), "finetune_env": settings.get("env"),
                "eval_code": meta.get("code"), "train_code": record.get("code"),
            })
    return rows


def _mean_se(values: list[float]) -> tuple[float, float]:
    v = [x for x in values if x is not None and not (isinstance(x, float) and math.isnan(x))]
    if not v:
        return float("nan"), float("nan")
    m = float(np.mean(v))
    return m, (float(np.std(v, ddof=1) / math.sqrt(len(v))) if len(v) > 1 else float("nan"))


def _fmt(m: float, se: float, pct: bool = True) -> str:
    if math.isnan(m):
        return "-"
    k = 100 if pct else 1
    body = f"{k * m:.1f}" if pct else f"{m:.2f}"
    return body + ("" if math.isnan(se) else (f" ± {k * se:.1f}" if pct else f" ± {se:.2f}"))


def reference_rows(items: list[str]) -> list[dict]:
    rows = []
    for item in items:
        label, sep, path = item.partition("=")
        if not sep or not label or not path:
            raise FinetuneError(f"--reference takes LABEL=RESULTS.json, got {item!r}")
        p = Path(path)
        if not p.is_file():
            raise FinetuneError(f"--reference {label}: {p} is not a file: pass the results.json of `adaptformer test`")
        data = json.loads(p.read_text())
        meta = data.get("meta", {})
        for env, summary in data.get("summaries", {}).items():
            rows.append({"env": env, "label": label, "train_seed": meta.get("train_seed"), "path": str(p),
                         "preset": meta.get("preset"), **{k: summary.get(k) for k in KEYS}})
    return rows


def markdown(rows: list[dict], refs: list[dict], command: str) -> str:
    lines = ["# Online fine-tuning: test success against online episodes", "",
             f"Written by: `{command}`", "",
             "Each cell: mean ± standard error over training seeds (n seeds) of the success on the paper's test maps "
             "and protocol (the validation maps where the variant says `[val maps]`) under the paper's planner "
             "(Algorithm 2, no planner plug-in); round 0 is the offline checkpoint. `paired` is the change from "
             "round 0 on the same training seed (mean ± SE); one seed is an anecdote, its SE is left out.", ""]
    groups: dict = {}
    for r in rows:
        groups.setdefault((r["env"], r["method"], r.get("start_entropy"), r["variant"]), {}).setdefault(
            r["online_episodes"], []).append(r)
    lines += ["| env | method | entropy reading of the model | variant | online episodes | seeds | success % | "
              "paired vs round 0 | SPL | length / optimum |", "|---|---|---|---|---|---|---|---|---|---|"]
    for (env, method, reading, variant), by_n in sorted(groups.items(), key=lambda kv: tuple(map(str, kv[0]))):
        base = {r["train_seed"]: r["success_mean"] for r in by_n.get(0, [])}
        for n in sorted(by_n):
            pts = by_n[n]
            m, se = _mean_se([r["success_mean"] for r in pts])
            diffs = [r["success_mean"] - base[r["train_seed"]] for r in pts if r["train_seed"] in base]
            dm, dse = _mean_se(diffs) if n else (float("nan"), float("nan"))
            spl, spl_se = _mean_se([r["spl"] for r in pts])
            lo, lo_se = _mean_se([r["length_over_optimal"] for r in pts])
            lines.append(f"| {env} | {method} | {reading or '-'} | {variant} | {n} | {len(pts)} | {_fmt(m, se)} | "
                         f"{_fmt(dm, dse) if n else '-'} | {_fmt(spl, spl_se, False)} | {_fmt(lo, lo_se, False)} |")
    lines += switch_lines(rows)
    if refs:
        lines += ["", "References (the same rows, `adaptformer test`):", "",
                  "| env | reference | seeds | success % | SPL | length / optimum |", "|---|---|---|---|---|---|"]
        by: dict = {}
        for r in refs:
            by.setdefault((r["env"], r["label"]), []).append(r)
        for (env, label), pts in sorted(by.items()):
            m, se = _mean_se([r["success_mean"] for r in pts])
            spl, spl_se = _mean_se([r["spl"] for r in pts])
            lo, lo_se = _mean_se([r["length_over_optimal"] for r in pts])
            lines.append(f"| {env} | {label} | {len(pts)} | {_fmt(m, se)} | {_fmt(spl, spl_se, False)} | "
                         f"{_fmt(lo, lo_se, False)} |")
    return "\n".join(lines) + "\n"


def switch_lines(rows: list[dict]) -> list[str]:
    """The table of each variant against every variant of the same row whose switches are a part of its
    own (the run without the extra switches), paired by training seed at the same online episodes."""
    cells: dict = {}
    for r in rows:
        key = (r["env"], r["method"], r.get("start_entropy"), r["split"])
        cells.setdefault(key, {}).setdefault(tuple(r.get("switches", ())), {}).setdefault(
            r["online_episodes"], {})[r["train_seed"]] = r["success_mean"]
    out = []
    for (env, method, reading, split), variants in sorted(cells.items(), key=lambda kv: tuple(map(str, kv[0]))):
        for mine, by_n in sorted(variants.items()):
            for theirs, their_n in sorted(variants.items()):
                if not set(theirs) < set(mine):
                    continue
                for n in sorted(set(by_n) & set(their_n) - {0}):
                    seeds = sorted(set(by_n[n]) & set(their_n[n]), key=str)
                    if not seeds:
                        continue
                    dm, dse = _mean_se([by_n[n][k] - their_n[n][k] for k in seeds])
                    a, _ = _mean_se([by_n[n][k] for k in seeds])
                    b, _ = _mean_se([their_n[n][k] for k in seeds])
                    extra = "; ".join(x for x in mine if x not in theirs)
                    out.append(f"| {env} | {method} | {reading or '-'} | {extra} | {'; '.join(theirs) or '-'} | {n} | "
                               f"{', '.join(map(str, seeds))} | {_fmt(a, float('nan'))} | {_fmt(b, float('nan'))} | "
                               f"{_fmt(dm, dse)} |")
    if not out:
        return []
    return ["", "Switches, paired: each variant against the run of the same row without its extra switches, on the "
                "training seeds both ran, at the same online episodes (success %, mean over those seeds):", "",
            "| env | method | entropy reading of the model | switch | over | online episodes | seeds | with | "
            "without | paired difference |", "|---|---|---|---|---|---|---|---|---|---|", *out]


def figure(rows: list[dict], refs: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    envs = sorted({r["env"] for r in rows})
    fig, axes = plt.subplots(1, len(envs), figsize=(4.5 * len(envs), 3.6), squeeze=False)
    for ax, env in zip(axes[0], envs):
        lines: dict = {}
        for r in rows:
            if r["env"] == env:
                label = f"{r['method']} ({r.get('start_entropy') or '-'} entropy) {r['variant']}"
                lines.setdefault(label, {}).setdefault(r["online_episodes"], []).append(
                    r["success_mean"])
        for label, by_n in sorted(lines.items()):
            xs = sorted(by_n)
            ms = [_mean_se(by_n[x]) for x in xs]
            m = np.array([100 * a for a, _ in ms])
            se = np.array([0.0 if math.isnan(b) else 100 * b for _, b in ms])
            ax.plot(xs, m, marker="o", label=label)
            ax.fill_between(xs, m - se, m + se, alpha=0.2)
        by_label: dict = {}
        for x in refs:
            if x["env"] == env:
                by_label.setdefault(x["label"], []).append(x["success_mean"])
        for i, (label, values) in enumerate(sorted(by_label.items())):
            m, _ = _mean_se(values)
            ax.axhline(100 * m, ls="--", color=f"C{(i + 3) % 10}", label=f"{label}")
        ax.set_title(env, fontsize=9)
        ax.set_xlabel("online episodes")
        ax.set_ylabel("test success % (paper planner)")
        ax.set_ylim(-2, 102)
        ax.legend(fontsize=6)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)


def report_main(argv: list[str]) -> dict:
    p = argparse.ArgumentParser(prog="adaptformer finetune report", exit_on_error=False,
                                description="Write the learning curve (curve.json, curve.md, curve.png) of "
                                            "fine-tuning runs.")
    p.add_argument("runs", nargs="+", help="run folders of `adaptformer finetune` (their eval/round-*/results.json)")
    p.add_argument("--out", required=True, help="folder for curve.json, curve.md and curve.png")
    p.add_argument("--reference", action="append", default=[], metavar="LABEL=RESULTS.json",
                   help="results.json of `adaptformer test` shown beside the curve (repeatable; one per seed)")
    p.add_argument("--split", choices=("test", "val", "all"), default="all",
                   help="the evaluations shown: the test maps, the validation maps, or both (default)")
    p.add_argument("--no-figure", action="store_true")
    args = p.parse_args(argv)
    from adaptformer.evaluation.report import atomic_write_text

    rows = [row for run in args.runs for row in run_rows(Path(run)) if args.split in ("all", row["split"])]
    if not rows:
        raise FinetuneError("no evaluated rounds in those runs: run `adaptformer finetune ... --eval-every N`")
    refs = reference_rows(args.reference)
    command = "adaptformer finetune report " + " ".join(argv)
    out = Path(args.out)
    atomic_write_text(out / "curve.json", json.dumps({"command": command, "rows": rows, "references": refs},
                                                     indent=1) + "\n")
    atomic_write_text(out / "curve.md", markdown(rows, refs, command))
    if not args.no_figure:
        figure(rows, refs, out / "curve.png")
    print(f"wrote {out / 'curve.json'}, {out / 'curve.md'}" + ("" if args.no_figure else f", {out / 'curve.png'}"))
    return {"rows": rows, "references": refs}
