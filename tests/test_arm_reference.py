"""The passive arm + stick bond graph against an independent multibody reference.

``tests/reference/multibody.py`` integrates the same physics (humerus and forearm free
rigid bodies, stick hinged about the airframe x axis, exact spherical shoulder / elbow /
wrist constraints, quaternion-potential joint springs, viscous dampers, gravity) in
maximal coordinates with Lagrange multipliers and Baumgarte stabilisation. The bond graph
breaks the loop at the stick pivot with a stiff spring + damper (singular perturbation).

Error measure of the free response: the RMS of theta_bg - theta_ref divided by the RMS of
theta_ref - theta_ref(t_end), i.e. relative to the *dynamic* part of the response. Under
gravity the arm settles at theta_eq ~ 0.014 rad, so RMS(theta) ~ 0.0145 rad is ~15 times
RMS(theta - theta_eq) ~ 0.001 rad; normalising by RMS(theta) would let a wrong transient
(or a wrong equilibrium of a few 1e-4 rad) pass a 1 % test. Both ratios are reported.

The comparison found a real bug once (the elbow's anisotropic stiffness collapsed to its
first value when passed as a CasADi DM column); the default-parameter test guards it.
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import simpson
from scipy.optimize import minimize
from scipy.spatial.transform import Rotation

from pilotbdft.bondgraph import simulate
from pilotbdft.pilot.assembly import build_pilot_model
from pilotbdft.pilot.params import load_pilot
sys.path.insert(0, str(Path(__file__).resolve().parent))
from reference.multibody import (RotationalSpringDamper, _rotvec, arm_initial_state,  # noqa: E402
                                 arm_system, simulate_arm_reference)

THETA0 = 0.02          # rad, initial stick angle (arm at rest, least joint-spring energy)
T_END = 3.0            # s
T = np.linspace(0.0, T_END, 601)
RTOL_BG = 1e-8
RMS_TOL = 0.01         # 1 % of RMS(theta_ref - theta_ref(t_end))
# Every joint through the symbolic alpha scaling (alpha = 1), physically the same model.
ALL_ALPHA = {"alpha_joints": ["shoulder", "elbow", "wrist"]}
NO_DAMPING = {"joints": {j: {"damping": [0.0, 0.0, 0.0]} for j in ("shoulder", "elbow", "wrist")},
              "stick": {"damping_ratio": 0.0, "pivot_damping": 0.0}}
BODIES = ("humerus", "forearm", "stick")


def _merge(*dicts):
    out = {}
    for d in dicts:
        for k, v in d.items():
            out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def _bg_run(params, theta0=THETA0, outputs=None, t=T, rtol=RTOL_BG, atol=1e-10, soft_pivot=True):
    pm = build_pilot_model(params, muscles=False, gravity=True, soft_pivot=soft_pivot)
    x0 = pm.initial_state(theta0)
    ds = simulate(pm.equations(), t_grid=t, x0=x0, rtol=rtol, atol=atol, outputs=outputs)
    return pm, x0, ds


def _theta(ds):
    return ds["state:stick.spring"].values.ravel()


def _errors(theta, ref):
    """(RMS error / RMS(ref - ref(end)), RMS error / RMS(ref))."""
    rms = lambda a: float(np.sqrt(np.mean(np.square(a))))
    e = rms(theta - ref)
    return e / rms(ref - ref[-1]), e / rms(ref)


@pytest.fixture(scope="module")
def default_params():
    return load_pilot()


@pytest.fixture(scope="module")
def pose0(default_params):
    pm = build_pilot_model(default_params, muscles=False, gravity=True)
    return pm.initial_state(THETA0)


@pytest.fixture(scope="module")
def reference(default_params, pose0):
    """Damped reference with the default parameters (~3 s)."""
    return simulate_arm_reference(default_params, pose0, T, damping=True, gravity=True)


# ------------------------------------------------------------- the reference itself
def test_spring_torque_is_minus_gradient_of_potential():
    """tau_child = -dV/dphi for a virtual rotation dphi of the child (central differences),
    and the parent gets -tau (V depends on the relative rotation only)."""
    rng = np.random.default_rng(7)
    K = np.array([5.0, 20.0, 10.0])
    sd = RotationalSpringDamper("j", None, None, K, 0.0, Rotation.random(random_state=3).as_matrix())
    h = 1e-6
    for seed in range(4):
        Rp, Rc = (Rotation.random(random_state=int(s)).as_matrix() for s in rng.integers(0, 999, 2))
        tau = Rp @ sd.spring_torque_parent_axes(Rp, Rc)
        fd_c = np.array([-(sd.potential_from(Rp, _rotvec(h * e) @ Rc)
                           - sd.potential_from(Rp, _rotvec(-h * e) @ Rc)) / (2 * h) for e in np.eye(3)])
        fd_p = np.array([-(sd.potential_from(_rotvec(h * e) @ Rp, Rc)
                           - sd.potential_from(_rotvec(-h * e) @ Rp, Rc)) / (2 * h) for e in np.eye(3)])
        np.testing.assert_allclose(tau, fd_c, atol=1e-7 * max(1.0, np.abs(tau).max()))
        np.testing.assert_allclose(-tau, fd_p, atol=1e-7 * max(1.0, np.abs(tau).max()))
    # small rotations: V = theta^T K theta / 2 + O(theta^4), tau = -K theta + O(theta^2)
    th = np.array([1e-4, -2e-4, 3e-4])
    sd0 = RotationalSpringDamper("j", None, None, K, 0.0, np.eye(3))
    np.testing.assert_allclose(sd0.spring_torque_parent_axes(np.eye(3), _rotvec(th)), -K * th,
                               rtol=1e-3)


def _static_minimum(p):
    """Equilibrium by direct minimisation of the total potential over the closed-loop
    configuration (rotation vectors of humerus and forearm from the reference posture,
    stick angle; wrist closure as an equality). Uses scipy's Rotation, not the reference."""
    post, st, J = p.posture, p.stick, p.joints
    Rh0, Rf0 = post.pose("humerus")[0], post.pose("forearm")[0]

    def spring(name, Rp, Rc, Rp0, Rc0):
        v = Rotation.from_matrix(Rp.T @ Rc @ (Rp0.T @ Rc0).T).as_quat()[:3]  # (x, y, z, w)
        return 2 * v @ (J[name].stiffness * v)

    def pose(z):
        Rh = Rotation.from_rotvec(z[:3]).as_matrix() @ Rh0
        Rf = Rotation.from_rotvec(z[3:6]).as_matrix() @ Rf0
        Rs = Rotation.from_rotvec([z[6], 0.0, 0.0]).as_matrix()
        o_h = J["shoulder"].position_in_parent - Rh @ J["shoulder"].position_in_child
        o_f = o_h + Rh @ J["elbow"].position_in_parent - Rf @ J["elbow"].position_in_child
        return Rh, Rf, Rs, o_h, o_f

    def V(z):
        Rh, Rf, Rs, o_h, o_f = pose(z)
        e = (spring("shoulder", np.eye(3), Rh, np.eye(3), Rh0) + spring("elbow", Rh, Rf, Rh0, Rf0)
             + spring("wrist", Rf, Rs, Rf0, np.eye(3)) + 0.5 * st.spring * z[6] ** 2)
        for b, R, o in (("humerus", Rh, o_h), ("forearm", Rf, o_f), ("stick", Rs, st.pivot)):
            e -= p.bodies[b].mass * p.gravity @ (o + R @ p.bodies[b].com)
        return e

    def closure(z):
        Rh, Rf, Rs, o_h, o_f = pose(z)
        return o_f + Rf @ J["wrist"].position_in_parent - st.pivot - Rs @ J["wrist"].position_in_child

    sol = minimize(V, np.zeros(7), constraints=[{"type": "eq", "fun": closure}], method="SLSQP",
                   options={"ftol": 1e-15, "maxiter": 500})
    assert sol.success, sol.message
    Rh, Rf, Rs, o_h, o_f = pose(sol.x)
    wxyz = lambda R: np.roll(Rotation.from_matrix(R).as_quat(), 1)
    pose_dict = {"humerus.attitude": wxyz(Rh), "forearm.attitude": wxyz(Rf),
                 "humerus.position": o_h + Rh @ p.bodies["humerus"].com,
                 "forearm.position": o_f + Rf @ p.bodies["forearm"].com,
                 "stick.spring": sol.x[6]}
    return sol.x[6], pose_dict


