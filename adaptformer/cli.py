"""The `adaptformer` command: LightningCLI for fit/validate plus demos, envs, plugins and test subcommands."""

from __future__ import annotations

import argparse
import logging
import os
import sys
import warnings
from pathlib import Path
from typing import Sequence

USAGE = """usage: adaptformer <command> [options]

commands:
  fit       train a planner:            adaptformer fit --config configs/maze.yaml
  validate  validation loss/rollouts:   adaptformer validate --config configs/maze.yaml --ckpt_path PATH
  test      plan in the env suite:      adaptformer test --ckpt PATH [--env ID] [--stochastic 0.2]
  finetune  learn online (hindsight):   adaptformer finetune --ckpt PATH --env ROW --out DIR [--rounds N]
  benchmark reproduce the paper:      adaptformer benchmark --table 1|2|demos|landscape [--rows ROW ...]
  demos     generate demonstrations:    adaptformer demos --env GoToObjMazeS4 --episodes 500 --expert bot
  compare   tables of saved results:    adaptformer compare results/kc_val | PATH ... [--by env]
  replay    trace saved episodes:       adaptformer replay PATH --trace key|doors|rooms|loops
  probe     goals at every replan:      adaptformer probe --ckpt PATH --env ID --measure goals|subgoals
  envs      list the environment suite
  plugins   list the registered plug-ins, training and planner [PATTERN]

Run `adaptformer <command> --help` for the options of one command.
"""


class CLIError(Exception):
    """A user error reported as one line by `main`."""


class _DropAdverts(logging.Filter):
    """Lightning logs cloud-service tips at every fit; they are not about this run."""

    def filter(self, record: logging.LogRecord) -> bool:
        return "Tip:" not in record.getMessage()


def _check_ckpt_path(argv: list[str]) -> None:
    """A `--ckpt_path FILE` that is missing or damaged fails here in one line (LightningCLI reads the
    file before any of our hooks run, and a damaged one surfaced as an unpickler traceback)."""
    for i, arg in enumerate(argv):
        if arg == "--ckpt_path" and i + 1 < len(argv):
            value = argv[i + 1]
        elif arg.startswith("--ckpt_path="):
            value = arg.split("=", 1)[1]
        else:
            continue
        if value in ("last", "best", "hpc", "registry", "null", "None", ""):
            continue
        if not Path(value).is_file():
            raise CLIError(f"--ckpt_path {value} is not a file: pass a .ckpt written by `adaptformer fit`, "
                           f"or `last` for the newest last.ckpt of the run folder")
        from adaptformer.training.checkpoint import read_checkpoint

        read_checkpoint(value)


def _ckpt_hparams_without_retired(path: str) -> dict | None:
    """The hyperparameters of checkpoint ``path`` less the retired model options (training/retired.py)
    that changed nothing there, where it has any; None where it has none (LightningCLI reads it as it
    is). One line (CLIError) for a retired option the checkpoint really used."""
    from adaptformer.training.checkpoint import read_checkpoint
    from adaptformer.training.retired import RETIRED_MODEL_OPTIONS, RetiredOptionError, drop_retired

    hparams = dict(read_checkpoint(path).get("hyper_parameters") or {})
    if not any(name in hparams for name in RETIRED_MODEL_OPTIONS):
        return None
    try:
        hparams = drop_retired(hparams)
    except RetiredOptionError as err:
        raise CLIError(f"{path}: {err}") from None
    hparams.pop("_instantiator", None)
    return hparams


