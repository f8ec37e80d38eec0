"""Figures return Figures with labelled, unit-bearing axes, draw into given axes, and never
switch the matplotlib backend on import."""
import os
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest
import xarray as xr
from matplotlib.figure import Figure

from pilotbdft.analysis.steady.sweep import Setting, to_dataset
from pilotbdft.io.netcdf import combine_settings
from pilotbdft.plotting import activation_bars, bode, muscle_curves, spectrogram, time_histories
from pilotbdft.plotting.bode import DEG_PER_G
from pilotbdft.plotting.spectrogram import relative_db

FREQS = np.geomspace(0.8, 8, 20)   # the main job's grid: fine enough to locate a peak


def _bdft(setting, peak_hz, n_orders=17):
    g = 0.02 / np.sqrt((1 - (FREQS / peak_hz) ** 2) ** 2 + (0.3 * FREQS / peak_hz) ** 2)
    rows = {round(f, 9): {"gain_rad_per_mps2": gi, "phase_deg": -40 * f, "residual_rms_rad": 0,
                          "outside_power_share": 0.0, "cycles_used": 8, "converged": "True"}
            for f, gi in zip(FREQS, g)}
    order = np.arange(n_orders) / 4
    spectra = {round(f, 9): gi * np.where(order == 1, 1.0, 1e-3 * (order % 1 == 0) + 1e-5)
               for f, gi in zip(FREQS, g)}
    ds = to_dataset(setting, FREQS, rows, spectra, cycles=4)
    ds.attrs["a0_origin"] = "optimised"
    return ds


@pytest.fixture(scope="module")
def sets():
    return [_bdft(Setting(0.5, 0, 1.0, 1.0), 2.0), _bdft(Setting(1.25, 0, 5.0, 1.0), 3.0),
            _bdft(Setting(0, 0, 1.0, 1.0, False), 1.5)]


def _labels(fig):
    return [(a.get_xlabel(), a.get_ylabel()) for a in fig.axes]


def test_bode_panels_units_and_ratio(sets, tmp_path):
    fig = bode(sets, tmp_path / "bode.png")
    assert isinstance(fig, Figure) and (tmp_path / "bode.png").stat().st_size > 10_000
    ys = [a.get_ylabel() for a in fig.axes + fig.axes[0].child_axes]
    assert "gain [rad/(m/s²)]" in ys and "phase [deg]" in ys and "gain [deg/g]" in ys
    assert "pilot / bare-stick gain [-]" in ys
    assert any(a.get_xlabel() == "excitation frequency [Hz]" for a in fig.axes)
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert legend[0].startswith("kp=0.5, α=1, A=1 m/s², a0 optimised\n")
    assert legend[2].startswith("bare stick, A=1 m/s²\n")
    # the ratio panel shows pilot gain / bare gain, point by point
    ratio = fig.axes[2].get_lines()[0].get_ydata()
    np.testing.assert_allclose(ratio, sets[0]["gain"].values / sets[2]["gain"].values)
    # the annotated peak is the interpolated one the summaries report, in both units: at
    # least the largest sample, between that sample's neighbours
    from pilotbdft.analysis.metrics import interpolated_peak
    gains = sets[0]["gain"].values
    k = int(np.argmax(gains))
    fp, gp = interpolated_peak(FREQS, gains)
    assert gp >= gains[k] and FREQS[k - 1] < fp < FREQS[k + 1]
    assert legend[0].endswith(f"peak ▽ {gp:.3g} rad/(m/s²) = {gp * DEG_PER_G:.3g} deg/g at {fp:.2f} Hz")


def test_deg_per_g_conversion():
    # 1 rad/(m/s^2) = (180/pi deg) / (1/9.80665 g)
    assert DEG_PER_G == pytest.approx(180 / np.pi * 9.80665)


def test_bode_draws_into_given_axes_and_takes_a_combined_dataset(sets):
    fig = Figure()
    axes = fig.subplots(3, 1)
    assert bode(combine_settings(sets), ax=axes) is fig
    assert len(axes[0].get_lines()) >= 3
    legend = lambda f: [t.get_text() for t in f.axes[0].get_legend().get_texts()]
    assert legend(fig) == legend(bode(sets))     # the same names from the combined dataset
    without_bare = bode(sets[:2])
    assert len([a for a in without_bare.axes if a.get_ylabel().startswith("pilot")]) == 0


