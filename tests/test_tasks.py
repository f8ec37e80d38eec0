"""Tasks set the nervous system (analysis.tasks, jobs.tasks): the H2 costs against brute-force
integration over frequency, the reduction against the full model's response, the optimum of
each task doing its job (variances below the relaxed pilot's, a stationary or bounded
gradient), the verdict rules on curves whose answer is known, and the outputs' layout and
CF compliance."""
import json

import control
import numpy as np
import pytest

from pilotbdft.analysis.linear.statespace import freqresp
from pilotbdft.analysis.tasks.cost import (C_MIN, REFERENCE, TaskPilot, lyapunov_variances,
                                           minimal_part)
from pilotbdft.analysis.tasks.disturbance import Disturbance, shaping_filter, spectrum
from pilotbdft.analysis.tasks.optimize import (TASKS, TaskOptions, gradient, optimize_task,
                                               stationarity)
from pilotbdft.analysis.tasks.verdicts import peak, verdicts


@pytest.fixture(scope="module")
def pilot():
    from pilotbdft.pilot.assembly import build_pilot_model
    return TaskPilot(build_pilot_model())


def _brute_force(sys, dist, f):
    """int_0^inf |G(j 2 pi f)|^2 S(f) df on a dense log grid, output by output."""
    H = freqresp(sys, f)                     # (outputs, inputs, freqs)
    S = spectrum(dist, f)                    # (inputs, freqs), independent disturbances
    integrand = np.einsum("oif,if->of", np.abs(H) ** 2, S)
    return np.trapezoid(integrand, f, axis=1)


def test_filter_variance_is_the_stated_rms():
    """Lyapunov variance of the shaping filter alone = the stated RMS^2 (and = the
    spectrum's integral, a second route)."""
    dist = Disturbance(accel_rms=1.5, force_rms=0.5)
    F = shaping_filter(dist)
    P = control.lyap(F.A, F.B @ F.B.T)
    var = np.diag(F.C @ P @ F.C.T)
    np.testing.assert_allclose(var, [1.5 ** 2, 0.5 ** 2], rtol=1e-9)
    f = np.geomspace(1e-4, 1e4, 40001)
    np.testing.assert_allclose(np.trapezoid(spectrum(dist, f), f, axis=1), var, rtol=1e-4)


def test_h2_cost_equals_frequency_integration(pilot):
    """The Lyapunov variances of the stick angle, grip force and activations equal the
    brute-force integral of |G|^2 S over frequency."""
    theta = (2.0, 0.5, C_MIN)
    sys = pilot.system(theta)
    cov, _ = lyapunov_variances(sys, pilot.noise)
    f = np.geomspace(1e-3, 1e3, 8001)
    brute = _brute_force(sys, pilot.options.disturbance, f)
    np.testing.assert_allclose(np.diag(cov), brute, rtol=2e-3)
    terms = pilot.terms(theta)
    assert terms["stick_angle_variance_rad2"] == pytest.approx(
        terms["stick_angle_variance_from_accel_rad2"] + terms["stick_angle_variance_from_force_rad2"],
        rel=1e-9)


def test_minimal_part_keeps_the_response(pilot):
    """Splitting off the neutral subspace leaves the full model's frequency response."""
    sys = pilot.system((1.0, 0.2, C_MIN))
    f = np.geomspace(0.05, 50.0, 30)
    full = freqresp(sys.full, f)
    red = freqresp(sys, f)[:2]
    np.testing.assert_allclose(red, full, rtol=1e-6, atol=1e-12 * np.abs(full).max())
    assert np.max(np.linalg.eigvals(sys.A).real) < 0


def test_relax_reference_costs_one(pilot):
    assert pilot.cost("relax", REFERENCE) == pytest.approx(1.0, rel=1e-12)
    assert pilot.cost("position", REFERENCE) == pytest.approx(2.0, rel=1e-12)


