"""The markdown table of planner settings compared on validation maps: one row per sub-folder holding an
`adaptformer test` results.json (used by <folder>/summarize.py)."""

import json
from pathlib import Path


def planner_table(here: Path, order, label=None, count: str | None = "maps", digits: int = 0) -> str:
    """Rows in `order` (sub-folder names; missing ones skipped), labelled by label[name] or the name.
    count names what every row has the same number of ("maps", "runs"); None adds an episodes column."""
    label = label or {}
    head = f"success % ({{n}} {count})" if count else "success % | episodes"
    lines = [f"| planner setting | {head} | SPL | successful length / BFS optimum | stall rate | command |",
             "|---|---|---|---|---|---|" + ("" if count else "---|")]
    n = None
    for name in order:
        f = Path(here) / name / "results.json"
        if not f.exists():
            continue
        d = json.loads(f.read_text())
        (s,) = d["summaries"].values()
        n = s.get("groups") or s.get("episodes")
        cmd = d["meta"]["command"].split(" --out ")[0]
        eps = "" if count else f" {s['episodes']} |"
        lines.append(f"| {label.get(name, name)} | {100 * s['success_mean']:.{digits}f} |{eps} {s['spl']:.2f} | "
                     f"{s['mean_length_success']:.{digits}f} / {s['mean_optimal_success']:.{digits}f} | "
                     f"{s['stall_rate']:.2f} | `{cmd}` |")
    lines[0] = lines[0].format(n=n if n is not None else "?")
    return "\n".join(lines) + "\n"
