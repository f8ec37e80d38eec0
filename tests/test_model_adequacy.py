"""Identification knows when the pilot model cannot have made the data: a flat curve or
structured residuals end as "not identifiable" (exit code 1 on the command line), a
bare-stick curve is "not identifiable from these data" (the stick-alone null model
explains it as well), and data the model did make, exact or with noise at the stated
level, are fitted and not taken for the stick.

References: the runs test against brute-force enumeration of every sign arrangement; the
stick-alone chi^2 against the closed-form least squares of its nuisance constants; the
curves' origins are known by construction."""
import csv
import itertools
import subprocess
import sys
from math import comb

import numpy as np
import pytest

from pilotbdft.analysis.identification.fit import (NO_PILOT, NOT_IDENTIFIABLE, LinearBDFT, NoiseModel,
                                                   identify, runs_test)
from pilotbdft.analysis.identification.measured import Measured
from pilotbdft.analysis.identification.null import stick_chi2
from pilotbdft.analysis.identification.problem import Unknowns
from pilotbdft.analysis.linear.pilot import linear_pilot
from pilotbdft.pilot.assembly import build_pilot_model

FREQS = np.geomspace(0.8, 8.0, 12)
A0 = np.full(16, 0.05)


def _runs(signs):
    return 1 + sum(a != b for a, b in zip(signs, signs[1:]))


@pytest.mark.parametrize("n1,n2", [(3, 4), (5, 5), (2, 7)])
def test_runs_test_is_the_exact_tail_of_every_arrangement(n1, n2):
    """For each observed arrangement, p = the share of all C(n, n1) arrangements with at
    most as many runs (enumerated)."""
    n = n1 + n2
    arrangements = [[1 if i in pos else -1 for i in range(n)]
                    for pos in itertools.combinations(range(n), n1)]
    counts = [_runs(a) for a in arrangements]
    for a in arrangements[::7]:
        expected = sum(c <= _runs(a) for c in counts) / comb(n, n1)
        assert runs_test(a) == pytest.approx(expected, abs=1e-12)


@pytest.fixture(scope="module")
def pilot():
    pm = build_pilot_model()
    return pm, LinearBDFT(pm, A0)


def _measured(G):
    return Measured(FREQS, np.abs(G), np.degrees(np.angle(G)), np.array(["t"] * FREQS.size))


def _bare_curve():
    bare = build_pilot_model(with_pilot=False)
    g, ph = linear_pilot(bare, bare.equations().param_vector()).bdft(FREQS)
    return g * np.exp(1j * np.radians(ph))


def test_a_bare_stick_curve_is_not_identifiable(pilot):
    """At the default noise (5 %, 5 deg) the pilot model reproduces a bare-stick curve
    within the noise (kp 1.2, alpha 0.54), so no test of the residuals rejects it; the
    stick-alone null model does: it reproduces its own curve (chi^2 = 0 by construction),
    so AIC(stick) - AIC(pilot) = -chi^2_pilot - 4 < 2 whatever the pilot fit."""
    pm, lin = pilot
    # the rule does not depend on how well the pilot fits: a coarse start, Wald intervals
    est = identify(pm, _measured(_bare_curve()), A0, forward="linear", linear=lin, grid=(2, 2),
                   interval="wald")
    rec = est.stick_alone
    assert rec["chi2_stick"] == pytest.approx(0.0, abs=1e-9) and rec["k_stick"] == 0
    assert rec["delta_aic"] == pytest.approx(-est.chi2 - 4.0)
    assert not rec["pilot_detected"] and est.warnings[0].startswith(NO_PILOT), est.summary()
    assert est.identifiability["kp"] == est.identifiability["alpha"] == NO_PILOT


