"""Energy transformer: energy = summed masked NLLs, entropy, masking, ablations, checkpoints."""

import math

import pytest
import torch

from adaptformer import PAD_ACTION
from adaptformer.model import EnergyTransformer, ModelConfig, ModelOutput, check_compatible


def make_batch(B=3, T=6, grid=8, vocab=20, seed=0):
    """A random batch in the DataModule format of docs/architecture.md (row 0 padded after step 4)."""
    g = torch.Generator().manual_seed(seed)
    ri = lambda hi, *shape: torch.randint(0, hi, shape, generator=g)  # noqa: E731
    valid = torch.ones(B, T, dtype=torch.bool)
    valid[0, 4:] = False
    goals = ri(grid, B, 2, 2)
    goals[1, 1] = -1
    subgoal = ri(grid, B, 2)
    subgoal[2] = -1
    return {
        "grid": torch.stack([ri(11, B, grid, grid), ri(6, B, grid, grid), ri(4, B, grid, grid)], -1),
        "pos": ri(grid, B, T, 2), "direction": ri(4, B, T), "carrying": ri(11, B, T),
        "actions": ri(6, B, T).masked_fill(~valid, PAD_ACTION),
        "rtg": -torch.arange(T, dtype=torch.float).flip(0).expand(B, T).clone(),
        "valid": valid, "mission": ri(vocab - 1, B, 7) + 1, "mission_clauses": ri(vocab, B, 2, 5),
        "goals": goals, "subgoal": subgoal,
    }


def tiny(**kw):
    base = dict(grid_size=8, horizon=6, d_model=32, n_layers=2, n_heads=2, vocab_size=20, cnn_channels=8)
    base.update(kw)
    torch.manual_seed(0)
    return EnergyTransformer(ModelConfig(**base)).eval()


@pytest.mark.parametrize("head", ["gaussian", "categorical"])
def test_energy_equals_sum_of_separately_masked_nlls(head):
    model, batch = tiny(policy_head=head), make_batch()
    B, T = batch["valid"].shape
    with torch.no_grad():
        energy = model.energy(batch)
        reference = torch.zeros(B)
        for t in range(T):
            mask = torch.zeros(B, T, dtype=torch.bool)
            mask[:, t] = True
            nll = -model.action_log_prob(model(batch, mask), batch["actions"])[:, t]
            reference += nll * batch["valid"][:, t]
    torch.testing.assert_close(energy, reference, atol=1e-5, rtol=0)
    assert (energy > 0).all()


def test_energy_entropy_weight_subtracts_masked_entropies():
    model, batch = tiny(), make_batch()
    B, T = batch["valid"].shape
    with torch.no_grad():
        expanded, mask = model.masked_copies(batch)
        H = (model.action_entropy(model(expanded, mask)) * mask).sum(1).reshape(B, T)
        expected = model.energy(batch) - 0.5 * (H * batch["valid"]).sum(1)
        torch.testing.assert_close(model.energy(batch, entropy_weight=0.5), expected, atol=1e-5, rtol=0)


def test_masked_step_is_hidden_and_reads_its_neighbours():
    model, batch = tiny(), make_batch()
    mask = torch.zeros(3, 6, dtype=torch.bool)
    mask[:, 2] = True
    hidden_change = {k: v.clone() for k, v in batch.items()}
    hidden_change["actions"][:, 2] = (batch["actions"][:, 2] + 1) % 6
    hidden_change["pos"][:, 2] = (batch["pos"][:, 2] + 1) % 8
    hidden_change["rtg"][:, 2] += 5.0
    neighbour_change = {k: v.clone() for k, v in batch.items()}
    neighbour_change["actions"][:, 3] = (batch["actions"][:, 3] + 1) % 6
    with torch.no_grad():
        a, b, c = model(batch, mask), model(hidden_change, mask), model(neighbour_change, mask)
    torch.testing.assert_close(a.action_mean, b.action_mean)  # [M] replaced all of step 2
    torch.testing.assert_close(a.x_logits, b.x_logits)
    assert (a.action_mean[:, 2] - c.action_mean[:, 2]).abs().amax() > 1e-4  # bidirectional context


