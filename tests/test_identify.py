"""Identification of (kp, alpha) with intervals and warnings, on data the model made.

Truth (kp, alpha) = (0.85, 2.6): off the 3 x 3 start grid (kp 0, 1, 2; alpha 0.5, 2, 8).
Noise: 5 % multiplicative on the gain (log-normal, sigma 0.05), 3 deg on the phase,
the same levels stated to the fit."""
import numpy as np
import pytest

from pilotbdft.analysis.equilibrium import settle
from pilotbdft.analysis.identification.fit import NO_PILOT, LinearBDFT, identify
from pilotbdft.analysis.linear.modal import linearize
from pilotbdft.analysis.sensitivity import linear_gain
from pilotbdft.analysis.identification.measured import Measured
from pilotbdft.pilot.assembly import build_pilot_model

A0 = np.full(16, 0.05)
TRUTH = (0.85, 2.6)
FREQS = np.geomspace(0.8, 8, 8)
GAIN_SIGMA, PHASE_SIGMA = 0.05, 3.0
OPTS = dict(kp_bounds=(0.0, 2.0), alpha_bounds=(0.5, 8.0), grid=(3, 3), forward="linear",
            gain_sigma=GAIN_SIGMA, phase_sigma_deg=PHASE_SIGMA)


@pytest.fixture(scope="module")
def pm():
    return build_pilot_model()


@pytest.fixture(scope="module")
def lin(pm):
    return LinearBDFT(pm, A0)


@pytest.fixture(scope="module")
def clean(lin):
    G, _ = lin(*TRUTH, FREQS)
    return np.abs(G), np.degrees(np.angle(G))


def _noisy(clean, seed):
    rng = np.random.default_rng(seed)
    g, ph = clean
    return Measured(FREQS, g * np.exp(GAIN_SIGMA * rng.standard_normal(g.size)),
                    ph + PHASE_SIGMA * rng.standard_normal(g.size), np.array(["synthetic"] * g.size))


def _contains(res):
    return (res.kp_interval[0] <= TRUTH[0] <= res.kp_interval[1],
            res.alpha_interval[0] <= TRUTH[1] <= res.alpha_interval[1])


def test_exact_data_recovered_and_noisy_intervals_contain_truth(pm, lin, clean):
    exact = identify(pm, Measured(FREQS, *clean, np.array(["x"] * FREQS.size)), A0, **OPTS, linear=lin)
    assert exact.kp == pytest.approx(TRUTH[0], rel=1e-4)
    assert exact.alpha == pytest.approx(TRUTH[1], rel=1e-4)
    res = identify(pm, _noisy(clean, 0), A0, **OPTS, linear=lin)
    assert all(_contains(res)), res.summary()
    assert not res.warnings, res.summary()
    assert res.identifiability["alpha"] == "well determined"


@pytest.mark.slow
def test_phase_is_used(pm, lin, clean):
    """Replacing every measured phase by 0 deg changes the estimate and is flagged as a
    misfit; dropping the phase (use_phase=False) gives another estimate again."""
    meas = _noisy(clean, 0)
    with_phase = identify(pm, meas, A0, **OPTS, linear=lin)
    zeroed = identify(pm, Measured(meas.frequency_hz, meas.gain, 0 * meas.phase_deg, meas.task),
                      A0, **OPTS, linear=lin)
    no_phase = identify(pm, meas, A0, **OPTS, use_phase=False, linear=lin)
    assert abs(zeroed.kp - with_phase.kp) + abs(np.log(zeroed.alpha / with_phase.alpha)) > 0.05
    assert any("misfit far above" in w for w in zeroed.warnings)
    assert (no_phase.kp, no_phase.alpha) != pytest.approx((with_phase.kp, with_phase.alpha), rel=1e-3)
    assert np.isnan(no_phase.rms_phase_error_deg)


@pytest.mark.slow
def test_flat_curve_and_bare_stick_curve_are_flagged(pm, lin):
    """A made-up flat curve (5 %, 3 deg stated noise) and the exact bare-stick curve (stated
    as precise to 1 % and 1 deg, as a noise-free curve is) are misfits the fit reports.
    (At 5 % and 3 deg the bare-stick curve is within the pilot model's reach with these
    data and a0: see docs/sensitivity.md.) The bare-stick curve is built here from the
    state-space matrices (a second formalism): the fit's stick-alone null model
    (`null.StickAlone`, from the linear pilot's modal form) reproduces it, so it is
    rejected as "not identifiable from these data" too."""
    flat = Measured(FREQS, np.full(FREQS.size, 0.01), np.zeros(FREQS.size), np.array(["flat"] * 8))
    res = identify(pm, flat, A0, **OPTS, linear=lin)
    assert any("misfit far above" in w for w in res.warnings), res.summary()
    bare = build_pilot_model(with_pilot=False)
    eq = bare.equations()
    p = eq.param_vector()
    x, _ = settle(eq, p, eq.state_vector(bare.initial_state(0.0)))
    A, B = linearize(eq, x, p)
    c = np.zeros(eq.nx)
    c[eq.state_slices[bare.stick_state].start] = 1.0
    G = linear_gain(A, B[:, eq.input_slices["airframe_accel"].start + 2], c, FREQS)
    meas = Measured(FREQS, np.abs(G), np.degrees(np.angle(G)), np.array(["bare"] * 8))
    res = identify(pm, meas, A0, **{**OPTS, "gain_sigma": 0.01, "phase_sigma_deg": 1.0},
                   linear=lin)
    assert any("misfit far above" in w for w in res.warnings), res.summary()
    assert res.stick_alone["chi2_stick"] < 1e-6 and not res.stick_alone["pilot_detected"]
    assert any(w.startswith(NO_PILOT) for w in res.warnings), res.summary()


