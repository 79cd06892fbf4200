"""The benchmark's outputs: Table 1, Table 2 and Figure 3 as markdown beside the paper's numbers,
with each row's command and wall times, and the JSON of every row."""

from __future__ import annotations

import json
from pathlib import Path

from adaptformer.evaluation import paper
from adaptformer.evaluation.benchmark.cache import OUTPUT_JSON
from adaptformer.evaluation.benchmark.jobs import DEMOS_ROW, METHODS, OWN_PLANNER, ROW_CONFIG, TrainSpec
from adaptformer.evaluation.report import _json_default, atomic_write_text


# ------------------------------------------------------------------ tables
def _pct(x, std=None) -> str:
    if x is None or x != x:
        return "-"
    return f"{100 * x:.0f}" + ("" if std is None or std != std else f" ± {100 * std:.0f}") + " %"


def _cell(e: dict | None) -> str:
    if e is None:
        return "not run"
    ref = paper.paper_value(e["env"], e["method"], e["stochastic"])
    paper_s = "-" if ref is None else _pct(ref["mean"], ref["std"])
    return f"{_pct(e['success_mean'], e['success_std'])} (paper {paper_s})"


def _md_header(title: str, command: str, note: str) -> list[str]:
    return [f"# {title}", "", f"Written by: `{command}`", "", note, ""]


def _commands_section(entries: list[dict]) -> list[str]:
    """Each entry's own command (rerunning it reproduces that row alone), with its wall times."""
    lines = ["", "Commands (training time is of the shared training of the row's config and method):", ""]
    for e in entries:
        setting = " stochastic" if e.get("stochastic") else ""
        demos = f" {e['demos']} demos" if e.get("demos") else ""
        lines.append(f"- {e['env']} {e['method']}{setting}{demos}: `{e['command']}` "
                     f"(train {_dur(e.get('train_seconds'))}, eval {_dur(e.get('eval_seconds'))})")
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
    by = {(e["env"], e["method"], e["stochastic"], e.get("planner", OWN_PLANNER)): e for e in entries}
    lines = _md_header(
        "Table 1: success rate, ours beside the paper's",
        command,
        "Each cell: our success (mean ± std over maps for trajectory rows, over seeds for instruction rows) "
        "and, in brackets, the paper's. Stochastic rows: 20% of the chosen left/right actions replaced by a "
        "uniform pick of the six actions, same checkpoint. `planner`: the planner every method of the row "
        "was evaluated with (paper: Algorithm 2 and no plug-in; extended: every planner plug-in; config: "
        "each checkpoint's own). `episodes` is what this run used (the paper: 50 maps x 5 starts, or 3 "
        "seeds x 50 initialisations).")
    labels = "/".join(paper.METHOD_LABELS[m] for m in methods)
    head = ("| env | setting | planner | " + " | ".join(paper.METHOD_LABELS[m] for m in methods)
            + f" | episodes | SPL ({labels}) | length / optimum | stall rate |")
    lines += [head, "|" + "---|" * (len(methods) + 7)]
    keys = list(dict.fromkeys((e["env"], e["stochastic"], e.get("planner", OWN_PLANNER)) for e in entries))
    for env, st, planner in keys:
        row = [by.get((env, m, st, planner)) for m in methods]
        eps = sorted({str(e["episodes"]) for e in row if e})
        spl, ratio, stall = ("/".join(_num(e.get(k)) if e else "-" for e in row)
                             for k in ("spl", "length_over_optimal", "stall_rate"))
        lines.append(f"| {env} | {'stochastic 0.2' if st else 'deterministic'} | {planner} | "
                     + " | ".join(_cell(e) for e in row) + f" | {', '.join(eps)} | {spl} | {ratio} | {stall} |")
    lines += ["", _settings_note(entries), *_commands_section(entries)]
    return "\n".join(lines) + "\n"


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


def _epochs(e: dict) -> str:
    """The training's epoch budget: --epochs where given, else the row config's trainer.max_epochs."""
    given = (e.get("settings") or {}).get("epochs")
    if given:
        return str(given)
    config = ROW_CONFIG.get(e["env"])
    if config is None:
        return "-"
    epochs = (TrainSpec(config, e["method"]).load_row_config().get("trainer") or {}).get("max_epochs")
    return str(epochs) if epochs else "-"


def table2_markdown(entries: list[dict], command: str) -> str:
    lines = _md_header(
        "Table 2: ablations of Adaptformer, ours beside the paper's",
        command,
        "Each ablation is an overlay in configs/ablations/ on the row's config; `full` is Adaptformer "
        "itself (Table 1). Drop: full minus ablation, ours and (in brackets) the paper's.")
    lines += ["| env | ablation | success (paper) | drop vs full (paper) | episodes | epochs | SPL | stall rate |",
              "|---|---|---|---|---|---|---|---|"]
    for env in dict.fromkeys(e["env"] for e in entries):
        full = next((e for e in entries if e["env"] == env and e["method"] == "adaptformer"), None)
        for e in [x for x in entries if x["env"] == env]:
            label = "full (Adaptformer)" if e["method"] == "adaptformer" else paper.ABLATION_LABELS[e["method"]]
            drop = "-"
            if e["method"] in paper.ABLATION_LABELS:
                ref = paper.TABLE2.get(env, {}).get(e["method"])
                ours = "-" if full is None else f"{100 * (full['success_mean'] - e['success_mean']):.0f} %"
                drop = f"{ours} (paper {_pct(ref['drop'], ref['drop_std']) if ref else '-'})"
            lines.append(f"| {env} | {label} | {_cell(e)} | {drop} | {e['episodes']} | {_epochs(e)} "
                         f"| {_num(e.get('spl'))} | {_num(e.get('stall_rate'))} |")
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
    payload = json.dumps({"rows": entries, "command": command}, indent=2, default=_json_default) + "\n"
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
