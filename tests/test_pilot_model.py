"""The assembled pilot model: the modes the singular perturbation adds."""
import pytest

from pilotbdft.analysis.linear.modal import spurious_modes
from pilotbdft.pilot.assembly import build_pilot_model
from pilotbdft.pilot.params import load_pilot


@pytest.fixture(scope="module")
def passive():
    return build_pilot_model(muscles=False)


def test_spurious_modes_far_above_bdft_band(passive):
    """The stiff pivot C + R adds modes; the default ones lie above 10 x 8 Hz."""
    f, z = spurious_modes(passive)
    assert f.size >= 1
    assert f.min() > 80.0, f


def test_spurious_modes_scale_with_pivot_stiffness():
    """Pivot-mode frequency ~ sqrt(k): 100 x the stiffness gives ~10 x the frequency."""
    lo = load_pilot(overrides={"stick": {"pivot_stiffness": 1e5, "pivot_damping": 590.0}})
    hi = load_pilot(overrides={"stick": {"pivot_stiffness": 1e7, "pivot_damping": 5900.0}})
    f_lo, _ = spurious_modes(build_pilot_model(lo, muscles=False))
    f_hi, _ = spurious_modes(build_pilot_model(hi, muscles=False))
    ratio = f_hi.max() / f_lo.max()
    assert 7.0 < ratio < 13.0, (f_lo, f_hi)


def test_literal_reflex_input_reads_normalised_length():
    """reflex_input="length" takes eq. (57) literally: at the reference posture x = 1, so
    a = clip(a0 + kp); the default (stretch) gives a = a0 there."""
    import numpy as np
    from pilotbdft.bondgraph import simulate
    for mode, expect in (("length", lambda a0, kp: np.clip(a0 + kp, 0, 1)),
                         ("stretch", lambda a0, kp: a0)):
        pm = build_pilot_model(reflex_input=mode)
        eq = pm.equations()
        a0 = np.linspace(0.0, 0.9, len(pm.muscles))
        ds = simulate(eq, t_grid=[0.0, 1e-6], x0=pm.initial_state(0.0),
                      params={"a0": a0, "kp": 0.3}, outputs=["*.a"])
        got = np.array([ds[f"{mu['name']}.a"].values[0] for mu in pm.muscles])
        np.testing.assert_allclose(got, expect(a0, 0.3), atol=1e-9)
