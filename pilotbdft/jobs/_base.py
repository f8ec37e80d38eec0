"""Plumbing every job shares: the option objects of their signatures (`Outputs`,
`BasePilot`, the chapter's settings; `Activations` is in `jobs.activations`), the output folder, its result store, the
model's identity for unit keys, the memory budget, and a no-op progress bar."""
from __future__ import annotations

import dataclasses
import os
import re
import tempfile
from dataclasses import dataclass
from pathlib import Path

from pilotbdft._code import source_hash
from pilotbdft.analysis.steady.sweep import Setting
from pilotbdft.io.store import STORE_NAME, Store, file_digest, inputs_hash

__all__ = ["JobError", "Outputs", "BasePilot", "PILOT_SETTINGS", "BARE_STICK",
           "output_dir", "open_store", "model_identity", "check_memory", "memory_budget",
           "no_progress", "GiB"]

GiB = 1 << 30
# the chapter's (kp, alpha) pairs of Fig. 3-17, and the stick without the pilot
PILOT_SETTINGS = (Setting(0.5, 0.0, 1.0), Setting(1.25, 0.0, 5.0))
BARE_STICK = Setting(0.0, 0.0, 1.0, 1.0, False)


class JobError(ValueError):
    """A job cannot run as asked (bad input, unusable folder, beyond the memory budget):
    the message is one line for the user."""


@dataclass(frozen=True)
class Outputs:
    """Where a job writes, and what besides its own files.

    Parameters
    ----------
    folder : str or Path
        The output folder (its results.sqlite keeps the finished units).
    exports : sequence of str or Path
        Further files the combined result is written to, format by suffix (`io.writers`).
    plots : bool
        Draw the job's figures (PNG).
    model_name : str, optional
        The model's name in the result files (default: the job's own, e.g. "default").

    Examples
    --------
    >>> Outputs.of("results").plots
    True
    """
    folder: object = "results"
    exports: tuple = ()
    plots: bool = True
    model_name: str | None = None

    @classmethod
    def of(cls, out) -> "Outputs | None":
        """`out` as Outputs: a folder becomes Outputs(folder); None and Outputs stay."""
        return out if out is None or isinstance(out, Outputs) else cls(out)


@dataclass(frozen=True)
class BasePilot:
    """The pilot a sampled population is scaled from.

    Parameters
    ----------
    params : PilotParams, str or Path, optional
        The base pilot: its data (input data and overrides are used), a model file
        (any format `io.load_model` reads), or None for the bundled pilot.
    strength_law : {"mass^(2/3)", "volume"}
        Muscle strength f0 scaling with body size (`pilot.scaling`).

    Examples
    --------
    >>> BasePilot().strength_law
    'mass^(2/3)'
    """
    params: object = None
    strength_law: str = "mass^(2/3)"

    def load(self):
        """The base pilot's PilotParams."""
        from pilotbdft.io import load_model
        from pilotbdft.pilot.params import PilotParams
        return self.params if isinstance(self.params, PilotParams) else load_model(self.params)


def output_dir(path, option="--out") -> Path:
    """The output folder, created if needed; refused (before any work) if it is a file
    or not writable."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise JobError(f"{option} {path}: is a file, not a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=path, prefix=".write-test-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise JobError(f"{option} {path}: cannot write there ({exc.strerror or exc})") from None
    _remove_orphans(path)
    return path


_PART = re.compile(r"^\..+\.(\d+)\.[^.]+\.part(\.[^.]+)?$")


def _remove_orphans(folder):
    """Delete temporary exports left by a process that was killed (SIGKILL cannot clean
    up); those of a live process, e.g. a second run into this folder, are left alone."""
    for p in folder.glob(".*.part*"):
        m = _PART.match(p.name)
        if not m:
            continue
        try:
            os.kill(int(m.group(1)), 0)
        except ProcessLookupError:
            p.unlink(missing_ok=True)
        except (PermissionError, OverflowError):
            pass


def open_store(folder, option="--out") -> Store:
    """The result store of a folder (a file path ending in .sqlite is used as it is)."""
    folder = Path(folder)
    if folder.suffix == ".sqlite":
        output_dir(folder.parent, option)
        return Store(folder)
    return Store(output_dir(folder, option) / STORE_NAME)


def model_identity(pm) -> str:
    """Hash of everything about a built model that can change a number: the data file's
    bytes, the resolved values (overrides, deltoid), the build options, pilot or bare, and
    the source of the code that builds it."""
    params = pm.params
    values = {k: v for k, v in params.to_dict().items() if k not in ("path",)}
    path = getattr(params, "path", None)
    digest = file_digest(path) if path and Path(path).is_file() else None
    return inputs_hash(file=digest, values=values, options=dataclasses.asdict(pm.options),
                       pilot=bool(getattr(pm, "with_pilot", True)),
                       soft_pivot=bool(getattr(pm, "soft_pivot", True)),
                       code=source_hash("pilotbdft.pilot.assembly"))


def memory_budget() -> int:
    """Bytes a job may use: PILOTBDFT_MEMORY_GB if set, else half the physical memory,
    at most 4 GiB (the machine is shared)."""
    env = os.environ.get("PILOTBDFT_MEMORY_GB")
    if env:
        return int(float(env) * GiB)
    try:
        total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        total = 8 * GiB
    return int(min(4 * GiB, total / 2))


def check_memory(estimate: int, what: str, hint: str):
    """Refuse work whose estimated memory exceeds the budget, before it starts."""
    budget = memory_budget()
    if estimate > budget:
        raise JobError(f"{what} would need about {estimate / GiB:.1f} GiB, beyond the "
                       f"{budget / GiB:.1f} GiB budget (PILOTBDFT_MEMORY_GB); {hint}")


class _NoBar:
    def update(self, n=1):
        pass

    def set_postfix(self, **kw):
        pass

    def close(self):
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def no_progress(total=None, desc="", unit=""):
    """A progress-bar factory that shows nothing (the default for library calls)."""
    return _NoBar()
