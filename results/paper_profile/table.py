"""The paper profile against the defaults (docs/deviations.md), from the benchmark tables of its runs.

    python results/paper_profile/table.py > results/paper_profile/table.md

Rows: Adaptformer with the defaults (results/table2.json, Table 2's `full` rows: the same rows, training
seeds and presets), under the paper profile (results/paper_profile/table1.json) and with one addition set
back on over the profile (results/paper_profile/<addition>/table1.json, its --override and --planner in the row; the
folders of one --override, e.g. its seed 0 and its seeds 1-2, merged).
Per (row, planner preset, setting): success mean ± standard error over the training seeds, each seed's
success, the change against the defaults and against the profile (mean ± standard error of the per-seed
differences, over the seeds both hold; one seed: an anecdote, no error), SPL. Deterministic actions only
(the rows Table 2 has).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

HERE = Path(__file__).resolve().parent
DEFAULT = HERE.parent / "table2.json"


def _rows(path: Path, overridden: bool = False, method: str = "adaptformer") -> dict:
    """(env, planner) -> {seed: row} of the file's deterministic rows of this method, those with an
    --override or those without (a benchmark --out also lists the rows its --work holds of other runs)."""
    out: dict = {}
    for r in json.loads(path.read_text())["rows"]:
        if r.get("method") != method or r.get("stochastic") or "train_seed" not in r or r.get("planner") == "config":
            continue
        if bool(r["settings"].get("overrides")) != overridden:
            continue
        out.setdefault((r["env"], r["planner"]), {})[int(r["train_seed"])] = r
    return out


def _mse(values: list[float], sign: str = "+") -> str:
    """Mean ± standard error over seeds (one seed: the value, marked)."""
    m = sum(values) / len(values)
    if len(values) < 2:
        return f"{m:{sign}.1f} (1 seed)"
    se = math.sqrt(sum((v - m) ** 2 for v in values) / (len(values) - 1) / len(values))
    return f"{m:{sign}.1f} ± {se:.1f}"


def _success(seeds: dict) -> str:
    return _mse([100 * r["success_mean"] for r in seeds.values()], sign="")


def _change(a: dict, b: dict) -> str:
    both = sorted(set(a) & set(b))
    if not both:
        return "-"
    return _mse([100 * (b[s]["success_mean"] - a[s]["success_mean"]) for s in both])


def settings() -> list[tuple[str, dict]]:
    """(label, rows) of the defaults, the profile and each addition over it, in that order."""
    additions: dict[str, dict] = {}  # one setting's runs (rows, seeds) may lie in several folders
    for table in sorted(HERE.glob("*/table1.json")):
        rows = _rows(table, overridden=True)
        overrides = {o for seeds in rows.values() for r in seeds.values()
                     for o in r["settings"].get("overrides", []) + [f"--planner {x}" for x in r["settings"].get("planner") or []]}
        merged = additions.setdefault(f"profile + {', '.join(sorted(overrides)) or table.parent.name}", {})
        for key, seeds in rows.items():
            merged.setdefault(key, {}).update(seeds)
    return [("defaults", _rows(DEFAULT)), ("paper profile", _rows(HERE / "table1.json")), *additions.items()]


def table() -> str:
    named = settings()
    default, profile = named[0][1], named[1][1]
    keys = sorted({k for _, rows in named[1:] for k in rows})
    lines = ["| row | planner | setting | seeds | success % | per seed | change against the defaults | "
             "change against the profile | SPL |", "|---|---|---|---|---|---|---|---|---|"]
    for key in keys:
        for label, rows in named:
            seeds = rows.get(key)
            if not seeds:
                continue
            per_seed = ", ".join(f"{100 * seeds[s]['success_mean']:.0f}" for s in sorted(seeds))
            spl = sum(r["spl"] for r in seeds.values()) / len(seeds)
            vs_default = "-" if label == "defaults" else _change(default.get(key, {}), seeds)
            vs_profile = "-" if label in ("defaults", "paper profile") else _change(profile.get(key, {}), seeds)
            lines.append(f"| {key[0]} | {key[1]} | {label} | {','.join(map(str, sorted(seeds)))} | {_success(seeds)} "
                         f"| {per_seed} | {vs_default} | {vs_profile} | {spl:.2f} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    print(table(), end="")
