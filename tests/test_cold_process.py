"""The shortcuts of a cold process (issue 31, part 2) give what the long way gives.

The sweep's equilibrium is the operating point's Newton solution, not a free response from
the initial pose: checked against that free response (time integration, a second method).
"""
import numpy as np
import pytest

from pilotbdft.analysis.equilibrium import settle
from pilotbdft.analysis.steady.sweep import Setting, SweepRunner
from pilotbdft.pilot.assembly import build_pilot_model


@pytest.fixture(scope="module")
def pilot():
    return build_pilot_model()


@pytest.mark.parametrize("kp", [0.0, 1.25])
def test_sweep_equilibrium_is_the_free_response_end(pilot, kp):
    """Same configuration as 8+ s of free response from the pose (to its own tolerance),
    every rate below the settling tolerance; only the work integrals (what the muscles did
    while settling, which no rate depends on) differ."""
    runner, setting = SweepRunner(pilot), Setting(kp, 0.0, 1.0)
    a0 = np.full(len(pilot.muscles), 0.05)
    x, rate = runner.equilibrium(setting, a0)
    eq = pilot.equations()
    pv = runner.param_vector(setting, a0)
    x_free, rate_free = settle(eq, pv, eq.state_vector(pilot.initial_state(0.0)))
    assert rate < 1e-6 and rate_free < 1e-6
    work = np.zeros(eq.nx, bool)
    for name, sl in eq.state_slices.items():
        work[sl] = name.endswith(".work")
    assert work.sum() == len(pilot.muscles)
    # the free response stops at rates < 1e-6: within 1e-6 x its slowest time constant (< 10 s)
    assert np.max(np.abs(x[~work] - x_free[~work])) < 1e-5
    assert np.all(x[work] == 0.0)   # the operating point solves statics: no work done


def test_sweep_equilibrium_without_muscles_still_settles():
    """The bare stick has no operating point: the free response, as before."""
    pm = build_pilot_model(with_pilot=False)
    runner = SweepRunner(pm)
    x, rate = runner.equilibrium(Setting(pilot=False))
    eq = pm.equations()
    assert (x, rate)[1] < 1e-6
    x_free, _ = settle(eq, runner.param_vector(Setting(pilot=False)),
                       eq.state_vector(pm.initial_state(0.0)))
    np.testing.assert_array_equal(x, x_free)


def test_a_kept_operating_point_is_the_solved_one_or_none(pilot, tmp_path, monkeypatch):
    """Kept between processes: the same bits as a fresh solve; a file cut short, or one
    whose state is no longer an equilibrium, is solved again (and rewritten)."""
    from pilotbdft.analysis.operating import operating_point, stored_operating_point
    monkeypatch.setenv("PILOTBDFT_CACHE_DIR", str(tmp_path))
    p = pilot.equations().param_vector({"a0": np.full(len(pilot.muscles), 0.07), "kp": 0.5})
    fresh = operating_point(pilot, p)
    first = stored_operating_point(pilot, p)
    files = list((tmp_path / "operating").glob("*.npz"))
    assert len(files) == 1
    kept = stored_operating_point(pilot, p)
    for op in (first, kept):
        np.testing.assert_array_equal(op.x, fresh.x)
        np.testing.assert_array_equal(op.p, fresh.p)
        np.testing.assert_array_equal(op.z, fresh.z)
    files[0].write_bytes(files[0].read_bytes()[:200])
    np.testing.assert_array_equal(stored_operating_point(pilot, p).x, fresh.x)
    with np.load(files[0]) as f:
        wrong = {k: f[k] for k in f.files}
    wrong["x"] = wrong["x"] + 1e-3   # the right key, a state that is no equilibrium
    np.savez(files[0], **wrong)
    np.testing.assert_array_equal(stored_operating_point(pilot, p).x, fresh.x)
    other = pilot.equations().param_vector({"a0": np.full(len(pilot.muscles), 0.08), "kp": 0.5})
    assert not np.array_equal(stored_operating_point(pilot, other).x, fresh.x)
    assert len(list((tmp_path / "operating").glob("*.npz"))) == 2


