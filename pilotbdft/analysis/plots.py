"""Deprecated location of the figures: they live in ``pilotbdft.plotting`` (one module per
figure, each returning its Figure). Kept as a re-export until the callers move."""
from __future__ import annotations

import matplotlib.pyplot as plt  # noqa: F401  (population's envelope plot still uses it)

from ..plotting import activation_bars, bode, muscle_curves, spectrogram, time_histories
from ..plotting._common import hz_axis as _hz_axis  # noqa: F401

__all__ = ["bode", "spectrogram", "activation_bars", "muscle_curves", "time_histories"]
