"""The IG engine, paths and quadrature against closed forms and captum."""
import math

import pytest
import torch
from captum.attr import IntegratedGradients

from eama.attribution.ig import endpoint_gap, integrated_gradients
from eama.attribution.paths import SlerpPath
from eama.attribution.quadrature import quadrature


@pytest.fixture(autouse=True)
def _float64():
    # float64 for tight comparisons; restored so other test modules keep float32
    old = torch.get_default_dtype()
    torch.set_default_dtype(torch.float64)
    yield
    torch.set_default_dtype(old)


def _cubic(x):  # separable: IG_i = x_i^3 - x0_i^3 exactly on the linear path
    return (x**3).flatten(1).sum(1, keepdim=True)


def test_quadrature_rules():
    for rule in ("riemann_right", "riemann_left", "midpoint", "trapezoid", "gausslegendre"):
        a, w = quadrature(rule, 7)
        assert math.isclose(float(w.sum()), 1.0, rel_tol=1e-14) and a.min() >= 0 and a.max() <= 1
    a, w = quadrature("riemann_right", 4)
    assert torch.equal(a, torch.tensor([0.25, 0.5, 0.75, 1.0]))
    a, w = quadrature("gausslegendre", 5)  # exact to degree 9: int_0^1 t^9 = 1/10
    assert math.isclose(float((w * a**9).sum()), 0.1, rel_tol=1e-13)
    with pytest.raises(ValueError, match="unknown quadrature rule 'simpson'"):
        quadrature("simpson", 5)


def test_linear_ig_matches_closed_form():
    x, x0 = torch.randn(4, 3, 2), torch.randn(4, 3, 2)
    attr = integrated_gradients(_cubic, x, x0, rule="gausslegendre", steps=3)  # degree-2 integrand: exact
    torch.testing.assert_close(attr[:, 0], x**3 - x0**3, rtol=1e-12, atol=1e-12)
    # right Riemann: (x-x0) * mean_k 3 (x0 + k/S (x-x0))^2, computed by hand
    S = 5
    ks = torch.arange(1, S + 1).reshape(-1, 1, 1, 1) / S
    by_hand = (x - x0) * (3 * (x0 + ks * (x - x0)) ** 2).mean(0)
    torch.testing.assert_close(integrated_gradients(_cubic, x, x0, steps=S)[:, 0], by_hand)


def _net():
    torch.manual_seed(0)
    return torch.nn.Sequential(torch.nn.Linear(6, 16), torch.nn.Tanh(), torch.nn.Linear(16, 3))


def test_agrees_with_captum_float64():
    f = _net().double()
    x, x0 = torch.randn(5, 6), torch.randn(5, 6)
    ours = integrated_gradients(f, x, x0, rule="riemann_right", steps=20, chunk_size=7)
    ig = IntegratedGradients(f)
    for o in range(3):
        ref = ig.attribute(x, baselines=x0, target=o, n_steps=20, method="riemann_right")
        torch.testing.assert_close(ours[:, o], ref, rtol=1e-6, atol=1e-12)


def test_chunking_order_and_no_leakage():
    f = _net().double()
    x, x0 = torch.randn(6, 6), torch.randn(6, 6)
    full = integrated_gradients(f, x, x0, steps=9)
    for cs in (1, 5, 13):
        torch.testing.assert_close(integrated_gradients(f, x, x0, steps=9, chunk_size=cs), full,
                                   rtol=1e-12, atol=1e-14)
    perm = torch.randperm(6)
    torch.testing.assert_close(integrated_gradients(f, x[perm], x0[perm], steps=9), full[perm],
                               rtol=1e-12, atol=1e-14)
    x2 = x.clone()
    x2[3] += 5.0  # another sample changes: nobody else's attributions may move
    other = integrated_gradients(f, x2, x0, steps=9, chunk_size=4)
    keep = torch.arange(6) != 3
    torch.testing.assert_close(other[keep], full[keep], rtol=1e-12, atol=1e-14)
    assert (other[3] - full[3]).abs().max() > 1e-3


def _unit_quats(n):
    q = torch.randn(n, 4)
    return q / q.norm(dim=-1, keepdim=True)


def test_slerp_path_geometry_and_derivative():
    x, x0 = torch.randn(5, 9), torch.randn(5, 9)
    x[:, 2:6], x0[:, 2:6] = _unit_quats(5), _unit_quats(5)
    x[0, 2:6] = x0[0, 2:6]  # identical endpoints: degenerate branch
    path = SlerpPath([(2, 3, 4, 5)])
    a = torch.full((5,), 0.3)
    g, dg = path(x, x0, a)
    torch.testing.assert_close(path(x, x0, torch.zeros(5))[0], x0)
    torch.testing.assert_close(path(x, x0, torch.ones(5))[0], x)
    torch.testing.assert_close(g[:, 2:6].norm(dim=-1), torch.ones(5))  # stays on the sphere
    # great-circle angle from x0 is alpha * theta
    theta = torch.acos((x[:, 2:6] * x0[:, 2:6]).sum(-1).clamp(-1, 1))
    torch.testing.assert_close(torch.acos((g[1:, 2:6] * x0[1:, 2:6]).sum(-1).clamp(-1, 1)), 0.3 * theta[1:])
    eps = 1e-6
    fd = (path(x, x0, a + eps)[0] - path(x, x0, a - eps)[0]) / (2 * eps)
    torch.testing.assert_close(dg, fd, rtol=1e-6, atol=1e-8)
    torch.testing.assert_close(dg[:, [0, 1, 6, 7, 8]], (x - x0)[:, [0, 1, 6, 7, 8]])
    with pytest.raises(ValueError, match="4 indices"):
        SlerpPath([(0, 1, 2)])


class _SlerpWithWrongMultiplier(SlerpPath):
    def __call__(self, x, x0, alpha):
        g, _ = super().__call__(x, x0, alpha)
        return g, (x - x0).expand_as(g).clone()


def test_slerp_completeness_and_wrong_multiplier_fails():
    f = _net().double()
    x, x0 = torch.randn(8, 6), torch.randn(8, 6)
    x[:, 1:5], x0[:, 1:5] = _unit_quats(8), _unit_quats(8)
    gap = endpoint_gap(f, x, x0)
    grp = [(1, 2, 3, 4)]

    def err(path, rule, S):
        return float((integrated_gradients(f, x, x0, path=path, rule=rule, steps=S).sum(-1) - gap).abs().max())

    e16, e32, e64 = (err(SlerpPath(grp), "riemann_right", s) for s in (16, 32, 64))
    assert 1.7 < e16 / e32 < 2.3 and 1.7 < e32 / e64 < 2.3  # first order
    m8, m16 = err(SlerpPath(grp), "midpoint", 8), err(SlerpPath(grp), "midpoint", 16)
    assert 3.3 < m8 / m16 < 4.7  # second order
    assert err(SlerpPath(grp), "gausslegendre", 24) < 1e-11
    wrong = err(_SlerpWithWrongMultiplier(grp), "gausslegendre", 24)
    assert wrong > 1e-3 and err(_SlerpWithWrongMultiplier(grp), "gausslegendre", 48) > 0.5 * wrong


def test_bad_shapes():
    with pytest.raises(ValueError, match="baseline shape"):
        integrated_gradients(_cubic, torch.zeros(2, 3), torch.zeros(2, 4))
    with pytest.raises(ValueError, match="extra tensor"):
        integrated_gradients(lambda p, e: p, torch.zeros(2, 3), torch.zeros(2, 3), extra=(torch.zeros(3),))
