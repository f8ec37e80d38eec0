"""Muscle activations a0 for a setting, by one of three policies:

* fixed: one value for every muscle, or one per muscle (a comma list);
* file: a JSON or CSV file; muscle names in it are matched to the model's, not taken by
  row position (a CSV needs a `muscle` column; JSON may be a list, {"a0": [...],
  "labels": [...]} as `optimize` writes, or {muscle: value});
* optimised: eq. (59) minimised by the optimiser, committed to the result store under a
  hash of the model, the setting, the method and the source of the code.
"""
from __future__ import annotations

import csv
import dataclasses
import functools
import io
import json
import os
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pilotbdft.analysis import interrupt
from pilotbdft._code import source_hash
from pilotbdft.io.store import Store, inputs_hash
from pilotbdft.jobs._base import JobError, model_identity, no_progress, open_store

__all__ = ["DEFAULT_A0", "FIXED_A0", "Activations", "parse_a0", "read_a0_file", "activations", "cached_activations",
           "prefetch_activations", "prefetch", "pending"]


@dataclass(frozen=True)
class Activations:
    """How the muscle activations a0 of each setting are found.

    Parameters
    ----------
    a0 : None, float, sequence of float or str
        None: optimised by eq. (59) per setting and kept in a result store; else fixed:
        one value for every muscle, one per muscle, a comma list, or a JSON/CSV file
        (`parse_a0`).
    method : {"gradient", "nelder-mead"}
        The optimiser, when a0 is optimised.
    cache : str or Path, optional
        Folder whose result store keeps optimised a0 (default: the job's output folder).

    Examples
    --------
    >>> Activations(a0=0.05).method
    'gradient'
    """
    a0: object = None
    method: str = "gradient"
    cache: object = None

    def store(self, default) -> Store:
        """The result store that keeps optimised a0: that of `cache`, else `default` (a
        Store, or a folder whose store is opened)."""
        if self.cache:
            return open_store(self.cache, "--cache")
        return default if isinstance(default, Store) else open_store(default)

    def resolve(self, pm, store, setting, progress=None):
        """(a0, OptimResult or None) of `setting` for model `pm`; optimised ones through
        `self.store(store)`, opened only then (fixed a0 leave no result store behind)."""
        if parse_a0(self.a0, pm.muscle_labels) is None:
            store = self.store(store)
        return activations(pm, self.a0, store, setting.kp, setting.kv, setting.alpha,
                           self.method, progress or no_progress)


# assumption: a light, uniform co-contraction of every muscle, the activation of the jobs
# that hold a0 fixed unless told otherwise (simulate, sensitivity, fit, the MJCF export);
# the jobs that optimise a0 by eq. (59) by default do not use it
DEFAULT_A0 = 0.05
FIXED_A0 = Activations(a0=DEFAULT_A0)


def _checked(vals, labels, origin):
    n = len(labels)
    vals = [float(v) for v in vals]
    if len(vals) == 1 and n > 1:
        vals = vals * n
    if len(vals) != n:
        raise JobError(f"{origin}: need {n} activations (or one for all), got {len(vals)}")
    bad = [v for v in vals if not (np.isfinite(v) and 0 <= v <= 1)]
    if bad:
        raise JobError(f"{origin}: activations must lie in [0, 1], got {bad[0]:g}")
    return np.asarray(vals, float)


def _by_name(pairs, labels, origin):
    given = dict(pairs)
    unknown = [k for k in given if k not in labels]
    missing = [k for k in labels if k not in given]
    if unknown or missing:
        parts = ([f"unknown muscle(s) {', '.join(unknown[:4])}"] if unknown else []) + \
                ([f"missing {', '.join(missing[:4])}"] if missing else [])
        raise JobError(f"{origin}: {'; '.join(parts)} (the model's muscles: {', '.join(labels)})")
    return [given[k] for k in labels]


