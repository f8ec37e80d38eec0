"""The reproduce job: the chapter's figure analogs and claims report (analysis.report),
with every optimiser result and every sweep unit committed to the result store in OUT, so
an interrupted run continues where it stopped and a rerun only redraws."""
from __future__ import annotations

from ._base import no_progress, open_store
from .activations import cached_activations
from .bdft import sweep_setting

__all__ = ["run_reproduce"]


def run_reproduce(out, freqs, params=None, log=print, progress=no_progress, claims=True):
    """Write the figures and report.md in `out`; returns the report's path. `claims`: run
    the claims study (jobs.claims) into OUT/claims, sharing the store, and include it."""
    from .. import plotting
    from ..analysis.report import reproduce
    from ..pilot.assembly import build_pilot_model
    from ..pilot.params import load_pilot
    params = params if params is not None else load_pilot()
    pm = build_pilot_model(params)
    store = open_store(out)
    return reproduce(
        pm, build_pilot_model(params, with_pilot=False), store.path.parent, freqs, log,
        activations=lambda kp, alpha: cached_activations(pm, store, progress, kp=kp, kv=0.0,
                                                         alpha=alpha, method="gradient"),
        sweep=lambda runner, s, a0, bar: sweep_setting(runner, store, s, freqs, a0, progress),
        figures=plotting,
        claims=(lambda: _claims(store.path.parent / "claims", params, log, store, progress))
        if claims else None)


def _claims(out, params, log, store, progress):
    """The claims study's Markdown, computed through the shared store."""
    from .claims import run_claims
    run_claims(out, params=params, log=log, store=store, progress=progress)
    return (out / "claims.md").read_text()
