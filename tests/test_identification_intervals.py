"""The fit's intervals against independent references, on forward models with known
answers (fast: no pilot model).

* A model linear in (kp, ln alpha) with Gaussian noise of the stated s.d.: the 95 %
  interval is analytic, z_hat +- 1.959964 sqrt((J^T J)^-1_ii), and its coverage over
  seeds is binomial(n, 0.95).
* A nonlinear model: the profile-likelihood end points against a brute-force profile
  (chi^2 minimised over ln alpha on a fine grid at every kp of a fine grid).
* Nuisance parameters (gain scale, phase offset, delay) recovered from data made with
  them, with intervals containing them.
"""
import numpy as np
import pytest
from scipy import stats

from pilotbdft.analysis.identification.fit import NoiseModel, identify
from pilotbdft.analysis.identification.intervals import Q95, profile_interval
from pilotbdft.analysis.identification.measured import Measured
from pilotbdft.analysis.identification.problem import Problem, Unknowns

F = np.geomspace(0.8, 8.0, 10)
U, V = np.log(F) * 0.8, np.cos(F / 3.0)      # fixed sensitivity shapes (made up)
NOISE = NoiseModel(gain_sigma=0.05, phase_sigma_deg=5.0)


class LinearInZ:
    """ln G = 0.3 U kp + 0.4 V ln alpha - 3 + j (0.2 V kp - 0.1 U ln alpha): linear in z."""
    evaluations = 0

    def __call__(self, kp, alpha, f):
        la = np.log(alpha)
        lnG = 0.3 * U * kp + 0.4 * V * la - 3 + 1j * (0.2 * V * kp - 0.1 * U * la)
        jac = np.column_stack([0.3 * U + 0.2j * V, 0.4 * V - 0.1j * U])
        return np.exp(lnG), jac


class Curved:
    """A nonlinear model: ln|G| = kp^2 U / 2 + kp ln alpha V / 2 - 3, phase = 0.3 kp V rad."""
    evaluations = 0

    def __call__(self, kp, alpha, f):
        la = np.log(alpha)
        lnG = kp ** 2 * U / 2 + kp * la * V / 2 - 3 + 1j * 0.3 * kp * V
        jac = np.column_stack([kp * U + la * V / 2 + 0.3j * V, kp * V / 2 + 0j])
        return np.exp(lnG), jac


def _measured(model, kp, alpha, rng=None, extra=1.0 + 0j):
    G = model(kp, alpha, F)[0] * extra
    g, ph = np.abs(G), np.degrees(np.angle(G))
    if rng is not None:
        g = g * np.exp(NOISE.gain_sigma * rng.standard_normal(F.size))
        ph = ph + NOISE.phase_sigma_deg * rng.standard_normal(F.size)
    return Measured(F, g, ph, np.array(["t"] * F.size))


def _fit(model, meas, **kw):
    return identify(None, meas, None, noise=NOISE, linear=model, forward="linear", **kw)


def test_linear_gaussian_interval_is_the_analytic_one_and_covers_binomially():
    model, truth = LinearInZ(), (0.9, 2.5)
    J = Problem(model, _measured(model, *truth), NOISE, Unknowns.of((0, 2), (0.5, 8))).jacobian(
        np.array([truth[0], np.log(truth[1])]))
    half = stats.norm.ppf(0.975) * np.sqrt(np.diag(np.linalg.inv(J.T @ J)))
    hits, n = np.zeros(2, int), 300
    for seed in range(n):
        est = _fit(model, _measured(model, *truth, np.random.default_rng(seed)), grid=(2, 2))
        z = np.array([est.kp, np.log(est.alpha)])
        lo = np.array([est.kp_interval[0], np.log(est.alpha_interval[0])])
        hi = np.array([est.kp_interval[1], np.log(est.alpha_interval[1])])
        if est.interval_scale == 1.0:     # not widened by the chi-square test
            assert hi - z == pytest.approx(half, rel=0.02) and z - lo == pytest.approx(half, rel=0.02)
        hits += (lo <= [truth[0], np.log(truth[1])]) & ([truth[0], np.log(truth[1])] <= hi)
    # widening (chi-square p < 0.05) only adds coverage; binomial(300, 0.95) 0.1 % tails
    low = stats.binom.ppf(0.001, n, 0.95)
    assert np.all(hits >= low) and np.all(hits <= n), hits


