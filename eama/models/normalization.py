"""Running observation normaliser that lives inside a policy network.

Keeping it inside the model (as buffers) makes checkpoints self-contained and lets
attribution differentiate from raw, semantically indexed observations.
"""
from __future__ import annotations

import math

import torch
from torch import nn


class RunningNorm(nn.Module):
    """y = (x - mean) / sqrt(var + eps), statistics merged with Chan's parallel update.

    `update(x)` is called explicitly by the training loop on collected data (never in
    `forward`), so evaluation and attribution see a fixed affine map.
    `clip`: the standardised value is clamped to [-clip, clip] (rl_games' normaliser: 5), so a feature
    that never varied in training cannot map its first firing to ~1/sqrt(eps). `active=False`: the
    statistics are kept but observations pass through raw (the public MAT builds its normaliser and
    never applies it).
    """

    def __init__(self, dim: int, eps: float = 1e-5, clip: float | None = None, active: bool = True) -> None:
        super().__init__()
        if clip is not None and not (math.isfinite(clip) and clip > 0):
            raise ValueError(f"RunningNorm: clip must be a finite number > 0 or None, got {clip!r}")
        self.eps, self.clip, self.active = eps, clip, bool(active)
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("var", torch.ones(dim))
        self.register_buffer("count", torch.zeros((), dtype=torch.float64))

    @torch.no_grad()
    def update(self, x: torch.Tensor) -> int:
        """Merge the rows of `x` [..., dim]; rows holding a NaN/inf are left out (one bad sample
        would poison the statistics for good). Returns how many rows were left out."""
        x = x.reshape(-1, x.shape[-1]).to(self.mean.dtype)
        finite = torch.isfinite(x).all(1)
        dropped = int((~finite).sum())
        if dropped:
            x = x[finite]
        if x.shape[0] == 0:
            return dropped
        b_count = x.shape[0]
        b_mean = x.mean(0)
        b_var = x.var(0, unbiased=False)
        total = self.count + b_count
        delta = b_mean - self.mean
        frac = (b_count / total).to(self.mean.dtype)
        new_mean = self.mean + delta * frac
        m_a = self.var * self.count.to(self.mean.dtype)
        m_b = b_var * b_count
        m2 = m_a + m_b + delta.pow(2) * (self.count.to(self.mean.dtype) * frac)
        self.mean.copy_(new_mean)
        self.var.copy_(m2 / total.to(self.mean.dtype))
        self.count.copy_(total)
        return dropped

    def standardize(self, x: torch.Tensor) -> torch.Tensor:
        """(x - mean) / sqrt(var + eps), neither clamped nor skipped when inactive (what `forward` starts from)."""
        return (x - self.mean) / torch.sqrt(self.var + self.eps)

    def _clamp(self, y: torch.Tensor) -> torch.Tensor:
        return y if self.clip is None else y.clamp(-self.clip, self.clip)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self._clamp(self.standardize(x)) if self.active else x

    def destandardize(self, y: torch.Tensor) -> torch.Tensor:
        """The inverse map, standardised units -> data units, `y` clamped first (as rl_games' denorm)."""
        return self._clamp(y) * torch.sqrt(self.var + self.eps) + self.mean
