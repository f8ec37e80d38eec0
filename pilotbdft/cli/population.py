"""BDFT envelopes over a sampled pilot population (ANSUR II anthropometry + scatter), on Dask,
into a resumable Zarr store; bands, Sobol indices and the pilots who feed through most."""
from __future__ import annotations

import sys
from pathlib import Path

from pilotbdft.cli._common import (command, UserError, floats, freqs_of, interrupt_line,
                                   load_params, model_opt, progress)
from pilotbdft.cli._cost import population_estimate, yes_opt
from pilotbdft.cli._sample_options import sample_of, sample_opts, strength_law_of
from pilotbdft.io.files import atomic_path


def _inputs(args):
    """Validated sample, settings, frequencies and a0 from the options; the cost estimate
    (refused past the budget unless --yes) before the sample is drawn."""
    from pilotbdft.analysis.steady.sweep import Setting
    if args.n < 1:
        raise UserError(f"--n must be >= 1, got {args.n}")
    if args.workers is not None and args.workers < 1:
        raise UserError(f"--workers must be >= 1, got {args.workers}")
    if args.batch is not None and args.batch < 1:
        raise UserError(f"--batch must be >= 1, got {args.batch}")
    try:
        settings = [Setting(kp, args.kv, alpha) for kp in floats(args.kp, "kp")
                    for alpha in floats(args.alpha, "alpha")]
        for s in settings:
            s.check()
    except ValueError as exc:
        raise UserError(f"population: {exc}") from None
    a0 = None
    if args.a0:
        a0 = floats(args.a0, "a0")
        if not all(0 <= v <= 1 for v in a0):
            raise UserError("--a0: activations must lie in [0, 1]")
        if len(a0) == 1:  # one value for every muscle
            a0 = a0 * len(load_params(args).enabled_muscles)
    freqs = freqs_of(args)
    sample_of(args, 1)   # the sample's options checked on one pilot (cheap), then the cost
    population_estimate(args, len(settings), len(freqs))   # refused past the budget
    return sample_of(args, args.n), settings, freqs, a0


def _csv(frame, path):
    """A table written whole or not at all (io.files.atomic_path)."""
    with atomic_path(path) as tmp:
        frame.to_csv(tmp)


def _report(store, out: Path):
    """Envelope, sensitivity and top-pilot files; one summary line per setting."""
    from pilotbdft.analysis.population.envelopes import STATUS, envelope, sensitivity, top_feedthrough
    from pilotbdft.plotting.envelope import envelope_figure
    from pilotbdft.io.netcdf import write_netcdf
    write_netcdf(envelope(store), out / "envelope.nc")
    sens = sensitivity(store)
    _csv(sens.to_dataframe(), out / "sensitivity.csv")
    status = store["status"].values
    for si in range(store.sizes["setting"]):
        with atomic_path(out / f"envelope_setting{si}.png") as tmp:
            envelope_figure(store, tmp, setting=si)
        top, rho = top_feedthrough(store, si)
        _csv(top, out / f"top_feedthrough_setting{si}.csv")
        _csv(rho, out / f"rank_correlation_setting{si}.csv")
        ok = int((status[:, si] == STATUS["ok"]).sum())
        first = rho.abs().idxmax() if rho.notna().any() else "n/a"
        print(f"setting {si} (kp={float(store['setting_kp'][si]):g}, alpha={float(store['setting_alpha'][si]):g}): "
              f"{ok}/{status.shape[0]} pilots finished; peak gain most rank-correlated with {first}")
    bad = [(int(p), str(store["message"].values[p, s])) for p, s in zip(*((status != STATUS["ok"]).nonzero()))]
    for p, msg in bad[:10]:
        print(f"  pilot {p}: {msg}", file=sys.stderr)


def run(args):
    """`pilotbdft population`: sample, run (or resume) the job, write the reports."""
    from pilotbdft.jobs._base import BasePilot
    from pilotbdft.jobs.population import Execution, StoreMismatch, population_job
    sample, settings, freqs, a0 = _inputs(args)
    out = Path(args.out)
    run = Execution(workers=args.workers, scheduler=args.scheduler, batch=args.batch,
                    shared_model=not args.per_pilot_model, progress=progress)
    try:
        store = population_job(sample, settings, freqs, out, a0=a0,
                               base=BasePilot(load_params(args), strength_law_of(args)),
                               execution=run)
        _report(store, out)
    except (StoreMismatch, ValueError, OSError) as exc:
        raise UserError(f"population: {exc}") from None
    except KeyboardInterrupt:
        print(f"pilotbdft: {interrupt_line(out / 'population.zarr', what='pilot')}", file=sys.stderr)
        return 130
    print(f"store {out / 'population.zarr'} (xarray.open_zarr), envelope_setting*.png, "
          f"envelope.nc, sensitivity.csv, top_feedthrough_setting*.csv in {out}/")
    return 0


def register(sub):
    """Add this command's parser."""
    po = command(sub, "population", run, "BDFT envelope over a sampled pilot population "
                 "(ANSUR II stature/mass, Dask, resumable Zarr store)", model_opt)
    po.add_argument("--n", type=int, default=10, help="number of pilots")
    po.add_argument("--kp", default="0.5", help="reflex gain(s), comma list: one setting each")
    po.add_argument("--alpha", default="1.0", help="joint stiffness factor(s), comma list")
    po.add_argument("--kv", type=float, default=0.0, help="reflex gain on lengthening speed")
    po.add_argument("--freqs", default="0.8:8:12", help="frequencies [Hz]: lo:hi:n (log-spaced) or a list")
    po.add_argument("--a0", help="fixed activations for every pilot (default: optimise each, "
                    "eq. 59, on the shared model)")
    sample_opts(po)
    po.add_argument("--workers", type=int, help="LocalCluster worker processes (default: one per core)")
    po.add_argument("--scheduler", help="Dask scheduler address, or 'inline' (no Dask)")
    po.add_argument("--batch", type=int, help="pilots per Dask task (default: about four tasks "
                    "per worker, at most 16)")
    po.add_argument("--per-pilot-model", action="store_true",
                    help="build and compile one model per pilot, for its a0 and its sweep "
                    "(default: one shared symbolic model)")
    po.add_argument("--out", default="results/population", help="output folder (the store, figures, tables)")
    yes_opt(po)
