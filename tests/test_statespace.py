"""The linearised pilot as a state-space model: against a hinge in closed form, against
python-control's own evaluation and a small-amplitude nonlinear sweep; reductions keep
the response within their stated bounds; .npz/.mat round trips."""
import numpy as np
import pytest

from pilotbdft.analysis.operating import reflex_params

from pilotbdft.analysis.linear.statespace import freqresp, linearize_pilot, reduce
from pilotbdft.pilot.assembly import _bare_lever, build_pilot_model
from pilotbdft.vehicle import load_statespace, save_statespace

F = np.array([0.3, 0.8, 2.0, 5.0, 12.0])


@pytest.fixture(scope="module")
def bare():
    pm = build_pilot_model(with_pilot=False)
    eq = pm.equations()
    return pm, linearize_pilot(pm, eq.param_vector({"alpha": 1.0}))


def pilot_state_count(pm):
    """States of the built pilot from its parts: the stick is a hinged body (axis momentum
    1 + hinge angle 1 + COM position 3); the soft pivot a 3-D C (3); each free rigid body
    angular momentum 3 + attitude quaternion 4 + COM position 3; each joint spring its
    relative attitude quaternion (4); each muscle its path vector AB (3) and work (1)."""
    free_bodies = [b for b in pm.bodies if b not in ("airframe", "stick")]
    return (5 + 3 * pm.soft_pivot + 10 * len(free_bodies) + 4 * len(pm.joint_springs)
            + 4 * len(pm.muscles))


@pytest.fixture(scope="module")
def pilot():
    pm = build_pilot_model()
    eq = pm.equations()
    pv = eq.param_vector({"kp": 0.5, "alpha": 1.0, "a0": np.full(len(pm.muscles), 0.02)})
    pv = reflex_params(pm, pv)   # l_op at the operating point, as the sweep sets it
    return pm, pv, linearize_pilot(pm, pv)


def _hinge(pm):
    """The bare stick as a 1-DOF hinge: J_pivot th'' + c th' + (k - m g l) th = -m l a + L F."""
    st = pm.params.stick
    com, J = _bare_lever(st)
    m = st.lever_mass + st.grip_mass
    ax = np.asarray(st.axis, float)
    r = com - ax * (ax @ com)
    Jp = ax @ J @ ax + m * r @ r
    g = -pm.params.gravity[1]
    K = st.spring - m * g * com[1]
    s = 2j * np.pi * F
    den = Jp * s ** 2 + st.damping * s + K
    return -m * com[1] / den, st.length / den


def test_bare_stick_against_hinge_in_closed_form(bare):
    pm, sys = bare
    H = freqresp(sys, F)
    i = sys.output_labels.index("stick_angle")
    accel, force = _hinge(pm)
    # the soft pivot (mode ~377 Hz) is the only difference: (f / 377)^2 < 1e-3 at 12 Hz
    np.testing.assert_allclose(H[i, sys.input_labels.index("accel_lateral")], accel, rtol=2e-3)
    np.testing.assert_allclose(H[i, sys.input_labels.index("grip_force_lateral")], force, rtol=2e-3)


def test_response_equals_python_control_evaluation(pilot):
    pm, _, sys = pilot
    H = freqresp(sys, F)
    Hc = np.stack([sys(2j * np.pi * f) for f in F], axis=-1)
    np.testing.assert_allclose(H, Hc, rtol=1e-9, atol=1e-12)
    assert sys.nstates == pilot_state_count(pm) and sys.input_labels[0] == "accel_lateral"
    assert "grip_force_lateral" in sys.output_labels and "wrist_rotation_z" in sys.output_labels


def test_reductions_keep_the_response(pilot):
    _, _, sys = pilot
    siso = sys[sys.output_labels.index("stick_angle"), 0]
    H = freqresp(siso, F)[0, 0]
    red, info = reduce(siso, "minimal")
    # minimal order by the PBH test on the full realisation: the modes with a nonzero
    # eigenvalue (the zero ones span the neutral subspace: work integrators, positions,
    # invariants) that are both controllable (|w^H B| > 0) and observable (|C v| > 0)
    A, B, C = (np.asarray(m, float) for m in (siso.A, siso.B, siso.C))
    lam, V = np.linalg.eig(A)
    reach = np.abs(np.linalg.solve(V, B)).ravel() * np.abs(C @ V).ravel()
    dynamic = (np.abs(lam) > 1e-6 * np.max(np.abs(lam))) & (reach > 1e-10 * np.max(reach))
    assert red.nstates == np.sum(dynamic)
    np.testing.assert_allclose(freqresp(red, F)[0, 0], H, rtol=1e-5)
    for order in (4, 6):
        bal, info = reduce(siso, "balanced", order=order)
        assert bal.nstates == order
        err = np.max(np.abs(freqresp(bal, F)[0, 0] - H))
        assert err <= info.error_bound * (1 + 1e-6) and info.error_measured <= info.error_bound * (1 + 1e-6)
    modal, info = reduce(siso, "modal", max_hz=20.0)
    # residualised fast modes keep the static gain exactly
    dc = lambda m: (np.asarray(m.D) - m.C @ np.linalg.solve(m.A, m.B))[0, 0]
    np.testing.assert_allclose(dc(modal), dc(red), rtol=1e-9)
    # modal keeps the dynamic modes below max_hz = 20 Hz (|lambda| / 2 pi), residualising the rest
    assert modal.nstates == np.sum(dynamic & (np.abs(lam) / (2 * np.pi) < 20.0))
    assert info.error_measured < 0.1 * np.max(np.abs(H))