def test_padding_steps_change_nothing():
    model, batch = tiny(), make_batch()
    other = {k: v.clone() for k, v in batch.items()}
    other["pos"][0, 4:] = 0
    other["direction"][0, 4:] = 3
    other["rtg"][0, 4:] = 9.0
    with torch.no_grad():
        torch.testing.assert_close(model.energy(batch), model.energy(other))
        no_mask = torch.zeros(3, 6, dtype=torch.bool)
        torch.testing.assert_close(model(batch, no_mask).action_mean[0, :4], model(other, no_mask).action_mean[0, :4])


def test_gaussian_entropy_matches_monte_carlo():
    torch.manual_seed(1)
    mu, logvar = torch.randn(2, 3, 6), torch.randn(2, 3, 6).clamp(-2, 1)
    out = ModelOutput(mu, logvar, None, None, None, None)
    closed = tiny().action_entropy(out)  # (2, 3)
    z = mu + (0.5 * logvar).exp() * torch.randn(20000, 2, 3, 6)
    log_density = torch.distributions.Normal(mu, (0.5 * logvar).exp()).log_prob(z).sum(-1)
    torch.testing.assert_close(closed, -log_density.mean(0), atol=0.05, rtol=0)
    assert closed.shape == (2, 3)


def test_categorical_entropy_and_nll():
    model = tiny(policy_head="categorical")
    logits = torch.log(torch.tensor([0.5, 0.25, 0.25, 1e-9, 1e-9, 1e-9]))[None, None]
    out = ModelOutput(logits, None, None, None, None, None)
    assert model.action_entropy(out).item() == pytest.approx(1.5 * math.log(2), abs=1e-5)
    nll = model.action_nll(out, torch.tensor([[1]]), training=True)
    assert nll.item() == pytest.approx(math.log(4), abs=1e-5)


def test_training_nll_averages_reparameterised_samples():
    model = tiny(n_logit_samples=4000)
    mu = torch.tensor([[[2.0, 0.0, 0.0, 0.0, 0.0, 0.0]]])
    actions = torch.tensor([[0]])
    sharp = ModelOutput(mu, torch.full_like(mu, -5.0), None, None, None, None)
    wide = ModelOutput(mu, torch.full_like(mu, 2.0), None, None, None, None)
    det = model.action_nll(sharp, actions, training=False)
    assert model.action_nll(sharp, actions, training=True).item() == pytest.approx(det.item(), abs=0.02)
    # wide logit noise lowers the expected probability of the mode: a larger training NLL
    assert model.action_nll(wide, actions, training=True).item() > det.item() + 0.2
    assert model.action_nll(wide, actions, training=False).item() == pytest.approx(det.item())
    pad = model.action_nll(sharp, torch.tensor([[PAD_ACTION]]), training=True)
    assert pad.item() == 0.0


def test_masked_copies_subset_picks_distinct_valid_steps():
    model, batch = tiny(), make_batch()
    expanded, mask = model.masked_copies(batch, copies=3, generator=torch.Generator().manual_seed(0))
    assert mask.shape == (9, 6) and expanded["grid"].shape[0] == 9
    assert (mask.sum(1) == 1).all()
    per_row = mask.reshape(3, 3, 6)
    assert (per_row.sum(1) <= 1).all()  # distinct steps within a window
    assert not (per_row[0].any(0) & ~batch["valid"][0]).any()  # row 0 has 4 valid steps: all picked valid
    torch.testing.assert_close(expanded["actions"][3:6], batch["actions"][1:2].expand(3, 6))


@pytest.mark.parametrize("flags", [dict(use_action_rtg_tokens=False), dict(use_goal_conditioning=False),
                                   dict(use_action_rtg_tokens=False, use_goal_conditioning=False)])
