"""The paper's evaluation protocol.

* trajectory rows: 50 maps x 5 start positions; success mean and std over maps;
* instruction rows: 3 seeds x 50 environment initialisations (150 maps); mean and std over seeds;
* the random-walk row (MultiRoomN2S4): 150 runs, one per map from the level's own start.

A registered gymnasium MiniGrid / BabyAI level (``BabyAI-GoToLocal-v0``) is planned in under the
protocol its caller names (``protocol=``), trajectory by default.

Test maps start at ``EVAL_SEED_BASE`` (disjoint from training seeds); validation rollouts use
``VAL_SEED_BASE`` (between the two) so model selection never sees the test maps.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from adaptformer.envs import ENV_INFO, EVAL_SEED_BASE, VAL_SEED_BASE
from adaptformer.envs.registry import resolve_env
from adaptformer.evaluation.metrics import summarize
from adaptformer.evaluation.report import save_gif, write_report
from adaptformer.planner.rollout import run_episodes

SEED_BLOCK = 10_000  # instruction rows: seed block s uses maps base + s * SEED_BLOCK + i
# protocols grouped by map -> (maps, starts per map) by default; "runs": each map from the level's own start
MAP_PROTOCOLS = {"trajectory": (50, 5), "runs": (150, 1)}
PROTOCOLS = ("trajectory", "instruction", "runs")


@dataclass(frozen=True)
class EpisodeSpec:
    seed: int  # map seed
    start_index: int  # 0 = the level's own start, k >= 1 another start on the same map
    group: int  # map (trajectory) or seed block (instruction) the spread is taken over


def row_protocol(env_id: str, protocol: str | None = None) -> str:
    """The protocol of a row: ``protocol`` when given, else the suite level's own (trajectory for a level
    outside the suite)."""
    if protocol is not None:
        if protocol not in PROTOCOLS:
            raise ValueError(f"unknown protocol {protocol!r}: choose one of {', '.join(PROTOCOLS)}")
        return protocol
    name = resolve_env(env_id)
    return ENV_INFO[name].protocol if name in ENV_INFO else "trajectory"


def protocol_specs(env_id: str, n_maps: int | None = None, n_starts: int | None = None,
                   n_seeds: int | None = None, episodes: int | None = None,
                   seed_base: int = EVAL_SEED_BASE, protocol: str | None = None) -> list[EpisodeSpec]:
    """Episodes of one table row. Trajectory: n_maps (50) x n_starts (5), grouped by map.
    Instruction: n_seeds (3) x episodes (50) maps from the level's own start, grouped by seed.
    ``protocol`` overrides the row's own (see ``row_protocol``)."""
    proto = row_protocol(env_id, protocol)
    if proto in MAP_PROTOCOLS:
        default_maps, default_starts = MAP_PROTOCOLS[proto]
        n_maps = default_maps if n_maps is None else n_maps
        n_starts = default_starts if n_starts is None else n_starts
        return [EpisodeSpec(seed_base + m, k, m) for m in range(n_maps) for k in range(n_starts)]
    n_seeds = 3 if n_seeds is None else n_seeds
    episodes = (50 if n_maps is None else n_maps) if episodes is None else episodes
    return [EpisodeSpec(seed_base + s * SEED_BLOCK + i, 0, s) for s in range(n_seeds) for i in range(episodes)]


def shard_specs(specs: list[EpisodeSpec], rank: int, world: int) -> list[int]:
    """Indices of the specs rank ``rank`` of ``world`` runs: maps (seeds) r, r + world, ... in order of
    first appearance, so every start position of a map stays on one rank."""
    if world < 1 or not 0 <= rank < world:
        raise ValueError(f"rank {rank} is outside a world of {world} processes")
    maps: dict[int, int] = {}
    for spec in specs:
        maps.setdefault(spec.seed, len(maps))
    return [i for i, spec in enumerate(specs) if maps[spec.seed] % world == rank]


def _gather_objects(obj, world: int) -> list:
    """Every rank's ``obj`` on every rank (torch.distributed must be initialised when world > 1)."""
    if world == 1:
        return [obj]
    import torch.distributed as dist

    out = [None] * world
    dist.all_gather_object(out, obj)
    return out


def evaluate(planner, env_ids, stochastic: float = 0.0, out_dir=None, n_maps: int | None = None,
             n_starts: int | None = None, n_seeds: int | None = None, episodes: int | None = None,
             batch_envs: int = 50, record: int = 0, progress: bool = True, seed_base: int = EVAL_SEED_BASE,
             meta: dict | None = None, rank: int = 0, world: int = 1, protocol: str | None = None,
             should_stop=None) -> dict:
    """Run the protocol on each env id; returns row name -> summary, writes a report if out_dir.

    With ``world > 1`` (an initialised torch.distributed group, e.g. from Lightning Fabric) each rank
    plans the maps of its shard (``shard_specs``), the episode records are gathered, and every rank
    returns the same summaries; only rank 0 writes the report. Because the planner's random streams
    are keyed by episode, the figures equal a single-process run exactly. ``protocol`` overrides every
    row's own (``row_protocol``).
    """
    rows = {}
    for env_id in env_ids:
        specs = protocol_specs(env_id, n_maps, n_starts, n_seeds, episodes, seed_base, protocol)
        label = resolve_env(env_id)
        name = label + (f" (stochastic {stochastic:g})" if stochastic else "")
        mine = shard_specs(specs, rank, world)
        res = run_episodes(planner, env_id, [specs[i] for i in mine], stochastic=stochastic,
                           batch_envs=batch_envs, record=[i < record for i in mine], progress=progress,
                           should_stop=should_stop)
        if out_dir is not None:
            for r in res:
                if r.frames:
                    save_gif(r.frames, Path(out_dir) / "gifs" / f"{label.replace('/', '_')}_{r.seed}_{r.start_index}.gif")
        for r in res:
            r.frames = None  # saved above; never sent between ranks
        ordered: list = [None] * len(specs)
        for idx, part in _gather_objects((mine, res), world):
            for i, r in zip(idx, part):
                ordered[i] = r
        rows[name] = ordered
    if out_dir is not None and rank == 0:
        write_report(rows, out_dir, meta={**(meta or {}), "stochastic": stochastic, "world_size": world,
                                          "planner": dict(planner.config.__dict__)})
    return {k: summarize(v) for k, v in rows.items()}
