"""What `adaptformer benchmark` runs: the rows, methods, planners and training seeds of each table
(from configs/benchmark.yaml unless flags say otherwise), as jobs, and the settings they run with."""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, replace
from pathlib import Path

from adaptformer.configs import config_dir, fit_config, fit_config_names, missing_hint, shown
from adaptformer.planner.build import OWN_PRESET, PresetError, load_preset, preset_names

# the shipped configs (adaptformer/configs.py: the checkout's configs/, or a wheel's copy), wherever
# the command runs from; read at each use, so a test may point it at a copy
CONFIG_DIR: Path = config_dir()
STOCHASTIC_P = 0.2

# Table 1 row -> training config (configs/<name>.yaml); rows sharing a config share one training.
ROW_CONFIG = {
    "GoToLocalS8N7G2": "local",
    "GoToObjMazeS4G2": "maze",
    "GoToObjMazeS4G2Close": "maze",
    "GoToObjMazeS4G1": "maze",
    "GoToSeqS5R2": "seq",
    "KeyCorridorS3R3": "keycorridor",
    "MultiRoomN2S4": "multiroom",
}
TABLE1_ROWS = tuple(ROW_CONFIG)
STOCHASTIC_ROWS = ("GoToLocalS8N7G2", "GoToObjMazeS4G2")  # also evaluated with --stochastic 0.2
METHODS = ("adaptformer", "leap", "leap_no_gc")  # configs/methods/<name>.yaml
ABLATIONS = ("no_gc", "no_action_rtg", "no_entropy", "no_discriminator")  # configs/ablations/<name>.yaml
# the full model with one plug-in as the paper's text writes it (configs/variants/<name>.yaml); Table 2
# runs them when --methods names them, beside the full model they are compared with
VARIANTS = ("entropy_policy", "disc_plan")
TABLE2_ROWS = ("GoToObjMazeS4G2", "GoToSeqS5R2")
DEMOS_ROW = "GoToObjMazeS4G2"
DEMOS_METHODS = ("adaptformer", "leap")
DEFAULT_DEMOS = (50, 100, 250, 500, 1000)
TABLES = ("1", "2", "demos", "landscape")
# the planner a row is evaluated with: "config", the checkpoint's own (its row config and method
# overlay, as validation used in training), or a preset configs/planners/<name>.yaml applied on top
OWN_PLANNER = OWN_PRESET


def planner_dir() -> Path:
    """The folder of the planner presets (configs/planners/)."""
    return CONFIG_DIR / "planners"


DESCRIPTION = """Train (adaptformer fit, in a subprocess) and evaluate (the paper's protocol) every selected
(row, method), caching each finished row under --work, then write the table with the paper's numbers
beside ours to --out. --table 1: Table 1; 2: the ablations of Table 2 (plus the full model as reference);
demos: Figure 3, success vs number of demonstrations on GoToObjMazeS4G2; landscape: Figure 4, the energy
landscape of one map. The full protocol takes hours on a CPU: --episodes/--starts/--epochs size it down
(what was used is recorded in every row)."""


class BenchmarkError(ValueError):
    """A user error (unknown row or method, failed training) reported in one line."""



# ------------------------------------------------------------------ jobs
@dataclass(frozen=True)
class TrainSpec:
    config: str  # configs/<config>.yaml
    method: str  # method or ablation name
    demos: int | None = None  # data.episodes override (Figure 3)
    seed: int | None = None  # seed_everything override (None: the row config's own, the plain training)
    profile: Path | None = None  # --profile: a config overlay given after the method overlay (resolve_profile)

    @property
    def overlay(self) -> Path:
        sub = "ablations" if self.method in ABLATIONS else "variants" if self.method in VARIANTS else "methods"
        return CONFIG_DIR / sub / f"{self.method}.yaml"

    @property
    def row_config(self) -> Path:
        return CONFIG_DIR / f"{self.config}.yaml"

    def load_row_config(self) -> dict:
        import yaml

        return yaml.safe_load(self.row_config.read_text()) or {}

    @property
    def configs(self) -> tuple[Path, ...]:
        """The config files of the fit, in the order it is given them: the row config, the method
        overlay and, with --profile, the profile (the run folder's generated overlay comes after)."""
        return (self.row_config, self.overlay) + ((self.profile,) if self.profile is not None else ())

    def digest(self) -> str:
        """Short hash of the text of the row config, the overlay and the profile (where there is one; a
        training without one hashes the first two alone): a training, or a row evaluated from one,
        made from other text is stale."""
        h = hashlib.sha1()
        for path in self.configs:
            try:
                h.update(path.read_bytes() + b"\0")
            except OSError as e:
                raise BenchmarkError(f"cannot read {shown(path)} ({type(e).__name__}): "
                                     f"{missing_hint(CONFIG_DIR)}") from None
        return h.hexdigest()[:8]