def _retired_sources(argv: list[str]) -> dict[str, list[tuple[str, object]]]:
    """retired model option -> [(where, value)] for each time argv sets it: ``--model.X V``,
    ``--model.X=V``, ``--model '{X: V}'``, or the ``model`` section of a ``--config`` file or text.
    A value not known (a file that does not read) is left out; this only words an error."""
    import yaml

    from adaptformer.training.retired import RETIRED_MODEL_OPTIONS

    found: dict[str, list[tuple[str, object]]] = {}

    def section(model, where: str) -> None:
        if isinstance(model, dict):
            for name in RETIRED_MODEL_OPTIONS:
                if name in model:
                    found.setdefault(name, []).append((where, model[name]))

    def load(text: str):
        try:
            return yaml.safe_load(text)
        except yaml.YAMLError:
            return None

    for i, arg in enumerate(argv):
        key, eq, value = arg.partition("=")
        if not eq:
            value = argv[i + 1] if i + 1 < len(argv) else ""
        if key == "--model":
            section(load(value), "the command line")
        elif key.startswith("--model.") and key[len("--model."):] in RETIRED_MODEL_OPTIONS:
            found.setdefault(key[len("--model."):], []).append(("the command line", load(value)))
    for _, _, value in _config_values(argv):
        if _inline_config(value):
            cfg, where = load(value), "the --config text"
        else:
            try:
                cfg, where = load(Path(value).read_text()), value
            except OSError:
                continue
        if isinstance(cfg, dict):
            section(cfg.get("model"), where)
    return found


def _retired_option_line(text: str, argv: list[str]) -> str | None:
    """The one line for a jsonargparse error about a retired model option (an unrecognized
    ``--model.X``, or "Group 'model' does not accept option 'X'" from a config such as an old run's
    config.yaml): which options are retired (docs/retired.md), what the code computes instead, and the
    last commit that reads them; None for an error about anything else."""
    import re

    from adaptformer.training.retired import LAST_COMMIT, RETIRED_MODEL_OPTIONS

    named = [n for n in RETIRED_MODEL_OPTIONS if re.search(rf"\b{n}\b", text)]
    if not named:
        return None
    sources = _retired_sources(argv)
    names = [n for n in RETIRED_MODEL_OPTIONS if n in named or n in sources]
    shown = []
    for name in names:
        values = {repr(v) for _, v in sources.get(name, []) if v is not None}
        shown.append(f"model.{name}" + (f"={values.pop()}" if len(values) == 1 else ""))
    where = list(dict.fromkeys(w for n in names for w, _ in sources.get(n, [])))
    it = "it" if len(names) == 1 else "them"
    if len(names) == 1:
        option = RETIRED_MODEL_OPTIONS[names[0]]
        said = f"{shown[0]} is retired ({option.what}; no measured gain: docs/retired.md) and {option.now}"
    else:
        now = "; ".join(RETIRED_MODEL_OPTIONS[n].now for n in names)
        said = f"{', '.join(shown[:-1])} and {shown[-1]} are retired (no measured gain: docs/retired.md): {now}"
    place = f" from {' and '.join(where)}" if where else ""
    return (f"{said}: remove {it}{place}, or use adaptformer at commit {LAST_COMMIT}, the last that reads {it} "
            f"(git checkout {LAST_COMMIT})")


CONFIG_FLAGS = ("--config", "-c")  # LightningCLI's config-file option and its short form


def _config_values(argv: list[str]):
    """(index, prefix, value) of every ``--config X`` / ``--config=X`` / ``-c X`` in argv: argv[index]
    is ``prefix + value``, the prefix ``--config=`` for the joined form and empty otherwise."""
    i = 0
    while i < len(argv):
        arg = argv[i]
        if arg in CONFIG_FLAGS and i + 1 < len(argv):
            yield i + 1, "", argv[i + 1]
            i += 2
            continue
        if arg.startswith("--config="):
            yield i, "--config=", arg.split("=", 1)[1]
        i += 1


def _inline_config(value: str) -> bool:
    """A --config value that is a config's text itself (jsonargparse reads such a string as YAML)."""
    text = value.strip()
    return text.startswith(("{", "[")) or "\n" in value or ": " in value


def _resolve_configs(argv: list[str]) -> list[str]:
    """argv with each ``--config`` value that is no existing path and names a shipped fit config
    (``maze``, ``maze.yaml``, ``methods/leap``: configs.fit_config) replaced by that file's path, so
    the shipped configs work from any folder; a value that is neither is one line (CLIError). An
    existing path, or a config's text, is left as it is."""
    from adaptformer.configs import fit_config, unknown_fit_config

    out = list(argv)
    for index, prefix, value in _config_values(argv):
        if not value or value == "-" or Path(value).exists() or _inline_config(value):
            continue
        path = fit_config(value)
        if path is None:
            raise CLIError(unknown_fit_config(value))
        out[index] = f"{prefix}{path}"
    return out


