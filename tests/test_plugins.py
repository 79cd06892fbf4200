"""Plug-ins: registry, entropy dual step, discriminator, goal augmentation's two-clause recall."""

import pytest
import torch

from adaptformer.model import EnergyTransformer, ModelConfig
from plugins import (
    PLUGINS, EntropyConstraint, GoalAugmentation, Plugin, Registry, StateDiscriminator,
    UnknownPluginError, build_plugins, get_plugin, list_plugins,
)


# ---------------------------------------------------------------- registry
def test_duplicate_name_is_an_error():
    reg = Registry()

    @reg.register("thing")
    class A(Plugin):
        """First thing."""

    with pytest.raises(ValueError, match="'thing' is already registered"):
        @reg.register("thing")
        class B(Plugin):
            """Second thing."""

    assert reg.list() == [("thing", "First thing.")]


def test_unknown_name_lists_the_registered_ones():
    with pytest.raises(UnknownPluginError) as err:
        get_plugin("goal_augmentaton")
    msg = str(err.value)
    assert "\n" not in msg and "goal_augmentaton" in msg
    assert "discriminator, entropy, goal_augmentation" in msg
    assert isinstance(err.value, KeyError) and isinstance(err.value, ValueError)


def test_wildcard_listing():
    names = [n for n, _ in list_plugins()]
    assert names == ["discriminator", "entropy", "goal_augmentation"]
    assert [n for n, _ in list_plugins("*aug*")] == ["goal_augmentation"]
    assert list_plugins("e*")[0][0] == "entropy" and list_plugins("e*")[0][1]
    assert list_plugins("nothing*") == []


def test_build_plugins_toggles_each_off_and_fills_defaults():
    spec = {"goal_augmentation": {"max_goals": 3}, "discriminator": {"lambda2": 0.5}, "entropy": {"beta": 2.0}}
    defaults = {"d_model": 32, "grid_size": 7, "horizon": 5}
    built = build_plugins(spec, defaults)
    assert set(built) == set(spec)
    assert built["goal_augmentation"].max_goals == 3 and built["goal_augmentation"].cell.in_features == 32
    assert built["discriminator"].grid_size == 7 and built["discriminator"].lambda2 == 0.5
    assert built["entropy"].beta == 2.0
    for name in spec:
        for off in (False, None):
            assert name not in build_plugins({**spec, name: off}, defaults)
    assert set(build_plugins({"entropy": True})) == {"entropy"}
    assert build_plugins(None) == {}


def test_build_plugins_rejects_bad_names_and_arguments():
    with pytest.raises(UnknownPluginError, match="registered plug-ins: discriminator"):
        build_plugins({"entropyy": {}})
    with pytest.raises(ValueError, match=r"'entropy' has no argument\(s\) \['betta'\]"):
        build_plugins({"entropy": {"betta": 1.0}})
    assert PLUGINS.get("entropy") is EntropyConstraint


# ---------------------------------------------------------------- entropy
def test_lambda1_rises_below_beta_and_falls_to_zero_above():
    ent = EntropyConstraint(beta=1.0, lr=0.1, init_lambda=0.5)
    for _ in range(5):
        ent.dual_step(torch.tensor(0.2))  # H < beta: each step adds 0.1 * 0.8
    assert float(ent.lambda1) == pytest.approx(0.5 + 5 * 0.08)
    for _ in range(50):
        logs = ent.dual_step(torch.tensor(3.0))  # H > beta: decays by 0.2, clamped at 0
    assert float(ent.lambda1) == 0.0 and logs["entropy/lambda1"] == 0.0
    h = torch.tensor(0.7, requires_grad=True)
    ent.lambda1.fill_(2.0)
    ent.policy_term(h).backward()
    assert h.grad.item() == pytest.approx(-2.0) and ent.lambda1.grad is None
    restored = EntropyConstraint()
    restored.load_state_dict(ent.state_dict())  # lambda1 is a buffer: checkpointed
    assert float(restored.lambda1) == 2.0
    with pytest.raises(ValueError, match="entropy measure must be one of gaussian, policy, got 'softmax'"):
        EntropyConstraint(measure="softmax")