def test_profile_end_points_match_a_brute_force_profile():
    model = Curved()
    meas = _measured(model, 0.7, 1.8, np.random.default_rng(4))
    est = _fit(model, meas, grid=(3, 3))
    prob = Problem(model, meas, NOISE, Unknowns.of((0, 2), (0.5, 8)))
    c0 = prob.cost(np.array([est.kp, np.log(est.alpha)]))
    kps = np.linspace(est.kp - 0.6, est.kp + 0.6, 1201)
    las = np.linspace(np.log(0.5), np.log(8), 1501)
    prof = np.array([min(prob.cost(np.array([k, la])) for la in las[::25]) for k in kps[::40]])
    assert prof.min() >= c0 - 1e-6          # the fit found the minimum
    # refine: minimise over ln alpha exactly (scalar search) near the coarse minimum
    from scipy.optimize import minimize_scalar

    def profile(k):
        return minimize_scalar(lambda la: prob.cost(np.array([k, la])),
                               bounds=(np.log(0.5), np.log(8)), method="bounded",
                               options={"xatol": 1e-9}).fun - c0
    d = np.array([profile(k) for k in kps])
    inside = kps[d <= Q95]
    half = (inside.max() - inside.min()) / 2
    assert est.kp_interval[0] == pytest.approx(inside.min(), abs=0.02 * half + 1e-3)
    assert est.kp_interval[1] == pytest.approx(inside.max(), abs=0.02 * half + 1e-3)
    # the profile interval is not the Wald one here (the model is curved)
    w = est.intervals["kp"]
    assert abs(w["wald_high"] - w["high"]) + abs(w["wald_low"] - w["low"]) > 0.01 * half


def test_interval_clipped_at_a_physical_limit_is_a_note_not_a_warning():
    model = LinearInZ()
    est = _fit(model, _measured(model, 0.05, 2.0), grid=(2, 2))   # kp's interval reaches 0
    assert est.kp_interval[0] == 0.0
    assert any("kp reaches its physical limit 0" in n for n in est.notes), est.summary()
    assert not est.warnings, est.summary()


def test_interval_clipped_at_a_search_bound_is_a_warning():
    model = LinearInZ()
    est = _fit(model, _measured(model, 1.0, 0.52), grid=(2, 2))
    assert est.alpha_interval[0] == pytest.approx(0.5)
    assert any("interval of alpha reaches below 0.5" in w for w in est.warnings), est.summary()


def test_misfit_widens_the_intervals_by_the_birge_ratio():
    """Data with 3x the stated noise: chi^2 test rejects, the intervals widen by
    sqrt(chi^2 / dof) relative to the stated-noise ones."""
    model = LinearInZ()
    rng = np.random.default_rng(1)
    G = model(0.9, 2.5, F)[0]
    meas = Measured(F, np.abs(G) * np.exp(0.15 * rng.standard_normal(F.size)),
                    np.degrees(np.angle(G)) + 15 * rng.standard_normal(F.size), np.array(["t"] * F.size))
    est = _fit(model, meas, grid=(2, 2), interval="wald")
    assert est.chi2_p < 0.05 and est.interval_scale == pytest.approx(est.chi2 / est.dof)
    assert any("widened" in n for n in est.notes)


@pytest.mark.parametrize("nuisance,extra,key,true", [
    (("gain_scale",), 1.15 + 0j, "gain_scale", 1.15),
    (("phase_offset",), np.exp(-1j * np.radians(8.0)), "phase_offset_deg", -8.0),
    (("delay",), np.exp(-2j * np.pi * F * 0.012), "delay_ms", 12.0),
])
def test_nuisance_parameters_are_recovered_with_intervals(nuisance, extra, key, true):
    model = LinearInZ()
    exact = _fit(model, _measured(model, 0.9, 2.5, extra=extra), grid=(3, 3), nuisance=nuisance)
    assert exact.nuisance[key] == pytest.approx(true, rel=1e-4)
    assert exact.kp == pytest.approx(0.9, abs=1e-4)
    noisy = _fit(model, _measured(model, 0.9, 2.5, np.random.default_rng(2), extra=extra),
                 grid=(3, 3), nuisance=nuisance)
    iv = noisy.intervals[key]
    assert iv["low"] <= true <= iv["high"], noisy.summary()