def _lightning_cli(argv: list[str]) -> None:
    from lightning.pytorch.cli import LightningCLI

    own = argv == sys.argv[1:]  # run from the command line (not main([...]) from Python)
    # --no-progress, as every other command spells it: no bar, one line per epoch (progress.add_epoch_lines)
    argv = ["--trainer.enable_progress_bar=false" if a == "--no-progress" else a for a in argv]
    argv = _resolve_configs(argv)
    if own:  # the shipped configs' paths in sys.argv too: DDP's other processes rerun sys.argv
        sys.argv[1:] = argv
    _check_ckpt_path(argv)

    for name in ("lightning.pytorch", "lightning.pytorch.utilities.rank_zero"):
        logging.getLogger(name).addFilter(_DropAdverts())

    from adaptformer.data.datamodule import AdaptformerDataModule
    from adaptformer.training.module import AdaptformerModule

    class AdaptformerCLI(LightningCLI):
        def add_arguments_to_parser(self, parser):
            # The model's grid, vocabulary and horizon come from the data, so a config names them once.
            for name in ("grid_size", "vocab_size", "max_mission_len", "max_clauses"):
                parser.link_arguments(f"data.{name}", f"model.{name}", apply_on="instantiate")
            parser.link_arguments("data.horizon", "model.horizon")

        def _parse_ckpt_path(self):
            """LightningCLI reads a --ckpt_path checkpoint's hyperparameters into the config; one written
            before a model option was retired still carries it: dropped where it changed nothing (as
            load_module does), one line where the checkpoint used it."""
            sub = self.config.get("subcommand")
            path = self.config[sub].get("ckpt_path") if sub else None
            hparams = _ckpt_hparams_without_retired(path) if path and Path(path).is_file() else None
            if hparams is None:
                return super()._parse_ckpt_path()
            self.config = self.parser.parse_object({sub: {"model": hparams}}, self.config)

        def before_fit(self):
            from adaptformer.training.interrupt import SaveOnInterrupt

            self._resolve_last(self.subcommand)
            if self.config_init[self.subcommand].get("ckpt_path"):
                from adaptformer.training.resume import set_aside_metrics

                logger = self.trainer.logger  # continue_run's folder or a fixed version: its earlier rows kept
                set_aside_metrics(getattr(logger, "log_dir", None) if logger is not None else None)
            self.trainer.callbacks.append(SaveOnInterrupt())  # SIGTERM / Ctrl-C: last.ckpt after the batch
            from adaptformer.training.progress import add_epoch_lines

            add_epoch_lines(self.trainer)  # stdout not a terminal, or no bar: one line per epoch instead

        def before_validate(self):
            self._resolve_last(self.subcommand)

        def after_fit(self):
            """Say where the run's checkpoints and logs are (rank 0)."""
            if self.trainer.global_rank != 0:
                return
            dirs = sorted({str(cb.dirpath) for cb in self.trainer.checkpoint_callbacks if getattr(cb, "dirpath", None)})
            from adaptformer.training.resume import merge_metrics

            logger = self.trainer.logger
            log_dir = getattr(logger, "log_dir", None) if logger is not None else None
            merge_metrics(log_dir)  # a resumed run's earlier rows and its own, in one metrics.csv
            if dirs:
                print(f"checkpoints: {', '.join(dirs)}", file=sys.stderr)
            if log_dir:
                print(f"logs: {log_dir}", file=sys.stderr)

        def _resolve_last(self, subcommand: str) -> None:
            """`--ckpt_path last`: the newest last.ckpt of this run folder (each fit logs to a new version)."""
            cfg = self.config_init[subcommand]
            if cfg.get("ckpt_path") != "last":
                return
            from adaptformer.training.interrupt import newest_last_checkpoint

            root = Path(self.trainer.default_root_dir)
            found = newest_last_checkpoint(root, recursive=True)
            if found is None:
                raise CLIError(f"--ckpt_path last: no last.ckpt under {root}; train first or pass a checkpoint path")
            from adaptformer.training.checkpoint import read_checkpoint

            read_checkpoint(found)  # a damaged last.ckpt: one line here, not the unpickler's traceback
            cfg["ckpt_path"] = str(found)
            if subcommand == "fit":
                from adaptformer.training.resume import continue_run

                continue_run(self.trainer, found)  # the same version folder, its metrics kept
            print(f"resuming from {found}", file=sys.stderr)

    AdaptformerCLI(
        AdaptformerModule,
        AdaptformerDataModule,
        args=None if own else argv,  # LightningCLI warns when given its own argv
        seed_everything_default=0,
        save_config_kwargs={"overwrite": True},
        parser_kwargs={"default_env": False, "exit_on_error": False},
        trainer_defaults={"max_epochs": 20, "log_every_n_steps": 10},
    )