# ---------------------------------------------------------------- discriminator
def random_walks(B, T, grid, g):
    """Plausible state sequences: turn or step forward each step, inside the grid."""
    pos = torch.empty(B, T, 2, dtype=torch.long)
    direction = torch.empty(B, T, dtype=torch.long)
    pos[:, 0] = torch.randint(1, grid - 1, (B, 2), generator=g)
    direction[:, 0] = torch.randint(0, 4, (B,), generator=g)
    vec = torch.tensor([[1, 0], [0, 1], [-1, 0], [0, -1]])
    for t in range(1, T):
        act = torch.randint(0, 3, (B,), generator=g)  # left, right, forward
        direction[:, t] = (direction[:, t - 1] + torch.where(act == 0, -1, torch.where(act == 1, 1, 0))) % 4
        step = torch.where((act == 2)[:, None], vec[direction[:, t - 1]], 0)
        pos[:, t] = (pos[:, t - 1] + step).clamp(0, grid - 1)
        direction[:, t] = torch.where(act == 2, direction[:, t - 1], direction[:, t])
    return pos, direction


def walk_batch() -> dict:
    """4 windows of 6 random-walk states on an 8x8 grid (the first padded after step 4), as a model batch."""
    pos, direction = random_walks(4, 6, 8, torch.Generator().manual_seed(1))
    valid = torch.ones(4, 6, dtype=torch.bool)
    valid[0, 4:] = False
    return {
        "grid": torch.zeros(4, 8, 8, 3, dtype=torch.long), "pos": pos, "direction": direction,
        "carrying": torch.zeros(4, 6, dtype=torch.long), "actions": torch.zeros(4, 6, dtype=torch.long),
        "rtg": torch.zeros(4, 6), "valid": valid, "mission": torch.ones(4, 3, dtype=torch.long),
    }


def test_discriminator_separates_real_from_time_shuffled_sequences():
    torch.manual_seed(0)
    g = torch.Generator().manual_seed(0)
    disc = StateDiscriminator(grid_size=8, horizon=6, hidden=128, lr=1e-3)
    opt = disc.configure_optimizer()
    valid = torch.ones(64, 6, dtype=torch.bool)

    def pair():
        pos, direction = random_walks(64, 6, 8, g)
        perm = torch.rand(64, 6, generator=g).argsort(1)  # a random time order per sequence
        real = disc.encode_states(pos, direction, valid)
        fake = disc.encode_states(pos.gather(1, perm[..., None].expand(-1, -1, 2)), direction.gather(1, perm), valid)
        return real, fake

    for _ in range(300):
        loss, logs = disc.discriminator_loss(*pair())
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        _, logs = disc.discriminator_loss(*pair())  # fresh sequences
    assert logs["disc/accuracy"] > 0.9, logs
    assert logs["disc/d_real"] > 0.7 and logs["disc/d_fake"] < 0.3


@pytest.mark.parametrize("non_saturating", [False, True])
def test_generator_loss_sends_gradient_to_the_state_head_only(non_saturating):
    torch.manual_seed(0)
    cfg = ModelConfig(grid_size=8, horizon=6, d_model=32, n_layers=1, n_heads=2, vocab_size=20, cnn_channels=8)
    model = EnergyTransformer(cfg)
    disc = StateDiscriminator(grid_size=8, horizon=6, hidden=32, non_saturating=non_saturating)
    batch = walk_batch()
    pos, direction, valid = batch["pos"], batch["direction"], batch["valid"]
    expanded, mask = model.masked_copies(batch, copies=2)
    real = disc.encode_states(pos, direction, valid)
    fake = disc.encode_predictions(model(expanded, mask), mask, real)
    assert fake.shape == real.shape
    assert torch.equal(fake[0, 4:], torch.zeros_like(fake[0, 4:]))  # padding stays empty
    changed_or_kept = fake.reshape(4, 6, -1)[..., :-1].sum(-1)  # three one-hots per valid step
    assert torch.equal(changed_or_kept, 3.0 * valid)
    unmasked = ~mask.reshape(4, 2, 6).any(1)
    assert torch.equal(fake[unmasked], real[unmasked])  # steps no copy masked keep the real state
    loss = disc.generator_loss(fake)
    loss.backward()
    assert model.x_head.weight.grad.abs().sum() > 0 and model.dir_head.weight.grad.abs().sum() > 0
    assert all(p.grad is None for p in disc.parameters())
    d_fake = torch.sigmoid(disc.logits(fake.detach())).mean()
    expected = -torch.log(d_fake) if non_saturating else torch.log(1 - d_fake)
    assert loss.item() == pytest.approx(disc.lambda2 * expected.item(), rel=0.05)  # batch of near-equal D


