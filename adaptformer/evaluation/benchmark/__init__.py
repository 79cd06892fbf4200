"""`adaptformer benchmark`: reproduce the paper's Table 1, Table 2, Figure 3 and Figure 4.

One job per module: ``jobs`` (what to run: rows, methods, planners, training seeds, from
configs/benchmark.yaml and the flags), ``training`` (one fit in a subprocess and its run folder),
``cache`` (the row cache and the tables already written), ``runner`` (train and evaluate in this
process), ``scheduler`` (``--jobs N``, longest first, and ``--dry-run``'s plan and estimate),
``tables`` (markdown and JSON), ``landscape`` (Figure 4) and ``main`` (the command line).

For each selected (row, method) the planner is trained with the real CLI (`adaptformer fit` in a
subprocess, row config + method/ablation overlay [+ the --profile overlay] + a generated overlay that
fixes the run folder)
and its checkpoint evaluated on the row's test env with the protocol API (`evaluate`). One training
per (training config, method, demonstrations, settings) is shared by every row of that config
(maze.yaml serves GoToObjMazeS4G2, G2Close and G1, deterministic and stochastic).

Work folder (``--work``, default runs/benchmark)::

    train/<config>__<method>[__demos<N>][__seed<S>][__<settings hash>]/   checkpoints/, logs/, fit.log, overlay.yaml,
                                                              train.json (written when fit finished)
    rows/<table>/<env>__<method>__<det|stoch0.2>[__demos<N>][__seed<S>][__planner-<P>].json   one finished (row, method, setting)
    rows/<table>/<same>@<settings hash>[-<configs digest>].json, eval/<table>/<same>@<same tag>/
                                                              the row as evaluated with other settings
                                                              or from other configs, set aside
    train/<same run>@<configs digest>/                        a training made from other configs text

A row file is written atomically as soon as its evaluation ends; a rerun skips the rows whose file
exists with the same settings, and skips training when train.json exists (an interrupted fit
resumes from its last.ckpt). Both are tied to the text of the row config and the overlay (and the
``--profile`` overlay, where one is given) they were made from (``configs.json`` in the run folder,
``configs`` in a row): after an edit of any of them, the run folder is moved to
``train/<same>@<old digest>/``, its rows are set aside, and both are made again.
Evaluating a row with other settings (``--episodes``, ``--planner``, ...) sets the row evaluated
before aside instead of overwriting it; the tables merge each row's most recent evaluation, and
asking for the earlier settings again brings that one back. ``--force`` redoes both.
Tables go to ``--out`` (default results/).
"""

from adaptformer.evaluation.benchmark.cache import (cached_row, find_row, read_json, read_output_rows, row_paths,
                                                    settings_tag, with_cached_rows)
from adaptformer.evaluation.benchmark.jobs import (ABLATIONS, CONFIG_DIR, DEMOS_ROW, METHODS, OWN_PLANNER, ROW_CONFIG,
                                                   STOCHASTIC_P, STOCHASTIC_ROWS, TABLE1_ROWS, TABLE2_ROWS, TABLES, VARIANTS,
                                                   BenchmarkError, Job, Settings, TrainSpec, config_demos,
                                                   parse_overrides, plan_jobs, planner_preset, planner_presets,
                                                   profile_label, resolve_profile,
                                                   default_methods, table_defaults, valid_methods, valid_rows)
from adaptformer.evaluation.benchmark.main import benchmark_main, build_parser
from adaptformer.evaluation.benchmark.runner import entry_command, evaluate_checkpoint, make_entry, run_jobs
from adaptformer.evaluation.benchmark.scheduler import group_argv, packed_wall_minutes, training_groups
from adaptformer.evaluation.benchmark.training import make_overlay, run_dir, select_checkpoint, train
