"""The encoders of what a window is conditioned on: the symbolic map (a small CNN) and the mission
text (a GRU)."""

from __future__ import annotations

import torch
import torch.nn as nn
from torch.nn.utils.rnn import pack_padded_sequence

from adaptformer.model.config import ModelConfig


class GridEncoder(nn.Module):
    """Embeds the 3 symbolic channels, runs a small CNN: per-cell features and a pooled map token."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        c, d = cfg.cnn_channels, cfg.d_model
        self.obj = nn.Embedding(cfg.n_object_types, c)
        self.color = nn.Embedding(cfg.n_colors, c)
        self.state = nn.Embedding(cfg.n_states, c)
        self.conv = nn.Sequential(
            nn.Conv2d(c, c, 3, padding=1), nn.GELU(), nn.Conv2d(c, c, 3, padding=1), nn.GELU()
        )
        self.cell_proj = nn.Linear(2 * c, d)  # local embedding + conv context per cell
        self.map_proj = nn.Linear(2 * c, d)  # mean- and max-pooled conv features

    def embed(self, grid: torch.Tensor) -> torch.Tensor:
        """(B, W, H, 3) symbolic grid -> (B, W, H, c) per-cell embeddings (before the CNN)."""
        return self.obj(grid[..., 0]) + self.color(grid[..., 1]) + self.state(grid[..., 2])

    def forward(self, grid: torch.Tensor):
        B, W, H, _ = grid.shape
        e = self.embed(grid)  # (B, W, H, c)
        h = self.conv(e.permute(0, 3, 1, 2))  # (B, c, W, H)
        h = h.permute(0, 2, 3, 1)  # (B, W, H, c)
        cells = self.cell_proj(torch.cat([e, h], -1)).reshape(B, W * H, -1)  # (B, W*H, d), cell = x*H + y
        pooled = torch.cat([h.mean((1, 2)), h.amax((1, 2))], -1)  # (B, 2c)
        return cells, self.map_proj(pooled)  # (B, W*H, d), (B, d)



class TextEncoder(nn.Module):
    """A GRU over mission tokens, trained from scratch; returns the hidden state at the last token."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.max_len = cfg.max_mission_len
        self.embed = nn.Embedding(cfg.vocab_size, cfg.d_model, padding_idx=0)
        self.gru = nn.GRU(cfg.d_model, cfg.d_model, batch_first=True)

    def forward(self, tokens: torch.Tensor):
        tokens = tokens[:, : self.max_len]  # (N, L)
        lengths = (tokens != 0).sum(1)  # (N,)
        packed = pack_padded_sequence(
            self.embed(tokens), lengths.clamp(min=1).cpu(), batch_first=True, enforce_sorted=False
        )
        _, h = self.gru(packed)  # (1, N, d)
        return h[0], lengths > 0  # (N, d), (N,) False for an empty text

