"""Virtual pilot populations: anthropometry from ANSUR II plus neuromuscular/passive scatter.

Stature and body mass by sex follow a bivariate normal on (stature, ln mass) fitted to the
ANSUR II public release (Gordon et al. 2014, NATICK/TR-15/007; statistics computed from the
public CSVs, pilot-anthropometry.md section 1: the suggested model, since mass is
right-skewed). r(ln stature, ln mass) stands in for r(stature, ln mass) (stature varies by
+-4 %, so its log is linear to 0.1 %). Joint stiffness/damping (one factor per joint),
muscle strength, kp and alpha scatter by log-normal factors (assumptions, as before).

The sample is drawn on the unit hypercube (Latin hypercube or scrambled Sobol, scipy.stats.qmc)
and mapped by inverse CDFs; the latent uniforms are independent, so they are also the inputs
of the global sensitivity analysis. Every pilot is built through the data file's units:
anthropometry by ``pilot.scaling``, scatter factors multiplied onto the values in place
(a dimensionless factor keeps any unit).
"""
from __future__ import annotations

import copy
from dataclasses import asdict, dataclass

import numpy as np
import xarray as xr
from scipy import stats
from scipy.stats import qmc

from pilotbdft.pilot.params import PilotParams, load_pilot_data
from pilotbdft.pilot.scaling import Subject, base_document, default_subject, scale_pilot

__all__ = ["ANSUR_II", "ANSUR_II_FEMALE_SHARE", "INPUTS", "METHODS", "Spread", "sample_population", "build_pilot",
           "pilot_document"]

# ANSUR II public release (pilot-anthropometry.md section 1, tag C): stature mean, SD [m],
# ln(mass [kg]) mean, SD, r(ln stature, ln mass); n = 4082 men, 1986 women.
ANSUR_II = {"m": dict(stature=(1.7562, 0.0686), ln_mass=(4.4351, 0.1654), r=0.472, n=4082),
            "f": dict(stature=(1.6285, 0.0642), ln_mass=(4.2030, 0.1605), r=0.539, n=1986)}
# the share of women in that sample, 1986 / (4082 + 1986) = 0.327 (the default of
# Spread.female_share: the population the statistics come from)
ANSUR_II_FEMALE_SHARE = ANSUR_II["f"]["n"] / (ANSUR_II["f"]["n"] + ANSUR_II["m"]["n"])
JOINTS = ("shoulder", "elbow", "wrist")
INPUTS = ("sex", "stature", "mass", "shoulder_stiffness", "elbow_stiffness", "wrist_stiffness",
          "strength", "kp", "alpha")  # the latent uniform columns, in order
METHODS = ("lhs", "sobol", "random")


@dataclass(frozen=True)
class Spread:
    """Population scatter. ``anthropometry``: stature and mass from ANSUR II (else every pilot
    keeps the base pilot's body); ``female_share`` of the pilots are women (default
    ANSUR II's, ``ANSUR_II_FEMALE_SHARE`` = 0.327; a value in [0, 1]); the ``*_cv`` are
    log-normal sigmas of factors on joint stiffness and damping (per joint), muscle strength
    f0 and the setting's kp and alpha (assumptions: no source gives these spreads)."""
    anthropometry: bool = True
    female_share: float = ANSUR_II_FEMALE_SHARE
    stiffness_cv: float = 0.30
    strength_cv: float = 0.20
    kp_cv: float = 0.0
    alpha_cv: float = 0.0

    def __post_init__(self):
        for name in ("stiffness_cv", "strength_cv", "kp_cv", "alpha_cv"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"{name.replace('_', '-')} must be a finite spread >= 0, got {v}")
        if not (isinstance(self.female_share, (int, float, np.floating, np.integer))
                and 0 <= self.female_share <= 1):   # NaN fails the comparison too
            raise ValueError(f"female-share must be in [0, 1], got {self.female_share}")


def _unit_sample(n: int, method: str, seed: int) -> np.ndarray:
    d = len(INPUTS)
    if method == "lhs":
        return qmc.LatinHypercube(d=d, seed=seed).random(n)
    if method == "sobol":
        return qmc.Sobol(d=d, scramble=True, seed=seed).random(n)
    if method == "random":
        return np.random.default_rng(seed).random((n, d))
    raise ValueError(f"sampling method must be one of {METHODS}, got {method!r}")