def test_reference_is_static_at_the_potential_minimum(default_params):
    """At the minimum of the total potential the reference's accelerations vanish:
    checks its constraint forces, gravity and spring torques together (one RHS call)."""
    theta_eq, pose = _static_minimum(default_params)
    sysm = arm_system(default_params, damping=True, gravity=True)
    y = arm_initial_state(sysm, default_params, pose)
    assert sysm.violation(y)[0] < 1e-8
    d = sysm.rhs(0.0, y)
    n = sysm.n
    acc_lin, acc_ang = d[7 * n:10 * n], d[10 * n:]
    # Scale: the same RHS 0.01 rad away from equilibrium gives O(1-100) rad/s^2.
    assert np.abs(acc_ang).max() < 2e-3 and np.abs(acc_lin).max() < 2e-4
    assert 0.005 < theta_eq < THETA0  # settles between the centred stick and theta0


def test_reference_settles_at_potential_minimum_and_keeps_constraints(default_params, reference):
    theta_eq, _ = _static_minimum(default_params)
    assert reference.theta[0] == pytest.approx(THETA0, abs=1e-12)
    assert abs(reference.theta[-1] - theta_eq) < 2e-5  # residual oscillation at 3 s
    assert reference.position_violation.max() < 1e-10
    assert reference.velocity_violation.max() < 1e-9