def _plugins(argv: list[str]) -> None:
    import plugins
    from plugins.planner import PLANNER_PLUGINS

    pattern = argv[0] if argv else "*"
    rows = [("training", n, d) for n, d in plugins.list_plugins(pattern)]
    rows += [("planner", n, d) for n, d in PLANNER_PLUGINS.list(pattern)]
    if not rows:
        raise CLIError(f"no plug-in matches {pattern!r}; run `adaptformer plugins` to list them all")
    width = max(len(name) for _, name, _ in rows)
    print(f"{'kind':<8}  {'name':<{width}}  description")
    for kind, name, description in rows:
        print(f"{kind:<8}  {name:<{width}}  {description}")
    print("training plug-ins: model.plugins in a config; planner plug-ins (beyond the paper's Algorithm 2): "
          "model.planner.plugins, or --planner plugins.NAME={} in test and benchmark")


def _envs(argv: list[str]) -> None:
    from adaptformer.envs import ENV_INFO, list_envs

    for name in list_envs():
        info = ENV_INFO[name]
        print(f"{name:<24} {info.protocol:<12} {info.description}")


def _test(argv: list[str]) -> None:
    from adaptformer.evaluation.test_command import test_main

    test_main(argv)


def _finetune(argv: list[str]) -> None:
    from adaptformer.online.command import finetune_main

    finetune_main(argv)


def _benchmark(argv: list[str]) -> None:
    from adaptformer.evaluation.benchmark import benchmark_main

    benchmark_main(argv)


def _compare(argv: list[str]) -> None:
    from adaptformer.evaluation.compare import compare_main

    compare_main(argv)


def _replay(argv: list[str]) -> None:
    from adaptformer.evaluation.replay import replay_main

    replay_main(argv)


def _probe(argv: list[str]) -> None:
    from adaptformer.evaluation.probe import probe_main

    probe_main(argv)


def _demos(argv: list[str]) -> None:
    from adaptformer.data.demos import demos_main

    code = demos_main(argv)
    if code:
        raise SystemExit(code)


def _union_cause(text: str, err: BaseException) -> str:
    """jsonargparse's "Does not validate against any of the Union subtypes" for a class_path (a logger
    whose package is missing) names the real problem only further down: that problem, in one line."""
    if not text.startswith("Does not validate against any of the Union subtypes"):
        return text
    root = err
    while root.__cause__ is not None or root.__context__ is not None:
        root = root.__cause__ or root.__context__
    lines = [ln.strip() for ln in text.splitlines()]
    where = next((ln for ln in lines if ln.startswith("- Problem with given class_path")), "")
    cause = str(root).strip().splitlines()[0] if root is not err and str(root).strip() else ""
    if not where and not cause:
        return text
    hint = ""
    if "tensorboard" in cause.lower():
        hint = ": install the extra with pip install -e '.[tensorboard]', or keep the CSVLogger"
    return f"{where.removeprefix('- ').rstrip(':')}: {cause.replace('`', '').rstrip('.')}{hint}".strip(": ")