def test_gradient_and_kkt_rules():
    """Finite differences against an analytic gradient; KKT classification."""
    fun = lambda z: float((z[0] - 0.3) ** 2 + 2 * z[1])
    g = gradient(fun, np.array([0.5, 0.0]), 1e-5)
    np.testing.assert_allclose(g, [0.4, 2.0], atol=1e-6)
    st = stationarity([0.3, 0.0, 1.0], [1e-5, 2.0, 0.5], 1e-3)
    assert [s["where"] for s in st] == ["interior", "at lower bound", "at upper bound"]
    assert [s["holds"] for s in st] == [True, True, False]


@pytest.fixture(scope="module")
def delayed():
    """The default job's pilot: the sourced reflex delay, in Pade form."""
    from pilotbdft.pilot.assembly import ModelOptions, build_pilot_model
    from pilotbdft.pilot.params import reflex_latency
    pm = build_pilot_model(options=ModelOptions(reflex_delay=reflex_latency()))
    return TaskPilot(pm.pade())


@pytest.mark.parametrize("task", TASKS)
def test_exact_gradient_matches_central_differences(delayed, task):
    """The adjoint-Lyapunov gradient against central differences of the cost (each
    difference re-solves the equilibrium and the reduction). Step 1e-2 in the gains: the
    truncation error (~h^2/6 times the third derivative) and the cost's evaluation noise
    (~1e-7, the equilibrium solve's tolerance) over 2h both stay below the tolerance."""
    theta, h = (2.0, 0.7, C_MIN), 1e-2
    J, g = delayed.cost_and_gradient(task, theta)
    assert J == pytest.approx(delayed.cost(task, theta), rel=1e-6)
    fd = []
    for i in range(2):
        up, down = list(theta), list(theta)
        up[i] += h
        down[i] -= h
        fd.append((delayed.cost(task, up) - delayed.cost(task, down)) / (2 * h))
    np.testing.assert_allclose(g, fd, rtol=1e-3, atol=5e-5)


def test_jacobians_are_affine_in_the_gains(delayed):
    """The premise of the exact derivative: at a fixed state the full pilot's matrices are
    affine in (kp, kv), so a unit difference is the derivative."""
    (A, B, C, D), dirs, _ = delayed.gain_directions((1.0, 0.3, C_MIN))
    (A3, B3, C3, D3), _, _ = delayed.gain_directions((3.0, 0.3, C_MIN))
    np.testing.assert_allclose(A3 - A, 2.0 * dirs[0][0], atol=1e-7 * np.abs(dirs[0][0]).max())
    np.testing.assert_allclose(C3 - C, 2.0 * dirs[0][2], atol=1e-7 * np.abs(dirs[0][2]).max())


def test_reduced_derivatives_against_differences():
    """First-order change of the non-neutral part (Schur + Sylvester decoupling) in its
    transfer function, against differences of `minimal_part`, on a random system whose
    neutral block is driven by the rest (the coupling the decoupling removes)."""
    from pilotbdft.analysis.tasks.gradient import reduced_derivatives
    rng = np.random.default_rng(3)
    n1, n0 = 5, 3
    A = rng.normal(size=(n1 + n0, n1 + n0))
    A[:n1, :n1] -= 6 * np.eye(n1)
    A[:n1, n1:] = 0.0   # the neutral block (eigenvalues 0), driven by the rest
    A[n1:, n1:] = 0.0
    T = rng.normal(size=A.shape) + 3 * np.eye(n1 + n0)
    Ti = np.linalg.inv(T)
    B, C = rng.normal(size=(n1 + n0, 2)), rng.normal(size=(3, n1 + n0))
    dB, dC = rng.normal(size=B.shape), rng.normal(size=C.shape)
    dA = rng.normal(size=A.shape)
    dA[n1:, n1:] = 0.0   # the neutral block stays neutral
    A, dA = T @ A @ Ti, T @ dA @ Ti
    (A1, B1, C1), [(dA1, dB1, dC1)] = reduced_derivatives(A, B, C, [(dA, dB, dC)])
    assert A1.shape == (n1, n1)
    s, h = 0.7j, 1e-6
    tf = lambda a, b, c: c @ np.linalg.solve(s * np.eye(a.shape[0]) - a, b)
    up = tf(*minimal_part(A + h * dA, B + h * dB, C + h * dC))
    down = tf(*minimal_part(A - h * dA, B - h * dB, C - h * dC))
    R = np.linalg.inv(s * np.eye(A1.shape[0]) - A1)
    exact = dC1 @ R @ B1 + C1 @ R @ dA1 @ R @ B1 + C1 @ R @ dB1
    np.testing.assert_allclose(exact, (up - down) / (2 * h), rtol=1e-6, atol=1e-8)