def read_a0_file(path, labels) -> np.ndarray:
    """Activations from a JSON or CSV file, checked against the model's muscle labels."""
    path, origin = Path(path), f"--a0 {path}"
    if path.is_dir():
        raise JobError(f"{origin}: is a folder, expected a JSON or CSV file")
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError:
        raise JobError(f"{origin}: not a UTF-8 text file") from None
    except OSError as exc:
        raise JobError(f"{origin}: cannot read ({exc.strerror or exc})") from None
    try:
        if path.suffix.lower() == ".json":
            data = json.loads(text)
            if isinstance(data, dict) and "a0" in data:
                vals = data["a0"]
                if data.get("labels") is not None:
                    vals = _by_name(zip(data["labels"], vals), labels, origin)
            elif isinstance(data, dict):
                vals = _by_name(data.items(), labels, origin)
            else:
                vals = data
            if not isinstance(vals, list):
                raise TypeError("expected a list of numbers")
        else:
            rows = list(csv.DictReader(io.StringIO(text)))
            cols = set(rows[0]) if rows else set()
            if "a0" not in cols or "muscle" not in cols:
                raise JobError(f"{origin}: a CSV needs columns 'muscle' and 'a0' "
                               f"(has {', '.join(sorted(c for c in cols if c)) or 'none'})")
            vals = _by_name(((r["muscle"].strip(), r["a0"]) for r in rows), labels, origin)
        return _checked(vals, labels, origin)
    except (ValueError, TypeError, KeyError, json.JSONDecodeError) as exc:
        if isinstance(exc, JobError):
            raise
        raise JobError(f"{origin}: cannot read activations ({exc})") from None


def parse_a0(spec, labels):
    """a0 from a value, a comma list or a file path; None for no spec (optimise)."""
    if spec is None or (isinstance(spec, str) and not spec.strip()):
        return None
    if not isinstance(spec, str):
        return _checked(np.atleast_1d(spec), labels, "a0")
    if Path(spec).exists():
        return read_a0_file(spec, labels)
    try:
        vals = [float(v) for v in spec.split(",") if v.strip()]
    except ValueError:
        raise JobError(f"--a0 {spec}: no such file, and not a number or a comma list") from None
    return _checked(vals, labels, "--a0")


def _key(pm, settings):
    """Settings completed with the optimiser's defaults, so equal runs share one key."""
    from pilotbdft.analysis.activations.optimize import optimizer_settings
    # numbers by value: kp=1 and kp=1.0 are one setting (bools stay flags)
    settings = {k: float(v) if isinstance(v, int) and not isinstance(v, bool) else v
                for k, v in optimizer_settings(**settings).items()}
    return inputs_hash(kind="a0", model=model_identity(pm), settings=settings,
                       code=source_hash(__name__))


def _optimise(pm, settings, slot, bar):
    from pilotbdft.analysis.activations.optimize import optimize_activations

    def on_eval(i, J):
        interrupt.check()
        bar.update(1)
        bar.set_postfix(J=f"{J:.4g}")
    res = optimize_activations(pm, callback=on_eval, slot=slot, **settings)
    if not np.all(np.isfinite(res.a0)) or not np.isfinite(res.J):
        raise JobError(f"the optimiser found no finite activations for {_label(settings)} "
                       f"(J = {res.J})")
    return res


def _label(settings):
    return f"kp={settings.get('kp', 0):g} alpha={settings.get('alpha', 1):g}"


