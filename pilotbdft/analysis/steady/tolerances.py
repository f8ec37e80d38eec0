"""The harmonic-balance solver's default tolerances, apart from the solver: the sweep's
store keys name them, and a rerun whose units are all stored then imports neither the
solver nor SciPy (about 0.2 s of its 1.1 s, measured 2026-12-15)."""

__all__ = ["ALIAS_TOL", "HARMONIC_TOL", "HB_TOL", "MAX_OVERSAMPLE", "PIN_DECAY"]

# The harmonic-balance residual tolerance (relative): see HarmonicBalanceOptions for the
# measurement behind it (<= 0.3 % of the accuracy goal at 1 and 5 m/s^2 on the pilot).
HB_TOL = 1e-6
# The share of the first harmonic that the top harmonics solved for must stay below
# (`periodic_samples.harmonic_tail`); see HarmonicBalanceOptions.
HARMONIC_TOL = 1e-4
# The rates are sampled at M times the N instants of the solved harmonics, M doubling up
# to MAX_OVERSAMPLE while a step at 2 M would move the output's first harmonic by more
# than ALIAS_TOL of it (`PeriodicProblem.aliasing`): docs/periodic.md, "fourth session".
ALIAS_TOL = 1e-5
MAX_OVERSAMPLE = 16

# For models whose invariants are not all of kinematic form (the drift pin), the conserved
# quantities are taken after a march over which the slowest mode decays by this factor: on
# the pilot with the drift pin, the accuracy goal (1e-4 in gain, 0.01 deg) needed it at
# 5 m/s^2 (1.4e-5 and 2.4e-3 deg with it, 2.2e-3 and 0.32 deg without). The leaf pin ignores it.
PIN_DECAY = 1e-2
