"""Data-file numbers as symbolic parameters; AD sensitivities of the linearised BDFT."""
import numpy as np
import pytest

from pilotbdft.analysis.linear.modal import linearize
from pilotbdft.pilot.assembly import build_pilot_model
from pilotbdft.pilot.reader import input_data, with_overrides


def _setting(eq):
    return eq.param_vector({"a0": np.full(16, 0.05), "kp": 0.7, "alpha": 2.0})


def test_symbolic_model_at_nominal_reproduces_numeric_equations():
    """Every data-file quantity symbolic, evaluated at its nominal value: the same state
    equations (random states and inputs) and the same linearisation as the numeric model."""
    pm, ps = build_pilot_model(), build_pilot_model(symbolic="all")
    eq, es = pm.equations(), ps.equations()
    assert "bodies.humerus.mass" in es.param_slices and es.p.numel() > eq.p.numel() + 200
    x = eq.state_vector(pm.initial_state(0.0))
    assert np.allclose(x, es.state_vector(ps.initial_state(0.0)), rtol=0, atol=1e-12)
    pv, psv = _setting(eq), _setting(es)
    rng = np.random.default_rng(0)
    for _ in range(3):
        xx, u = x + 1e-3 * rng.standard_normal(x.size), rng.standard_normal(eq.u.numel())
        f1 = np.array(eq.function()(0.1, xx, u, pv)).ravel()
        f2 = np.array(es.function()(0.1, xx, u, psv)).ravel()
        assert np.max(np.abs(f1 - f2)) <= 1e-12 * np.max(np.abs(f1))
    (A1, B1), (A2, B2) = linearize(eq, x, pv), linearize(es, x, psv)
    assert np.max(np.abs(A1 - A2)) <= 1e-12 * np.max(np.abs(A1))
    assert np.max(np.abs(B1 - B2)) <= 1e-12 * np.max(np.abs(B1))


def test_symbolic_parameter_changes_what_a_rebuilt_model_changes():
    """Setting a symbolic joint stiffness in the parameter vector gives the equations of a
    model rebuilt with that stiffness in the data (a second path to the same numbers)."""
    k = [31.0, 12.0, 17.0]
    ps = build_pilot_model(symbolic=["joints.shoulder.stiffness", "bodies.forearm"])
    es = ps.equations()
    assert set(es.param_names) >= {"joints.shoulder.stiffness", "bodies.forearm.mass",
                                   "bodies.forearm.com", "bodies.forearm.inertia"}
    pr = build_pilot_model(with_overrides(ps.params, {"joints": {"shoulder": {"stiffness": k}},
                                                   "bodies": {"forearm": {"mass": 1.5}}}))
    er = pr.equations()
    x = er.state_vector(pr.initial_state(0.0)) + 1e-3
    pv = es.param_vector({"a0": np.full(16, 0.05), "kp": 0.7, "alpha": 2.0,
                          "joints.shoulder.stiffness": k, "bodies.forearm.mass": 1.5})
    f1 = np.array(er.function()(0.0, x, np.zeros(er.u.numel()), _setting(er))).ravel()
    f2 = np.array(es.function()(0.0, x, np.zeros(es.u.numel()), pv)).ravel()
    assert np.max(np.abs(f1 - f2)) <= 1e-12 * np.max(np.abs(f1))


def test_unknown_symbolic_path_is_an_error():
    with pytest.raises(ValueError, match="unknown data-file quantity"):
        build_pilot_model(symbolic=["bodies.humerus.colour"])


# ------------------------------------------------------------------ equilibrium and AD

from pilotbdft.analysis.equilibrium import settle  # noqa: E402
from pilotbdft.analysis.steady.marching import SteadyStateProblem, fit_harmonic, steady_states  # noqa: E402
from pilotbdft.analysis.steady.sweep import SweepOptions  # noqa: E402
from pilotbdft.analysis.compiled import cycle_integrator  # noqa: E402
from pilotbdft.analysis.sensitivity import (datafile_chain, response_sensitivity,  # noqa: E402
                                            linear_gain)
from pilotbdft.analysis.equilibrium import static_equilibrium  # noqa: E402
from pilotbdft.pilot.configuration import configuration_of, state_map  # noqa: E402

SETTING = {"a0": np.full(16, 0.05), "kp": 0.5, "alpha": 1.0}