def test_linear_matches_small_amplitude_nonlinear_sweep(pilot):
    from pilotbdft.analysis.steady.sweep import Setting, SweepRunner
    pm, pv, sys = pilot
    a0 = pv[pm.equations().param_slices["a0"]]
    ds = SweepRunner(pm).run(Setting(0.5, 0.0, 1.0, 0.01), [2.0], a0)
    H = freqresp(sys, [2.0])[0, 0, 0]
    assert abs(float(ds["gain"][0]) - abs(H)) / abs(H) < 1e-3
    assert abs(float(ds["phase"][0]) - np.degrees(np.angle(H))) < 0.1


@pytest.mark.parametrize("suffix", [".npz", ".mat"])
def test_file_round_trip(pilot, tmp_path, suffix):
    pm, pv, sys = pilot
    red = linearize_pilot(pm, pv, reduce_to="balanced", order=8,
                          outputs=["stick_angle", "grip_force_lateral"], lp=sys.linear_pilot)
    path = save_statespace(red, tmp_path / f"pilot{suffix}", meta={"kp": 0.5})
    back = load_statespace(path)
    for k in "ABCD":
        np.testing.assert_array_equal(np.asarray(getattr(back, k)), np.asarray(getattr(red, k)))
    assert back.input_labels == red.input_labels and back.output_labels == red.output_labels
    assert back.state_labels == red.state_labels
    assert back.units["grip_force_lateral"] == "N" and back.meta["kp"] == 0.5
    assert red.reduction.error_measured <= red.reduction.error_bound * (1 + 1e-6)
    assert back.meta["reduction"]["order"] == 8


def test_equals_linear_bdft_of_analysis_linear(pilot):
    """Two routes to the same linear BDFT: the named state-space model (dense solves of
    C (jw - A)^-1 B) and analysis.linear.modal.linear_bdft (its own modal split of the Jacobian
    at the same operating point)."""
    from pilotbdft.analysis.linear.modal import linear_bdft
    pm, pv, sys = pilot
    lp = sys.linear_pilot
    gain, phase = linear_bdft(pm.equations(), lp.x, lp.p, F)
    H = freqresp(sys, F)[0, 0]
    np.testing.assert_allclose(np.abs(H), gain, rtol=1e-6)
    np.testing.assert_allclose(np.degrees(np.angle(H)), phase, atol=1e-4)


def test_muscles_on_the_kink_are_exactly_the_non_differentiable_muscles():
    """Muscles the kink rule puts on the kink (a0 on a clip bound, reflex about the operating
    point) make the rates non-differentiable at the operating point: the second difference
    f(x+hd) + f(x-hd) - 2 f(x) of the generated rates along muscle 1's length scales with
    h (a kink), not h^2 (smooth), as it does when no muscle is flagged."""
    import casadi as ca
    from pilotbdft.analysis.equilibrium import settle
    from pilotbdft.analysis.linear.pilot import rule_points
    pm = build_pilot_model()
    eq = pm.equations()
    labels = [mu["muscle"].label for mu in pm.muscles]
    f = ca.Function("f", [eq.x, eq.p], [ca.substitute(eq.xdot, eq.u, ca.DM.zeros(eq.u.shape))])
    pe = eq.state_slices[[k for k in eq.state_slices if k.startswith("m01_") and k.endswith(".PE")][0]]
    growth = {}
    for case, zeros in (("kink", [0, 5]), ("smooth", [])):
        a0 = np.full(len(labels), 0.02)
        a0[zeros] = 0.0
        pv = reflex_params(pm, eq.param_vector({"kp": 0.5, "alpha": 1.0, "a0": a0}))
        x = settle(eq, pv, eq.state_vector(pm.initial_state(0.0)))[0]
        assert rule_points(pm, x, pv)[3] == [labels[i] for i in zeros]
        f0 = np.array(f(x, pv)).ravel()
        d = np.zeros(eq.x.numel())
        d[pe] = x[pe] / np.linalg.norm(x[pe])   # lengthen muscle 1 (its PE state is AB)
        second = lambda h: np.linalg.norm(np.array(f(x + h * d, pv)).ravel()
                                          + np.array(f(x - h * d, pv)).ravel() - 2 * f0)
        growth[case] = second(1e-3) / second(1e-4)
    assert growth["kink"] < 20 < 50 < growth["smooth"], growth   # ~10 (O(h)) against ~100 (O(h^2))
    pv = reflex_params(pm, eq.param_vector({"kp": 0.0, "alpha": 1.0, "a0": np.zeros(len(labels))}))
    assert rule_points(pm, x, pv)[3] == []        # no reflex, no kink
