"""Identification knows when the pilot model cannot have made the data: a flat curve or
structured residuals end as "not identifiable" (exit code 1 on the command line), a
bare-stick curve is flagged, and data the model did make, exact or with noise at the
stated level, are fitted.

References: the runs test against brute-force enumeration of every sign arrangement; the
curves' origins are known by construction."""
import csv
import itertools
import subprocess
import sys
from math import comb

import numpy as np
import pytest

from pilotbdft.analysis.identification.fit import NOT_IDENTIFIABLE, LinearBDFT, identify, runs_test
from pilotbdft.analysis.identification.measured import Measured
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


def test_a_bare_stick_curve_is_flagged(pilot):
    """At the default noise (5 %, 5 deg) and 12 frequencies the pilot model reproduces a
    bare-stick curve within the noise (measured: rms 4.5 % and 4.0 deg at kp 1.2, alpha
    0.54), so no test of the residuals can reject it; what the fit must not do is call
    that estimate clean: alpha's interval reaches below its search range, and it says so."""
    pm, lin = pilot
    est = identify(pm, _measured(_bare_curve()), A0, forward="linear", linear=lin)
    assert any("interval of alpha reaches below" in w for w in est.warnings), est.summary()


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
