"""The options of the activation optimiser (`optimize`) as typed objects: what the cost
J of eq. (59) is (`CostOptions`) and how it is minimised (`OptimizeOptions`). The flat
keywords of both (`optimizer_settings`) are what the result store keys optimised
activations by (`jobs.activations`)."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

__all__ = ["CostOptions", "OptimizeOptions", "optimizer_settings", "with_changes",
           "SETTING_DEFAULTS"]

# the setting of an optimisation and its defaults: kp, kv (reflex gains), alpha
SETTING_DEFAULTS = {"method": "gradient", "kp": 0.0, "kv": 0.0, "alpha": 1.0}


@dataclass(frozen=True)
class CostOptions:
    """What J is: the free response it integrates and the weights of its terms.

    Parameters
    ----------
    theta0 : float
        Initial stick angle of the free response (rad).
    T : float
        Horizon of the free response (s).
    q, p : float
        Weights of the posture and effort terms (eq. 58).
    rtol, atol : float
        CVODES' tolerances of J's integration.
    criterion : {"work", "stress"}
        Effort term: (sum of muscle work)^2 (eq. 59) or the sum of squared muscle stress.
    cost_scaling : {"si", "normalised"}
        The weights on the SI terms, or on each term divided by a stated scale
        (`graph.cost_weights`).

    Examples
    --------
    >>> CostOptions(T=2.0).criterion
    'work'
    """
    theta0: float = 0.02
    T: float = 6.0
    q: float = 1.0
    p: float = 1.0
    rtol: float = 1e-6
    atol: float = 1e-8
    criterion: str = "work"
    cost_scaling: str = "si"


@dataclass(frozen=True)
class OptimizeOptions:
    """How `optimize_activations` minimises J over a0.

    Parameters
    ----------
    theta0, T : float
        The free response of J (`CostOptions`).
    starts : int
        Gradient method: number of starts (the first, then a0 = 0.05, then random).
    maxiter : int
        Iterations per start (gradient) or, times the muscle count, evaluations
        (Nelder-Mead).
    seed : int
        Seed of the random starts.
    smooth_clip : float or None
        Gradient method: softplus width of the activation clip of the model searched
        (None or 0: the model as given).
    criterion, cost_scaling : str
        The effort term and the weights' scaling (`CostOptions`).
    start : {"zero", "static"}
        Gradient method: the first start, a0 = 0 or the minimiser of J's static posture
        part (`CostFunction.static_start`).
    slot : int
        Which copy of the CasADi functions to use: calls running at the same time on
        different threads need different slots (the result does not depend on it).

    Examples
    --------
    >>> o = OptimizeOptions(T=2.0, maxiter=50)
    >>> o.cost().T, o.maxiter
    (2.0, 50)
    """
    theta0: float = 0.02
    T: float = 6.0
    starts: int = 1
    maxiter: int = 200
    seed: int = 0
    smooth_clip: float | None = 1e-3
    criterion: str = "work"
    cost_scaling: str = "si"
    start: str = "zero"
    slot: int = 0

    def cost(self) -> CostOptions:
        """The cost these options minimise.

        Returns
        -------
        CostOptions
            theta0, T, criterion and cost_scaling of these options (the rest default).

        Examples
        --------
        >>> OptimizeOptions(criterion="stress").cost().criterion
        'stress'
        """
        return CostOptions(theta0=self.theta0, T=self.T, criterion=self.criterion,
                           cost_scaling=self.cost_scaling)


def with_changes(base, changes: dict, where: str):
    """`base` (a dataclass instance) with the field keywords `changes` on top.

    Parameters
    ----------
    base : dataclass instance
        The options to start from.
    changes : dict
        Field names and values.
    where : str
        The caller, named in the TypeError an unknown keyword raises.

    Returns
    -------
    The same type as `base`.

    Examples
    --------
    >>> with_changes(CostOptions(), {"T": 1.0}, "f()").T
    1.0
    """
    try:
        return dataclasses.replace(base, **changes)
    except TypeError as exc:   # an unknown keyword
        raise TypeError(f"{where}: {exc}") from None


def optimizer_settings(**settings) -> dict:
    """The flat settings of an optimisation, completed with the defaults.

    Parameters
    ----------
    **settings
        `method`, `kp`, `kv`, `alpha` and `OptimizeOptions` fields (`slot` excluded:
        the result does not depend on it).

    Returns
    -------
    dict
        Every one of those keywords with its value: equal runs give equal dicts.

    Examples
    --------
    >>> s = optimizer_settings(kp=0.5)
    >>> s["kp"], s["method"], s["maxiter"], "slot" in s
    (0.5, 'gradient', 200, False)
    """
    flat = {**SETTING_DEFAULTS, **{k: v for k, v in dataclasses.asdict(OptimizeOptions()).items()
                                   if k != "slot"}}
    return {**flat, **settings}
