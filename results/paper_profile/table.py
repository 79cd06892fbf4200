"""The paper profile against the defaults (docs/deviations.md), from the benchmark tables of its runs.

    python results/paper_profile/table.py > results/paper_profile/table.md

Rows, per method: with the defaults (Adaptformer: results/table2.json, Table 2's `full` rows, training
seeds 0-2; LEAP and LEAP⊖GC: results/table1.json, seed 0), under the paper profile (the rows without an
--override or --planner of results/paper_profile/table1.json and its folders, e.g. `leap/`) and with one
addition set back on over the profile (results/paper_profile/<addition>/table1.json, its --override and
--planner in the row; the folders of one setting, e.g. its seed 0 and its seeds 1-2, merged).
Per (row, method, planner preset, setting): success mean ± standard error over the training seeds, each
seed's success, the change against the defaults and against the profile (mean ± standard error of the
per-seed differences, over the seeds both hold; one seed: an anecdote, no error), SPL. Deterministic
actions only (the rows Table 2 has).

Each row records the digest of the configs' text it was trained from (the row config, the method overlay
and the profile). Rows of the profile as it is now are "paper profile"; rows trained from an earlier text
of it keep that version's name (PROFILE_VERSIONS: v1 left the state token's extra features on, the
default `model.state_features: true`), and an addition is compared with the profile rows of its own
version; an earlier version itself with the profile as it is now (what its difference is worth).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

HERE = Path(__file__).resolve().parent
METHODS = ("adaptformer", "leap", "leap_no_gc")
# the defaults' rows: Adaptformer's from Table 2 (training seeds 0-2), LEAP's and LEAP⊖GC's from Table 1 (seed 0)
DEFAULT = {"adaptformer": HERE.parent / "table2.json", "leap": HERE.parent / "table1.json",
           "leap_no_gc": HERE.parent / "table1.json"}
# digests of earlier profile texts (GoToSeqS5R2 and GoToObjMazeS4G2 Adaptformer, GoToSeqS5R2 LEAP and
# LEAP⊖GC) -> the version's name: v1, the profile before it set model.state_features false (b313374)
PROFILE_VERSIONS = {"88a18aa2": "v1", "5baf5500": "v1", "370fd147": "v1", "cf6a592c": "v1"}
VERSION_LABELS = {"v1": "v1 (model.state_features=true)"}
_NOW: dict[tuple, str] = {}


def _version(r: dict) -> str:
    """"" for a row trained from the profile's text as it is now, else the earlier version's name."""
    from adaptformer.evaluation.benchmark.cache import current_digest

    key = (r["env"], r["method"])
    if key not in _NOW:
        _NOW[key] = current_digest(r, HERE.parents[1] / "configs" / "profiles" / "paper.yaml")
    digest = r.get("configs")
    if digest is None or digest == _NOW[key]:
        return ""
    return PROFILE_VERSIONS.get(digest, f"@{digest}")


def _added(r: dict) -> list[str]:
    """What a row sets over the profile: its --override and --planner settings."""
    return r["settings"].get("overrides", []) + [f"--planner {x}" for x in r["settings"].get("planner") or []]


def _rows(path: Path, method: str, overridden: bool = False, defaults: bool = False) -> dict:
    """(env, planner) -> {seed: row} of the file's deterministic rows of this method, those with an
    --override or --planner or those without (a benchmark --out may also list the rows its --work holds
    of other runs). ``defaults``: the defaults' own rows, whatever overrides they were run with."""
    out: dict = {}
    if not path.exists():
        return out
    for r in json.loads(path.read_text())["rows"]:
        if r.get("method") != method or r.get("stochastic") or r.get("planner") not in ("paper", "extended"):
            continue
        if not defaults and (r["settings"].get("profile") is None or bool(_added(r)) != overridden):
            continue
        out.setdefault((r["env"], r["planner"]), {})[int(r.get("train_seed") or 0)] = r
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


def settings(method: str) -> list[tuple[str, str, dict]]:
    """(label, the label of the profile it is compared with, rows) of the defaults, the profile (each
    version) and each addition over it, in that order, for one method."""
    profiles: dict[str, dict] = {}  # version -> rows
    additions: dict[tuple[str, str], dict] = {}  # (version, setting) -> rows; one setting may lie in several folders
    for table in [HERE / "table1.json", *sorted(HERE.glob("*/table1.json"))]:
        for key, seeds in _rows(table, method).items():
            for seed, r in seeds.items():
                profiles.setdefault(_version(r), {}).setdefault(key, {})[seed] = r
        for key, seeds in _rows(table, method, overridden=True).items():
            for seed, r in seeds.items():  # each row under its own setting (a file may hold several)
                additions.setdefault((_version(r), ", ".join(sorted(_added(r)))), {}).setdefault(key, {})[seed] = r

    def name(version: str) -> str:
        return "paper profile" + (f" {VERSION_LABELS.get(version, version)}" if version else "")

    out = [("defaults", "", _rows(DEFAULT[method], method, defaults=True))]
    # an earlier version is compared with the profile as it is now: its change is what that version's
    # difference (v1: model.state_features true) is worth over the profile, paired per seed
    out += [(name(v), name("") if v and "" in profiles else "", profiles[v]) for v in sorted(profiles)]
    for (v, setting), rows in additions.items():
        if rows:
            out.append(((f"profile {v} + " if v else "profile + ") + setting, name(v), rows))
    return out


def table() -> str:
    lines = ["| row | method | planner | setting | seeds | success % | per seed | change against the defaults | "
             "change against the profile (its version) | SPL |", "|---|---|---|---|---|---|---|---|---|---|"]
    for method in METHODS:
        lines += _method_lines(method)
    return "\n".join(lines) + "\n"


def _method_lines(method: str) -> list[str]:
    named = settings(method)
    default = named[0][2]
    base = {label: rows for label, _, rows in named}
    keys = sorted({k for _, _, rows in named[1:] for k in rows})
    lines = []
    for key in keys:
        for label, against, rows in named:
            seeds = rows.get(key)
            if not seeds:
                continue
            per_seed = ", ".join(f"{100 * seeds[s]['success_mean']:.0f}" for s in sorted(seeds))
            spl = sum(r["spl"] for r in seeds.values()) / len(seeds)
            vs_default = "-" if label == "defaults" else _change(default.get(key, {}), seeds)
            vs_profile = "-" if not against else _change(base.get(against, {}).get(key, {}), seeds)
            lines.append(f"| {key[0]} | {method} | {key[1]} | {label} | {','.join(map(str, sorted(seeds)))} | "
                         f"{_success(seeds)} | {per_seed} | {vs_default} | {vs_profile} | {spl:.2f} |")
    return lines


if __name__ == "__main__":
    print(table(), end="")