def prefetch_activations(pm, store, many, progress=no_progress, workers=None, side=None,
                         then=None):
    """Optimised a0 for several settings (a list of optimize_activations keyword dicts):
    those not in the store are optimised at the same time, one thread per setting up to
    the number of cores (each optimisation is independent and its result does not depend
    on its companions: every thread evaluates its own copy of the CasADi functions, all
    built beforehand in this thread), and each is committed as soon as it is finished.
    `side()`: work that needs no a0 (the bare stick's sweep), run on a thread of its own
    beside the first optimisations, holding the graph-building lock (`GRAPH_LOCK`), so
    that it uses the cores the shorter optimisation leaves idle; at once if nothing is to
    be optimised. `then(i, result)`: work on setting i once its a0 is found and committed
    (its sweep), on the thread that found it, holding the same lock, while the others are
    still optimised. Returns the OptimResults in the order given. Ctrl-C is honoured between
    evaluations."""
    from pilotbdft.analysis.activations.optimize import GRAPH_LOCK, OptimResult, prepare
    keys = [_key(pm, s) for s in many]
    out, todo = {}, []
    for i, k in enumerate(keys):
        hit = store.get(k)
        if hit is not None:
            out[i] = OptimResult(**hit.record)
        elif k not in [keys[j] for j in todo]:
            todo.append(i)
    if side is not None and not todo:
        side()
    workers = max(1, min(len(todo), workers or os.cpu_count() or 1))
    for group in (todo[j:j + workers] for j in range(0, len(todo), workers)):
        for slot, i in enumerate(group):
            prepare(pm, slots=(slot,), **many[i])
        bars = [progress(None, f"a0 {_label(many[i])}", "eval") for i in group]
        try:
            with ThreadPoolExecutor(len(group) + (side is not None)) as pool:
                futures = {pool.submit(_optimise_then, pm, many[i], slot, bars[slot],
                                       functools.partial(_commit, store, keys[i]),
                                       then and functools.partial(then, i), GRAPH_LOCK): i
                           for slot, i in enumerate(group)}
                if side is not None:   # CasADi graphs are not built on two threads at once
                    futures[pool.submit(_locked, GRAPH_LOCK, side)] = None
                    side = None
                for fut in as_completed(futures):
                    i = futures[fut]
                    res = fut.result()
                    if i is not None:
                        out[i] = res
        finally:
            for bar in bars:
                bar.close()
    return [out[i] if i in out else out[keys.index(keys[i])] for i in range(len(many))]


def _locked(lock, fn):
    with lock:
        return fn()


def _commit(store, key, res):
    store.put(key, dataclasses.asdict(res), kind="a0")


def _optimise_then(pm, settings, slot, bar, commit, then, lock):
    """_optimise, commit the result, then `then(result)` holding `lock`."""
    res = _optimise(pm, settings, slot, bar)
    commit(res)
    if then is not None:
        _locked(lock, lambda: then(res))
    return res


def cached_activations(pm, store, progress=no_progress, **settings):
    """Optimised a0 for a setting (optimize_activations keywords), from the store when
    already computed; committed to it otherwise. Ctrl-C is honoured between evaluations."""
    return prefetch_activations(pm, store, [settings], progress)[0]


def prefetch(pm, a0_store, a0, gains, method="gradient", progress=no_progress, side=None,
             then=None):
    """Optimise the activations of every (kp, kv, alpha) in `gains` at once (in parallel,
    `prefetch_activations`, with `side()` beside them and `then(i, result)` as each is
    found) when a0 is to be optimised; else only run `side()`."""
    if pm.muscles and parse_a0(a0, pm.muscle_labels) is None:
        prefetch_activations(pm, a0_store, [dict(kp=kp, kv=kv, alpha=alpha, method=method)
                                            for kp, kv, alpha in gains], progress, side=side,
                             then=then)
    elif side is not None:
        side()


def pending(pm, a0_store, a0, gains, method="gradient") -> list:
    """The (kp, kv, alpha) of `gains` whose activations `prefetch` would optimise (a0 to
    be optimised, and not in the store)."""
    if not pm.muscles or parse_a0(a0, pm.muscle_labels) is not None:
        return []
    return [g for g in gains if a0_store.get(_key(pm, dict(kp=g[0], kv=g[1], alpha=g[2],
                                                           method=method))) is None]


def activations(pm, spec, store, kp, kv, alpha, method="gradient", progress=no_progress):
    """(a0, OptimResult or None) by the policy of `spec` (see the module docstring)."""
    fixed = parse_a0(spec, pm.muscle_labels)
    if fixed is not None:
        return fixed, None
    res = cached_activations(pm, store, progress, kp=kp, kv=kv, alpha=alpha, method=method)
    return np.asarray(res.a0, float), res
