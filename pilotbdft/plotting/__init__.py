"""Figures, one module per figure. Each function returns a ``matplotlib.figure.Figure``,
draws into ``ax=`` (or ``axes=``) when given, and saves to ``path`` when given.

Nothing here selects a matplotlib backend: figures are built as ``Figure`` objects (no
pyplot state), so importing this package leaves notebooks' inline plotting alone, and
saving a file needs no display.
"""
from pilotbdft.plotting.activations import activation_bars
from pilotbdft.plotting.bode import bode
from pilotbdft.plotting.curves import muscle_curves
from pilotbdft.plotting.describing import balance_gearing
from pilotbdft.plotting.envelope import envelope_figure
from pilotbdft.plotting.population_margins import population_margins
from pilotbdft.plotting.rpc import loop_bode, margin_map, nyquist, seat_height_margins
from pilotbdft.plotting.spectrogram import spectrogram
from pilotbdft.plotting.time_histories import time_histories
from pilotbdft.plotting.tornado import tornado

__all__ = ["bode", "spectrogram", "activation_bars", "muscle_curves", "time_histories",
           "nyquist", "loop_bode", "seat_height_margins", "envelope_figure",
           "tornado", "margin_map", "population_margins", "balance_gearing"]