# ---------------------------------------------------------------- per-group gains
def test_muscle_groups_file_covers_every_muscle_once():
    """Every muscle of the default pilot in exactly one group, each grouping stated as an
    assumption."""
    import tomllib
    from pilotbdft.analysis.tasks.groups import GROUPS_FILE, load_groups
    from pilotbdft.pilot.assembly import build_pilot_model
    M = load_groups().matrix(build_pilot_model().muscle_labels)
    assert M.shape == (16, 6) and np.all(M.sum(axis=1) == 1)
    for row in tomllib.loads(GROUPS_FILE.read_text())["groups"]:
        assert row["reasoning"].startswith("assumption:")


def test_per_muscle_split_against_the_activation_parameter(pilot):
    """Without a delay a = clip(a0 + s), so each muscle's column u_i of the split (from
    the gain derivative) must equal df/da0_i, the model's derivative in that muscle's
    a0: a second route through the equations (CasADi, symbolic)."""
    import casadi as ca
    from pilotbdft.analysis.tasks.groups import GroupedTaskPilot, load_groups
    gp = GroupedTaskPilot(pilot.pm, load_groups(), pilot.options, pilot.reference)
    gp._nodes = pilot._nodes
    sp = gp.split(C_MIN)
    eq = pilot.eq
    xdot = ca.substitute(eq.xdot, ca.vertcat(eq.t, eq.u), ca.SX.zeros(1 + eq.u.numel()))
    dfdp = ca.Function("dfdp", [eq.x, eq.p], [ca.jacobian(xdot, eq.p)])
    nd = pilot.node(C_MIN)
    p = pilot._params(nd["a0"])
    p[eq.param_slices["l_op"]] = nd["op"].p[eq.param_slices["l_op"]]
    da0 = np.array(dfdp(nd["op"].x, p))[:, eq.param_slices["a0"]]
    U = sp["U"][:sp["n"]]
    np.testing.assert_allclose(U, da0, atol=1e-6 * np.abs(da0).max())


def test_equal_group_gains_are_the_global_pilot(delayed):
    """Every group at one pair: the split's pilot has the model's own linearisation's
    frequency response, cost and gradient (summed over the groups)."""
    from pilotbdft.analysis.tasks.groups import GroupedTaskPilot, load_groups
    gp = GroupedTaskPilot(delayed.pm, load_groups(), delayed.options, delayed.reference)
    gp._nodes = delayed._nodes
    theta = (2.0, 0.7, C_MIN)
    f = np.geomspace(0.1, 20.0, 15)
    a, b = delayed.curves(theta, f), gp.curves(theta, f)
    np.testing.assert_allclose(b["bdft"], a["bdft"], rtol=1e-7)
    np.testing.assert_allclose(b["admittance"], a["admittance"], rtol=1e-7)
    J, g = delayed.cost_and_gradient("force", theta)
    Jg, gg = gp.cost_and_gradient("force", (*[2.0] * 6, *[0.7] * 6, C_MIN))
    assert Jg == pytest.approx(J, rel=1e-7)
    np.testing.assert_allclose([gg[:6].sum(), gg[6:].sum()], g, rtol=1e-6)


def test_group_gradient_matches_central_differences(delayed):
    """The exact gradient in 12 group gains against central differences (as above)."""
    from pilotbdft.analysis.tasks.groups import GroupedTaskPilot, load_groups
    gp = GroupedTaskPilot(delayed.pm, load_groups(), delayed.options, delayed.reference)
    gp._nodes = delayed._nodes
    rng = np.random.default_rng(0)
    theta = [*rng.uniform(0.5, 3.0, 6), *rng.uniform(0.1, 1.0, 6), C_MIN]
    J, g = gp.cost_and_gradient("position", theta)
    h, fd = 1e-2, []
    for i in range(12):
        up, down = list(theta), list(theta)
        up[i] += h
        down[i] -= h
        fd.append((gp.cost("position", up) - gp.cost("position", down)) / (2 * h))
    np.testing.assert_allclose(g, fd, rtol=1e-3, atol=5e-5)


