"""Populations with a0 optimised per pilot on one shared symbolic model (issue 31, part 3).

The shared path (`analysis.activations.shared`) evaluates eq. (59)'s J of a sampled pilot
on the one model whose data-file quantities are CasADi parameters, with the pilot's start
pose and its linear-invariant matrix M as inputs. The reference is an independent
construction of the same pilot, as in test_population_shared: its data document written
to a TOML file, read back by `load_pilot`, and a numeric model built from those
PilotParams, whose own J graph bakes in its pose and its M.

Tolerances. Both integrate J with CVODES at rtol = 1e-6 (`CostOptions.rtol`), each
within rtol of the exact J (atol 1e-8 is far below J's size here), so the two may
differ by 2 rtol: J and its adjoint gradient to 2e-6 (relative; the gradient relative
to its largest component). A minimiser of a function known to a relative accuracy eps is
itself determined only to about sqrt(eps) (Gill, Murray & Wright, Practical
Optimization, 1981, sec. 8.2.2): optimised a0 agree to sqrt(2 rtol) = 1.4e-3 of their
largest value, and each optimum is as good as the other on the pilot's own model to 2 rtol.
The references run on CasADi's VM (PILOTBDFT_NATIVE=0): native code is the same operations.
"""
import numpy as np
import pytest

from pilotbdft.analysis.activations.optimize import CostFunction, optimize_activations, smoothed
from pilotbdft.analysis.activations.options import OptimizeOptions
from pilotbdft.analysis.activations.optimize import optimize_pilot
from pilotbdft.analysis.population.sampling import Spread, pilot_document, sample_population

RTOL = 1e-6                       # CostOptions().rtol, CVODES' relative tolerance of J
J_RTOL = 2 * RTOL                 # two solutions each within rtol of the exact J
A0_RTOL = np.sqrt(2 * RTOL)       # a minimiser to sqrt(eps) (module docstring)
T, KP = 0.5, 0.5                  # a short free response: the test stays small


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    """(shared symbolic model, the pilot's own model from its data file, its row)."""
    from pilotbdft.pilot.assembly import build_pilot_model
    from pilotbdft.pilot.reader import load_pilot
    from pilotbdft.pilot.scaling import write_pilot
    sample = sample_population(2, seed=9, spread=Spread(stiffness_cv=0.3, strength_cv=0.2))
    row = {k: v.values[1].item() for k, v in sample.data_vars.items() if v.dims == ("pilot",)}
    raw, _ = pilot_document(row)
    own = build_pilot_model(load_pilot(write_pilot(raw, tmp_path_factory.mktemp("p") / "pilot.toml")))
    return build_pilot_model(symbolic="all"), own, row


@pytest.fixture(autouse=True)
def _vm(monkeypatch):
    monkeypatch.setenv("PILOTBDFT_NATIVE", "0")


def test_shared_cost_and_gradient_equal_the_pilots_own(models):
    shared, own, _ = models
    a0 = np.linspace(0.0, 0.1, 16)
    ref = CostFunction(own, KP, T=T)
    got = CostFunction(shared, KP, T=T, pilot=own)
    assert got(a0) == pytest.approx(ref(a0), rel=J_RTOL, abs=0)
    # the gradient method's smoothed clip, with the reflex about the operating point
    ref = CostFunction(smoothed(own, 1e-3), KP, T=T)
    got = CostFunction(smoothed(shared, 1e-3), KP, T=T, pilot=own)
    (J_ref, g_ref), (J, g) = ref.value_and_grad(a0), got.value_and_grad(a0)
    assert J == pytest.approx(J_ref, rel=J_RTOL, abs=0)
    assert np.max(np.abs(g - g_ref)) <= J_RTOL * np.max(np.abs(g_ref))
    # and the pilot is not the base pilot: the comparison can fail
    base = CostFunction(shared, KP, T=T)
    assert abs(base(a0) / ref(a0) - 1) > 100 * J_RTOL


def test_one_graph_serves_every_pilot(models):
    from pilotbdft.bondgraph.memo import memo
    from pilotbdft.pilot.assembly import build_pilot_model
    shared, own, _ = models
    a, b = CostFunction(shared, KP, T=T, pilot=own), CostFunction(shared, KP, T=T,
                                                                  pilot=build_pilot_model())
    assert a.graph.shared is b.graph.shared
    assert [k for k in memo(shared, "cost", dict) if k[0] == "shared"].__len__() == 1
    assert not np.array_equal(a.graph.x0, b.graph.x0) and not np.array_equal(a.graph.m, b.graph.m)


