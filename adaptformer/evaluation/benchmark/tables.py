"""The benchmark's outputs: Table 1, Table 2 and Figure 3 as markdown beside the paper's numbers,
with each row's command and wall times, and the JSON of every row."""

from __future__ import annotations

import json
from pathlib import Path

from adaptformer.evaluation import paper
from adaptformer.evaluation.benchmark.cache import OUTPUT_JSON
from adaptformer.evaluation.benchmark.jobs import DEMOS_ROW, METHODS, OWN_PLANNER
from adaptformer.evaluation.report import atomic_write_text, json_default


# ------------------------------------------------------------------ tables
def _pct(x, std=None) -> str:
    if x is None or x != x:
        return "-"
    return f"{100 * x:.0f}" + ("" if std is None or std != std else f" ± {100 * std:.0f}") + " %"


def _paper_cell(e: dict) -> str:
    """The paper's success for e's row, method and setting, as a cell shows it."""
    ref = paper.paper_value(e["env"], e["method"], e["stochastic"])
    return "-" if ref is None else _pct(ref["mean"], ref["std"])


def _cell(e: dict | None) -> str:
    if e is None:
        return "not run"
    return f"{_pct(e['success_mean'], e['success_std'])} (paper {_paper_cell(e)})"


def _md_header(title: str, command: str, note: str) -> list[str]:
    return [f"# {title}", "", f"Written by: `{command}`", "", note, ""]


def _commands_section(entries: list[dict]) -> list[str]:
    """Each entry's own command (rerunning it reproduces that row alone), with its wall times."""
    lines = ["", "Commands (training time is of the shared training of the row's config and method):", ""]
    for e in entries:
        setting = " stochastic" if e.get("stochastic") else ""
        demos = f" {e['demos']} demos" if e.get("demos") else ""
        demos += f" seed {e['train_seed']}" if e.get("train_seed") else ""
        demos += f" ({e['planner']} planner)" if e.get("planner", OWN_PLANNER) != OWN_PLANNER else ""
        code = "".join(f", {what} at {e[k]}" for what, k in (("trained", "train_code"), ("evaluated", "eval_code"))
                       if e.get(k))
        lines.append(f"- {e['env']} {e['method']}{setting}{demos}: `{e['command']}` "
                     f"(train {_dur(e.get('train_seconds'))}, eval {_dur(e.get('eval_seconds'))}{code})")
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
    by: dict[tuple, list[dict]] = {}
    for e in entries:
        by.setdefault((e["env"], e["method"], e["stochastic"], e.get("planner", OWN_PLANNER)), []).append(e)
    lines = _md_header(
        "Table 1: success rate, ours beside the paper's",
        command,
        "Each cell: our success (mean ± std over maps for trajectory rows, over seeds for instruction rows) "
        "and, in brackets, the paper's; where a cell has several training seeds, the mean over them ± its "
        "standard error, with each seed's success after it. Stochastic rows: 20% of the chosen left/right "
        "actions replaced by a uniform pick of the six actions, same checkpoint. `planner`: the planner every "
        "method of the row was evaluated with (paper: Algorithm 2 and no plug-in; extended: every planner "
        "plug-in; config: each checkpoint's own). `episodes` is what this run used (the paper: 50 maps x 5 "
        "starts, or 3 seeds x 50 initialisations); SPL, length / optimum and stall rate are means over seeds.")
    labels = "/".join(paper.METHOD_LABELS[m] for m in methods)
    head = ("| env | setting | planner | " + " | ".join(paper.METHOD_LABELS[m] for m in methods)
            + f" | episodes | SPL ({labels}) | length / optimum | stall rate |")
    lines += [head, "|" + "---|" * (len(methods) + 7)]
    keys = list(dict.fromkeys((e["env"], e["stochastic"], e.get("planner", OWN_PLANNER)) for e in entries))
    for env, st, planner in keys:
        row = [by.get((env, m, st, planner)) for m in methods]
        eps = sorted({str(e["episodes"]) for cell in row if cell for e in cell})
        spl, ratio, stall = ("/".join(_num(_seed_mean(cell, k)) if cell else "-" for cell in row)
                             for k in ("spl", "length_over_optimal", "stall_rate"))
        lines.append(f"| {env} | {'stochastic 0.2' if st else 'deterministic'} | {planner} | "
                     + " | ".join(_seeds_cell(cell) for cell in row) + f" | {', '.join(eps)} | {spl} | {ratio} | {stall} |")
    lines += ["", _settings_note(entries), *_commands_section(entries)]
    return "\n".join(lines) + "\n"