def test_the_stick_alone_chi2_is_the_closed_form_with_nuisance():
    """Data = the stick x gain 1.2 x exp(j 3 deg), seeded noise: with gain scale and phase
    offset fitted (both constants in ln G) the least-squares nuisance values are the means
    of the ln-gain and phase differences, and chi^2 the sum of the squared deviations."""
    rng = np.random.default_rng(3)
    G = _bare_curve()
    dg, dp = np.log(1.2) + 0.05 * rng.standard_normal(FREQS.size), 3.0 + 5.0 * rng.standard_normal(FREQS.size)
    meas = Measured(FREQS, np.abs(G) * np.exp(dg), np.degrees(np.angle(G)) + dp, np.array(["t"] * FREQS.size))
    u = Unknowns.of((0.0, 2.0), (0.5, 8.0), ("gain_scale", "phase_offset"))
    chi2, nuis, k = stick_chi2(G, meas, NoiseModel(), u)
    assert k == 2
    assert nuis["gain_scale"] == pytest.approx(np.exp(dg.mean()), rel=1e-8)
    assert nuis["phase_offset_deg"] == pytest.approx(dp.mean(), abs=1e-6)
    expected = np.sum(((dg - dg.mean()) / 0.05) ** 2) + np.sum(((dp - dp.mean()) / 5.0) ** 2)
    assert chi2 == pytest.approx(expected, rel=1e-8)


@pytest.mark.slow
@pytest.mark.parametrize("kp,alpha", [(0.5, 1.0), (1.25, 5.0)])
def test_pilot_data_with_noise_are_not_taken_for_the_stick(pilot, kp, alpha):
    """The chapter's two settings, 3 noise seeds each at the stated level: the pilot is
    detected. On exact data the stick alone leaves chi^2 = lambda (computed here from
    the two curves, independently of the fit); with noise chi^2_stick - chi^2_pilot has
    mean about lambda + 2 and s.d. about 2 sqrt(lambda), so with lambda > 50 a rejection
    (difference <= 6) would be a > 3 s.d. event."""
    pm, lin = pilot
    G, _ = lin(kp, alpha, FREQS)
    bare = _bare_curve()
    lam = np.sum((np.log(np.abs(G / bare)) / 0.05) ** 2) + \
        np.sum((((np.degrees(np.angle(G / bare)) + 180) % 360 - 180) / 5.0) ** 2)
    assert lam > 50
    for seed in range(3):
        rng = np.random.default_rng(seed)
        Gn = G * np.exp(0.05 * rng.standard_normal(FREQS.size)
                        + 1j * np.radians(5.0 * rng.standard_normal(FREQS.size)))
        est = identify(pm, _measured(Gn), A0, forward="linear", linear=lin)
        assert est.stick_alone["pilot_detected"], est.summary()
        assert not any(w.startswith(NO_PILOT) for w in est.warnings)


def test_a_flat_curve_is_not_identifiable(pilot):
    pm, lin = pilot
    est = identify(pm, _measured(np.full(FREQS.size, 0.02 + 0j)), A0, forward="linear", linear=lin)
    assert any(w.startswith(NOT_IDENTIFIABLE) for w in est.warnings), est.summary()
    assert est.identifiability["kp"] == est.identifiability["alpha"] == NOT_IDENTIFIABLE


def test_a_constant_phase_offset_is_not_identifiable(pilot):
    """Model data with every phase 8 deg late (a measurement delay or filter the model does
    not have; the stated phase noise is 5 deg): the phase residuals keep one sign."""
    pm, lin = pilot
    G, _ = lin(0.8, 2.0, FREQS)
    est = identify(pm, _measured(G * np.exp(-1j * np.radians(8.0))), A0, forward="linear", linear=lin)
    assert any(w.startswith(NOT_IDENTIFIABLE) for w in est.warnings), est.summary()


def test_sign_test_against_the_binomial_sum():
    from pilotbdft.analysis.identification.fit import sign_test
    r = [1.0] * 9 + [-1.0] * 3          # P(>= 9 of 12 one way) twice
    assert sign_test(r) == pytest.approx(2 * sum(comb(12, k) for k in range(9, 13)) / 2 ** 12)


