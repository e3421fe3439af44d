"""Bradley-Terry with a side term (eama/analysis/ratings.py) against hand computations."""
import math

import numpy as np
import pytest

from eama.analysis.ratings import ELO_PER_LOGIT, bootstrap_ratings, elo, fit_bradley_terry

EXACT = 1e-12  # (almost) no ridge: the maximum-likelihood estimate itself


def test_one_pairing_gives_the_log_odds_as_side_term():
    r = fit_bradley_terry([[3]], [[4]], ridge=EXACT)  # 3 of 4: odds 3
    assert r.side == pytest.approx(math.log(3)) and r.ants[0] == 0 and r.bugs[0] == 0
    assert r.p_ants_win(0, 0) == pytest.approx(0.75)


def test_two_ants_against_one_bug_by_hand():
    # A1 scores 3/4, A2 1/4 against the same bug: a1 - a2 = logit(3/4) - logit(1/4) = 2 ln 3, centred: +-ln 3,
    # and the side term is what is left: logit(3/4) - ln 3 = 0.
    r = fit_bradley_terry([[3], [1]], [[4], [4]], ridge=EXACT)
    assert r.ants == pytest.approx([math.log(3), -math.log(3)]) and r.side == pytest.approx(0.0, abs=1e-9)
    # Draws count half: 2 wins + 2 draws of 4 = 3 points, as 3 wins of 4.
    w, d, n = np.array([[2], [1]]), np.array([[2], [0]]), np.array([[4], [4]])
    assert bootstrap_ratings(w, d, n, n_boot=0, ridge=EXACT).ants == pytest.approx(r.ants)


def test_recovers_a_consistent_matrix_and_refuses_bad_counts():
    a, b, h = np.array([0.7, -0.2, -0.5]), np.array([0.3, -0.3]), 0.4  # centred by construction
    n = np.full((3, 2), 100.0)
    s = n / (1 + np.exp(-(a[:, None] - b[None] + h)))  # expected scores: the likelihood's fixed point
    r = fit_bradley_terry(s, n, ridge=EXACT)
    assert r.ants == pytest.approx(a, abs=1e-8) and r.bugs == pytest.approx(b, abs=1e-8)
    assert r.side == pytest.approx(h, abs=1e-8)
    # A pairing never played (0 games) does not move the fit.
    n2 = n.copy()
    n2[0, 1] = 0
    s2 = s.copy()
    s2[0, 1] = 0
    r2 = fit_bradley_terry(s2, n2, ridge=EXACT)
    assert r2.ants == pytest.approx(a, abs=1e-6) and r2.side == pytest.approx(h, abs=1e-6)
    with pytest.raises(ValueError, match="0 <= scores <= games"):
        fit_bradley_terry([[5]], [[4]])
    with pytest.raises(ValueError, match="no games"):
        fit_bradley_terry([[0]], [[0]])
    with pytest.raises(ValueError, match="must be finite"):
        fit_bradley_terry([[float("nan")]], [[4]])


def test_perfect_records_stay_finite_and_bootstrap_covers_the_fit():
    w = np.array([[10, 10], [0, 5]])
    n = np.full((2, 2), 10)
    r = bootstrap_ratings(w, np.zeros_like(w), n, n_boot=100, seed=1)
    assert np.isfinite(r.ants).all() and r.ants[0] > r.ants[1]
    assert (r.ants_ci[:, 0] <= r.ants + 1e-9).all() and (r.ants <= r.ants_ci[:, 1] + 1e-9).all()
    assert r.side_ci[0] <= r.side <= r.side_ci[1]
    assert float(elo(1.0)) == pytest.approx(1500 + 400 / math.log(10)) and ELO_PER_LOGIT == pytest.approx(173.7, abs=0.1)


def test_a_side_that_wins_every_game_gets_a_finite_side_term_at_the_ridge_optimum():
    # One pairing, 10 of 10 won. The ridge (lambda/2)(a^2 + b^2 + h^2) on z = a - b + h is smallest at
    # a = -b = h = z/3, i.e. (lambda/2) z^2 / 3, so the optimum solves 10 (1 - sigmoid(z)) = lambda z / 3;
    # after centring, the side term is all of z.
    lam = 1e-2
    r = fit_bradley_terry([[10]], [[10]], ridge=lam)
    z = r.side
    assert r.iterations < 100 and 3 < z < 15
    assert 10 * (1 - 1 / (1 + math.exp(-z))) == pytest.approx(lam * z / 3, rel=1e-6)