def test_ablations_run_and_ignore_what_they_drop(flags):
    model, batch = tiny(**flags), make_batch()
    other = {k: v.clone() for k, v in batch.items()}
    if not flags.get("use_action_rtg_tokens", True):
        other["actions"] = torch.randint(0, 6, (3, 6)).masked_fill(~batch["valid"], PAD_ACTION)
        other["rtg"] = other["rtg"] + 3.0
    if not flags.get("use_goal_conditioning", True):
        other["goals"] = torch.randint(0, 8, (3, 2, 2))
        other["subgoal"] = torch.randint(0, 8, (3, 2))
    mask = torch.zeros(3, 6, dtype=torch.bool)
    mask[:, 1] = True
    with torch.no_grad():
        a, b = model(batch, mask), model(other, mask)
        energy = model.energy(batch)
    torch.testing.assert_close(a.action_mean, b.action_mean)
    assert energy.shape == (3,) and torch.isfinite(energy).all()


@pytest.mark.parametrize("value_iteration", [0, 4])
def test_state_features_off_is_the_state_token_without_them(value_iteration):
    """model.state_features false: no offset embeddings and no cell-feature projections, and the
    model computes what the default model computes with those pieces zeroed (value features, when on,
    stay). Same computation up to the order of a few float sums: a tolerance."""
    off = tiny(state_features=False, value_iteration=value_iteration)
    names = ("here_proj", "ahead_proj", "rel_forward", "rel_right", "rel_sub_forward", "rel_sub_right")
    assert not any(hasattr(off, n) for n in names)
    on = tiny(value_iteration=value_iteration)
    missing, unexpected = on.load_state_dict(off.state_dict(), strict=False)
    assert not unexpected and {k.split(".")[0] for k in missing} == set(names)
    with torch.no_grad():
        for n in names:
            for p in getattr(on, n).parameters():
                p.zero_()
    batch = make_batch()
    mask = torch.zeros(3, 6, dtype=torch.bool)
    mask[:, 2] = True
    with torch.no_grad():
        a, b = off(batch, mask), on(batch, mask)
        torch.testing.assert_close(a.action_mean, b.action_mean, rtol=1e-5, atol=1e-5)
        torch.testing.assert_close(off.energy(batch), on.energy(batch), rtol=1e-5, atol=1e-5)
        torch.testing.assert_close(off.masked_forward(batch)[2].x_logits, on.masked_forward(batch)[2].x_logits,
                                   rtol=1e-5, atol=1e-5)

def test_goal_conditioning_is_used():
    model, batch = tiny(), make_batch()
    other = {k: v.clone() for k, v in batch.items()}
    other["goals"][:, 0] = (other["goals"][:, 0] + 3) % 8
    mask = torch.zeros(3, 6, dtype=torch.bool)
    with torch.no_grad():
        assert not torch.allclose(model(batch, mask).action_mean, model(other, mask).action_mean)


def test_state_dict_round_trip_gives_identical_outputs():
    model, batch = tiny(), make_batch()
    clone = EnergyTransformer(model.config).eval()
    clone.load_state_dict(model.state_dict())
    with torch.no_grad():
        assert torch.equal(model.energy(batch), clone.energy(batch))
        out_a, out_b = model(batch, batch["valid"]), clone(batch, batch["valid"])
        assert torch.equal(out_a.action_logvar, out_b.action_logvar)


def test_sampling_is_reproducible_with_a_generator():
    model, batch = tiny(), make_batch()
    with torch.no_grad():
        out = model(batch, torch.ones(3, 6, dtype=torch.bool))
    a = model.sample_actions(out, torch.Generator().manual_seed(3))
    b = model.sample_actions(out, torch.Generator().manual_seed(3))
    s = model.sample_states(out, torch.Generator().manual_seed(3))
    assert torch.equal(a, b) and a.shape == (3, 6) and int(a.max()) < 6
    assert s["pos"].shape == (3, 6, 2) and s["direction"].shape == (3, 6) and int(s["pos"].max()) < 8


def test_check_compatible_names_the_fix():
    cfg = ModelConfig(grid_size=10)
    check_compatible(cfg, (8, 8))
    with pytest.raises(ValueError, match=r"^model trained for 10x10 grids cannot plan on 25x25 .*retrain with"):
        check_compatible(cfg, (25, 25, 3))
    model, batch = tiny(), make_batch(grid=9)
    with pytest.raises(ValueError, match="8x8 grids cannot plan on 9x9"):
        model(batch, batch["valid"])