def test_a_pilot_whose_quantities_are_not_the_models_parameters_is_refused(models):
    _, own, _ = models
    with pytest.raises(ValueError, match="symbolic parameters"):
        CostFunction(own, KP, T=T, pilot=own)


@pytest.mark.slow
def test_optimised_a0_on_the_shared_model_equal_the_pilots_own(models):
    shared, own, _ = models
    opts = OptimizeOptions(T=T, maxiter=60)   # to convergence (L-BFGS-B stops at ~20 iterations)
    ref = optimize_activations(own, kp=KP, options=opts)
    got = optimize_pilot(shared, own, kp=KP, options=opts)
    a_ref, a_got = np.array(ref.a0), np.array(got.a0)
    assert np.max(np.abs(a_got - a_ref)) <= A0_RTOL * np.max(a_ref)
    assert got.J == pytest.approx(ref.J, rel=J_RTOL, abs=0)
    # each optimum as good as the other on the pilot's own model
    J_own = CostFunction(own, KP, T=T)
    assert J_own(a_got) <= J_own(a_ref) * (1 + J_RTOL)
    assert got.labels == ref.labels


def test_a_batch_optimises_every_pilot_on_the_one_shared_model():
    from pilotbdft.bondgraph.memo import memo
    from pilotbdft.analysis.population.envelopes import PilotTask, run_pilots, shared_runner
    from pilotbdft.analysis.steady.sweep import Setting
    sample = sample_population(2, seed=9, spread=Spread(stiffness_cv=0.3, strength_cv=0.2,
                                                        kp_cv=0.2))
    rows = [{k: v.values[i].item() for k, v in sample.data_vars.items() if v.dims == ("pilot",)}
            for i in range(2)]
    opts = OptimizeOptions(T=0.2, maxiter=2)
    res = run_pilots([PilotTask(i, 0, rows[i], Setting(KP, 0.0, 1.0), (2.0,), threads=1,
                                optimize=opts) for i in range(2)])
    assert [r["status"] for r in res] == ["ok", "ok"], [r["message"] for r in res]
    assert [r["model"] for r in res] == ["shared", "shared"]
    # both pilots' J on the one graph of the smoothed shared model (one oracle, one library)
    searched = smoothed(shared_runner(None, 1).pm, opts.smooth_clip)
    graphs = [v for k, v in memo(searched, "cost", dict).items() if k[0] == "shared"]
    assert len(graphs) == 1 and set(graphs[0]._fns) == {"fg"}
    assert not np.allclose(res[0]["a0"], res[1]["a0"])   # two pilots, two optima
    # the wiring: the pilot's own quantities and its own kp (kp factor != 1) reach the
    # optimiser (its equality with the pilot's own model: the tests above)
    assert rows[1]["kp_factor"] != 1.0
    from pilotbdft.analysis.population.sampling import build_pilot
    from pilotbdft.pilot.assembly import build_pilot_model
    ref = optimize_pilot(shared_runner(None, 1).pm, build_pilot_model(build_pilot(rows[1])),
                         kp=KP * rows[1]["kp_factor"], options=opts)
    np.testing.assert_allclose(res[1]["a0"], ref.a0, rtol=1e-12, atol=0)


@pytest.mark.slow
def test_the_last_fallback_runs_on_the_pilots_own_graph(models):
    """Forward sensitivities (both backward solves failed) on the pilot's own graph: the
    same function at the same numbers (the shared parameter vector's kp, kv, alpha, a0 and
    l_op), so the same J and gradient, bit for bit, mapped onto the shared model's
    parameters (zero elsewhere)."""
    shared, own, _ = models
    t = 0.05   # the shortest free response: forward sensitivities are slow on the VM
    got = CostFunction(smoothed(shared, 1e-3), KP, T=t, pilot=own)
    ref = CostFunction(smoothed(own, 1e-3), KP, T=t)
    pv = got.params(np.linspace(0.0, 0.1, 16))
    p_own = ref.params(np.zeros(16))
    for k, sl in ref.eq.param_slices.items():
        p_own[sl] = pv[got.eq.param_slices[k]]
    J, g = got.graph["fg_forward"](pv)
    J_ref, g_ref = (np.array(v).ravel() for v in ref.graph["fg_forward"](p_own))
    assert float(J) == float(J_ref[0])
    for k, sl in ref.eq.param_slices.items():
        np.testing.assert_array_equal(g[got.eq.param_slices[k]], g_ref[sl])
    assert np.count_nonzero(g) <= g_ref.size
