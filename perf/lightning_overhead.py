"""Lightning overhead: one training epoch through AdaptformerModule + Trainer vs the same epoch as a plain
PyTorch loop over the same model, data and losses (NLL, state NLL, entropy term, goal augmentation, the
discriminator step and the λ1 dual step), measured in one run.

    python perf/lightning_overhead.py [--env GoToLocalS8N7] [--episodes 100] [--batches 30]

Both loops start from the same weights and seed; the script also reports how far their final weights are
apart (they run the same computation, so this should be ~0).
"""

from __future__ import annotations

import argparse
import copy
import os
import time

import torch


def plain_epoch(module, loader, max_batches: int) -> float:
    """The module's training step written out without Lightning (same calls, same order)."""
    opts = module.configure_optimizers()
    opts = list(opts) if isinstance(opts, (list, tuple)) else [opts]
    policy_opt = opts[0]
    disc = module.plugin("discriminator")
    ga = module.plugin("goal_augmentation")
    ent = module.plugin("entropy")
    disc_params = set(disc.parameters()) if disc is not None else set()
    policy_params = [p for p in module.parameters() if p not in disc_params]
    clip = module.hparams.grad_clip
    module.train()
    t0 = time.perf_counter()
    for i, batch in enumerate(loader):
        if i >= max_batches:
            break
        for p in disc_params:
            p.requires_grad_(False)
        losses = module._masked_losses(batch, training=True)
        loss = losses["nll"] + module.hparams.state_loss_weight * losses["state_nll"]
        if ent is not None:
            loss = loss + ent.policy_term(losses["entropy"])
        if disc is not None:
            real = disc.encode_states(batch["pos"], batch["direction"], batch["valid"])
            fake = disc.encode_predictions(losses["out"], losses["mask"], real)
            loss = loss + disc.generator_loss(fake)
        if ga is not None:
            ga_loss, _ = ga.training_loss(module.model, batch, module.model.encode_context(batch))
            loss = loss + ga_loss
        if not torch.isfinite(loss):
            raise RuntimeError("non-finite loss")
        policy_opt.zero_grad()
        loss.backward()
        if clip > 0:
            torch.nn.utils.clip_grad_norm_(policy_params, clip)
        policy_opt.step()
        for p in disc_params:
            p.requires_grad_(True)
        if disc is not None:
            for p in policy_params:
                p.requires_grad_(False)
            d_loss, _ = disc.discriminator_loss(real.detach(), fake.detach())
            opts[1].zero_grad()
            d_loss.backward()
            if clip > 0:
                torch.nn.utils.clip_grad_norm_(list(disc_params), clip)
            opts[1].step()
            for p in policy_params:
                p.requires_grad_(True)
        if ent is not None:
            ent.dual_step(losses["entropy"].detach())
        module.batches_seen += 1
    return time.perf_counter() - t0


def lightning_epoch(module, dm, max_batches: int) -> float:
    import lightning.pytorch as pl

    trainer = pl.Trainer(max_epochs=1, accelerator="cpu", devices=1, limit_train_batches=max_batches,
                         limit_val_batches=0, num_sanity_val_steps=0, logger=False, enable_checkpointing=False,
                         enable_progress_bar=False, enable_model_summary=False)
    t0 = time.perf_counter()
    trainer.fit(module, datamodule=dm)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--env", default="GoToLocalS8N7")
    ap.add_argument("--episodes", type=int, default=300)
    ap.add_argument("--batches", type=int, default=30)
    ap.add_argument("--batch-size", type=int, default=32)
    ap.add_argument("--d-model", type=int, default=64)
    ap.add_argument("--layers", type=int, default=2)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--data-root", default=None)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    import logging

    logging.getLogger("lightning.pytorch").setLevel(logging.ERROR)
    from adaptformer.data.datamodule import AdaptformerDataModule
    from adaptformer.training.module import AdaptformerModule

    dm = AdaptformerDataModule(env=args.env, episodes=args.episodes, batch_size=args.batch_size, data_root=args.data_root)
    dm.prepare_data()
    dm.setup("fit")
    torch.manual_seed(0)
    base = AdaptformerModule(grid_size=dm.grid_size, vocab_size=dm.vocab_size, d_model=args.d_model,
                             n_layers=args.layers, n_heads=4, masked_copies=4,
                             plugins={"goal_augmentation": {}, "discriminator": {"lambda2": 0.1}, "entropy": {}})
    a, b = copy.deepcopy(base), copy.deepcopy(base)
    n = min(args.batches, len(dm.train_dataloader()))
    # warm-up (allocator, first-call costs) on a throwaway copy, outside the timings
    plain_epoch(copy.deepcopy(base), dm.train_dataloader(), 2)
    torch.manual_seed(1)
    t_plain = plain_epoch(a, dm.train_dataloader(), n)
    torch.manual_seed(1)
    t_light = lightning_epoch(b, dm, n)
    diff = max((x - y).abs().max().item() for x, y in zip(a.state_dict().values(), b.state_dict().values())
               if x.is_floating_point())
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"{n} batches of {args.batch_size} windows, d_model {args.d_model}, {args.layers} layers, "
          f"{args.threads} thread(s), load average {load:.2f}")
    print(f"plain PyTorch loop : {t_plain:7.2f} s  ({t_plain / n * 1000:6.1f} ms/batch)")
    print(f"Lightning Trainer  : {t_light:7.2f} s  ({t_light / n * 1000:6.1f} ms/batch, incl. fit setup)")
    print(f"overhead ratio     : {t_light / t_plain:7.3f}x   (max |weight difference| {diff:.3g})")


if __name__ == "__main__":
    main()