def test_window_longer_than_horizon_is_a_clear_error():
    model, batch = tiny(horizon=4), make_batch()
    with pytest.raises(ValueError, match="6 steps is longer than the model's horizon=4"):
        model.energy(batch)


def test_unknown_config_key_is_one_clear_error():
    with pytest.raises(ValueError, match="unknown model config key.*d_modle"):
        ModelConfig.from_dict({"d_modle": 64})


def test_training_lowers_the_energy_of_demonstrated_actions():
    """A few updates on one action pattern make it lower-energy than a shuffled pattern."""
    model, batch = tiny().train(), make_batch(B=8, seed=2)
    batch["valid"][:] = True
    batch["actions"] = torch.tensor([2, 2, 0, 2, 1, 2]).expand(8, 6).clone()
    opt = torch.optim.AdamW(model.parameters(), lr=3e-3)
    for _ in range(40):
        expanded, mask = model.masked_copies(batch, copies=3)
        nll = model.action_nll(model(expanded, mask), expanded["actions"], training=True)
        loss = (nll * mask).sum() / mask.sum()
        opt.zero_grad()
        loss.backward()
        opt.step()
    shuffled = dict(batch, actions=torch.tensor([1, 0, 2, 1, 0, 0]).expand(8, 6).clone())
    with torch.no_grad():
        model.eval()
        assert (model.energy(batch) + 3.0 < model.energy(shuffled)).all()


def test_state_visible_shows_the_state_and_hides_the_action():
    model = tiny()
    b = make_batch(T=6)
    mask = torch.ones(3, 6, dtype=torch.bool)
    current = torch.zeros_like(mask)
    current[:, 0] = True
    with torch.no_grad():
        base = model(b, mask, state_visible=current).action_mean
        moved = dict(b, pos=b["pos"].clone())
        moved["pos"][:, 0] = (moved["pos"][:, 0] + 1) % 8
        other_action = dict(b, actions=(b["actions"] + 1) % 6)
        hidden = model(moved, mask).action_mean  # without state_visible step 0 is fully masked
        assert not torch.allclose(model(moved, mask, state_visible=current).action_mean, base)
        assert torch.allclose(model(other_action, mask, state_visible=current).action_mean, base)
        assert torch.allclose(hidden, model(b, mask).action_mean)


def test_policy_entropy_measure_is_the_action_distributions():
    model, batch = tiny(), make_batch()
    mask = torch.zeros(3, 6, dtype=torch.bool)
    mask[:, 1] = True
    out = model(batch, mask)
    p = torch.softmax(out.action_mean, -1)
    # outside training: the entropy of softmax(mu), bounded by log(#actions), unlike the Gaussian's
    torch.testing.assert_close(model.action_entropy(out, "policy"), -(p * p.log()).sum(-1))
    assert (model.action_entropy(out, "policy") <= math.log(out.action_mean.shape[-1]) + 1e-6).all()
    # training: Monte Carlo over z ~ N(mu, sigma^2), differentiable in mu (the Gaussian's is not)
    h = model.action_entropy(out, "policy", training=True).sum()
    (g,) = torch.autograd.grad(h, out.action_mean)
    assert g.abs().sum() > 0
    with pytest.raises(ValueError, match="unknown entropy measure 'softmax'"):
        model.action_entropy(out, "softmax")


def test_energy_with_policy_entropy_is_deterministic():
    model, batch = tiny(), make_batch()
    with torch.no_grad():
        e1 = model.energy(batch, entropy_weight=0.5, entropy_measure="policy")
        e2 = model.energy(batch, entropy_weight=0.5, entropy_measure="policy")
    torch.testing.assert_close(e1, e2, atol=0, rtol=0)
    assert not torch.allclose(e1, model.energy(batch, entropy_weight=0.5))