@pytest.mark.parametrize("noise", [0.0, 1.0])
def test_data_the_model_made_are_not_rejected(pilot, noise):
    """Exact data, and data with seeded noise at the stated level (5 % in gain, 5 deg)."""
    pm, lin = pilot
    G, _ = lin(0.8, 2.0, FREQS)
    rng = np.random.default_rng(0)
    G = G * np.exp(noise * 0.05 * rng.standard_normal(FREQS.size)
                   + 1j * np.radians(noise * 5.0 * rng.standard_normal(FREQS.size)))
    est = identify(pm, _measured(G), A0, forward="linear", linear=lin)
    assert not any(w.startswith(NOT_IDENTIFIABLE) for w in est.warnings), est.summary()
    assert est.kp_interval[0] <= 0.8 <= est.kp_interval[1] or noise == 0.0


def _fit_command(tmp_path, G, *extra):
    path = tmp_path / "measured.csv"
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["frequency_hz", "gain_rad_per_mps2", "phase_deg"])
        w.writerows(zip(FREQS, np.abs(G), np.degrees(np.angle(G))))
    return subprocess.run([sys.executable, "-m", "pilotbdft", "fit", "--measured", str(path),
                           "--forward", "linear", "--out", str(tmp_path / "fit"), *extra],
                          capture_output=True, text=True)


@pytest.mark.slow
def test_the_command_says_no_pilot_in_one_line_and_exits_1(tmp_path):
    """The bare-stick curve on the command line: one stdout line per task, exit code 1."""
    r = _fit_command(tmp_path, _bare_curve(), "--grid", "2")
    lines = [ln for ln in r.stdout.splitlines() if ln.startswith("measured:")]
    assert r.returncode == 1 and len(lines) == 1 and lines[0].startswith(f"measured: {NO_PILOT}"), \
        r.stdout + r.stderr[-2000:]


def test_the_command_exits_1_and_says_not_identifiable(tmp_path):
    G = np.full(FREQS.size, 0.02 + 0j)
    path = tmp_path / "bare.csv"
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["frequency_hz", "gain_rad_per_mps2", "phase_deg"])
        w.writerows(zip(FREQS, np.abs(G), np.degrees(np.angle(G))))
    r = subprocess.run([sys.executable, "-m", "pilotbdft", "fit", "--measured", str(path),
                        "--forward", "linear", "--out", str(tmp_path / "fit")],
                       capture_output=True, text=True)
    assert r.returncode == 1 and NOT_IDENTIFIABLE in r.stderr, r.stderr[-2000:]


@pytest.mark.slow
def test_a_truth_at_optimised_activations_is_contained_or_the_a0_assumption_is_flagged(tmp_path):
    """Done-when of issue 30: data made at the optimiser's a0 (eq. 59) for (kp, alpha) =
    (0.85, 2.6), exact, fitted by the job at its default fixed a0 = 0.05 (linear path):
    either both intervals contain the truth, or a warning names the activation assumption
    (rejected by AIC, or deciding the answer)."""
    import json

    from pilotbdft.analysis.activations.optimize import optimize_activations
    from pilotbdft.jobs.fit import run_fit
    pm = build_pilot_model()
    a0o = np.asarray(optimize_activations(pm, kp=0.85, alpha=2.6).a0, float)
    G, _ = LinearBDFT(pm, a0o)(0.85, 2.6, FREQS)
    run_fit(_measured(G), tmp_path, forward="linear")
    d = json.loads((tmp_path / "fit.json").read_text())["t"]
    contained = d["kp_interval"][0] <= 0.85 <= d["kp_interval"][1] and \
        d["alpha_interval"][0] <= 2.6 <= d["alpha_interval"][1]
    flagged = any("activation" in w for w in d["warnings"])
    assert contained or flagged, d["warnings"]
    assert d["a0_comparison"] is not None