@dataclass(frozen=True)
class Job:
    table: str
    env: str
    method: str
    stochastic: bool
    train: TrainSpec
    planner: str = OWN_PLANNER  # the planner preset it is evaluated with

    @property
    def key(self) -> str:
        demos = f"__demos{self.train.demos}" if self.train.demos else ""
        demos += f"__seed{self.train.seed}" if self.train.seed is not None else ""
        preset = f"__planner-{self.planner}" if self.planner != OWN_PLANNER else ""
        return f"{self.env}__{self.method}__{f'stoch{STOCHASTIC_P:g}' if self.stochastic else 'det'}{demos}{preset}"


def planner_presets() -> tuple[str, ...]:
    return preset_names(planner_dir())


def planner_preset(name: str) -> dict:
    """The planner overrides of preset ``name`` ({} for the checkpoint's own planner), checked
    (``planner.build.load_preset`` of this module's CONFIG_DIR; names only: a row's key holds its name)."""
    try:
        return load_preset(name, planner_dir(), paths=False)
    except PresetError as e:
        raise BenchmarkError(str(e)) from None


def profile_label(path: Path) -> str:
    """How a profile is named in a row's settings, its command and its training's tag: a shipped one
    by its name under the configs folder (``profiles/paper``, wherever the command runs from), another
    file by its path as shown (relative to the current folder where it is below it)."""
    return _shipped_name(path) or shown(path)


def _shipped_name(path: Path) -> str | None:
    """The name of a file below the configs folder (``profiles/paper``), None for one elsewhere."""
    try:
        name = Path(path).resolve().relative_to(Path(CONFIG_DIR).resolve())
    except (ValueError, OSError):
        return None
    return name.with_suffix("").as_posix()


def shipped_profiles() -> list[str]:
    """The shipped overlays of configs/profiles/ by name (``profiles/paper``, ...)."""
    return [name for name in fit_config_names(CONFIG_DIR)[1] if name.startswith("profiles/")]