def test_configuration_map_gives_the_initial_pose_and_the_free_response_equilibrium():
    """x(z, p) at the initial pose's configuration is the initial state; the Gauss-Newton
    equilibrium on the configuration equals the free response's end state (a second,
    independent way: time integration), work integrals aside."""
    pm = build_pilot_model(symbolic=["stick.spring"])
    eq = pm.equations()
    pv = eq.param_vector(SETTING)
    x0 = eq.state_vector(pm.initial_state(0.0))
    assert np.allclose(np.array(state_map(pm)(configuration_of(pm, x0), pv)).ravel(), x0,
                       rtol=0, atol=1e-12)
    xe, rate = settle(eq, pv, x0)
    z, x, resid = static_equilibrium(pm, pv)
    keep = np.ones(eq.nx, bool)
    for name in eq.state_names:
        if name.endswith(".work"):
            keep[eq.state_slices[name]] = False
    assert resid < 1e-8 and rate < 1e-6
    assert np.max(np.abs(x - xe)[keep]) < 1e-6


def _nonlinear_gain(pm, ci, pvec, z0, freqs, amplitude):
    """Gain and phase of the nonlinear forced response (periodic steady state) from the
    static equilibrium of pvec."""
    eq = pm.equations()
    x = static_equilibrium(pm, pvec, z0=z0)[1]
    problem = SteadyStateProblem(ci, x, pvec, amplitude, eq.state_slices[pm.stick_state].start)
    out = steady_states(problem, freqs, SweepOptions(tol=1e-7, max_cycles=400, batch=len(freqs)))
    fits = [fit_harmonic(out[f].tau, out[f].theta, amplitude) for f in freqs]
    return np.array([h.gain for h in fits]), np.array([h.phase_deg for h in fits])


def _check_against_nonlinear_sweep(names, freqs, rel=0.01):
    """AD elasticities (scaling each quantity as a whole) against central differences of
    the nonlinear sweep at 0.05 m/s^2, +-0.2 % steps."""
    pm = build_pilot_model(symbolic=names)
    eq = pm.equations()
    pv = eq.param_vector(SETTING)
    res = response_sensitivity(pm, pv, freqs)
    ci = cycle_integrator(eq, rtol=1e-9, atol=1e-11)
    z0 = static_equilibrium(pm, pv)[0]
    for name in names:
        sl, h = eq.param_slices[name], 0.002   # 1 % steps: truncation error ~1 % on geometry
        direction = np.zeros(pv.size)
        direction[sl] = pv[sl]
        e_ad = res.d_log_gain @ direction
        p_ad = res.d_phase_deg @ direction
        (gp, php), (gm, phm) = (_nonlinear_gain(pm, ci, pv + s * h * direction, z0, freqs, 0.05)
                                for s in (1, -1))
        e_fd, p_fd = (np.log(gp) - np.log(gm)) / (2 * h), (php - phm) / (2 * h)
        assert np.all(np.abs(e_fd - e_ad) <= rel * np.abs(e_ad)), (name, e_fd, e_ad)
        assert np.all(np.abs(p_fd - p_ad) <= rel * np.abs(p_ad)), (name, p_fd, p_ad)


def test_ad_derivative_matches_finite_differences_of_the_nonlinear_sweep():
    _check_against_nonlinear_sweep(["joints.shoulder.stiffness"], np.array([2.2]))


@pytest.mark.slow
def test_ad_derivatives_match_nonlinear_sweep_for_five_quantities():
    """Masses, stick spring, joint damping, and two geometric quantities that act through
    the equilibrium and the reference lengths (humerus length, a muscle origin)."""
    _check_against_nonlinear_sweep(["bodies.forearm.mass", "stick.spring",
                                    "joints.shoulder.damping", "joints.elbow.position_in_parent",
                                    "muscles.TRIlong.origin"], np.array([1.2, 3.0]))


def test_datafile_chain_through_the_loader():
    """Linear loader relations come out exactly: scaling force_gradient scales the stick
    spring (spring = force_gradient L^2) and the humerus mass is itself."""
    pm = build_pilot_model(symbolic=["stick.spring", "bodies.humerus.mass", "stick.damping"])
    eq = pm.equations()
    paths, T, failed = datafile_chain(pm.params, eq, paths=[
        "stick.force_gradient", "bodies.humerus.mass", "bodies.forearm.mass"])
    assert not failed
    col = {p: T[:, i] for i, p in enumerate(paths)}
    sp = eq.param_slices
    assert col["stick.force_gradient"][sp["stick.spring"]] == pytest.approx(pm.params.stick.spring, rel=1e-8)
    assert col["stick.force_gradient"][sp["stick.damping"]] != 0   # via K_net in the damping
    assert col["bodies.humerus.mass"][sp["bodies.humerus.mass"]] == pytest.approx(
        pm.params.bodies["humerus"].mass, rel=1e-8)
    assert col["bodies.forearm.mass"][sp["bodies.humerus.mass"]] == 0


