"""Collect results/local/*/results.json into results/local/table.md (run: python results/local/summarize.py)."""

import json
from pathlib import Path

HERE = Path(__file__).parent
PAPER = {  # paper Table 1, success % (Ours / LEAP / LEAP without GC); the paper has no single-goal row
    ("GoToLocalS8N7G2", False): (98, 88, 92),
    ("GoToLocalS8N7G2", True): (98, 95, 97),
}
METHODS = ("adaptformer", "leap", "leap_no_gc")

rows = {}
for method in METHODS:
    for p in ("0", "0.2"):
        f = HERE / f"{method}-stoch{p}" / "results.json"
        if not f.exists():
            continue
        for name, s in json.loads(f.read_text())["summaries"].items():
            env = name.split(" ")[0]
            rows.setdefault((env, p != "0"), {})[method] = s

lines = [
    "| env | actions | Adaptformer | LEAP | LEAP⊖GC | paper (Ours / LEAP / LEAP⊖GC) |",
    "|---|---|---|---|---|---|",
]
for (env, stoch), by in sorted(rows.items()):
    cells = []
    for m in METHODS:
        s = by.get(m)
        cells.append(
            "not run" if s is None else
            f"{100 * s['success_mean']:.1f} ± {100 * s['success_std']:.1f} (SPL {s['spl']:.2f}, stall {s['stall_rate']:.2f})"
        )
    paper = PAPER.get((env, stoch))
    lines.append(f"| {env} | {'stochastic 0.2' if stoch else 'deterministic'} | " + " | ".join(cells)
                 + f" | {'/'.join(map(str, paper)) if paper else '-'} |")
text = "\n".join(lines) + "\n"
(HERE / "table.md").write_text(text)
print(text, end="")
