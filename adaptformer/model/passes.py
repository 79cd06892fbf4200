"""How the model runs a planner's no-grad passes: attention kernel, padding left out, compiled, bf16.

``EnergyTransformer.passes`` holds a ``PassOptions``; ``using(model, options)`` sets it for a block
(the planner: for each of its model calls). The weights are the same in every setting. The defaults
are the computation every recorded rollout used; each other setting changes floats in their last
bits (bfloat16: in more), so plans agree with the defaults' except where two scores tie to rounding.
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass

import torch
import torch.nn.functional as F

ATTENTIONS = ("fastpath", "sdpa")
PRECISIONS = ("float32", "bfloat16")


@dataclass(frozen=True)
class PassOptions:
    # "fastpath": nn.TransformerEncoderLayer's fused inference kernel (its attention is not SDPA when a
    # padding mask is given); "sdpa": the same layers written out with F.scaled_dot_product_attention,
    # the computation training runs
    attention: str = "fastpath"
    keep: tuple[int, ...] | None = None  # condition tokens to run (None: all); the others are padding in every row
    compile: bool = False  # torch.compile the layers and heads (dynamic shapes; the first passes pay the compile)
    precision: str = "float32"  # "bfloat16": autocast on the batch's device; the outputs are returned in float32

    def __post_init__(self):
        if self.attention not in ATTENTIONS or self.precision not in PRECISIONS:
            raise ValueError(f"attention must be one of {ATTENTIONS} and precision one of {PRECISIONS}, "
                             f"got {self.attention!r} and {self.precision!r}")


@contextmanager
def using(model, options: PassOptions | None):
    """The model's passes run with ``options`` inside the block (nothing changes for None or for a
    model without PassOptions)."""
    if options is None or not hasattr(model, "passes"):
        yield
        return
    before, model.passes = model.passes, options
    try:
        yield
    finally:
        model.passes = before


def padded_condition(model, batch: dict) -> list[bool]:
    """Per condition token of the model (map, mission, goals..., sub-goal): True where it is padding in
    every row of the batch, so the batch's passes may leave it out (``PassOptions.keep``). One small
    tensor is read back to the host."""
    has_mission = (batch["mission"][:, : model.config.max_mission_len] != 0).any(1)  # (B,) as the TextEncoder
    return torch.stack(model._condition_pad(batch, has_mission), 1).all(0).tolist()


def sdpa_layers(encoder: torch.nn.TransformerEncoder, x: torch.Tensor, pad: torch.Tensor) -> torch.Tensor:
    """The encoder's pre-norm layers written out with F.scaled_dot_product_attention, on its weights:
    what nn.TransformerEncoderLayer computes outside its inference fast path, without dropout (eval).
    x (B, L, d), pad (B, L) True at padding -> (B, L, d)."""
    B, L, d = x.shape
    attend = ~pad[:, None, None, :]  # (B, 1, 1, L) True where a key takes part
    for layer in encoder.layers:
        mha = layer.self_attn
        qkv = F.linear(layer.norm1(x), mha.in_proj_weight, mha.in_proj_bias)  # (B, L, 3d)
        q, k, v = qkv.view(B, L, 3, mha.num_heads, d // mha.num_heads).permute(2, 0, 3, 1, 4)  # (B, heads, L, d/heads)
        a = F.scaled_dot_product_attention(q, k, v, attn_mask=attend)  # (B, heads, L, d/heads)
        x = x + mha.out_proj(a.transpose(1, 2).reshape(B, L, d))
        x = x + layer.linear2(layer.activation(layer.linear1(layer.norm2(x))))
    return x


def compiled_trunk(model):
    """``model._trunk`` (layers, final norm, heads) through torch.compile, built on the first call and
    kept on the model; batch size and token count are dynamic, so a replan's passes share one graph."""
    if "_trunk_compiled" not in model.__dict__:
        model.__dict__["_trunk_compiled"] = torch.compile(model._trunk, dynamic=True)
    return model.__dict__["_trunk_compiled"]