@pytest.mark.slow
def test_datafile_elasticity_matches_rebuilt_models():
    """Elasticity of the linearised peak gain to stick.length (a loader-derived quantity:
    spring, damping, stick body, grip point and pivot all move) against central
    differences of numeric models rebuilt from the scaled data file."""
    pm = build_pilot_model(symbolic="all")
    eq = pm.equations()
    pv = eq.param_vector(SETTING)
    res = response_sensitivity(pm, pv, [2.0])
    paths, T, _ = datafile_chain(pm.params, eq, paths=["stick.length"])
    e_ad = res.d_log_peak @ T[:, 0]
    peaks = []
    for s in (1, -1):
        raw = input_data(pm.params)
        raw["stick"]["length"]["value"] *= 1 + s * 1e-4
        from pilotbdft.pilot.reader import load_pilot_data
        p2 = build_pilot_model(load_pilot_data(raw, pm.params.path))
        peaks.append(response_sensitivity(p2, p2.equations().param_vector(SETTING), [2.0]).peak_gain)
    e_fd = (np.log(peaks[0]) - np.log(peaks[1])) / 2e-4
    assert e_fd == pytest.approx(e_ad, rel=1e-4)


def test_sensitivity_command_rejects_bad_input(tmp_path, capsys):
    from pilotbdft.cli import main
    assert main(["sensitivity", "--alpha", "0", "--out", str(tmp_path)]) == 2
    assert main(["sensitivity", "--a0", "0.1,0.2", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "--alpha" in err and "need 16 activations" in err and "Traceback" not in err


@pytest.mark.slow
def test_sensitivity_job_ranks_every_datafile_entry(tmp_path):
    """The job writes a ranked table with one row per data-file entry (plus kp, alpha),
    sorted by the larger elasticity, and the tornado chart; a table entry (stick.length,
    moved by the loader into spring, damping, stick body, grip and pivot) equals central
    differences of models rebuilt from the scaled data file."""
    import pandas as pd

    from pilotbdft.analysis.sensitivity import datafile_entries
    from pilotbdft.jobs.sensitivity import run_sensitivity
    ds = run_sensitivity(tmp_path, freqs=np.geomspace(0.8, 8, 6))
    table = pd.read_csv(tmp_path / "sensitivity.csv")
    n = len(datafile_entries(input_data(build_pilot_model().params)))
    assert len(table) == n + 2 and ds.sizes["parameter"] == n + 2
    rank = np.maximum(table["e_resonance"].abs(), table["e_peak_gain"].abs()).values
    assert np.all(np.diff(rank) <= 0)
    assert (tmp_path / "tornado.png").stat().st_size > 10000
    # a disabled muscle (the optional deltoid) changes nothing
    assert np.all(ds["e_gain"].sel(parameter="muscles[DELT1].heads[DELT1].f0").values == 0)
    # the job's elasticity of the peak gain to stick.length, against central differences
    # of numeric models rebuilt from the scaled data file at the job's setting (kp 0.5,
    # alpha 1, its fixed a0), l_op held at the nominal operating point as the job holds it
    from pilotbdft.analysis.operating import reflex_params
    from pilotbdft.pilot.reader import load_pilot_data
    row = table.set_index("parameter").loc["stick.length"]
    assert row["e_peak_gain"] == pytest.approx(float(ds["e_peak_gain"].sel(parameter="stick.length")))
    nominal = build_pilot_model()
    a0 = np.array([float(v) for v in ds.attrs["a0_origin"].split("[")[1].rstrip("]").split(",")])
    a0 = np.full(16, a0[0]) if a0.size == 1 else a0
    setting = {"a0": a0, "kp": 0.5, "kv": 0.0, "alpha": 1.0}
    pv0 = reflex_params(nominal, nominal.equations().param_vector(setting))
    l_op = pv0[nominal.equations().param_slices["l_op"]]
    peaks = []
    for sign in (1, -1):
        raw = input_data(nominal.params)
        raw["stick"]["length"]["value"] *= 1 + sign * 1e-4
        p2 = build_pilot_model(load_pilot_data(raw, nominal.params.path))
        pv2 = p2.equations().param_vector({**setting, "l_op": l_op})
        peaks.append(response_sensitivity(p2, pv2, np.geomspace(0.8, 8, 6)).peak_gain)
    e_fd = (np.log(peaks[0]) - np.log(peaks[1])) / 2e-4
    assert row["e_peak_gain"] == pytest.approx(e_fd, rel=1e-3)
