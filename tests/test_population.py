"""Population sampling: factors are applied to the data, and the envelope brackets."""
import numpy as np

from pilotbdft.analysis.population import Spread, population_bdft, sample_pilots
from pilotbdft.analysis.sweep import Setting
from pilotbdft.pilot.params import load_pilot


def test_sampled_overrides_scale_the_data():
    base = load_pilot()
    (ov, fac), = sample_pilots(base, 1, seed=3)
    p = load_pilot(overrides=ov)
    fm, fs = fac["mass_factor"], fac["strength_factor"]
    assert p.bodies["humerus"].mass == np.float64(base.bodies["humerus"].mass * fm)
    np.testing.assert_allclose(p.bodies["forearm"].inertia, base.bodies["forearm"].inertia * fm, rtol=1e-12)
    np.testing.assert_allclose([m.f0 for m in p.muscles], [m.f0 * fs for m in base.muscles], rtol=1e-12)
    for j in base.joints:
        np.testing.assert_allclose(p.joints[j].stiffness,
                                   base.joints[j].stiffness * fac[f"{j}_stiffness_factor"], rtol=1e-12)


def test_zero_spread_population_equals_the_default_pilot():
    """With no scatter every pilot is the default pilot: identical BDFT rows."""
    base = load_pilot()
    ds = population_bdft(base, 2, Setting(0.5, 0.0, 1.0), [1.5, 3.0], a0=[0.05] * 16,
                         spread=Spread(0.0, 0.0, 0.0), workers=1)
    g = ds["gain"].values
    np.testing.assert_allclose(g[0], g[1], rtol=1e-10)
    assert np.all(g > 0) and ds["converged"].values.all()