def test_the_jacobian_library_compiled_beside_is_the_one_loaded(tmp_path, monkeypatch):
    """`steady.space`: the Jacobian's native library compiled by `native.beside` (as the
    main job does) is the file a later model object loads, with no symbolic Jacobian built
    and nothing compiled again; it evaluates as CasADi's VM on the symbolic Jacobian; and
    another model's Jacobian gets another key."""
    import casadi as ca
    from pilotbdft.analysis import native
    from pilotbdft.analysis.linear.modal import jacobian_function
    from pilotbdft.analysis.steady import space
    monkeypatch.setenv("PILOTBDFT_CACHE_DIR", str(tmp_path))
    with native.beside(space.native_functions(build_pilot_model(with_pilot=False).equations())):
        pass
    compiled = sorted((tmp_path / "native").glob("*.so"))
    assert [f.name.split("_")[0] for f in compiled] == ["lin", "ode"]

    eq = build_pilot_model(with_pilot=False).equations()
    symbolic = jacobian_function(eq)

    def unbuilt(_):
        raise AssertionError("the symbolic Jacobian was built")
    monkeypatch.setattr(space, "jacobian_function", unbuilt)
    fresh = build_pilot_model(with_pilot=False).equations()
    fn = space.model_jacobian(fresh)
    assert sorted((tmp_path / "native").glob("*.so")) == compiled
    assert isinstance(fn, ca.Function) and fn.name() == "lin"
    rng = np.random.default_rng(3)
    for _ in range(3):
        args = (0.0, rng.uniform(-0.5, 0.5, eq.nx), np.zeros(eq.u.numel()), eq.param_vector(None))
        for got, want in zip(fn(*args), symbolic(*args)):
            np.testing.assert_allclose(np.array(ca.DM(got)), np.array(ca.DM(want)),
                                       rtol=1e-13, atol=1e-13)
    assert space.jacobian_library(eq).key != space.jacobian_library(
        build_pilot_model().equations()).key


def test_a_kept_problem_setup_is_the_derived_one(pilot, tmp_path, monkeypatch):
    """`io.kept` with `steady.setup_cache`'s keys: a second harmonic-balance problem at the
    same point reads its linearisation and its invariant leaf back instead of deriving them
    (the derivations are made to fail), with the same bits, and solves to the same bits;
    another point derives its own."""
    from pilotbdft.analysis.steady import periodic, pin
    monkeypatch.setenv("PILOTBDFT_CACHE_DIR", str(tmp_path))
    runner, setting = SweepRunner(pilot), Setting(0.0, 0.0, 1.0)
    a0 = np.full(len(pilot.muscles), 0.05)
    x, _ = runner.equilibrium(setting, a0)
    pv = runner.param_vector(setting, a0)
    eq, out = pilot.equations(), runner.stick_index

    def problem(x_eq):
        return periodic.PeriodicProblem(eq, x_eq, pv, 1.0, output_index=out)
    first = problem(x)
    assert first.pin.kind == "leaf"
    assert len(list((tmp_path / "steady").glob("*.npz"))) == 2
    for name, module in (("linearize", periodic), ("invariant_leaf", pin)):
        monkeypatch.setattr(module, name, lambda *a, **k: 1 / 0)
    first.eq.__dict__["_memo"].pop("invariant_leaves")   # the leaf kept in this process, forgotten
    again = problem(x)
    np.testing.assert_array_equal(again.A, first.A)
    np.testing.assert_array_equal(again.b, first.b)
    for f in ("states", "eliminated", "kept", "x_ref"):
        np.testing.assert_array_equal(getattr(again.pin.leaf, f), getattr(first.pin.leaf, f))
    a, b = first.solve(2.0), again.solve(2.0)
    np.testing.assert_array_equal(a.theta, b.theta)
    with pytest.raises(ZeroDivisionError):
        problem(x + 1e-9)


def test_the_command_ends_without_teardown_and_leaves_a_closed_store(tmp_path):
    """`pilotbdft bdft` from the command line ends after the exit handlers without the
    interpreter's teardown (`cli._end_now`): its exit code and output arrive, the result
    store was closed (no write-ahead log left beside it) and holds its units, and a rerun
    reads them all."""
    import os
    import sqlite3
    import subprocess
    import sys
    from pathlib import Path
    root = str(Path(__file__).resolve().parents[1])
    cmd = [sys.executable, "-m", "pilotbdft", "bdft", "--a0", "0.05", "--kp", "0", "--alpha", "1",
           "--freqs", "2", "--no-bare", "--out", str(tmp_path / "out")]
    env = {**os.environ, "PYTHONPATH": root}
    run = subprocess.run(cmd, capture_output=True, text=True, cwd=root, env=env, timeout=300)
    assert run.returncode == 0, run.stderr
    assert "Results in" in run.stdout.splitlines()[-1]
    out = tmp_path / "out"
    assert not list(out.glob("results.sqlite-*")), sorted(p.name for p in out.iterdir())
    with sqlite3.connect(out / "results.sqlite") as db:
        kinds = sorted(k for (k,) in db.execute("SELECT kind FROM units"))
    assert kinds == ["bdft", "equilibrium", "exports"]
    again = subprocess.run(cmd, capture_output=True, text=True, cwd=root, env=env, timeout=300)
    assert again.returncode == 0 and again.stdout == run.stdout
