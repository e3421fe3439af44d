"""Bradley-Terry ratings with a side term, for policies of two asymmetric teams (hand-written).

Every game is an ants policy i against a bugs policy j; the model is

    P(ants i beat bugs j) = sigmoid(a_i - b_j + h)

with h the ants' side advantage (the game is asymmetric: the two teams are different bodies). A
draw counts half a win for each side (the usual convention of Elo and of Bradley-Terry with ties
split). Only a_i - b_j + h is seen in the data, so the scale has two free offsets; they are fixed by
centring each team's ratings (mean a = mean b = 0) after the fit. A small ridge prior
(lambda/2)(|a|^2 + |b|^2 + h^2) keeps every estimate finite for perfect records (h too: when the ants
win every game, the likelihood alone would push h to infinity); the centring moves no prediction. Ratings are
then comparable within a team directly and across teams through h: ants i beats bugs j with
probability sigmoid(a_i - b_j + h). `elo()` turns logits into Elo points (400 / ln 10 per logit).

Fitted by Newton's method on the penalised log-likelihood (convex, a few dozen parameters);
intervals by bootstrap over each pairing's episodes (resampled win/draw/loss counts): the noise of
these episodes for these policies. The side term also gets an interval over the policies themselves
(each team's policies resampled with replacement within their configuration, e.g. the seeds of
MAT-curriculum ants among themselves, every one's games kept): how much h would move with other
runs of the same conditions, the question a claim about "the ants' advantage" asks. Why not a
library: choix (the maintained Luce-model package) has no side term and no fractional (draw) scores,
and the whole fit is ~40 lines of numpy; tests/test_study_ratings.py checks it against hand
computations.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

ELO_PER_LOGIT = 400.0 / math.log(10.0)


@dataclass
class Ratings:
    ants: np.ndarray  # [A] logits, mean 0
    bugs: np.ndarray  # [Bu] logits, mean 0
    side: float  # h: the ants' side advantage (logit)
    ants_ci: np.ndarray | None = None  # [A, 2] bootstrap 95% interval
    bugs_ci: np.ndarray | None = None
    side_ci: tuple[float, float] | None = None
    side_policy_ci: tuple[float, float] | None = None  # h over policies resampled within their configurations
    iterations: int = 0

    def p_ants_win(self, i: int, j: int) -> float:
        return float(1.0 / (1.0 + math.exp(-(self.ants[i] - self.bugs[j] + self.side))))


def _sigmoid(x):
    return 1.0 / (1.0 + np.exp(-x))


def fit_bradley_terry(scores, games, ridge: float = 1e-2, tol: float = 1e-10, max_iter: int = 100) -> Ratings:
    """scores[i, j]: ants i's points against bugs j (wins + draws / 2); games[i, j]: episodes played
    (0 for a pairing never played). Returns centred ratings and the side term."""
    s = np.asarray(scores, dtype=np.float64)
    n = np.asarray(games, dtype=np.float64)
    if s.shape != n.shape or s.ndim != 2:
        raise ValueError(f"scores and games must be matrices of one shape [ants, bugs], got {s.shape} and {n.shape}")
    if not (np.isfinite(s).all() and np.isfinite(n).all()):
        raise ValueError("scores and games must be finite in every pairing (a NaN or inf in a count)")
    if (n < 0).any() or (s < 0).any() or (s > n + 1e-9).any():
        raise ValueError("need 0 <= scores <= games in every pairing")
    if not n.sum():
        raise ValueError("no games to rate")
    A, B = s.shape
    theta = np.zeros(A + B + 1)  # a, b, h

    def design(theta):
        a, b, h = theta[:A], theta[A:A + B], theta[-1]
        return a[:, None] - b[None, :] + h

    def objective(theta):
        z = design(theta)
        ll = (s * -np.logaddexp(0, -z) + (n - s) * -np.logaddexp(0, z)).sum()
        return -ll + 0.5 * ridge * (theta ** 2).sum()

    f = objective(theta)
    for it in range(1, max_iter + 1):
        p = _sigmoid(design(theta))
        r = s - n * p  # d ll / d z
        w = n * p * (1 - p)  # -d2 ll / d z2
        grad = np.concatenate([-r.sum(1), r.sum(0), [-r.sum()]])
        grad += ridge * theta
        H = np.zeros((A + B + 1, A + B + 1))
        H[:A, :A] = np.diag(w.sum(1))
        H[A:A + B, A:A + B] = np.diag(w.sum(0))
        H[:A, A:A + B] = -w
        H[A:A + B, :A] = -w.T
        H[-1, -1] = w.sum()
        H[:A, -1] = H[-1, :A] = w.sum(1)
        H[A:A + B, -1] = H[-1, A:A + B] = -w.sum(0)
        H += ridge * np.eye(A + B + 1)
        step = np.linalg.lstsq(H, grad, rcond=None)[0]
        t = 1.0
        while True:  # backtracking keeps every step a descent step
            cand = theta - t * step
            fc = objective(cand)
            if fc <= f + 1e-12 or t < 1e-8:
                break
            t /= 2
        theta, f_old, f = cand, f, fc
        if np.abs(t * step).max() < tol or abs(f_old - f) < tol * max(1.0, abs(f)):
            break
    a, b, h = theta[:A].copy(), theta[A:A + B].copy(), float(theta[-1])
    # Centre each team (a shift of a and b against h changes no a_i - b_j + h).
    h += a.mean() - b.mean()
    a -= a.mean()
    b -= b.mean()
    return Ratings(ants=a, bugs=b, side=h, iterations=it)


def bootstrap_ratings(wins, draws, games, n_boot: int = 200, seed: int = 0, ridge: float = 1e-2,
                      level: float = 0.95, ants_groups=None, bugs_groups=None) -> Ratings:
    """Fit on the counts, then refit on `n_boot` resamples of each pairing's episodes (multinomial
    win/draw/loss counts with the observed frequencies); percentile intervals at `level`. The side
    term's interval over policies resamples each team's rows within `ants_groups` / `bugs_groups`
    (a label per policy, its configuration; None: one group)."""
    w, d, n = (np.asarray(x, dtype=np.float64) for x in (wins, draws, games))
    fit = fit_bradley_terry(w + 0.5 * d, n, ridge=ridge)
    if n_boot <= 0:
        return fit
    rng = np.random.default_rng(seed)
    with np.errstate(invalid="ignore", divide="ignore"):
        pw, pd = np.where(n > 0, w / np.maximum(n, 1), 0), np.where(n > 0, d / np.maximum(n, 1), 0)
    samples_a, samples_b, samples_h = [], [], []
    flat_n = n.astype(int).ravel()
    probs = np.stack([pw.ravel(), pd.ravel(), np.clip(1 - pw.ravel() - pd.ravel(), 0, 1)], 1)
    for _ in range(n_boot):
        counts = np.stack([rng.multinomial(k, p / p.sum()) if k else np.zeros(3, int) for k, p in zip(flat_n, probs)])
        sw, sd = counts[:, 0].reshape(n.shape), counts[:, 1].reshape(n.shape)
        r = fit_bradley_terry(sw + 0.5 * sd, n, ridge=ridge)
        samples_a.append(r.ants)
        samples_b.append(r.bugs)
        samples_h.append(r.side)
    lo, hi = 100 * (1 - level) / 2, 100 * (1 + level) / 2
    fit.ants_ci = np.percentile(np.stack(samples_a), [lo, hi], axis=0).T
    fit.bugs_ci = np.percentile(np.stack(samples_b), [lo, hi], axis=0).T
    fit.side_ci = tuple(float(x) for x in np.percentile(samples_h, [lo, hi]))
    fit.side_policy_ci = _policy_side_ci(w + 0.5 * d, n, n_boot, seed, ridge, (lo, hi), ants_groups, bugs_groups)
    return fit


def _resample(groups: np.ndarray, rng) -> np.ndarray:
    """Indices drawn with replacement within each group, as many from each as it holds."""
    members = [np.flatnonzero(groups == g) for g in np.unique(groups)]
    return np.concatenate([rng.choice(m, m.size) for m in members])


def _policy_side_ci(scores, games, n_boot: int, seed: int, ridge: float, percentiles, ants_groups=None,
                    bugs_groups=None) -> tuple[float, float] | None:
    """The side term's percentile interval over `n_boot` resamples of the policies (rows and columns drawn
    with replacement within their groups); None with one policy a side and nothing to resample."""
    A, B = games.shape
    if A * B < 2:
        return None
    ga = np.zeros(A, int) if ants_groups is None else np.unique(np.asarray(ants_groups), return_inverse=True)[1]
    gb = np.zeros(B, int) if bugs_groups is None else np.unique(np.asarray(bugs_groups), return_inverse=True)[1]
    rng = np.random.default_rng([seed, 1])  # a stream of its own: the episode bootstrap's draws stay as they were
    hs = []
    for _ in range(n_boot):
        ia, ib = _resample(ga, rng), _resample(gb, rng)
        n = games[np.ix_(ia, ib)]
        if n.sum():
            hs.append(fit_bradley_terry(scores[np.ix_(ia, ib)], n, ridge=ridge).side)
    return tuple(float(x) for x in np.percentile(hs, list(percentiles))) if hs else None


def elo(logits, base: float = 1500.0):
    """Logit ratings as Elo points (1500 at the team mean)."""
    return base + ELO_PER_LOGIT * np.asarray(logits, dtype=np.float64)


__all__ = ["Ratings", "fit_bradley_terry", "bootstrap_ratings", "elo", "ELO_PER_LOGIT"]
