"""Counter-based random numbers: every draw is a hash of its keys (seed, episode, replan, purpose, lane).

A planner that draws this way plans an episode the same whatever other episodes share its batch, so
rollouts can be batched and sharded exactly. ``hash_uniform`` is the one entry point.
"""

from __future__ import annotations

import numpy as np
import torch

# Purposes: one stream each, so changing one draw never shifts another.
P_MASK, P_EPS1, P_EPS2, P_ACT, P_X, P_Y, P_DIR, P_EXPLORE = range(8)

_M32 = 0xFFFFFFFF


def _mul32(x: torch.Tensor, c: int) -> torch.Tensor:
    """(x * c) mod 2^32 for int64 x in [0, 2^32) without signed overflow."""
    lo, hi = c & 0x7FFFFFFF, c >> 31
    return (x * lo + ((x & 1) << 31) * hi) & _M32


def _mix(x: torch.Tensor) -> torch.Tensor:
    """A 32-bit integer finaliser (lowbias32): good avalanche, pure int64 tensor ops."""
    x = x ^ (x >> 16)
    x = _mul32(x, 0x7FEB352D)
    x = x ^ (x >> 15)
    x = _mul32(x, 0x846CA68B)
    return x ^ (x >> 16)


def hash_uniform_torch(*parts) -> torch.Tensor:
    """``hash_uniform`` in int64 torch ops, on the parts' device (the reference implementation)."""
    h = None
    for p in parts:
        p = torch.as_tensor(p, dtype=torch.long) & _M32
        h = _mix(p ^ 0x9E3779B9) if h is None else _mix(p ^ _mul32((h + 0x9E3779B9) & _M32, 0x85EBCA6B))
    return ((h >> 8).double() + 0.5) / float(1 << 24)


_U = np.uint32


def _mix_np(x: np.ndarray) -> np.ndarray:
    """``_mix`` in uint32 numpy arithmetic (products wrap mod 2^32 natively)."""
    x = x ^ (x >> _U(16))
    x = x * _U(0x7FEB352D)
    x = x ^ (x >> _U(15))
    x = x * _U(0x846CA68B)
    return x ^ (x >> _U(16))


def _hash_uniform_np(parts) -> torch.Tensor:
    with np.errstate(over="ignore"):  # 0-d operands are numpy scalars, which warn when a product wraps
        h = None
        for p in parts:
            a = p.numpy() if torch.is_tensor(p) else p
            p = (np.asarray(a, dtype=np.int64) & _M32).astype(np.uint32)
            h = _mix_np(p ^ _U(0x9E3779B9)) if h is None else _mix_np(p ^ ((h + _U(0x9E3779B9)) * _U(0x85EBCA6B)))
        return torch.from_numpy(np.asarray(((h >> _U(8)).astype(np.float64) + 0.5) / float(1 << 24)))


def hash_uniform(*parts) -> torch.Tensor:
    """Uniform (0, 1) float64 from broadcastable int64 tensors / ints: a keyed counter-based RNG.

    On the CPU it runs in uint32 numpy arithmetic, several times faster than the int64 torch ops it
    equals bit for bit (``hash_uniform_torch``, used for tensors on other devices;
    ``perf/hash_uniform.py`` measures both)."""
    if any(torch.is_tensor(p) and p.device.type != "cpu" for p in parts):
        return hash_uniform_torch(*parts)
    return _hash_uniform_np(parts)
