"""Statistics over seeds for the report (eama/analysis/data.py re-exports them): Student-t intervals of a
mean, Welch intervals of a difference (Welch-Satterthwaite df) and of any signed sum of independent means
(a difference of differences: a claim's change between budgets), cut to what a quantity can take; a
trailing moving average for the curves."""
from __future__ import annotations

import math

import numpy as np


def t_cdf(x: float, df: float) -> float:
    """Student's t CDF at x >= 0 for real df > 0: 1/2 plus the density integrated over [0, x] (Simpson, 2000
    intervals; the density is smooth there, so this is accurate to ~1e-9 for the quantiles used here)."""
    k = np.arange(2001)
    t = x * k / 2000
    logc = math.lgamma((df + 1) / 2) - math.lgamma(df / 2) - 0.5 * math.log(df * math.pi)
    f = np.exp(logc - (df + 1) / 2 * np.log1p(t * t / df))
    w = np.where((k == 0) | (k == 2000), 1.0, np.where(k % 2 == 1, 4.0, 2.0))
    return 0.5 + float((w * f).sum()) * (x / 2000) / 3


def t975(df: float) -> float:
    """The 0.975 quantile of Student's t for real df > 0 (Welch-Satterthwaite df are not integers): t_cdf
    inverted by bisection. NaN for df < 1 or NaN df (fewer than two seeds)."""
    if not df >= 1:
        return float("nan")
    df = min(df, 1e6)  # beyond, t is the normal's 1.95996 to 1e-6 (and lgamma would lose precision)
    lo, hi = 1.959, 12.71  # the quantile for df = inf and df = 1 bracket every df >= 1
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if t_cdf(mid, df) < 0.975 else (lo, mid)
    return 0.5 * (lo + hi)


def _finite(values) -> np.ndarray:
    return np.asarray([x for x in values if x is not None and not math.isnan(x)], dtype=np.float64)


def within(lo, hi, bounds: tuple[float, float] | None):
    """An interval (floats, or arrays of them pointwise) cut to the values its quantity can take (`bounds`,
    None: unbounded); NaN stays NaN."""
    if bounds is None:
        return lo, hi
    return np.clip(lo, *bounds), np.clip(hi, *bounds)


def mean_ci(values, bounds: tuple[float, float] | None = None) -> tuple[float, float, float, int]:
    """(mean, lo, hi, n): 95% Student-t interval over seeds, cut to `bounds`; NaN bounds for a single seed."""
    v = _finite(values)
    n = len(v)
    if n == 0:
        return float("nan"), float("nan"), float("nan"), 0
    m = float(v.mean())
    if n == 1:
        return m, float("nan"), float("nan"), 1
    half = t975(n - 1) * float(v.std(ddof=1)) / math.sqrt(n)
    return (m, *within(m - half, m + half, bounds), n)


def welch_df(va: float, na: int, vb: float, nb: int) -> float:
    """Welch-Satterthwaite degrees of freedom of a difference of two means (sample variances va, vb)."""
    qa, qb = va / na, vb / nb
    if qa + qb == 0:
        return float("inf")
    return (qa + qb) ** 2 / (qa * qa / (na - 1) + qb * qb / (nb - 1))


def diff_ci(a, b, bounds: tuple[float, float] | None = None) -> tuple[float, float, float, int]:
    """Difference of two independent means, 95% Welch interval (Welch-Satterthwaite df) cut to `bounds`;
    n = min(n_a, n_b)."""
    a, b = _finite(a), _finite(b)
    na, nb = len(a), len(b)
    if na == 0 or nb == 0:
        return float("nan"), float("nan"), float("nan"), 0
    m = float(a.mean() - b.mean())
    if na < 2 or nb < 2:
        return m, float("nan"), float("nan"), min(na, nb)
    va, vb = float(a.var(ddof=1)), float(b.var(ddof=1))
    se = math.sqrt(va / na + vb / nb)
    half = 0.0 if se == 0 else t975(welch_df(va, na, vb, nb)) * se
    return (m, *within(m - half, m + half, bounds), min(na, nb))


def smooth(ys: np.ndarray, window: int) -> np.ndarray:
    """Trailing moving average (the first points average what exists so far)."""
    if window <= 1 or len(ys) == 0:
        return ys
    c = np.cumsum(np.insert(ys, 0, 0.0))
    idx = np.arange(1, len(ys) + 1)
    lo = np.maximum(idx - window, 0)
    return (c[idx] - c[lo]) / (idx - lo)


def linear_ci(groups: list[tuple[float, list[float]]], bounds: tuple[float, float] | None = None
              ) -> tuple[float, float, float, int]:
    """sum_i sign_i * mean(values_i) over independent groups (sign, values) with a 95% Welch interval
    (Welch-Satterthwaite df over every group); n = the smallest group. For two groups with signs +1 and
    -1 this is diff_ci. NaN bounds when a group has fewer than two values."""
    gs = [(s, _finite(v)) for s, v in groups]
    if not gs or any(len(v) == 0 for _, v in gs):
        return float("nan"), float("nan"), float("nan"), 0
    m = float(sum(s * v.mean() for s, v in gs))
    n = min(len(v) for _, v in gs)
    if n < 2:
        return m, float("nan"), float("nan"), n
    q = [float(v.var(ddof=1)) / len(v) for _, v in gs]
    se = math.sqrt(sum(q))
    if se == 0:
        return (m, *within(m, m, bounds), n)
    df = sum(q) ** 2 / sum(qi * qi / (len(v) - 1) for qi, (_, v) in zip(q, gs))
    half = t975(df) * se
    return (m, *within(m - half, m + half, bounds), n)


__all__ = ["diff_ci", "linear_ci", "mean_ci", "smooth", "t975", "t_cdf", "welch_df", "within"]