def test_crossplay_json_is_strict_json(tmp_path):
    """An undefined mean (e.g. a formation metric no episode defined) is null, not the NaN strict JSON lacks."""
    import json

    from eama.analysis.crossplay import write_document

    rec = {"ants_run": "a", "bugs_run": "b", "episodes": 2, "wins": 1, "formation/encirclement": float("nan")}
    path = write_document(tmp_path, "2a1b", True, {"seed": 0}, [rec], complete=True)
    doc = json.loads(path.read_text(), parse_constant=lambda c: pytest.fail(f"{c} in crossplay.json"))
    assert doc["pairings"] == [{**rec, "formation/encirclement": None}] and doc["complete"]


def test_bootstrap_interval_is_the_fit_at_the_binomial_quantiles():
    """One pairing, k wins of n: a resample's wins are Binomial(n, k/n) and its side term is monotone in
    them, so the 95% interval is the fit at that binomial's 2.5% and 97.5% quantiles (from its CDF here)."""
    k, n = 20, 32
    r = bootstrap_ratings([[k]], [[0]], [[n]], n_boot=4000, seed=3)

    def side(wins):
        return fit_bradley_terry([[wins]], [[n]]).side

    def quantile(q):  # smallest j with P(K <= j) >= q, K ~ Binomial(n, k / n)
        p, cdf = k / n, 0.0
        for j in range(n + 1):
            cdf += math.comb(n, j) * p ** j * (1 - p) ** (n - j)
            if cdf >= q:
                return j
        return n

    lo, hi = quantile(0.025), quantile(0.975)
    assert (lo, hi) == (15, 25)  # by the CDF: P(K <= 14) = 0.024, P(K <= 15) = 0.052; P(K <= 24) = 0.954, P(K <= 25) = 0.981
    assert side(lo - 1) <= r.side_ci[0] <= side(lo + 1) and side(hi - 1) <= r.side_ci[1] <= side(hi + 1)
    assert side(lo - 1) < side(lo) < side(lo + 1)  # monotone, so the brackets are tight


def test_the_side_term_has_an_interval_over_policies_worked_by_hand():
    """Two ants policies against one bugs policy, 0.9 and 0.1 of 10,000 games each: resampling the two ants
    policies gives {i0, i0} (h = logit 0.9 = +2.197) a quarter of the time, {i1, i1} (-2.197) a quarter and a
    mix (0) half, so the 95% interval over policies is about [-2.197, +2.197], while the one over episodes
    stays tight around the fitted h = 0."""
    from eama.analysis.ratings import bootstrap_ratings

    wins = np.array([[9000.0], [1000.0]])
    r = bootstrap_ratings(wins, np.zeros_like(wins), np.full_like(wins, 10000.0), n_boot=400, seed=0, ridge=1e-6)
    logit = math.log(0.9 / 0.1)
    assert r.side == pytest.approx(0.0, abs=1e-6)
    assert r.side_policy_ci == pytest.approx((-logit, logit), abs=1e-3)
    assert r.side_ci[1] - r.side_ci[0] < 0.1


def test_the_interval_over_policies_resamples_within_each_configuration():
    """The same two ants policies as two configurations of one run each: every resample keeps one of each,
    so h never moves (an interval of one point at the fitted h); resampled across configurations it spans
    +-logit 0.9, as worked above."""
    from eama.analysis.ratings import bootstrap_ratings

    wins = np.array([[9000.0], [1000.0]])
    r = bootstrap_ratings(wins, np.zeros_like(wins), np.full_like(wins, 10000.0), n_boot=200, seed=0, ridge=1e-6,
                          ants_groups=["mat-cur", "mlp-cur"], bugs_groups=["mat-cur"])
    assert r.side_policy_ci == pytest.approx((r.side, r.side), abs=1e-9)
    one = bootstrap_ratings(wins, np.zeros_like(wins), np.full_like(wins, 10000.0), n_boot=200, seed=0, ridge=1e-6,
                            ants_groups=["mat-cur", "mat-cur"])
    assert one.side_policy_ci[1] - one.side_policy_ci[0] > 4.0