def test_reference_energy_balance_with_damping(reference):
    """E(t) + integral of the dissipated power = E(0) (checks the dampers' sign and size)."""
    sysm = reference.system
    diss = np.array([sysm.dissipation(y) for y in reference.y.T])
    idx = np.arange(2, len(diss), 2)  # Simpson's rule on an odd number of samples
    lost = np.array([simpson(diss[:i + 1], x=reference.t[:i + 1]) for i in idx])
    budget = reference.energy[idx] + lost - reference.energy[0]
    assert lost[-1] > 1e-3  # it does dissipate (~2 mJ)
    assert np.abs(budget).max() < 1e-3 * lost[-1]


# ------------------------------------------------------- bond graph vs the reference
def test_elbow_spring_energy_uses_the_anisotropic_stiffness(default_params, pose0):
    """The generated elbow spring energy is 2 v^T diag(K) v with K = params' elbow stiffness."""
    pm = build_pilot_model(default_params, muscles=False, gravity=True)
    eq = pm.equations()
    q = np.array([1.0, 0.03, -0.02, 0.01])
    q /= np.linalg.norm(q)
    x = eq.state_vector({**pose0, "elbow.spring": q})
    f, _, _ = eq.output_function(["elbow.spring.energy"])
    e = float(f(0.0, x, np.zeros(eq.u.numel()), eq.param_vector(None)))
    K = default_params.joints["elbow"].stiffness
    assert e == pytest.approx(2 * q[1:] @ (K * q[1:]), rel=1e-12)


def test_free_response_matches_reference(default_params, reference):
    """Default parameters, soft pivot (1e7 N/m), rtol 1e-8, gravity on, muscles off."""
    _, _, ds = _bg_run(default_params)
    rel_dev, rel_theta = _errors(_theta(ds), reference.theta)
    assert rel_dev < RMS_TOL, (rel_dev, rel_theta)


def test_free_response_matches_reference_all_joints_symbolic(reference):
    """The same with every joint's stiffness through the alpha path (alpha = 1): this
    is the bond graph of the specified physics despite the _diag bug."""
    _, _, ds = _bg_run(load_pilot(overrides=ALL_ALPHA))
    theta = _theta(ds)
    rel_dev, rel_theta = _errors(theta, reference.theta)
    assert rel_dev < RMS_TOL, (rel_dev, rel_theta)
    assert abs(theta[-1] - reference.theta[-1]) < 1e-5


