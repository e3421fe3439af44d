"""Integration paths gamma(alpha) from a baseline x0 (alpha = 0) to the input x (alpha = 1),
with their analytic derivative d gamma / d alpha, the IG multiplier that makes completeness
hold on any smooth path (for a linear path it is x - x0)."""
from __future__ import annotations

from collections.abc import Sequence

import torch


class LinearPath:
    def __call__(self, x: torch.Tensor, x0: torch.Tensor, alpha: torch.Tensor):
        a = alpha.to(x.dtype).reshape(-1, *([1] * (x.dim() - 1)))
        return x0 + a * (x - x0), (x - x0).expand_as(x).clone()


class SlerpPath:
    """Linear on every index of the last dim except the quaternion groups, which follow a
    spherical interpolation of their directions with a linearly interpolated norm.

    quat_groups: sequences of 4 indices into the last dim (e.g. (3, 4, 5, 6)).
    No sign flip to the shorter arc: the path must end exactly at the observed quaternion
    (q and -q are the same rotation but different inputs). Groups whose endpoints are nearly
    parallel (angle < 1e-4 rad) or have a near-zero norm fall back to the linear-direction
    path, still paired with its own exact derivative.
    """

    def __init__(self, quat_groups: Sequence[Sequence[int]]):
        groups = [tuple(int(i) for i in g) for g in quat_groups]
        for g in groups:
            if len(g) != 4:
                raise ValueError(f"each quaternion group needs 4 indices, got {g}")
        flat = [i for g in groups for i in g]
        if len(set(flat)) != len(flat):
            raise ValueError(f"quaternion groups overlap: {groups}")
        self.groups = groups
        self.index = torch.tensor(groups, dtype=torch.long).reshape(-1, 4) if groups else None

    def __call__(self, x: torch.Tensor, x0: torch.Tensor, alpha: torch.Tensor):
        gamma, dgamma = LinearPath()(x, x0, alpha)
        if self.index is None:
            return gamma, dgamma
        if int(self.index.max()) >= x.shape[-1]:
            raise ValueError(f"quaternion index {int(self.index.max())} out of range for last dim {x.shape[-1]}")
        idx = self.index.reshape(-1)
        q1 = x[..., idx].unflatten(-1, self.index.shape)  # [..., G, 4]
        q0 = x0.expand_as(x)[..., idx].unflatten(-1, self.index.shape)
        a = alpha.to(x.dtype).reshape(-1, *([1] * (q1.dim() - 1)))
        r0, r1 = q0.norm(dim=-1, keepdim=True), q1.norm(dim=-1, keepdim=True)
        tiny = torch.finfo(x.dtype).tiny ** 0.5
        u0, u1 = q0 / r0.clamp_min(tiny), q1 / r1.clamp_min(tiny)
        cos = (u0 * u1).sum(-1, keepdim=True).clamp(-1.0, 1.0)
        theta = torch.acos(cos)
        sin = torch.sin(theta)
        ok = (theta > 1e-4) & (sin > 1e-6) & (r0 > tiny) & (r1 > tiny)
        safe_sin = torch.where(ok, sin, torch.ones_like(sin))
        s_sl = (torch.sin((1 - a) * theta) * u0 + torch.sin(a * theta) * u1) / safe_sin
        ds_sl = theta * (-torch.cos((1 - a) * theta) * u0 + torch.cos(a * theta) * u1) / safe_sin
        s_lin, ds_lin = (1 - a) * u0 + a * u1, (u1 - u0).expand_as(s_sl)
        s = torch.where(ok, s_sl, s_lin)
        ds = torch.where(ok, ds_sl, ds_lin)
        r = (1 - a) * r0 + a * r1
        g_q = r * s
        dg_q = (r1 - r0) * s + r * ds
        # degenerate norms: plain linear interpolation of the raw values
        lin_q, dlin_q = (1 - a) * q0 + a * q1, (q1 - q0).expand_as(g_q)
        fine = (r0 > tiny) & (r1 > tiny)
        g_q = torch.where(fine, g_q, lin_q)
        dg_q = torch.where(fine, dg_q, dlin_q)
        gamma = gamma.clone()
        gamma[..., idx] = g_q.flatten(-2)
        dgamma[..., idx] = dg_q.flatten(-2)
        return gamma, dgamma