def test_alpha_grid_takes_the_cheapest_and_one_reference(pilot):
    """Over an alpha grid the optimum is the grid's cheapest (brute force over the grid),
    every pilot divides by the reference at the default alpha, and the check of alpha is
    the neighbours' rule."""
    from pilotbdft.analysis.tasks.cost import CostOptions
    from pilotbdft.analysis.tasks.groups import task_pilots
    pilots = task_pilots(pilot.pm, CostOptions(), TaskOptions(alpha_grid=(1.0, 2.0)))
    pilots[1.0]._nodes = pilot._nodes
    assert pilots[2.0].reference == pilots[1.0].reference
    res = optimize_task(pilots, "relax", TaskOptions(c_grid=(C_MIN,), alpha_grid=(1.0, 2.0),
                                                     maxiter=3))
    brute = {a: tp.cost("relax", (0.0, 0.0, C_MIN)) for a, tp in pilots.items()}
    assert res["parameters"]["alpha"] == min(brute, key=brute.get)
    assert res["cost"] == pytest.approx(min(brute.values()), rel=1e-9)
    assert res["stationarity"]["alpha"]["holds"]


def test_unknown_task_is_refused_before_any_work(pilot):
    """optimize_task and TaskPilot.cost_and_gradient refuse a task name outside TASK_ERROR
    with the one message of the cost module, before any posture is solved."""
    from pilotbdft.analysis.tasks.cost import TASK_ERROR
    assert set(TASKS) == set(TASK_ERROR)
    nodes = dict(pilot._nodes)
    for call in (lambda: optimize_task(pilot, "hover"),
                 lambda: pilot.cost_and_gradient("hover", REFERENCE)):
        with pytest.raises(ValueError, match=r"task must be one of \['position', 'force', 'relax'\]"):
            call()
    assert pilot._nodes == nodes


@pytest.mark.slow
def test_population_search_leaves_an_unstable_nominal_start(delayed):
    """A sampled pilot for whom the nominal parameters are unstable is re-optimised from
    no reflex: its optimum is stable and costs no more than the reference pilot."""
    from pilotbdft.analysis.linear.pilot import UnstableEquilibrium
    from pilotbdft.jobs.tasks import TasksOptions, _pilot_task
    with pytest.raises(UnstableEquilibrium):   # the premise: high stretch gain, no damping
        delayed.cost("position", (10.0, 0.0, C_MIN))
    nominal = {"parameters": {"kp": 10.0, "kv": 0.0, "c": C_MIN, "alpha": 1.0,
                              "theta": [10.0, 0.0, C_MIN]}}
    o = TasksOptions(search=TaskOptions(c_grid=(C_MIN,), maxiter=10))
    p, rec = _pilot_task({1.0: delayed}, "position", nominal, o, optimize_task)
    assert rec["cost_at_nominal_parameters"] is None and rec["reoptimised"]
    assert rec["cost"] <= delayed.cost("position", REFERENCE)


def test_verdict_rules_on_known_curves():
    f = np.geomspace(0.1, 10.0, 41)
    res = lambda fn, z: 1.0 / (1 - (f / fn) ** 2 + 2j * z * f / fn)
    curves = {"position": {"bdft": 2 * res(4.0, 0.1), "admittance": 0.5 * res(4.0, 0.3)},
              "force": {"bdft": res(2.0, 0.2), "admittance": 3 * res(2.0, 0.3)},
              "relax": {"bdft": res(1.0, 0.2), "admittance": res(1.0, 0.3)}}
    assert [v["verdict"] for v in verdicts(f, curves)] == ["holds", "holds", "holds"]
    curves["relax"]["bdft"] = res(20.0, 0.1)   # peak beyond the grid
    assert verdicts(f, curves)[0]["verdict"].startswith("not evaluated")
    assert np.isnan(peak(f, np.abs(res(20.0, 0.1)))[0])


