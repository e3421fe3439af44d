"""Batched integrated gradients along an arbitrary path.

IG_f(x) = sum_s w_s * grad f(gamma(alpha_s)) * gamma'(alpha_s), which sums (completeness) to
f(x) - f(x0) up to the quadrature error, for any smooth path gamma from x0 to x.

Path points of all (sample, step) pairs are flattened and processed in chunks of
`chunk_size` points: one forward per chunk, then one backward per output with
`retain_graph` (on CPU this beats vmap/jacrev and batched grads).
"""
from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass

import torch

from eama.attribution.paths import LinearPath
from eama.attribution.quadrature import quadrature


@dataclass
class PathChunk:
    sample: torch.Tensor  # [m] index of the sample (row of x) each point belongs to
    weight: torch.Tensor  # [m] quadrature weight, in x's dtype
    gamma: torch.Tensor  # [m, *shape] path points
    dgamma: torch.Tensor  # [m, *shape] path derivative at those points


def path_chunks(x: torch.Tensor, baseline: torch.Tensor, path=None, rule: str = "riemann_right",
                steps: int = 50, chunk_size: int | None = None) -> Iterator[PathChunk]:
    """Yield the path points of every (sample, step) pair of x [B, *shape], chunk by chunk."""
    if baseline.shape != x.shape:
        raise ValueError(f"baseline shape {tuple(baseline.shape)} must equal input shape {tuple(x.shape)}")
    path = path or LinearPath()
    alphas, weights = quadrature(rule, steps)
    B, S = x.shape[0], steps
    total = B * S
    chunk_size = total if chunk_size is None else int(chunk_size)
    if chunk_size < 1:
        raise ValueError(f"chunk_size must be >= 1, got {chunk_size}")
    for start in range(0, total, chunk_size):
        m = torch.arange(start, min(start + chunk_size, total))
        b, s = m // S, m % S  # sample-major: a chunk covers consecutive samples
        with torch.no_grad():
            gamma, dgamma = path(x[b], baseline[b], alphas[s].to(x.dtype))
        yield PathChunk(b, weights[s].to(x.dtype), gamma, dgamma)


def integrated_gradients(f: Callable[..., torch.Tensor], x: torch.Tensor, baseline: torch.Tensor,
                         extra: Sequence[torch.Tensor] = (), path=None, rule: str = "riemann_right",
                         steps: int = 50, chunk_size: int | None = None) -> torch.Tensor:
    """Attributions [B, n_out, *shape] of every output of f to every input element.

    f(points [m, *shape], *extra_rows) -> [m, n_out] (or [m, *out], flattened); row r of the
    output must depend on row r of the points only. `extra` tensors have leading dim B and
    are gathered per point (e.g. the observations a logit override belongs to).
    """
    for e in extra:
        if e.shape[0] != x.shape[0]:
            raise ValueError(f"extra tensor has leading dim {e.shape[0]}, expected B={x.shape[0]}")
    attr = None
    for ch in path_chunks(x, baseline, path, rule, steps, chunk_size):
        pts = ch.gamma.detach().requires_grad_(True)
        with torch.enable_grad():
            out = f(pts, *[e[ch.sample] for e in extra]).flatten(1)
            n_out = out.shape[1]
            if attr is None:
                attr = torch.zeros(x.shape[0], n_out, *x.shape[1:], dtype=x.dtype)
            scale = (ch.weight.reshape(-1, *([1] * (x.dim() - 1))) * ch.dgamma)
            for o in range(n_out):
                (g,) = torch.autograd.grad(out[:, o].sum(), pts, retain_graph=o < n_out - 1)
                attr[:, o].index_add_(0, ch.sample, (g * scale).to(x.dtype))
    return attr


def endpoint_gap(f: Callable[..., torch.Tensor], x: torch.Tensor, baseline: torch.Tensor,
                 extra: Sequence[torch.Tensor] = ()) -> torch.Tensor:
    """f(x) - f(baseline), [B, n_out]: what the attributions of each output should sum to."""
    with torch.no_grad():
        return (f(x, *extra) - f(baseline, *extra)).flatten(1)
