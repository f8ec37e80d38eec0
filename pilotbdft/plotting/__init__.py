"""Figures, one module per figure. Each function returns a ``matplotlib.figure.Figure``,
draws into ``ax=`` (or ``axes=``) when given, and saves to ``path`` when given.

Nothing here selects a matplotlib backend: figures are built as ``Figure`` objects (no
pyplot state), so importing this package leaves notebooks' inline plotting alone, and
saving a file needs no display.
"""
from .activations import activation_bars
from .bode import bode
from .curves import muscle_curves
from .describing import balance_gearing
from .envelope import envelope_figure
from .population_margins import population_margins
from .rpc import loop_bode, margin_map, nyquist, seat_height_margins
from .spectrogram import spectrogram
from .time_histories import time_histories
from .tornado import tornado

__all__ = ["bode", "spectrogram", "activation_bars", "muscle_curves", "time_histories",
           "nyquist", "loop_bode", "seat_height_margins", "envelope_figure",
           "tornado", "margin_map", "population_margins", "balance_gearing"]
