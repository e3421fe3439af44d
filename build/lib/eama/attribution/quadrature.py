"""Quadrature rules on [0, 1] for path integrals: (alphas, weights), both float64 [S]."""
from __future__ import annotations

import numpy as np
import torch

RULES = ("riemann_right", "riemann_left", "midpoint", "trapezoid", "gausslegendre")


def quadrature(rule: str, steps: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Nodes and weights with sum(weights) == 1.

    riemann_right (the paper's 1/S sum, alpha = k/S, k = 1..S) and riemann_left are O(1/S);
    midpoint and trapezoid O(1/S^2); gausslegendre is exact for polynomials of degree 2S-1.
    trapezoid uses S nodes including both ends (weights 1/(2(S-1)) at the ends, 1/(S-1) inside).
    """
    if not isinstance(steps, int) or steps < 1:
        raise ValueError(f"steps must be a positive int, got {steps!r}")
    k = np.arange(steps, dtype=np.float64)
    if rule == "riemann_right":
        a, w = (k + 1) / steps, np.full(steps, 1.0 / steps)
    elif rule == "riemann_left":
        a, w = k / steps, np.full(steps, 1.0 / steps)
    elif rule == "midpoint":
        a, w = (k + 0.5) / steps, np.full(steps, 1.0 / steps)
    elif rule == "trapezoid":
        if steps < 2:
            raise ValueError("trapezoid needs steps >= 2")
        a = k / (steps - 1)
        w = np.full(steps, 1.0 / (steps - 1))
        w[0] = w[-1] = 0.5 / (steps - 1)
    elif rule == "gausslegendre":
        x, wx = np.polynomial.legendre.leggauss(steps)
        a, w = (x + 1) / 2, wx / 2
    else:
        raise ValueError(f"unknown quadrature rule {rule!r}; expected one of {RULES}")
    return torch.from_numpy(a), torch.from_numpy(w)
