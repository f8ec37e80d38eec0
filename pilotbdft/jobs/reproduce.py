"""The reproduce job: the chapter's figure analogs and claims report (analysis.report),
with every optimiser result and every sweep unit committed to the result store in OUT, so
an interrupted run continues where it stopped and a rerun only redraws."""
from __future__ import annotations

from pilotbdft.io.provenance import recorded
from pilotbdft.jobs._base import no_progress, open_store
from pilotbdft.jobs.activations import cached_activations
from pilotbdft.jobs.bdft import sweep_setting

__all__ = ["run_reproduce"]


@recorded("run_reproduce")
def run_reproduce(out, freqs, params=None, log=print, progress=no_progress, claims=True):
    """The chapter's figure analogs and report.md, resumable through the result store.

    Every optimiser result and every sweep unit is committed to the result store in
    `out`, so an interrupted run continues where it stopped and a rerun only redraws.

    Parameters
    ----------
    out : str or Path
        The output folder.
    freqs : array_like
        Excitation frequencies of the sweeps, Hz.
    params : PilotParams, optional
        The pilot data (default: the bundled pilot).
    log : callable
        Called with a line of progress text.
    progress : callable
        Progress-bar factory ``progress(total, desc, unit)`` (default: none).
    claims : bool
        Run the claims study (`jobs.claims`) into OUT/claims, sharing the store, and
        include its verdicts.

    Returns
    -------
    pathlib.Path
        The report (report.md).

    Examples
    --------
    Nine activation optimisations and six sweeps (tens of minutes), so not run here:

    >>> import tempfile
    >>> report = run_reproduce(tempfile.mkdtemp(), [1.0, 2.0], claims=False)  # doctest: +SKIP
    """
    from pilotbdft import plotting
    from pilotbdft.analysis.report import ReportHooks, reproduce
    from pilotbdft.pilot.assembly import build_pilot_model
    from pilotbdft.pilot.params import load_pilot
    params = params if params is not None else load_pilot()
    pm = build_pilot_model(params)
    store = open_store(out)
    hooks = ReportHooks(
        log=log,
        activations=lambda kp, alpha: cached_activations(pm, store, progress, kp=kp, kv=0.0,
                                                         alpha=alpha, method="gradient"),
        sweep=lambda runner, s, a0, bar: sweep_setting(runner, store, s, freqs, a0, progress),
        figures=plotting,
        claims=(lambda: _claims(store.path.parent / "claims", params, log, store, progress))
        if claims else None)
    return reproduce(pm, build_pilot_model(params, with_pilot=False), store.path.parent, freqs,
                     hooks)


def _claims(out, params, log, store, progress):
    """The claims study's Markdown, computed through the shared store."""
    from pilotbdft.jobs.claims import run_claims
    run_claims(out, params=params, log=log, store=store, progress=progress)
    return (out / "claims.md").read_text()