@pytest.mark.parametrize("weight", [0.0, 0.5])
def test_energy_runs_only_planned_steps_and_equals_all_copies_bit_for_bit(weight):
    """Copies that mask a padding step add nothing: they are not run, and the energy is the one of
    all B*T copies exactly (rows of different lengths, an all-padding row, the entropy term)."""
    model, batch = tiny(), make_batch(B=4, seed=3)
    batch["valid"][1, 2:] = False
    batch["valid"][3] = False
    calls = []
    real = model.forward
    model.forward = lambda b, m, **kw: (calls.append(m.shape[0]), real(b, m, **kw))[1]
    with torch.no_grad():
        fast = model.energy(batch, entropy_weight=weight, entropy_measure="policy")
        ref = model.energy(batch, entropy_weight=weight, entropy_measure="policy", all_copies=True)
    assert calls == [int(batch["valid"].sum()), 4 * 6]
    assert torch.equal(fast, ref) and fast[3] == 0


# ---------------------------------------------------------------- value iteration (model.value_iteration)
def test_shortest_path_values_are_minus_the_learned_path_cost_through_walls():
    """The value map (model.value_iteration): with cost 1 on free cells and 1000 on walls, K steps give
    v = -(BFS distance) on every free cell within K moves, without setting any transition weight (the
    four moves are the module's structure), so the module can represent distances through the map's
    walls, which is what it is for; at initialisation every cell costs about 0.1, so v is minus about
    a tenth of the grid distance; cells beyond K moves sit at -K."""
    from adaptformer.envs.cells import cell_distances
    from adaptformer.model.value_map import ShortestPathValues

    W, H, K = 7, 6, 20
    free = torch.ones(W, H, dtype=torch.bool)
    free[0, :] = free[-1, :] = free[:, 0] = free[:, -1] = False
    free[3, 1:4] = False  # a wall with a gap at (3, 4)
    target = (1, 1)
    cfg = ModelConfig(grid_size=8, cnn_channels=4, value_iteration=K)
    sp = ShortestPathValues(cfg)
    with torch.no_grad():
        v0 = sp(torch.zeros(1, W, H, 4), torch.tensor([target]))[0]
    step = -v0[1, 4].item() / 3  # 3 moves away; every cell costs the same (a zero embedding)
    assert 0.05 < step < 0.2 and v0[5, 1].item() == pytest.approx(-4 * step, rel=1e-5)  # 4 moves, wall ignored
    cost = torch.where(free, 1.0, 1000.0)

    class Fixed(torch.nn.Module):
        def forward(self, x):
            return torch.log(torch.expm1(cost)).expand(x.shape[0], 1, W, H)  # softplus^-1

    sp.cost = Fixed()
    with torch.no_grad():
        v = sp(torch.zeros(1, W, H, 4), torch.tensor([target]))[0]
    dist = cell_distances(free, target)
    for cell, d in dist.items():
        assert v[cell].item() == pytest.approx(-d, abs=1e-3), cell
    assert v[3, 2].item() == -K  # a wall: beyond any path the iterations find
    short = ShortestPathValues(ModelConfig(grid_size=8, cnn_channels=4, value_iteration=3))
    short.cost = Fixed()
    with torch.no_grad():
        assert short(torch.zeros(1, W, H, 4), torch.tensor([target]))[0][5, 4].item() == -3  # 7 moves away
        assert sp(torch.zeros(1, W, H, 4), torch.tensor([[-1, -1]])).abs().max() == 0  # no target
    # the retired forms (docs/retired.md) are no model options any more
    for key in ("value_iteration_kind", "value_features"):
        with pytest.raises(ValueError, match=f"unknown model config key.*{key}"):
            ModelConfig.from_dict({key: "vin" if key.endswith("kind") else "values"})


def test_the_value_map_trains_through_the_nll_and_the_state_token():
    model, batch = tiny(value_iteration=6).train(), make_batch()
    expanded, mask = model.masked_copies(batch)
    nll = -(model.action_log_prob(model(expanded, mask), expanded["actions"]) * mask).sum()
    nll.backward()
    grads = [p.grad for n, p in model.named_parameters() if n.startswith("value_iteration.cost")]
    assert grads and all(g is not None and torch.isfinite(g).all() for g in grads)
    assert any(g.abs().sum() > 0 for g in grads)


