"""Cost of the result store against the work it protects, measured in one process.

Times (medians) of: committing one BDFT unit (fit row + 129-value spectrum, one SQLite
transaction with a full sync), reading it back, and computing one bare-stick frequency
(the cheapest unit there is). Prints the ratios store / compute.

    python benchmarks/store_overhead.py [--units 200]
"""
from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pilotbdft.analysis.steady.sweep import Setting, SweepRunner  # noqa: E402
from pilotbdft.io.store import Store, inputs_hash  # noqa: E402
from pilotbdft.pilot.assembly import build_pilot_model  # noqa: E402


def _median(fn, n):
    times = []
    for i in range(n):
        t0 = time.perf_counter()
        fn(i)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--units", type=int, default=200)
    args = ap.parse_args()
    row = {"gain_rad_per_mps2": 0.0123, "phase_deg": -45.0, "converged": True, "cycles_used": 8}
    spectrum = np.random.default_rng(0).random(129)
    with tempfile.TemporaryDirectory() as d, Store(Path(d) / "results.sqlite") as store:
        keys = [inputs_hash(i=i) for i in range(args.units)]
        put = _median(lambda i: store.put(keys[i], row, {"spectrum": spectrum}), args.units)
        get = _median(lambda i: store.get(keys[i]), args.units)
    runner = SweepRunner(build_pilot_model(with_pilot=False))
    s = Setting(pilot=False)
    start = runner.equilibrium(s)
    freqs = np.linspace(1.0, 6.0, 9)
    compute = _median(lambda i: runner.run(s, [freqs[i]], start=start), len(freqs))
    print(f"commit one unit {put * 1e3:.2f} ms, read one unit {get * 1e3:.3f} ms, "
          f"compute one bare-stick frequency {compute * 1e3:.1f} ms (medians)")
    print(f"ratio commit / compute {put / compute:.4f}; read / compute {get / compute:.5f}")


if __name__ == "__main__":
    main()
