"""Options of a sampled pilot population (`analysis.population.sampling`), shared by the `population`
and `rpc --population` commands: the spread, the design and the seed."""
from __future__ import annotations

from pilotbdft.cli._common import UserError

__all__ = ["SAMPLE_OPTIONS", "sample_opts", "sample_given", "sample_of", "strength_law_of"]

# option dest -> default (the defaults of analysis.population.sampling.Spread and sample_population)
# female_share: ANSUR II's share of women, 1986 of 6068 (Gordon et al. 2014 public release,
# pilot-anthropometry.md section 1; analysis.population.sampling.ANSUR_II_FEMALE_SHARE)
SAMPLE_OPTIONS = {"no_anthropometry": False, "female_share": 1986 / (4082 + 1986), "stiffness_cv": 0.30,
                  "strength_cv": 0.20, "kp_cv": 0.0, "alpha_cv": 0.0, "sampling": "lhs", "seed": 0,
                  "strength_law": "mass^(2/3)"}


def sample_opts(sp, prefix=""):
    """Add the sample options (defaults left unset, so a command can tell given ones;
    `sample_of` fills them in). `prefix` starts each help text (e.g. "--population: ")."""
    d = SAMPLE_OPTIONS
    sp.add_argument("--no-anthropometry", action="store_true", default=None,
                    help=prefix + "keep the base pilot's body (no ANSUR II stature/mass sampling)")
    sp.add_argument("--female-share", type=float, help=prefix + "share of women, in [0, 1] (default "
                    f"{d['female_share']:.3f}: ANSUR II's, 1986 of 6068)")
    sp.add_argument("--stiffness-cv", type=float,
                    help=prefix + f"log-normal sigma, joint stiffness/damping (default {d['stiffness_cv']})")
    sp.add_argument("--strength-cv", type=float,
                    help=prefix + f"log-normal sigma, muscle strength (default {d['strength_cv']})")
    sp.add_argument("--kp-cv", type=float, help=prefix + f"log-normal sigma on the setting's kp (default {d['kp_cv']})")
    sp.add_argument("--alpha-cv", type=float,
                    help=prefix + f"log-normal sigma on the setting's alpha (default {d['alpha_cv']})")
    sp.add_argument("--sampling", choices=["lhs", "sobol", "random"],
                    help=prefix + "design on the unit hypercube: Latin hypercube, scrambled Sobol, random "
                                  f"(default {d['sampling']})")
    sp.add_argument("--strength-law", choices=["mass^(2/3)", "volume"],
                    help=prefix + "f0 scaling with body size: (m/m0)^(2/3) or muscle volume / fibre "
                                  f"length (default {d['strength_law']})")
    sp.add_argument("--seed", type=int, help=prefix + f"seed of the sample (default {d['seed']})")


def sample_given(args) -> list:
    """The sample options the user gave (as --names)."""
    return ["--" + k.replace("_", "-") for k in SAMPLE_OPTIONS if getattr(args, k, None) is not None]


def _value(args, name):
    v = getattr(args, name, None)
    return SAMPLE_OPTIONS[name] if v is None else v


def sample_of(args, n, what="population"):
    """The sample of n pilots from the options (one-line UserError on a bad spread)."""
    from pilotbdft.analysis.population.sampling import Spread, sample_population
    from pilotbdft.cli._common import checked
    for name in ("stiffness_cv", "strength_cv", "kp_cv", "alpha_cv"):
        if _value(args, name) > 2:   # below 0 and NaN: Spread names them
            checked(_value(args, name), "cv", "--" + name.replace("_", "-"))
    try:
        spread = Spread(anthropometry=not _value(args, "no_anthropometry"),
                        female_share=_value(args, "female_share"),
                        stiffness_cv=_value(args, "stiffness_cv"), strength_cv=_value(args, "strength_cv"),
                        kp_cv=_value(args, "kp_cv"), alpha_cv=_value(args, "alpha_cv"))
        return sample_population(n, seed=_value(args, "seed"), spread=spread,
                                 method=_value(args, "sampling"))
    except ValueError as exc:
        raise UserError(f"{what}: {exc}") from None


def strength_law_of(args):
    """--strength-law, or its default."""
    return _value(args, "strength_law")