def test_spectrogram_shared_scale_relative_to_fundamental(sets):
    fig = spectrogram(sets[:2])
    from matplotlib.collections import QuadMesh
    panels = [a for a in fig.axes if a.collections and isinstance(a.collections[0], QuadMesh)]
    meshes = [a.collections[0] for a in panels]
    assert len(meshes) == 2
    assert len({m.get_clim() for m in meshes}) == 1            # one colour scale
    assert meshes[0].get_clim() == (-60.0, 0.0)
    cbar = [a for a in fig.axes if a not in panels]
    assert len(cbar) == 1 and "dB re fundamental" in cbar[0].get_ylabel()
    assert panels[0].get_ylabel() == "harmonic order [-]"
    order, db = relative_db(sets[0])
    np.testing.assert_allclose(db[order == 1.0], 0.0)
    np.testing.assert_allclose(db[order == 2.0], 20 * np.log10(1e-3 + 1e-5))   # as made above


def test_other_figures_draw_their_data(tmp_path):
    """Each figure draws the numbers it is given, not only labels: the bars' heights are
    the a0 of each result in order, the muscle curves are eq. (40) typed again in
    test_physiology (isometric active + passive f1 f2(0) + f3 and passive f3 against
    x, f2 against v), and
    the time history is the state's samples against time."""
    from test_physiology import f1_ref, f2_ref, f3_ref
    r = SimpleNamespace(labels=["A", "B", "C"], a0=[0.1, 0.0, 0.3], settings={"kp": 0.5, "alpha": 1})
    r2 = SimpleNamespace(labels=["A", "B", "C"], a0=[0.2, 0.05, 0.0], settings={"kp": 1.25, "alpha": 5})
    fig = activation_bars([r, r2], tmp_path / "a.png")
    assert isinstance(fig, Figure) and ("muscle (Table 4 number and label)", "initial activation a0 [-]") in _labels(fig)
    heights = [p.get_height() for ax in fig.axes for p in ax.patches]
    assert heights == r.a0 + r2.a0
    fig = muscle_curves(tmp_path / "c.png")
    assert all(x.endswith("[-]") and y.endswith("[-]") for x, y in _labels(fig))
    (both, passive), (speed,) = fig.axes[0].lines, fig.axes[1].lines
    x = np.asarray(both.get_xdata(), float)
    np.testing.assert_allclose(both.get_ydata(), [f1_ref(v) * f2_ref(0.0) + f3_ref(v) for v in x], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(passive.get_ydata(), [f3_ref(v) for v in passive.get_xdata()], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(speed.get_ydata(), [f2_ref(v) for v in speed.get_xdata()], rtol=1e-12, atol=1e-15)
    t = np.linspace(0, 1, 50)
    ds = xr.Dataset({"state:stick.spring": (("time", "c"), np.sin(np.linspace(0, 6, 50))[:, None])},
                    coords={"time": t})
    fig = time_histories(ds, tmp_path / "t.png", "state:stick.spring")
    assert _labels(fig) == [("time [s]", "stick angle [rad]")]
    (line,) = fig.axes[0].lines
    np.testing.assert_array_equal(line.get_xdata(), t)
    np.testing.assert_array_equal(line.get_ydata(), np.sin(np.linspace(0, 6, 50)))
    assert all((tmp_path / n).exists() for n in ("a.png", "c.png", "t.png"))


def test_import_does_not_switch_the_backend():
    code = ("import matplotlib, pilotbdft, pilotbdft.plotting, pilotbdft.analysis.population.envelopes\n"
            "import pilotbdft.plotting.bode, pilotbdft.plotting.spectrogram\n"
            "print(matplotlib.rcParams._get_backend_or_none())\n"
            "print(matplotlib.get_backend())")
    env = {k: v for k, v in os.environ.items() if k != "MPLBACKEND"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env=env).stdout.split()
    assert out[0] == "None"                     # nothing chose a backend on import
    env["MPLBACKEND"] = "svg"                   # and a user's choice survives the import
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env=env).stdout.split()
    assert out[-1] == "svg"


def _drawn(fig):
    """The figure drawn on an Agg canvas; its renderer."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return canvas.get_renderer()


@pytest.mark.parametrize("which", ["bode", "spectrogram"])
def test_fixed_layouts_keep_every_label_inside_and_apart(sets, which):
    """The main job's two figures have fixed margins (one draw instead of three): every
    drawn label (ticks, axis labels, titles, legend, colour bar, secondary axis) must
    still lie inside the figure, and no panel's tick or axis labels may reach into
    another panel (what constrained layout guaranteed)."""
    fig = bode(sets) if which == "bode" else spectrogram([s for s in sets if int(s.attrs["pilot"])])
    r = _drawn(fig)
    inside = fig.bbox.padded(0.5)
    axes = fig.axes + [c for a in fig.axes for c in a.child_axes]
    for a in axes:
        box = a.get_tightbbox(r)
        assert (box.x0 >= inside.x0 and box.y0 >= inside.y0 and box.x1 <= inside.x1
                and box.y1 <= inside.y1), (a.get_ylabel(), box, fig.bbox)
    if fig._suptitle is not None:
        box = fig._suptitle.get_window_extent(r)
        assert box.y1 <= inside.y1 and box.x0 >= inside.x0 and box.x1 <= inside.x1
    panels = [a for a in fig.axes if a.get_label() != "<colorbar>"]
    for a in panels:
        labels = [ax.get_tightbbox(r) for ax in (a.xaxis, a.yaxis)]
        for b in panels:
            if b is not a:
                assert not any(box is not None and box.overlaps(b.get_window_extent(r))
                               for box in labels), (a.get_ylabel(), b.get_ylabel())


def test_bode_says_when_the_grid_is_too_coarse_for_a_peak(sets):
    """Every third frequency only (neighbours 1.4x apart): the legend marks the largest
    sample and says it is one, instead of a parabola's guess."""
    coarse = [s.isel(frequency=slice(0, None, 3)) for s in sets[:1]]
    legend = [t.get_text() for t in bode(coarse).axes[0].get_legend().get_texts()]
    assert "largest sample: grid too coarse to locate the peak" in legend[0]


def test_balance_gearing_draws_the_closed_loop_points_it_is_given(tmp_path):
    """The closed loop's balance gearing is drawn at the amplitudes and values of the
    summary, and each closed-loop limit cycle at its amplitude on its gearing."""
    import json
    from pilotbdft.plotting.describing import balance_gearing
    A = np.array([1.0, 4.0, 8.0])
    summary = {"balance": [{"amplitude_mps2": a, "closed_loop": {"gearing_factor": k}}
                           for a, k in zip(A, (1.733, 1.750, 1.794))],
               "gearings": [{"gearing_factor": 1.79, "limit_cycles": [],
                             "closed_loop": [{"amplitude_mps2": 7.73, "stick_amplitude_rad": 0.148,
                                              "frequency_hz": 1.48}]}]}
    df = xr.Dataset({"balance_gearing": ("amplitude", [1.735, 1.762, 1.831]),
                     "balance_stick_amplitude": ("amplitude", [0.02, 0.077, 0.15])},
                    coords={"amplitude": A}, attrs={"summary": json.dumps(summary)})
    fig = balance_gearing(df, tmp_path / "d.png")
    lines = {ln.get_label(): ln for ln in fig.axes[0].get_lines()}
    closed = lines["balance gearing (loop closed on every harmonic)"]
    assert np.allclose(closed.get_xdata(), A) and np.allclose(closed.get_ydata(), [1.733, 1.750, 1.794])
    star = next(ln for label, ln in lines.items() if label.startswith("closed-loop limit cycle"))
    assert np.allclose([star.get_xdata()[0], star.get_ydata()[0]], [7.73, 1.79])
    assert (tmp_path / "d.png").stat().st_size > 0