def test_value_features_read_the_agents_cell_and_its_four_neighbours_in_its_frame():
    """The state token's value features are, for the first goal and then the sub-goal, v here, then
    each neighbour's (ahead, right, behind, left of the pose) v minus v here, times rtg_scale: read
    with a known value map and an identity projection."""
    model, batch = tiny(value_iteration=3), make_batch()
    W = H = 8
    vmap = (torch.arange(W)[:, None] * 10 + torch.arange(H)[None, :]).float()  # v(x, y) = 10 x + y
    model.value_iteration.forward = lambda emb, target: vmap.expand(target.shape[0], W, H) * (
        1 + (torch.arange(target.shape[0]) >= target.shape[0] // 2).float()[:, None, None])  # sub-goal: 2 v
    d = model.config.d_model
    with torch.no_grad():
        model.value_proj.weight.zero_()
        model.value_proj.weight[:10, :10] = torch.eye(10)
        model.value_proj.bias.zero_()
    batch["pos"][:, 0] = torch.tensor([3, 4])
    batch["direction"][:, 0] = 0  # facing +x: right of it is +y (MiniGrid), left -y
    with torch.no_grad():
        feats = model._value_features(batch)[:, 0]  # (B, d)
    # v = 34 here; ahead, right, behind, left are 44, 35, 24, 33: (v - 34) x rtg_scale 10
    want = torch.tensor([34.0, 100.0, 10.0, -100.0, -10.0])
    assert torch.equal(feats[0, :5], want) and torch.equal(feats[0, 5:10], 2 * want)
    assert feats.shape[-1] == d and not feats[:, 10:].any()


def test_value_iteration_is_off_by_default_and_trains_when_on():
    """value_iteration 0 (the paper's model) adds no parameter; K > 0 adds the module, its gradient
    reaches it through the NLL, and it changes the energy."""
    base = tiny()
    assert not any(n.startswith(("value_iteration", "value_proj")) for n, _ in base.named_parameters())
    model, batch = tiny(value_iteration=4).train(), make_batch()
    expanded, mask = model.masked_copies(batch)
    nll = -(model.action_log_prob(model(expanded, mask), expanded["actions"]) * mask).sum()
    nll.backward()
    grads = {n: p.grad for n, p in model.named_parameters() if n.startswith(("value_iteration.", "value_proj."))}
    assert grads and all(g is not None and torch.isfinite(g).all() for g in grads.values())
    assert any(g.abs().sum() > 0 for n, g in grads.items() if n.startswith("value_iteration.cost"))
    with pytest.raises(ValueError, match="value_iteration"):
        ModelConfig(value_iteration=-1)
    # without goal tokens there is no target: no module, so no parameter a distributed run leaves unused
    no_gc = tiny(value_iteration=4, use_goal_conditioning=False)
    assert not any(n.startswith(("value_iteration", "value_proj")) for n, _ in no_gc.named_parameters())
    no_gc(make_batch(), torch.zeros(3, 6, dtype=torch.bool))


def test_n_logit_samples_sets_the_draws_of_the_training_nll():
    """The Gaussian head's training NLL is the mean of -log softmax(z)[a] over n_logit_samples draws
    z = mu + sigma * eps: with one draw it is that one draw's value (same eps: same generator state, so
    the two sides run the very same computation); fewer than one is refused in one line."""
    batch = make_batch()
    m = tiny(n_logit_samples=1)
    out = m(batch, mask=torch.zeros(3, 6, dtype=torch.bool))
    torch.manual_seed(7)
    nll = m.action_nll(out, batch["actions"].clamp(0, 5), training=True)
    torch.manual_seed(7)
    eps = torch.randn((1, *out.action_logvar.shape))
    z = out.action_mean + (0.5 * out.action_logvar).exp() * eps
    want = -torch.log_softmax(z, -1)[0].gather(-1, batch["actions"].clamp(0, 5)[..., None])[..., 0]
    assert torch.equal(nll, want)
    assert m._logit_samples(out).shape[0] == 1 and tiny(n_logit_samples=3)._logit_samples(out).shape[0] == 3
    with pytest.raises(ValueError, match="n_logit_samples is a number of logit draws >= 1"):
        ModelConfig(n_logit_samples=0)