# ---------------------------------------------------------------- the tasks' optima
@pytest.fixture(scope="module")
def optima(pilot):
    o = TaskOptions(c_grid=(C_MIN,))
    return {t: optimize_task(pilot, t, o) for t in TASKS}


@pytest.mark.slow
def test_each_optimum_does_its_job(optima):
    """PT holds the stick stiller than RT, FT lets less force through than RT."""
    pt, ft, rt = (optima[t]["terms"] for t in TASKS)
    assert pt["stick_angle_variance_rad2"] < rt["stick_angle_variance_rad2"]
    assert ft["grip_force_variance_N2"] < rt["grip_force_variance_N2"]


@pytest.mark.slow
def test_each_optimum_is_stationary_or_at_a_bound(optima):
    for task, res in optima.items():
        for name in ("kp", "kv"):
            assert res["stationarity"][name]["holds"], (task, name, res["stationarity"][name])


# ---------------------------------------------------------------- the job's outputs
@pytest.fixture(scope="module")
def job_run(tmp_path_factory):
    from pilotbdft.jobs.tasks import TasksOptions, run_tasks
    from pilotbdft.pilot.assembly import ModelOptions
    out = tmp_path_factory.mktemp("tasks")
    o = TasksOptions(model=ModelOptions(), search=TaskOptions(c_grid=(C_MIN,), maxiter=3),
                     weight_factors=(10.0,), population=2,
                     freqs_hz=(0.3, 10.0, 25), check=False)
    run_tasks(out, o)
    return out


def _strict(text):
    def refuse(name):
        raise ValueError(f"non-strict JSON constant {name}")
    return json.loads(text, parse_constant=refuse)


@pytest.mark.slow
def test_tasks_json_layout(job_run):
    doc = _strict((job_run / "tasks.json").read_text())
    assert set(doc["tasks"]) == {"position", "force", "relax"}
    for rec in doc["tasks"].values():
        for key in ("parameters", "stick_angle_variance_rad2", "grip_force_variance_N2",
                    "cost_terms", "frequencies_hz", "bdft", "admittance"):
            assert key in rec
        assert {"kp", "kv", "c"} <= set(rec["parameters"])
        n = len(rec["frequencies_hz"])
        assert len(rec["bdft"]["gain_rad_per_mps2"]) == n == len(rec["admittance"]["gain_rad_per_N"])
        assert "effort" in rec["cost_terms"]
    assert len(doc["verdicts"]) == 3
    for v in doc["verdicts"]:
        assert set(v) == {"claim", "rule", "verdict", "numbers"}
        assert v["verdict"].split(":")[0] in ("holds", "does not hold", "not evaluated")
    assert (job_run / "tasks.png").stat().st_size > 10_000
    pop = doc["population"]
    for task in ("position", "force", "relax"):
        env = pop["envelope_bdft_gain_rad_per_mps2"][task]
        assert np.all(np.array(env["min"]) <= np.array(env["q50"]))
        assert np.all(np.array(env["q50"]) <= np.array(env["max"]))
        assert len(pop["gain_margins"][task]["gain_margin"]) + sum(
            f["task"] == task for f in pop["failed"]) == 2
    dm = pop["design_margin"]
    assert dm["gain_margin"] == min(min(v["gain_margin"]) for v in pop["gain_margins"].values())
    for task, recs in pop["parameters"].items():   # re-optimised: never worse than the nominal
        assert len(recs) == len(pop["gain_margins"][task]["gain_margin"])
        for r in recs:
            assert r["reoptimised"]
            if r["cost_at_nominal_parameters"] is not None:
                assert r["cost"] <= r["cost_at_nominal_parameters"] * (1 + 1e-12)


@pytest.mark.parametrize("args", [["--weight", "-1"], ["--reflex-delay", "-0.01"],
                                  ["--population", "-2"], ["--alpha-grid", "1,x"],
                                  ["--alpha-grid", "0,1"], ["--alpha-grid", "1,1"],
                                  ["--population", "2", "--gain-groups"]])
def test_bad_options_end_in_one_line(args, tmp_path, capsys):
    from pilotbdft.cli import main
    assert main(["tasks", *args, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0], err