# ---------------------------------------------------------------- goal augmentation
COLORS, TYPES = (0, 1, 2), (5, 6, 7)  # red green blue; key ball box (MiniGrid ids)
VOCAB = {"go": 1, "to": 2, "the": 3, "and": 4, **{f"c{c}": 5 + i for i, c in enumerate(COLORS)},
         **{f"t{t}": 8 + i for i, t in enumerate(TYPES)}}


def toy_scenes(B, n_clauses, g, W=7, n_objects=4):
    """Walled 7x7 rooms with 4 distinct objects; missions "go to the C T [and go to the C T]"."""
    grid = torch.zeros(B, W, W, 3, dtype=torch.long)
    grid[..., 0] = 1  # empty
    grid[:, 0, :, 0] = grid[:, -1, :, 0] = grid[:, :, 0, 0] = grid[:, :, -1, 0] = 2  # walls
    inner = W - 2
    cells = torch.rand(B, inner * inner, generator=g).argsort(1)[:, : n_objects + 1]  # distinct cells
    xy = torch.stack([cells // inner + 1, cells % inner + 1], -1)  # (B, n+1, 2)
    kinds = torch.rand(B, len(COLORS) * len(TYPES), generator=g).argsort(1)[:, :n_objects]  # distinct kinds
    color = torch.tensor(COLORS)[kinds // len(TYPES)]  # (B, n)
    typ = torch.tensor(TYPES)[kinds % len(TYPES)]
    rows = torch.arange(B)[:, None]
    grid[rows, xy[:, :n_objects, 0], xy[:, :n_objects, 1]] = torch.stack([typ, color, torch.zeros_like(typ)], -1)
    direction = torch.randint(0, 4, (B, 1), generator=g)
    pos = xy[:, n_objects:]  # (B, 1, 2) the agent's cell
    grid[rows, pos[:, :, 0], pos[:, :, 1]] = torch.stack([torch.full_like(direction, 10), 0 * direction, direction], -1)
    color_word = 5 + kinds // len(TYPES)  # tokens of VOCAB
    type_word = 8 + kinds % len(TYPES)
    go_to_the = torch.tensor([VOCAB["go"], VOCAB["to"], VOCAB["the"]]).expand(B, 3)
    clauses = torch.stack([torch.cat([go_to_the, color_word[:, j:j + 1], type_word[:, j:j + 1]], 1)
                           for j in range(n_clauses)], 1)  # (B, C, 5)
    joined = [clauses[:, 0]] + [torch.cat([torch.full((B, 1), VOCAB["and"]), clauses[:, j]], 1)
                                for j in range(1, n_clauses)]
    goals = torch.full((B, 2, 2), -1, dtype=torch.long)
    goals[:, :n_clauses] = xy[:, :n_clauses]
    return {"grid": grid, "pos": pos, "direction": direction, "carrying": torch.zeros(B, 1, dtype=torch.long),
            "mission": torch.cat(joined, 1), "mission_clauses": clauses, "goals": goals, "subgoal": pos[:, 0].clone()}


def test_goal_augmentation_trained_on_one_goal_proposes_both_goals_of_two():
    torch.manual_seed(0)
    g = torch.Generator().manual_seed(0)
    cfg = ModelConfig(grid_size=7, horizon=1, d_model=32, n_layers=1, n_heads=2, vocab_size=12, cnn_channels=16)
    model = EnergyTransformer(cfg)
    ga = GoalAugmentation(d_model=32, max_goals=4, hidden=64)
    opt = torch.optim.Adam([*model.parameters(), *ga.parameters()], lr=3e-3)
    for _ in range(80):
        loss, logs = ga.training_loss(model, toy_scenes(32, 1, g))
        opt.zero_grad()
        loss.backward()
        opt.step()
    test = toy_scenes(200, 2, g)
    with torch.no_grad():
        goals, subgoal = ga.propose(model.encode_context(test))
    assert goals.shape == (200, 4, 2) and subgoal.shape == (200, 2)
    assert ga.recall(goals, test["goals"]) > 0.9  # scoring the whole mission instead gives ~0.5
    assert (goals[..., 0] >= 0).sum(1).float().mean() < 2.5  # two peaks, not K cells of noise


def test_recall_counts_covered_goals():
    proposals = torch.tensor([[[1, 2], [3, 4], [-1, -1]]])
    true = torch.tensor([[[3, 4], [5, 5], [-1, -1]]])
    assert GoalAugmentation.recall(proposals, true) == 0.5


def test_clauses_sharing_a_peak_still_propose_one_goal_each():
    """A 2-clause mission never seen in training can give both clause heat maps the same peak (measured on
    GoToObjMazeS4G2: clause 1 put 0.97 on clause 0's object and 0.03 on its own); each clause then takes its
    best cell not already taken, so both objects are proposed and nothing below the threshold is added."""
    import torch

    from plugins.goal_augmentation import GoalAugmentation

    ga = GoalAugmentation(d_model=8, max_goals=4)
    W = H = 5
    logits = torch.full((1, 3, W * H), -20.0)
    a, b, c = 1 * H + 1, 3 * H + 2, 4 * H + 4  # cells (1, 1), (3, 2), (4, 4)
    logits[0, 0, a], logits[0, 0, b] = 5.0, 0.0  # clause 0: a >> b
    logits[0, 1, a], logits[0, 1, b] = 4.0, 0.5  # clause 1: also a first, b second
    logits[0, 2, c] = 9.0  # clause 2 is padding: never proposed
    ctx = {"grid_shape": (W, H), "clause_mask": torch.tensor([[True, True, False]])}
    goals, _ = ga._propose(logits, torch.zeros(1, W * H), ctx, 4)
    assert goals[0].tolist() == [[1, 1], [3, 2], [-1, -1], [-1, -1]]
    ctx1 = {"grid_shape": (W, H), "clause_mask": torch.tensor([[True, False, False]])}
    goals1, _ = ga._propose(logits, torch.zeros(1, W * H), ctx1, 4)
    assert goals1[0].tolist() == [[1, 1], [-1, -1], [-1, -1], [-1, -1]]  # one clause: b is below the threshold


def test_goal_augmentation_order_is_retired():
    """The retired goal_augmentation `order` (docs/retired.md): its kept value `clause` and any
    `next_weight` are dropped when a spec is built (old configs and checkpoints build the same plug-in);
    `order: next` is one line naming docs/retired.md and the last commit that reads it. Proposals come in
    clause order: with k = 1, the first clause's best cell."""
    plain = PLUGINS.build({"goal_augmentation": {"d_model": 8}})["goal_augmentation"]
    old = PLUGINS.build({"goal_augmentation": {"d_model": 8, "order": "clause", "next_weight": 2.0}})
    assert old["goal_augmentation"].state_dict().keys() == plain.state_dict().keys()
    with pytest.raises(ValueError, match=r"plug-in 'goal_augmentation' argument order='next' is retired \(.*"
                                         r"docs/retired.md\): remove it, or use adaptformer at commit 6b415fa"):
        PLUGINS.build({"goal_augmentation": {"order": "next"}})
    W = H = 5
    logits = torch.full((1, 2, W * H), -20.0)
    logits[0, 0, 1 * H + 1], logits[0, 1, 3 * H + 2] = 5.0, 5.0
    ctx = {"grid_shape": (W, H), "clause_mask": torch.tensor([[True, True]])}
    assert plain._propose(logits, torch.zeros(1, W * H), ctx, 1)[0][0].tolist() == [[1, 1]]
    assert plain._propose(logits, torch.zeros(1, W * H), ctx, 4)[0][0].tolist()[:2] == [[1, 1], [3, 2]]


def test_plan_fakes_sample_every_state_after_the_first_from_the_planners_pass():
    """fakes="plan": s_0 is the real state, every later valid state a one-hot sample of the pass with
    s_0 known and everything else masked, padding empty; the generator's gradient reaches the state
    heads through every step. An unknown kind of fake is refused in one line."""
    torch.manual_seed(0)
    cfg = ModelConfig(grid_size=8, horizon=6, d_model=32, n_layers=1, n_heads=2, vocab_size=20, cnn_channels=8)
    model = EnergyTransformer(cfg)
    disc = StateDiscriminator(grid_size=8, horizon=6, hidden=32, fakes="plan")
    batch = walk_batch()
    pos, direction, valid = batch["pos"], batch["direction"], batch["valid"]
    everything = torch.ones_like(valid)
    first = torch.zeros_like(valid)
    first[:, 0] = True
    out = model({**batch, "valid": everything}, everything, state_visible=first)
    real = disc.encode_states(pos, direction, valid)
    fake = disc.encode_plan(out, real)
    assert fake.shape == real.shape
    assert torch.equal(fake[:, 0], real[:, 0]) and torch.equal(fake[0, 4:], torch.zeros_like(fake[0, 4:]))
    assert torch.equal(fake[..., :-1].sum(-1), 3.0 * valid)  # three one-hots per valid step
    assert not torch.equal(fake[:, 1:], real[:, 1:])  # the later steps are the model's, not the demos'
    disc.generator_loss(fake).backward()
    assert model.x_head.weight.grad.abs().sum() > 0
    with pytest.raises(ValueError, match="fakes must be one of masked, plan, got 'rollout'"):
        StateDiscriminator(fakes="rollout")


# ---------------------------------------------------------------- the training step's interface (plugins.base)
def _probe_class(record: list):
    """A training plug-in that uses every hook: a constant term (``weight``) in the policy loss, an
    optimizer of its own driving its parameter to 3, a log, a validation log; ``record`` gets what it
    saw at each hook."""

    class Probe(Plugin):
        step_order = 25  # after the discriminator (20), before goal augmentation (30)

        def __init__(self, weight: float = 0.0, plan_pass: bool = False):
            super().__init__()
            self.weight = weight
            self.needs_plan_pass = plan_pass
            self.scale = torch.nn.Parameter(torch.ones(()))

        def configure_optimizer(self):
            return torch.optim.SGD(self.parameters(), lr=5.0)

        def loss(self, module, batch, losses):
            first = next(module.model.parameters())
            record.append(("loss", "discriminator" in losses, first.detach().clone()))
            return torch.tensor(self.weight), {"probe_weight": self.weight}

        def own_step(self, module, batch, losses):
            first = next(module.model.parameters())
            record.append(("own_step", not torch.equal(first, record[-1][2]), float(self.scale.detach())))
            opt = module.optimizer_of(self)
            with module.toggled_optimizer(opt):
                # SGD from 1: 3 in one step (a gradient of norm 0.4, within model.grad_clip)
                module.optimizer_step(opt, 0.1 * (self.scale - 3.0) ** 2, "train/probe_loss")
            return {"probe_scale": self.scale.detach().clone()}

        def validation_logs(self, module, batch):
            return {"probe_seen": float(batch["actions"].shape[0])}

    Probe.name = "probe"
    return Probe


def test_a_training_plugin_adds_its_term_and_its_own_step_through_the_interface(data_root, monkeypatch):
    """What training_step does with a plug-in: its loss term joins the policy loss (a constant w adds
    exactly w to train/loss and nothing to the training), in step_order among the others; its own step
    runs after the policy step, on the optimizer its configure_optimizer made (whose parameters the
    policy optimizer leaves out); its logs are train/<key> and val/<key>."""
    from conftest import TINY_PLUGINS, make_datamodule, make_module, make_trainer

    def fit(weight):
        record = []
        monkeypatch.setitem(PLUGINS._classes, "probe", _probe_class(record))
        dm = make_datamodule(data_root)
        torch.manual_seed(0)
        # the probe first in the spec: the step runs the plug-ins by step_order, not by the YAML's order
        m = make_module(plugins={"probe": {"weight": weight}, **TINY_PLUGINS}, vocab_size=dm.vocab_size)
        seen = []

        class Rec(__import__("lightning.pytorch", fromlist=["Callback"]).Callback):
            def on_train_batch_end(self, trainer, module, outputs, batch, batch_idx):
                seen.append({k: float(v) for k, v in trainer.callback_metrics.items()})

        trainer = make_trainer(callbacks=[Rec()], limit_train_batches=2)
        torch.manual_seed(1)
        trainer.fit(m, datamodule=dm)
        return m, record, seen, trainer.callback_metrics

    m, record, seen, metrics = fit(0.0)
    assert [p.name for p in m.training_plugins()] == ["entropy", "discriminator", "probe", "goal_augmentation"]
    assert [r[0] for r in record] == ["loss", "own_step"] * 2
    assert all(r[1] for r in record)  # the discriminator's term came before; the policy had stepped before own_step
    assert record[1][2] == 1.0 and record[3][2] == pytest.approx(3.0) == float(m.plugin("probe").scale.detach())
    policy = {id(p) for g in m.optimizers()[0].optimizer.param_groups for p in g["params"]}
    assert id(m.plugin("probe").scale) not in policy and m.optimizer_of(m.plugin("probe")).optimizer.param_groups[
        0]["params"][0] is m.plugin("probe").scale
    assert seen[0]["train/probe_scale_step"] == pytest.approx(3.0) and seen[0]["train/probe_weight_step"] == 0.0
    assert metrics["val/probe_seen"] > 0 and "train/g_loss_step" in seen[0] and "train/lambda1_step" in seen[0]
    _, _, heavy, _ = fit(1000.0)
    for a, b in zip(seen, heavy):  # the same training, train/loss higher by the constant term
        assert a["train/nll_step"] == b["train/nll_step"] and a["train/d_loss_step"] == b["train/d_loss_step"]
        assert b["train/loss_step"] - a["train/loss_step"] == pytest.approx(1000.0, abs=1e-3)


def test_plugins_ask_for_the_plan_pass_and_name_the_entropy_measure(data_root, monkeypatch):
    """needs_plan_pass: the core losses run the planner's first pass for a plug-in that reads it, even
    with plan_loss_weight 0; entropy_measure: the measure of losses["entropy"] ("gaussian" without one)."""
    from conftest import fixed_batch, make_datamodule, make_module

    monkeypatch.setitem(PLUGINS._classes, "probe", _probe_class([]))
    dm = make_datamodule(data_root)
    batch = fixed_batch(dm)
    plain = make_module(plugins={}, goal_source="none", plan_loss_weight=0.0, vocab_size=dm.vocab_size)
    assert "plan_out" not in plain._masked_losses(batch, training=False)
    asking = make_module(plugins={"probe": {"plan_pass": True}}, goal_source="none", plan_loss_weight=0.0,
                         vocab_size=dm.vocab_size)
    assert "plan_out" in asking._masked_losses(batch, training=False)
    assert make_module(plugins={"discriminator": {"fakes": "plan"}}, goal_source="none",
                       plan_loss_weight=0.0, vocab_size=dm.vocab_size).plugin("discriminator").needs_plan_pass
    torch.manual_seed(0)
    gauss = make_module(plugins={}, goal_source="none", vocab_size=dm.vocab_size)
    torch.manual_seed(0)
    policy = make_module(plugins={"entropy": {"measure": "policy"}}, goal_source="none", vocab_size=dm.vocab_size)
    for m, measure in ((gauss, "gaussian"), (policy, "policy")):
        torch.manual_seed(2)
        losses = m._masked_losses(batch, training=False)
        sel = losses["mask"] & losses["copies"]["valid"]
        want = (m.model.action_entropy(losses["out"], measure) * sel).sum() / sel.sum()
        assert torch.equal(losses["entropy"], want), measure
    assert not torch.equal(gauss._masked_losses(batch, False)["entropy"], policy._masked_losses(batch, False)["entropy"])