def test_soft_pivot_converges_to_exact_hinge(reference):
    """Pivot stiffness k = 1e5, 1e6, 1e7 N/m with c = 5900 sqrt(k / 1e7) N s/m (damping
    ratio of the pivot mode ~0.7 throughout): the error decreases about like 1/k."""
    errors = []
    for k in (1e5, 1e6, 1e7):
        c = 5900.0 * math.sqrt(k / 1e7)
        p = load_pilot(overrides=_merge(ALL_ALPHA, {"stick": {"pivot_stiffness": k,
                                                              "pivot_damping": c}}))
        _, _, ds = _bg_run(p)
        errors.append(_errors(_theta(ds), reference.theta)[0])
    assert errors[0] > errors[1] > errors[2], errors
    assert errors[0] / errors[1] > 3 and errors[1] / errors[2] > 3, errors
    assert errors[2] < RMS_TOL


# ------------------------------------------------------------------- energy
def _bg_total_energy(params, ds):
    E = sum(ds[k].values for k in ds.data_vars if k.endswith(".energy"))
    for b in BODIES:
        E = E - params.bodies[b].mass * ds[f"state:{b}.position"].values @ params.gravity
    return E


def test_initial_energy_agrees_between_formalisms(pose0):
    """Total energy (storages + m g y vs. the reference's own bookkeeping) at the common
    initial pose, all joints through the alpha path."""
    p = load_pilot(overrides=ALL_ALPHA)
    _, _, ds = _bg_run(p, outputs=["*.energy"], t=np.array([0.0, 1e-6]))
    sysm = arm_system(p)
    e_ref = sysm.energy(arm_initial_state(sysm, p, pose0))
    assert _bg_total_energy(p, ds)[0] == pytest.approx(e_ref, abs=1e-9)


@pytest.mark.slow
def test_bond_graph_conserves_energy_without_dampers():
    """All dampers 0 (joints, stick, pivot), gravity on: total energy (storages + m g y)
    constant to integrator tolerance; the drift shrinks with the tolerance."""
    p = load_pilot(overrides=NO_DAMPING)
    drifts = []
    for rtol in (1e-8, 1e-10):
        _, _, ds = _bg_run(p, outputs=["*.energy"], rtol=rtol, atol=rtol * 1e-2)
        E = _bg_total_energy(p, ds)
        kinetic = sum(ds[k].values for k in ds.data_vars
                      if k.endswith(".energy") and any(s in k for s in (".m.", ".J.", ".J_axis.")))
        drifts.append(np.abs(E - E[0]).max() / kinetic.max())
    assert drifts[0] < 1e-3, drifts
    assert drifts[1] < drifts[0] / 10, drifts


def test_reference_conserves_energy_without_dampers(pose0):
    p = load_pilot(overrides=NO_DAMPING)
    ref = simulate_arm_reference(p, pose0, T, damping=True, gravity=True)
    kinetic = [ref.system.kinetic_energy(y) for y in ref.y.T]
    assert max(kinetic) > 1e-4
    assert np.abs(ref.energy - ref.energy[0]).max() < 1e-6 * max(kinetic)


def test_exact_constraint_variant_matches_reference(default_params, reference):
    """The exact-constraint variant (pivot closed by a Lagrange multiplier in the engine,
    acceleration-level constraint) against the reference: much closer than the 1 % goal,
    and closer than the soft pivot; the pivot velocity violation stays near zero."""
    _, _, ds = _bg_run(default_params, soft_pivot=False, outputs=["pivot_exact.violation"])
    rel_exact, _ = _errors(_theta(ds), reference.theta)
    _, _, ds_soft = _bg_run(default_params)
    rel_soft, _ = _errors(_theta(ds_soft), reference.theta)
    assert rel_exact < 1e-3, rel_exact
    assert rel_exact < rel_soft, (rel_exact, rel_soft)
    assert np.abs(ds["pivot_exact.violation"].values).max() < 1e-6