def sample_population(n: int, seed: int = 0, spread: Spread = Spread(), method: str = "lhs",
                      base_subject: Subject | None = None) -> xr.Dataset:
    """n pilots over the ``pilot`` dimension: sex, stature [m], mass [kg], the scatter factors
    and the latent uniforms ``u`` (pilot x input) they came from; seed/method/spread in attrs."""
    if not (isinstance(n, (int, np.integer)) and n >= 1):
        raise ValueError(f"number of pilots must be an integer >= 1, got {n!r}")
    u = _unit_sample(int(n), method, seed)
    # keep the latent uniforms off 0 and 1 (Sobol may return 0): finite inverse CDFs
    u = np.clip(u, 0.5 / (1 << 20), 1 - 0.5 / (1 << 20))
    z = stats.norm.ppf(u)
    col = {name: i for i, name in enumerate(INPUTS)}
    ref = base_subject or default_subject()
    if spread.anthropometry:
        sex = np.where(u[:, col["sex"]] < spread.female_share, "f", "m")
        stature, mass = np.empty(n), np.empty(n)
        for s, a in ANSUR_II.items():
            k = sex == s
            zs, zm = z[k, col["stature"]], z[k, col["mass"]]
            stature[k] = a["stature"][0] + a["stature"][1] * zs
            r = a["r"]
            mass[k] = np.exp(a["ln_mass"][0] + a["ln_mass"][1] * (r * zs + np.sqrt(1 - r * r) * zm))
    else:
        sex, stature, mass = np.full(n, ref.sex), np.full(n, ref.stature), np.full(n, ref.mass)
    factor = lambda name, cv: np.exp(cv * z[:, col[name]])
    data = {"sex": ("pilot", sex.astype(str)),
            "stature": ("pilot", stature, {"units": "m"}),
            "mass": ("pilot", mass, {"units": "kg"}),
            **{f"{j}_stiffness_factor": ("pilot", factor(f"{j}_stiffness", spread.stiffness_cv))
               for j in JOINTS},
            "strength_factor": ("pilot", factor("strength", spread.strength_cv)),
            "kp_factor": ("pilot", factor("kp", spread.kp_cv)),
            "alpha_factor": ("pilot", factor("alpha", spread.alpha_cv)),
            "u": (("pilot", "input"), u, {"long_name": "latent uniform sample"})}
    ds = xr.Dataset(data, coords={"pilot": np.arange(n), "input": list(INPUTS)})
    ds.attrs.update(seed=int(seed), method=method,
                    **{f"spread_{k}": (int(v) if isinstance(v, bool) else v) for k, v in asdict(spread).items()},
                    anthropometry_source="ANSUR II public release (Gordon et al. 2014, NATICK/TR-15/007); "
                                         "bivariate normal on (stature, ln mass) per sex")
    return ds


def _scale_values(node: dict, factor: float) -> None:
    """Multiply a {value, unit, source} quantity in its own unit (no unit conversion)."""
    node["value"] = (np.asarray(node["value"], float) * factor).tolist()
    node["source"] = f"{node['source']} | population factor {factor:.6g}"


def pilot_document(row: dict, base=None, strength_law: str = "mass^(2/3)") -> tuple:
    """(data document, scaling factors) of one sampled pilot; ``row`` has the variables of
    ``sample_population`` for that pilot, ``base`` is as in ``pilot.scaling.base_document``.
    The anthropometry goes through ``scale_pilot`` unless the pilot is the base subject;
    scatter factors multiply the document's values."""
    raw0, path = base_document(base)
    ref = default_subject(raw0)
    subject = Subject(float(row["stature"]), float(row["mass"]), str(row["sex"]))
    if (subject.stature, subject.mass, subject.sex) == (ref.stature, ref.mass, ref.sex):
        raw, factors = copy.deepcopy(raw0), {}
    else:
        sp = scale_pilot(subject, (raw0, path), strength_law=strength_law, reference=ref)
        raw, factors = sp.raw, sp.factors
    for j in JOINTS:
        f = float(row[f"{j}_stiffness_factor"])
        if f != 1.0:
            for key in ("stiffness", "damping"):
                _scale_values(raw["joints"][j][key], f)
    fs = float(row["strength_factor"])
    if fs != 1.0:
        for m in raw["muscles"]:
            for h in m["heads"]:
                _scale_values(h["f0"], fs)
    return raw, factors


def build_pilot(row: dict, base=None, strength_law: str = "mass^(2/3)") -> PilotParams:
    """The validated parameters of one sampled pilot (see ``pilot_document``)."""
    raw, _ = pilot_document(row, base, strength_law)
    return load_pilot_data(raw, base_document(base)[1])