def _by_seed(cell: list[dict]) -> dict[int, dict]:
    """One entry per training seed (a later entry of the same seed replaces an earlier one)."""
    return {e.get("train_seed", 0): e for e in cell}


def _seed_mean(cell: list[dict], key: str):
    from adaptformer.evaluation.metrics import mean_se

    values = [e.get(key) for e in _by_seed(cell).values()]
    return mean_se([v for v in values if v is not None and v == v])[0]


def _mixed_configs(rows) -> list | None:
    """The configs digest of each row where the rows were trained from different configs' text (a row
    written before a config or profile edit: not one training's seeds), else None."""
    digests = [r.get("configs") for r in rows]
    return digests if len(set(digests) - {None}) > 1 else None


def _seeds_cell(cell: list[dict] | None) -> str:
    """One training seed: its success as before; several: mean over seeds ± standard error, per seed
    (listed without a mean where the seeds ran with other settings or were trained from other configs'
    text, by the ``configs`` digest their rows record)."""
    if not cell:
        return _cell(None)
    seeds = _by_seed(cell)
    if len(seeds) == 1:
        return _cell(next(iter(seeds.values())))
    from adaptformer.evaluation.benchmark.cache import run_settings
    from adaptformer.evaluation.metrics import mean_se

    paper_s = _paper_cell(next(iter(seeds.values())))
    order = sorted(seeds)
    per = ", ".join(f"{100 * seeds[s]['success_mean']:.1f}" for s in order)
    if len({json.dumps(run_settings(seeds[s].get("settings")), sort_keys=True, default=str) for s in order}) > 1:
        # seeds run with other settings (e.g. another --override) are not one training's seeds: no mean
        return f"seeds {', '.join(map(str, order))} run with different settings: {per} % (paper {paper_s})"
    if digests := _mixed_configs([seeds[s] for s in order]):  # no mean
        return (f"seeds {', '.join(map(str, order))} trained from different configs "
                f"({', '.join(d or '?' for d in digests)}): {per} % (paper {paper_s})")
    m, se = mean_se([seeds[s]["success_mean"] for s in order])
    return f"{_pm(m, se)} % over seeds {', '.join(map(str, order))} ({per}) (paper {paper_s})"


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
        if s.get("profile"):
            part += f", profile {s['profile']}"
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


def seed_summary(entries: list[dict]) -> list[dict]:
    """Table 2 over training seeds: per (env, planner, method) the mean success over seeds with its
    standard error (std over seeds / sqrt(n), None for one seed), and each ablation's drop against
    the full model as a paired difference over the seeds both have (mean and standard error). A group
    whose seeds were trained from different configs' text (the rows' ``configs`` digests) is marked
    ``mixed_configs`` (the digest per seed); its markdown cell lists the seeds without a mean or drop."""
    from adaptformer.evaluation.metrics import mean_se

    groups: dict[tuple, dict[int, dict]] = {}
    for e in entries:
        groups.setdefault((e["env"], e.get("planner", OWN_PLANNER), e["method"]), {})[e.get("train_seed", 0)] = e

    out = []
    for (env, planner, method), by_seed in groups.items():
        seeds = sorted(by_seed)
        m, se = mean_se([by_seed[s]["success_mean"] for s in seeds])
        row = {"env": env, "planner": planner, "method": method, "seeds": seeds, "success_mean": m,
               "success_se": se, "per_seed": [by_seed[s]["success_mean"] for s in seeds],
               "spl_mean": mean_se([by_seed[s].get("spl") for s in seeds if by_seed[s].get("spl") is not None])[0]}
        if digests := _mixed_configs([by_seed[s] for s in seeds]):
            row["mixed_configs"] = digests
        full = groups.get((env, planner, "adaptformer"), {})
        both = [s for s in seeds if s in full]
        if method != "adaptformer" and both:
            d, dse = mean_se([full[s]["success_mean"] - by_seed[s]["success_mean"] for s in both])
            row.update({"drop_mean": d, "drop_se": dse, "drop_seeds": both})
        out.append(row)
    return out