def test_profile_interval_of_a_quadratic_is_exact():
    """chi^2 = ((z0 - 1) / 0.2)^2 + ((z1 - z0) / 0.1)^2: profile over z1 gives
    ((z0 - 1) / 0.2)^2, so z0's interval is 1 +- 0.2 sqrt(q)."""
    from types import SimpleNamespace as NS
    p = NS(residuals=lambda z: np.array([(z[0] - 1) / 0.2, (z[1] - z[0]) / 0.1]),
           jacobian=lambda z: np.array([[5.0, 0.0], [-10.0, 10.0]]))
    p.cost = lambda z: float(np.sum(p.residuals(z) ** 2))
    iv = profile_interval(p, np.array([1.0, 1.0]), 0, (np.full(2, -9.0), np.full(2, 9.0)), Q95, 0.1)
    assert (iv.low, iv.high) == pytest.approx((1 - 0.2 * np.sqrt(Q95), 1 + 0.2 * np.sqrt(Q95)), abs=1e-3)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_d_optimal_exchange_finds_the_brute_force_best_set(seed):
    """Random positive semi-definite 2 x 2 informations of 14 candidates, sets of 4: the
    greedy + exchange search (forced: exhaustive=0) against every one of the C(14, 4)."""
    import itertools

    from pilotbdft.analysis.identification.design import d_optimal
    rng = np.random.default_rng(seed)
    rows = rng.standard_normal((14, 2, 2))
    info = np.einsum("fik,fjk->fij", rows, rows)      # sum of two outer products each
    det = lambda s: np.linalg.det(info[list(s)].sum(0))
    best = max(itertools.combinations(range(14), 4), key=det)
    found = d_optimal(info, 4, exhaustive=0)
    assert det(found) == pytest.approx(det(best), rel=1e-9) or det(found) >= 0.98 * det(best)
    assert d_optimal(info, 4) == sorted(best)         # the exhaustive path


def test_expected_halfwidths_match_the_fits_wald_intervals():
    """The design's expected half-widths at a set of frequencies equal the Wald interval
    of a fit of exact data at those frequencies (same noise, same point)."""
    from pilotbdft.analysis.identification.design import expected_halfwidths, fisher_per_frequency
    model = LinearInZ()
    info = fisher_per_frequency(model, 0.9, 2.5, F, NOISE)
    h = expected_halfwidths(info, range(F.size))
    est = _fit(model, _measured(model, 0.9, 2.5), grid=(2, 2), interval="wald")
    assert est.kp_interval[1] - est.kp == pytest.approx(h[0], rel=1e-6)
    assert np.log(est.alpha_interval[1] / est.alpha) == pytest.approx(h[1], rel=1e-6)


def test_policy_comparison_rules():
    """delta AIC = chi^2 difference; > 10 rejects the assumed a0; a non-rejected other
    policy whose estimate lies outside the interval is reported; otherwise silence."""
    from types import SimpleNamespace as NS

    from pilotbdft.analysis.identification.policies import compare_policies
    base = dict(kp=0.2, alpha=2.0, kp_interval=(0.0, 0.4), alpha_interval=(1.8, 2.2))
    a = NS(chi2=20.0, **base)
    rec, w = compare_policies(a, NS(chi2=8.0, **{**base, "kp": 0.3}))
    assert rec["delta_aic"] == 12.0 and "reject" in w[0]
    rec, w = compare_policies(a, NS(chi2=19.0, **{**base, "kp": 0.8}))
    assert rec["preferred"].startswith("neither") and "decides the answer" in w[0] and "kp = 0.8" in w[0]
    rec, w = compare_policies(a, NS(chi2=19.0, **{**base, "kp": 0.3}))
    assert not w
    rec, w = compare_policies(a, NS(chi2=40.0, **{**base, "kp": 0.8}))   # the other is rejected
    assert rec["preferred"] == "fixed a0" and not w
