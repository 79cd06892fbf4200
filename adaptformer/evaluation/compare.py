"""`adaptformer compare`: markdown tables of saved results, compared by setting or by env.

Reads the results.json of `adaptformer test` (a summary per env, the per-episode records, the command
in meta) and the table1.json of `adaptformer benchmark` (rows of env, method and actions, each with
its command). Two layouts:

* by setting: one row per entry (a planner setting, a checkpoint): success, episodes, SPL, successful
  length against the BFS optimum, stall rate and the command;
* by env: one row per env (deterministic or stochastic actions, test or validation maps), one column
  per entry, optionally the paper's numbers (adaptformer/evaluation/paper.py).

A study folder holds a compare.yaml naming its entries, labels and tables (format in
adaptformer/evaluation/study.py); without one, each path given (or each sub-folder of a folder
given) is one entry, labelled by its path.
"""

from __future__ import annotations

import argparse
from pathlib import Path

# the records and table cells, shared with study.py (which compare_main renders with); importable from
# here as before
from adaptformer.evaluation.records import (  # noqa: F401
    RESULT_FILES, CompareError, actions_name, cell, first_maps, num, paper_cell, paper_head, parse_row, read_json,
    records, result_files, row_key, row_name, short_command)
from adaptformer.evaluation.study import load_study, render


def compare_main(argv=None) -> None:
    from adaptformer.evaluation.report import atomic_write_text

    p = argparse.ArgumentParser(prog="adaptformer compare", description=__doc__.split("\n\n")[0],
                                epilog="A folder holding compare.yaml is a study: its tables as that file "
                                       "describes them (its keys: adaptformer/evaluation/study.py; examples: "
                                       "results/*/compare.yaml). Otherwise every path is one entry.")
    p.add_argument("paths", nargs="+", metavar="PATH",
                   help="a study folder (with compare.yaml) or compare.yaml; else results.json / table1.json "
                        "files or folders holding them (a folder without any: each sub-folder with one)")
    p.add_argument("--by", choices=("setting", "env"), default=None,
                   help="one row per entry (default) or one row per env and a column per entry")
    p.add_argument("--method", default=None, help="table1.json rows of this method only (adaptformer, leap, ...)")
    p.add_argument("--planner", default=None, help="table1.json rows of this planner preset only (paper, extended)")
    p.add_argument("--digits", type=int, default=None, help="decimals of success %% (default 1)")
    p.add_argument("--out", default=None, metavar="FILE", help="also write the markdown to FILE")
    args = p.parse_args(argv)
    study, base = load_study([Path(x) for x in args.paths], by=args.by, method=args.method, digits=args.digits,
                             planner=args.planner)
    text = render(study, base)
    print(text, end="")
    if args.out:
        atomic_write_text(args.out, text)