def test_capped_search_is_reported(pm, lin, clean):
    res = identify(pm, _noisy(clean, 0), A0, **{**OPTS, "max_evaluations": 2}, linear=lin)
    assert any("cap of 2 evaluations" in w for w in res.warnings)


@pytest.mark.slow
def test_interval_coverage_on_nonlinear_sweep_data(pm, lin):
    """Data from the NONLINEAR sweep at 1 m/s^2 (what a measurement is), 20 noise seeds
    (0..19): the 95 % intervals must contain the truth in at least 17 of 20 for each
    parameter (at a true coverage of 95 %, 16 or fewer happens with probability 1.6 %).
    The linear forward model is checked against the sweep at the estimate."""
    from pilotbdft.analysis.steady.sweep import Setting, SweepOptions, SweepRunner
    runner = SweepRunner(pm, SweepOptions(rtol=1e-8, atol=1e-10))
    ds = runner.run(Setting(*TRUTH[:1], 0.0, TRUTH[1], 1.0), FREQS, A0)
    clean = (ds["gain"].values, ds["phase"].values)
    hits = np.array([_contains(identify(pm, _noisy(clean, s), A0, **OPTS, linear=lin)) for s in range(20)])
    assert hits.sum(axis=0).min() >= 17, hits.sum(axis=0)
    res = identify(pm, _noisy(clean, 0), A0, **{**OPTS, "forward": "auto"}, runner=runner,
                   linear=lin)
    assert res.forward_model == "linearised"
    assert res.model_check["max_gain_diff"] < 0.25 * GAIN_SIGMA
    assert res.model_check["max_phase_diff_deg"] < 0.25 * PHASE_SIGMA


def test_fit_command_user_errors(tmp_path, capsys):
    from pilotbdft.cli import main
    csv = tmp_path / "m.csv"
    csv.write_text("frequency_hz,gain_rad_per_mps2,phase_deg\n1,0.01,170\n2,0.02,120\n3,0.01,60\n")
    assert main(["fit", "--measured", str(csv), "--kp-min", "2", "--kp-max", "1",
                 "--out", str(tmp_path / "o")]) == 2
    assert main(["fit", "--measured", str(tmp_path / "none.csv"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "--kp-min" in err and "no such file" in err and "Traceback" not in err


@pytest.mark.slow
def test_fit_command_end_to_end(tmp_path, lin, clean):
    """Two tasks from the model (one clean, one flat): intervals and warnings in the
    outputs; exit code 1 because the flat task carries warnings."""
    import pandas as pd

    from pilotbdft.cli import main
    meas = _noisy(clean, 3)
    rows = [f"{f},{g},{p},noisy" for f, g, p in zip(meas.frequency_hz, meas.gain, meas.phase_deg)]
    rows += [f"{f},0.01,0,flat" for f in FREQS]
    csv = tmp_path / "m.csv"
    csv.write_text("frequency_hz,gain_rad_per_mps2,phase_deg,task\n" + "\n".join(rows) + "\n")
    rc = main(["fit", "--measured", str(csv), "--forward", "linear", "--grid", "3",
               "--phase-sigma", "3", "--no-a0-check", "--out", str(tmp_path / "o")])
    est = pd.read_csv(tmp_path / "o" / "fit_estimates.csv").set_index("task")
    assert rc == 1 and "misfit far above" in est.loc["flat", "warnings"]
    assert est.loc["noisy", "kp_low"] <= TRUTH[0] <= est.loc["noisy", "kp_high"]
    assert (tmp_path / "o" / "fit.png").exists()


@pytest.mark.slow
def test_exact_sweep_data_at_a0_005_lie_inside_the_default_intervals(pm):
    """Done-when of issue 30: noise-free data from the NONLINEAR sweep at 1 m/s^2, a0 = 0.05,
    fitted at the defaults (forward auto, stated noise 5 %, 5 deg): the 95 % intervals
    contain the truth (before, they shrank to +-0.02 % around a linearisation bias)."""
    from pilotbdft.analysis.steady.sweep import Setting, SweepRunner
    runner = SweepRunner(pm)
    ds = runner.run(Setting(TRUTH[0], 0.0, TRUTH[1], 1.0), FREQS, A0)
    meas = Measured(FREQS, ds["gain"].values, ds["phase"].values, np.array(["x"] * FREQS.size))
    res = identify(pm, meas, A0, runner=runner)
    assert all(_contains(res)), res.summary()
    assert not res.warnings, res.summary()


def test_design_command_prints_frequencies_and_widths(tmp_path, capsys):
    """`fit --design 4`: four frequencies inside the band and expected half-widths, which
    for the D-optimal set are no wider than for four log-spaced frequencies (D-optimality
    minimises the determinant, so this is checked on the determinant's root: the product)."""
    import json

    from pilotbdft.cli import main
    assert main(["fit", "--design", "4", "--design-band", "0.8,8", "--out", str(tmp_path / "d")]) == 0
    out = capsys.readouterr().out
    assert "D-optimal:" in out and "half-widths kp +-" in out
    d = json.loads((tmp_path / "d" / "design.json").read_text())
    assert len(d["frequencies_hz"]) == 4 and all(0.8 - 1e-9 <= f <= 8 + 1e-9 for f in d["frequencies_hz"])
    info = np.array(d["fisher_information"])
    pick = [d["candidates_hz"].index(f) for f in d["frequencies_hz"]]
    even = [d["candidates_hz"].index(f) for f in d["log_spaced"]["frequencies_hz"]]
    assert np.linalg.det(info[pick].sum(0)) >= np.linalg.det(info[even].sum(0))
