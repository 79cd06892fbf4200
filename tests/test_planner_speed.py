"""The planner's speed settings plan what the defaults plan.

inference_mode is the same computation as no_grad: compared bit for bit. The other settings
(attention "sdpa", trim_padding, compile, bfloat16) run other kernels or fewer tokens, which sum in
another order, so their energies agree with the defaults' to rounding (float32) or to bf16's 3
significant digits, and their plans are the same except where two scores tie to within that.
"""

import pytest
import torch
from test_planner import STATES, close, ga, make_planner, model, one_thread  # noqa: F401  (fixtures)
from torch.utils._python_dispatch import TorchDispatchMode

from adaptformer.data.tokenizer import MissionTokenizer
from adaptformer.model.passes import PassOptions, padded_condition, using
from adaptformer.planner import EpisodeMemory, PlannerConfig
from adaptformer.planner.window import MissionTokens, base_batch, current_state

ENV = "GoToLocalS8N7G2"


def memories():
    return [EpisodeMemory(i) for i in range(len(STATES))]


def plan_under(context, planner):
    """planner.plan with ``context`` in place of its torch.inference_mode."""
    with context:
        return planner._plan(STATES, memories(), None, cache_static=True)


@pytest.mark.parametrize("kw", [dict(), dict(energy="window", accept="always"), dict(argmax=True, n_samples=1)])
def test_inference_mode_plans_the_no_grad_numbers_bit_for_bit(model, ga, kw):
    a = plan_under(torch.no_grad(), make_planner(model, ga, **kw))
    b = plan_under(torch.inference_mode(), make_planner(model, ga, **kw))
    for name in ("actions", "pos", "direction", "length", "energy", "energy_trace"):
        assert torch.equal(getattr(a, name).nan_to_num(), getattr(b, name).nan_to_num()), name


def window_batch(model, goals_used: int, subgoal: bool):
    batch = base_batch(STATES, 4, MissionTokens(MissionTokenizer(), model.config), torch.device("cpu"))
    N = len(STATES)
    batch["goals"] = torch.full((N, model.config.max_goals, 2), -1)
    batch["goals"][:, :goals_used] = 3
    batch["subgoal"] = torch.full((N, 2), 2 if subgoal else -1)
    return batch


def test_padded_condition_names_the_tokens_no_row_has(model):
    batch = window_batch(model, goals_used=1, subgoal=False)
    batch["goals"][0, 2] = 4  # one row has a third goal: that slot is not padding everywhere
    # map, mission, 4 goal slots, sub-goal
    assert padded_condition(model, batch) == [False, False, False, True, False, True, True]


@pytest.mark.parametrize("options", [PassOptions(attention="sdpa"), PassOptions(keep=(0, 1, 2)),
                                     PassOptions(attention="sdpa", keep=(0, 1, 2))], ids=["sdpa", "keep", "both"])
def test_a_pass_with_other_kernels_or_fewer_tokens_agrees_to_rounding(model, options):
    batch = window_batch(model, goals_used=1, subgoal=False)
    mask = torch.zeros(len(STATES), 4, dtype=torch.bool)
    mask[:, 1:3] = True
    with torch.inference_mode():
        ref = model(batch, mask, state_visible=current_state(mask))
        with using(model, options):
            got = model(batch, mask, state_visible=current_state(mask))
    for name in ("action_mean", "action_logvar", "x_logits", "dir_logits", "togo_logits"):
        assert torch.allclose(getattr(ref, name), getattr(got, name), rtol=1e-5, atol=1e-5), name


def test_sdpa_layers_are_the_encoder_s_training_computation(model):
    """With gradients on, nn.TransformerEncoderLayer runs outside its fast path: the written-out
    layers compute the same (to rounding: SDPA gets a boolean mask here, a float one there)."""
    from adaptformer.model.passes import sdpa_layers

    torch.manual_seed(0)
    x, pad = torch.randn(3, 9, model.config.d_model, requires_grad=True), torch.zeros(3, 9, dtype=torch.bool)
    pad[:, 4:6] = True
    ref = model.encoder(x, src_key_padding_mask=pad)
    assert ref.requires_grad and torch.allclose(sdpa_layers(model.encoder, x, pad), ref, rtol=1e-5, atol=1e-6)


OPTIONS = [dict(), dict(energy="window", accept="always"), dict(argmax=True, n_samples=1, execute="horizon")]
SOURCES = ["augmentation", "oracle", "none"]


@pytest.mark.parametrize("setting", [dict(attention="sdpa"), dict(trim_padding=True)], ids=["sdpa", "trim"])
@pytest.mark.parametrize("source", SOURCES)
@pytest.mark.parametrize("options", OPTIONS, ids=["default", "window-always", "leap"])
def test_speed_settings_plan_what_the_defaults_plan(model, ga, setting, source, options):
    oracle = [[(5, 5)]] * len(STATES) if source == "oracle" else None
    ref = make_planner(model, ga, goal_source=source, **options).plan(STATES, memories(), oracle)
    got = make_planner(model, ga, goal_source=source, **options, **setting).plan(STATES, memories(), oracle)
    assert torch.equal(ref.actions, got.actions) and torch.equal(ref.pos, got.pos)
    assert close(ref.energy.nan_to_num(), got.energy.nan_to_num()) and close(ref.energy_trace, got.energy_trace)


