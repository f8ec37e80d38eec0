"""Each extension point is one new registration in one module, and works end to end
through the command line: a muscle law, an excitation axis, an output format
(docs/layout.md). The toys are registered here, in this test module, and nowhere else."""
import csv

import numpy as np
import pytest

from pilotbdft.vehicle.excitation import Axis, _AXES, register_axis
from pilotbdft.cli import main
from pilotbdft.io import writers
from pilotbdft.physiology import MuscleLaw, register_law
from pilotbdft.physiology.laws import _LAWS


@pytest.fixture
def toys():
    """A law with flat active curves and no passive force, a diagonal axis, a writer."""
    register_law(MuscleLaw("toy_flat", lambda x: 1 + 0 * x, lambda v: 1 + 0 * v,
                           lambda x: 0 * x, "test: f1 = f2 = 1, f3 = 0"))
    register_axis(Axis("toy_diagonal", (0.0, 1.0, 1.0), "Diagonal"))
    writers.register_writer(writers.Writer(
        "toy", ".toy", lambda ds, path: path.write_text(
            ";".join(f"{g:.9g}" for g in ds["gain"].values.ravel())), "gains, semicolons"))
    yield
    _LAWS.pop("toy_flat")
    _AXES.pop("toy_diagonal")
    writers._WRITERS.pop(".toy")


def _gains(folder):
    with (folder / "bdft.csv").open() as fh:
        return {float(r["frequency_hz"]): float(r["gain_rad_per_mps2"]) for r in csv.DictReader(fh)}


def test_a_muscle_law_reaches_the_model(toys):
    """At rest (v = 0) the toy law's tension is f0 * a0 exactly (f1 = f2 = 1, f3 = 0)."""
    from pilotbdft.bondgraph import simulate
    from pilotbdft.pilot.assembly import build_pilot_model
    pm = build_pilot_model(muscle_law="toy_flat")
    eq = pm.equations()
    a0 = np.full(len(pm.muscles), 0.05)
    ds = simulate(eq, 1e-6, n_out=2, x0=pm.initial_state(0.0), params={"a0": a0},
                  outputs=[f"{m['name']}.tension" for m in pm.muscles])
    tension = [float(ds[f"{m['name']}.tension"].values.ravel()[0]) for m in pm.muscles]
    np.testing.assert_allclose(tension, [0.05 * m["muscle"].f0 for m in pm.muscles], rtol=1e-9)


def test_law_and_writer_end_to_end_through_the_cli(toys, tmp_path):
    common = ["bdft", "--a0", "0.05", "--kp", "0", "--alpha", "1", "--freqs", "2", "--no-bare"]
    assert main(common + ["--out", str(tmp_path / "chapter")]) == 0
    assert main(common + ["--muscle-law", "toy_flat", "--export", str(tmp_path / "g.toy"),
                          "--out", str(tmp_path / "toy")]) == 0
    toy, chapter = _gains(tmp_path / "toy")[2.0], _gains(tmp_path / "chapter")[2.0]
    assert np.isfinite(toy) and abs(toy / chapter - 1) > 1e-3   # the law changed the arm
    assert float((tmp_path / "g.toy").read_text()) == pytest.approx(toy, rel=1e-8)


def test_an_axis_end_to_end_through_the_cli(toys, tmp_path):
    """Superposition: at small amplitude the response to the diagonal (0, 1, 1)/sqrt(2)
    is (G_vertical + G_lateral)/sqrt(2) of the linearised model."""
    from pilotbdft.analysis.linear.modal import linear_bdft
    from pilotbdft.analysis.steady.sweep import Setting, SweepRunner
    from pilotbdft.pilot.assembly import build_pilot_model
    a = 0.01
    assert main(["bdft", "--a0", "0.05", "--kp", "0", "--alpha", "1", "--freqs", "2",
                 "--no-bare", "--amplitude", str(a), "--axis", "toy_diagonal",
                 "--out", str(tmp_path / "d")]) == 0
    runner = SweepRunner(build_pilot_model())
    s = Setting(0.0, 0.0, 1.0, a)
    a0 = np.full(len(runner.pm.muscles), 0.05)
    x_eq, _ = runner.equilibrium(s, a0)
    pv = runner.param_vector(s, a0)
    G = {ax: (lambda g, p: g * np.exp(1j * np.radians(p)))(*linear_bdft(runner.eq, x_eq, pv, [2.0], ax))
         for ax in ("vertical", "lateral")}
    expected = abs((G["vertical"] + G["lateral"]) / np.sqrt(2))[0]
    assert _gains(tmp_path / "d")[2.0] == pytest.approx(expected, rel=2e-3)