COMMANDS = {"benchmark": _benchmark, "compare": _compare, "demos": _demos, "envs": _envs, "finetune": _finetune,
            "plugins": _plugins,
            "probe": _probe, "replay": _replay, "test": _test}


def main(argv: Sequence[str] | None = None) -> None:
    argv = list(sys.argv[1:] if argv is None else argv)
    os.environ.setdefault("PYTHONWARNINGS", "ignore::DeprecationWarning")
    # Lightning's own use of a deprecated torch API; nothing a user can act on
    warnings.filterwarnings("ignore", message=r".*isinstance\(treespec, LeafSpec\).*")
    if not argv or argv[0] in ("-h", "--help"):
        print(USAGE)
        return
    command, rest = argv[0], argv[1:]
    from lightning.fabric.utilities.exceptions import MisconfigurationException
    from lightning.pytorch.utilities.exceptions import SIGTERMException

    try:
        if command in COMMANDS:
            COMMANDS[command](rest)
        elif command in ("fit", "validate"):
            _lightning_cli([command, *rest])
        else:
            raise CLIError(f"unknown command {command!r}; choose one of fit, validate, {', '.join(sorted(COMMANDS))}")
        sys.stdout.flush()  # a reader that went away (`| head`) surfaces here, not at interpreter exit
    except BrokenPipeError:
        # the reader of stdout closed it: stop quietly, as `cat | head` does (Python's documented recipe)
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        raise SystemExit(1)
    except argparse.ArgumentError as err:
        message = " ".join(str(err).split())
        retired = _retired_option_line(message, rest) if command in ("fit", "validate") else None
        if retired:
            print(f"adaptformer: error: {retired}", file=sys.stderr)
            raise SystemExit(2)
        print(f"adaptformer: error: {message}; run `adaptformer {command} --help` for the accepted options",
              file=sys.stderr)
        raise SystemExit(2)
    except KeyboardInterrupt:
        hint = {"benchmark": "; finished rows are cached: the same command resumes",
                "finetune": "; finished rounds are kept: the same command resumes"}.get(command, "")
        print(f"adaptformer: interrupted{hint}", file=sys.stderr)
        raise SystemExit(130)
    except SystemExit as exc:
        from adaptformer.data.demos import DemosTerminated

        if isinstance(exc, DemosTerminated):  # while the fit generated its demonstrations
            print("adaptformer: stopped by SIGTERM while generating demonstrations; none were written, "
                  "the same command generates them", file=sys.stderr)
            raise SystemExit(143) from None
        from adaptformer.online.finetune import FinetuneStopped

        if isinstance(exc, FinetuneStopped):
            print("adaptformer: stopped by SIGTERM; finished rounds are kept: the same command resumes", file=sys.stderr)
            raise SystemExit(143) from None
        if isinstance(exc, SIGTERMException):  # Lightning stops after the batch it was running
            from adaptformer.training.interrupt import STOPPED_BY

            hint = {"fit": "; resume with --ckpt_path last",
                    "finetune": "; finished rounds are kept: the same command resumes"}.get(command, "")
            by = STOPPED_BY["signal"] or "SIGTERM"
            print(f"adaptformer: stopped by {by}{hint}", file=sys.stderr)
            raise SystemExit(130 if by == "Ctrl-C" else 143) from None
        raise
    except (CLIError, ValueError, KeyError, FileNotFoundError, PermissionError, RuntimeError,
            MisconfigurationException) as err:  # Lightning's for a bad trainer value (max_epochs -3)
        text = str(err).strip()
        if isinstance(err, MisconfigurationException):
            text = text.replace("`", "").rstrip(".") + ": fix that trainer setting"
        text = _union_cause(text, err)
        if isinstance(err, KeyError) and len(text) > 1 and text[0] == text[-1] and text[0] in "'\"":
            text = text[1:-1]  # KeyError's repr quotes
        message = text.splitlines()
        print(f"adaptformer: error: {message[0] if message else type(err).__name__}", file=sys.stderr)
        raise SystemExit(2)


if __name__ == "__main__":
    main()