def resolve_profile(value: str) -> Path:
    """The file that a ``--profile`` value names: an existing path as given, else a name of
    configs/profiles/ (``paper``), else a shipped overlay named as ``adaptformer fit --config`` names it
    (``profiles/paper``, ``configs/profiles/paper.yaml``). It must hold a mapping of config keys; a
    shipped file that is no overlay (a row config, a planner preset, configs/benchmark.yaml) is no
    profile. Anything else is a BenchmarkError in one line."""
    import yaml

    folder = Path(CONFIG_DIR)
    path = Path(value)
    if not path.is_file():
        if not folder.is_dir():
            raise BenchmarkError(f"--profile {value}: no such file, and {missing_hint(folder)}")
        found = fit_config(f"profiles/{value}", folder) if "/" not in value else None
        path = found or fit_config(value, folder) or path
    shipped = ", ".join(shipped_profiles()) or "none"
    if not path.is_file():
        import difflib

        names = shipped_profiles()
        close = difflib.get_close_matches(value.removeprefix("configs/").removesuffix(".yaml"),
                                          names + [n.removeprefix("profiles/") for n in names], n=1, cutoff=0.6)
        guess = f"did you mean {close[0]}? " if close else ""
        raise BenchmarkError(f"--profile {value}: no such file, and no shipped profile of that name; {guess}"
                             f"shipped profiles: {shipped} (also as NAME or configs/profiles/NAME.yaml); "
                             f"or pass a path to a YAML overlay")
    label = _shipped_name(path)
    if label is not None and folder.is_dir():  # a shipped file: it must be an overlay
        rows, overlays = fit_config_names(folder)
        if label not in overlays:
            kind = "a row config" if label in rows else "no fit config"
            raise BenchmarkError(f"--profile {value}: the shipped {label}.yaml is {kind}, not a config overlay; "
                                 f"shipped profiles: {shipped}; or pass a path to a YAML overlay")
    try:
        text = yaml.safe_load(path.read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as e:
        problem = " ".join(str(e).split()) or type(e).__name__
        raise BenchmarkError(f"--profile {value}: cannot read {shown(path)} as YAML ({problem[:200]})") from None
    if not isinstance(text, dict) or not text:
        raise BenchmarkError(f"--profile {value}: {shown(path)} holds no mapping of config keys "
                             f"(a profile is an overlay, e.g. model: {{subgoal_dropout: 0.0}})")
    return path.resolve()


def valid_methods(table: str) -> tuple[str, ...]:
    if table == "2":
        return ("adaptformer",) + ABLATIONS + VARIANTS
    if table == "demos":
        return DEMOS_METHODS
    if table == "landscape":
        return ("adaptformer",)
    return METHODS


def valid_rows(table: str) -> tuple[str, ...]:
    if table == "2":
        return TABLE2_ROWS
    if table == "demos":
        return (DEMOS_ROW,)
    return TABLE1_ROWS


def default_methods(table: str) -> tuple[str, ...]:
    """The methods a table runs when --methods is not given: the paper's (Table 2 without the variants)."""
    return tuple(m for m in valid_methods(table) if m not in VARIANTS)


def _check_names(kind: str, given, valid, default=None) -> list[str]:
    if given is None:
        return list(default if default is not None else valid)
    bad = [g for g in given if g not in valid]
    if bad:
        raise BenchmarkError(f"unknown {kind} {', '.join(map(repr, bad))}; valid {kind}s: {', '.join(valid)}")
    return list(dict.fromkeys(given))


def table_defaults(table: str) -> dict:
    """The planners and training seeds a table runs by default, and the expected minutes of its
    trainings, from configs/benchmark.yaml."""
    import yaml

    path = CONFIG_DIR / "benchmark.yaml"
    try:
        spec = yaml.safe_load(path.read_text()) or {}
        entry = dict((spec.get("tables") or {})[table])
        entry.setdefault("planners", [OWN_PLANNER])
        entry.setdefault("train_seeds", [0])
        if not all(isinstance(s, int) for s in entry["train_seeds"]):
            raise ValueError("train_seeds must be a list of integers")
        entry["minutes"] = spec.get("minutes") or {}
    except (OSError, ValueError, KeyError, TypeError, AttributeError, yaml.YAMLError) as e:
        if isinstance(e, OSError):
            raise BenchmarkError(f"cannot read {shown(path)} ({type(e).__name__}): "
                                 f"{missing_hint(CONFIG_DIR)}") from None
        problem = f"no entry for table {table}" if isinstance(e, KeyError) else " ".join(str(e).split())
        raise BenchmarkError(f"{shown(path)}: {problem}: fix the file or restore it "
                             "(git checkout -- configs/benchmark.yaml, or reinstall adaptformer)") from None
    return entry


def config_seed(spec: TrainSpec) -> int:
    """seed_everything of the row config (0 where it sets none)."""
    return int(spec.load_row_config().get("seed_everything") or 0)


def expected_minutes(spec: TrainSpec, minutes: dict) -> float:
    """The recorded minutes of a training like spec with its rows (configs/benchmark.yaml), for packing;
    an ablation or variant counts as adaptformer, an unknown one as the longest recorded."""
    known = minutes.get(spec.config) or {}
    method = spec.method if spec.method in known else "adaptformer"
    longest = max((m for row in minutes.values() for m in row.values()), default=30)
    return float(known.get(method, longest))


def plan_jobs(table: str, rows=None, methods=None, demos=DEFAULT_DEMOS, planners=None, seeds=None,
              profile: Path | None = None) -> list[Job]:
    """The (row, method, stochastic, planner, training seed) entries of a table, in table order.
    planners / seeds None: the table's own (configs/benchmark.yaml); a seed equal to the row config's
    seed_everything is that config's plain training. profile: the --profile file every training is
    given after its method overlay (resolve_profile), or None."""
    defaults = table_defaults(table) if planners is None or seeds is None else {}
    planners = list(dict.fromkeys(planners if planners is not None else defaults["planners"]))
    seeds = list(dict.fromkeys(seeds if seeds is not None else defaults["train_seeds"]))
    for name in planners:
        planner_preset(name)  # an unknown or broken preset fails before any work
    base = _plan_jobs(table, rows, methods, demos)
    jobs = []
    for name in planners:
        for seed in seeds:
            for j in base:
                spec = replace(j.train, seed=None if seed == config_seed(j.train) else int(seed), profile=profile)
                jobs.append(Job(j.table, j.env, j.method, j.stochastic, spec, name))
    return jobs


def _plan_jobs(table: str, rows=None, methods=None, demos=DEFAULT_DEMOS) -> list[Job]:
    rows = _check_names("row", rows, valid_rows(table))
    methods = _check_names("method", methods, valid_methods(table), default_methods(table))
    jobs = []
    if table == "1":
        for stochastic in (False, True):
            for env in rows:
                if stochastic and env not in STOCHASTIC_ROWS:
                    continue
                for m in methods:
                    jobs.append(Job("1", env, m, stochastic, TrainSpec(ROW_CONFIG[env], m)))
    elif table == "2":
        for env in rows:
            for m in methods:
                jobs.append(Job("2", env, m, False, TrainSpec(ROW_CONFIG[env], m)))
    elif table == "demos":
        for n in demos:
            if n < 1:
                raise BenchmarkError(f"--demos must be >= 1, got {n}")
            for m in methods:
                jobs.append(Job("demos", DEMOS_ROW, m, False, TrainSpec(ROW_CONFIG[DEMOS_ROW], m, int(n))))
    else:
        raise BenchmarkError(f"unknown table {table!r}; valid tables: {', '.join(TABLES)}")
    return jobs


# ------------------------------------------------------------------ settings
# The settings of a run that change the trained weights: they make the training's tag (its folder)
# and, read from a written row's "settings", tell two trainings of the same row apart.
TRAINING_SETTINGS = ("epochs", "overrides", "val_maps", "profile")


def training_settings(settings: dict | None) -> dict:
    """The TRAINING_SETTINGS of a run's or a written row's evaluation settings (overrides as a list)."""
    settings = settings or {}
    return {k: (list(settings.get(k) or []) if k == "overrides" else settings.get(k)) for k in TRAINING_SETTINGS}


def _merged(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in (over or {}).items():
        out[k] = _merged(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def effective_training(settings: dict | None, spec: TrainSpec) -> dict:
    """training_settings as they reach the fit of spec: epochs None is the row config's max_epochs, and an
    override that sets what the row config, the method overlay and the profile (where settings name
    one) already set is dropped (so ``--override model.subgoal_dropout=0.5`` against an overlay that
    says 0.5 trains the same model)."""
    import yaml

    mine = training_settings(settings)
    config = _merged(spec.load_row_config(), yaml.safe_load(spec.overlay.read_text()) or {})
    profile = _profile_file(mine["profile"], spec)
    if profile is not None:
        config = _merged(config, yaml.safe_load(profile.read_text()) or {})
    if mine["epochs"] is None:
        mine["epochs"] = (config.get("trainer") or {}).get("max_epochs")
    kept = []
    for item in mine["overrides"]:
        key, _, value = item.partition("=")
        node, found = config, True
        for part in key.split("."):
            if not isinstance(node, dict) or part not in node:
                found = False
                break
            node = node[part]
        if not (found and yaml.safe_load(value) == node):
            kept.append(item)
    mine["overrides"] = kept
    return mine


def _profile_file(label: str | None, spec: TrainSpec) -> Path | None:
    """The file of a profile named label in a row's settings: spec's own where it has that name, else
    the file the name resolves to now; None where there is none (or it cannot be read)."""
    if not label:
        return None
    if spec.profile is not None and profile_label(spec.profile) == label:
        return spec.profile
    try:
        return resolve_profile(label)
    except BenchmarkError:
        return None


@dataclass
class Settings:
    episodes: int | None = None  # maps (trajectory) / initialisations per seed (instruction)
    starts: int | None = None
    seeds: int | None = None
    epochs: int | None = None
    overrides: tuple[str, ...] = ()  # "model.d_model=32" -> --model.d_model 32
    batch_envs: int = 50
    val_maps: int | None = None  # PlannerCallback n_maps (validation rollouts that pick the best checkpoint)
    planner: tuple[str, ...] = ()  # "plugins.warm_start={}": PlannerConfig overrides at evaluation (not training)
    profile: Path | None = None  # --profile: the overlay every training gets after its method overlay

    def train_tag(self) -> str:
        """Short hash of what changes the trained weights beyond the configs ('' for the defaults)."""
        mine = training_settings(self.eval_settings())
        if mine == training_settings(None):
            return ""
        # epochs and overrides are always in the hash, later settings only when set, so the tags (and
        # training folders) made before a setting existed stay the same
        blob = {k: v for k, v in mine.items() if k in ("epochs", "overrides") or v is not None}
        return hashlib.sha1(json.dumps(blob, sort_keys=True).encode()).hexdigest()[:8]

    def eval_settings(self) -> dict:
        out = {"episodes": self.episodes, "starts": self.starts, "seeds": self.seeds, "epochs": self.epochs,
               "overrides": list(self.overrides), "val_maps": self.val_maps}
        if self.planner:  # absent when unused, so rows cached before the option existed stay valid
            out["planner"] = list(self.planner)
        if self.profile is not None:  # likewise
            out["profile"] = profile_label(self.profile)
        return out


def job_settings(settings: Settings, job: Job) -> dict:
    """What a row of job was evaluated with: the run's settings and the planner preset's text."""
    out = settings.eval_settings()
    if job.planner != OWN_PLANNER:
        out["planner_preset"] = {job.planner: planner_preset(job.planner)}
    elif defaults := planner_defaults():  # the checkpoint's own settings fill in PlannerConfig's defaults
        out["planner_defaults"] = defaults
    return out


# PlannerConfig's defaults the config planner's rows were evaluated with before a row recorded them: a
# row records the defaults that differ from these (none: its key is as before), so a row cached under
# other defaults is evaluated again (a field added later is, as every new option, its old behaviour by default)
CACHED_PLANNER_DEFAULTS = {
    "horizon": 8, "iterations": 10, "n_mask": 2, "n_samples": 4, "execute": "first", "argmax": False,
    "temperature": 1.0, "goal_source": "augmentation", "oracle_goals": "remaining", "oracle_pick": "replan",
    "reach_memory": True, "view": "full", "n_goals": 4, "energy": "per_step", "accept": "lower",
    "plan_length": "model", "seed": 0, "max_rows": 256, "timing": False, "attention": "fastpath",
    "trim_padding": False, "compile": False, "precision": "float32", "plugins": {}}


def planner_defaults() -> dict:
    """PlannerConfig's defaults (what a checkpoint's own planner takes where its config sets nothing)
    that differ from CACHED_PLANNER_DEFAULTS."""
    import dataclasses

    from adaptformer.planner.config import PlannerConfig

    now = dataclasses.asdict(PlannerConfig())
    return {k: v for k, v in now.items() if k in CACHED_PLANNER_DEFAULTS and CACHED_PLANNER_DEFAULTS[k] != v}


def parse_overrides(items) -> list[str]:
    out = []
    for item in items or []:
        if "=" not in item or item.startswith("="):
            raise BenchmarkError(f"--override takes KEY=VALUE (e.g. model.d_model=32), got {item!r}")
        out.append(item)
    return out


def _override_args(overrides) -> list[str]:
    args = []
    for item in overrides:
        k, v = item.split("=", 1)
        args += [f"--{k.lstrip('-')}", v]
    return args


def config_demos(spec: TrainSpec) -> int | None:
    """data.episodes of the row config (the number of demonstrations its plain training uses)."""
    return (spec.load_row_config().get("data") or {}).get("episodes")


def protocol_used(env: str, settings: Settings) -> dict:
    from adaptformer.envs import ENV_INFO
    from adaptformer.evaluation.protocol import MAP_PROTOCOLS

    proto = ENV_INFO[env].protocol
    if proto in MAP_PROTOCOLS:
        maps, starts = MAP_PROTOCOLS[proto]
        return {"kind": proto, "maps": settings.episodes or maps, "starts": settings.starts or starts,
                "paper": "150 runs" if proto == "runs" else "50 maps x 5 starts, mean and std over maps"}
    return {"kind": proto, "seeds": settings.seeds or 3, "episodes_per_seed": settings.episodes or 50,
            "paper": "3 seeds x 50 initialisations, mean and std over seeds"}