def _pm(m, se) -> str:
    if m is None:
        return "-"
    return f"{100 * m:.1f}" + ("" if se is None else f" ± {100 * se:.1f}")


# Table 2 rows of the variants in configs/variants/ (the paper's table has none)
VARIANT_LABELS = {
    "entropy_policy": "full, entropy of π (measure: policy)",
    "disc_plan": "full, plan fakes (fakes: plan)",
}


def table2_markdown(entries: list[dict], command: str) -> str:
    lines = _md_header(
        "Table 2: ablations of Adaptformer, ours beside the paper's",
        command,
        "Each ablation is an overlay in configs/ablations/ on the row's config; `full` is Adaptformer "
        "itself (Table 1). Success: mean over training seeds ± its standard error (none with one seed: "
        "an anecdote), each seed's success being over the protocol's episodes. Drop: full minus "
        "ablation, paired over the seeds both have, ± its standard error; in brackets the paper's. "
        "A variant (configs/variants/) is the full model with one plug-in as the paper's text writes it; "
        "its drop is full minus variant (negative: the variant is better); the paper has no such row.")
    lines += ["| env | planner | ablation | seeds | success % (paper) | drop, points (paper) | per seed | SPL |",
              "|---|---|---|---|---|---|---|---|"]
    for r in seed_summary(entries):
        label = ("full (Adaptformer)" if r["method"] == "adaptformer"
                 else paper.ABLATION_LABELS.get(r["method"]) or VARIANT_LABELS.get(r["method"], r["method"]))
        ref = paper.TABLE2.get(r["env"], {}).get(r["method"])
        full_ref = paper.paper_value(r["env"], "adaptformer", False) if r["method"] == "adaptformer" else None
        ref_s = _pct(ref["mean"], ref["std"]) if ref else (_pct(full_ref["mean"], full_ref["std"]) if full_ref else "-")
        drop, success = "-", _pm(r["success_mean"], r["success_se"])
        if r.get("mixed_configs"):
            success = f"seeds trained from different configs ({', '.join(d or '?' for d in r['mixed_configs'])})"
        elif "drop_mean" in r:
            drop = f"{_pm(r['drop_mean'], r['drop_se'])} (paper {_pct(ref['drop'], ref['drop_std']) if ref else '-'})"
        per = ", ".join(f"{100 * x:.0f}" for x in r["per_seed"])
        lines.append(f"| {r['env']} | {r['planner']} | {label} | {len(r['seeds'])} | {success}"
                     f" ({ref_s}) | {drop} | {per} | {_num(r['spl_mean'])} |")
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


def write_outputs(table: str, entries: list[dict], out: Path, command: str) -> list[Path]:
    out = Path(out)
    body = {"rows": entries, "command": command}
    if table == "2":
        body["summary"] = seed_summary(entries)  # over training seeds: means, standard errors, paired drops
    payload = json.dumps(body, indent=2, default=json_default) + "\n"
    if table == "1":
        paths = [out / OUTPUT_JSON[table], out / "table1.md"]
        md = table1_markdown(entries, command)
    elif table == "2":
        paths = [out / OUTPUT_JSON[table], out / "table2.md"]
        md = table2_markdown(entries, command)
    else:
        paths = [out / OUTPUT_JSON[table], out / "demos_vs_success.md"]
        md = demos_markdown(entries, command)
    atomic_write_text(paths[0], payload)
    atomic_write_text(paths[1], md)
    if table == "demos":
        paths.append(out / "demos_vs_success.png")
        from adaptformer.evaluation.figures import plot_demos

        plot_demos(entries, paths[-1], DEMOS_ROW)
    return paths