def test_trim_padding_leaves_out_the_tokens_no_env_has(model, ga, monkeypatch):
    lengths = []
    trunk = model._trunk
    monkeypatch.setattr(model, "_trunk", lambda x, pad, T: (lengths.append(x.shape[1]), trunk(x, pad, T))[1])
    for trim in (False, True):
        make_planner(model, goal_source="none", trim_padding=trim).plan(STATES, memories())
    # map, mission, 4 goal slots and the sub-goal, then 4 steps; without goals 2 + 4 tokens
    assert set(lengths) == {7 + 4, 2 + 4} and lengths[0] == 11 and lengths[-1] == 6


def test_bfloat16_passes_agree_with_float32_to_bf16_precision(model, ga):
    p = make_planner(model, ga)
    ref = p.plan(STATES, memories())
    batch = window_batch(model, goals_used=2, subgoal=True)
    batch["actions"] = ref.actions
    with torch.inference_mode():
        e32 = model.energy(batch, 0.1)
        with using(model, PassOptions(precision="bfloat16")):
            e16 = model.energy(batch, 0.1)
            out = model(batch, torch.ones(len(STATES), 4, dtype=torch.bool))
    assert e16.dtype == e32.dtype == torch.float32 and out.action_mean.dtype == torch.float32
    assert torch.allclose(e16, e32, rtol=0.05) and not torch.equal(e16, e32)
    plan = make_planner(model, ga, precision="bfloat16").plan(STATES, memories())
    assert plan.actions.min() >= 0 and plan.actions.max() < 6 and bool(torch.isfinite(plan.energy).all())


@pytest.mark.slow
def test_compiled_passes_plan_what_the_defaults_plan(model, ga):
    """torch.compile of the layers and heads (its kernels fuse the element-wise ops: other sums)."""
    ref = make_planner(model, ga).plan(STATES, memories())
    got = make_planner(model, ga, compile=True).plan(STATES, memories())
    assert torch.equal(ref.actions, got.actions) and close(ref.energy, got.energy)
    assert "_trunk_compiled" in model.__dict__


class HostReads(TorchDispatchMode):
    """Counts the ops that read a device tensor back to the host: a scalar read (bool(), int(),
    .item()) and nonzero (its size is data). On a GPU each waits for the queued work."""

    def __init__(self):
        super().__init__()
        self.n = 0

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        self.n += func in (torch.ops.aten._local_scalar_dense.default, torch.ops.aten.nonzero.default)
        return func(*args, **(kwargs or {}))


def host_reads(model, ga, iterations, **kw) -> int:
    planner = make_planner(model, ga, iterations=iterations, max_rows=None, **kw)
    with HostReads() as reads:
        planner.plan(STATES, memories())
    return reads.n


@pytest.mark.parametrize("kw, per_iteration", [
    (dict(energy="window", accept="always"), 0), (dict(energy="window", accept="lower"), 0),
    (dict(energy="window", accept="always", trim_padding=True), 0),
    # the per-step energy: which chains' proposals changed, and which of their copies are planned steps
    (dict(), 2)], ids=["window-always", "window-lower", "trim", "per-step"])
def test_host_reads_per_iteration(model, ga, kw, per_iteration):
    assert host_reads(model, ga, 4, **kw) - host_reads(model, ga, 2, **kw) == 2 * per_iteration


def test_speed_settings_are_checked():
    for kw in (dict(attention="flash"), dict(precision="float16"), dict(compile="yes"), dict(trim_padding=1)):
        with pytest.raises(ValueError, match="planner (attention|precision|compile|trim_padding)"):
            PlannerConfig(**kw)


def test_the_direction_table_is_no_checkpoint_entry(model):
    assert "dir_vec" not in model.state_dict() and model.dir_vec.device == next(model.parameters()).device


def test_rollouts_skip_the_agent_view_and_execute_the_same_actions(model, ga, monkeypatch):
    """skip_view is exact: the planner reads extract_state, never MiniGrid's agent-view image."""
    from adaptformer import envs as envs_mod
    from adaptformer.planner.rollout import run_episodes

    env = envs_mod.skip_view(envs_mod.make_env(ENV))
    obs, _ = env.reset(seed=3)
    assert obs["image"] is None and isinstance(obs["mission"], str)
    assert env.step(2)[0]["image"] is None
    full = envs_mod.make_env(ENV)
    full.reset(seed=3)
    env.reset(seed=3)
    assert (envs_mod.extract_state(env)["grid"] == envs_mod.extract_state(full)["grid"]).all()

    specs = [(7, 0), (8, 1)]
    kw = dict(batch_envs=2, progress=False, optimal=False, env_kwargs={"max_steps": 6})
    fast = run_episodes(make_planner(model, ga, iterations=1, n_samples=2), ENV, specs, **kw)
    monkeypatch.setattr(envs_mod, "skip_view", lambda e: e)  # the view rendered after every step
    slow = run_episodes(make_planner(model, ga, iterations=1, n_samples=2), ENV, specs, **kw)
    assert [r.actions for r in fast] == [r.actions for r in slow]
    assert [r.success for r in fast] == [r.success for r in slow]
