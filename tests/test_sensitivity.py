"""Data-file numbers as symbolic parameters; AD sensitivities of the linearised BDFT."""
import numpy as np
import pytest

from pilotbdft.analysis.linear import linearize
from pilotbdft.pilot.assembly import build_pilot_model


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
        xx, u = x + 1e-3 * rng.standard_normal(x.size), rng.standard_normal(3)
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
    pr = build_pilot_model(ps.params.with_changes({"joints": {"shoulder": {"stiffness": k}},
                                                   "bodies": {"forearm": {"mass": 1.5}}}))
    er = pr.equations()
    x = er.state_vector(pr.initial_state(0.0)) + 1e-3
    pv = es.param_vector({"a0": np.full(16, 0.05), "kp": 0.7, "alpha": 2.0,
                          "joints.shoulder.stiffness": k, "bodies.forearm.mass": 1.5})
    f1 = np.array(er.function()(0.0, x, np.zeros(3), _setting(er))).ravel()
    f2 = np.array(es.function()(0.0, x, np.zeros(3), pv)).ravel()
    assert np.max(np.abs(f1 - f2)) <= 1e-12 * np.max(np.abs(f1))


def test_unknown_symbolic_path_is_an_error():
    with pytest.raises(ValueError, match="unknown data-file quantity"):
        build_pilot_model(symbolic=["bodies.humerus.colour"])
