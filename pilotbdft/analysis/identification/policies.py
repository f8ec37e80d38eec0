"""Which activation policy the data prefer: the same (kp, alpha) fit under two a0
assumptions (fixed a0, and a0 optimised by eq. 59 at the estimate), compared by AIC.

Both policies fit the same number of parameters (a0 is set by the policy, not fitted),
so AIC_assumed - AIC_other = chi^2_assumed - chi^2_other (on the same stated noise).
Rules, stated before any comparison (Burnham & Anderson's scale of delta AIC):

* delta AIC > `AIC_REJECT` (10): the data reject the assumed a0 (warning);
* |delta AIC| <= `AIC_TIE` (2): the data do not decide between the two;
* if the other policy is not rejected (delta AIC >= -10) and its estimate of kp or alpha
  lies outside the assumed fit's 95 % interval, the intervals hold only under the assumed
  a0: a warning says so (the activation assumption decides the answer).
"""
from __future__ import annotations

__all__ = ["AIC_REJECT", "AIC_TIE", "compare_policies"]

AIC_REJECT, AIC_TIE = 10.0, 2.0


def compare_policies(assumed, other, names=("fixed a0", "optimised a0")) -> tuple:
    """Compare two fits of the same data under two activation policies.

    Parameters
    ----------
    assumed, other : Identification
        The fit under the assumed a0 and under the alternative (need chi2, kp, alpha and
        the intervals).
    names : tuple of str
        How the two policies are named in the messages.

    Returns
    -------
    tuple
        (record, warnings): the record has delta_aic (assumed minus other; > 0 favours
        the other), preferred, both chi^2 and the other's estimate; warnings is a list.

    Examples
    --------
    >>> from types import SimpleNamespace as NS
    >>> a = NS(chi2=30.0, kp=0.1, alpha=2.0, kp_interval=(0, 0.3), alpha_interval=(1.8, 2.2))
    >>> b = NS(chi2=12.0, kp=0.8, alpha=2.1, kp_interval=(0.6, 1.0), alpha_interval=(1.9, 2.3))
    >>> rec, warn = compare_policies(a, b)
    >>> rec["delta_aic"], rec["preferred"], len(warn)
    (18.0, 'optimised a0', 1)
    """
    delta = float(assumed.chi2 - other.chi2)
    preferred = names[1] if delta > AIC_TIE else names[0] if delta < -AIC_TIE else \
        f"neither (|delta AIC| <= {AIC_TIE:g})"
    rec = {"delta_aic": delta, "preferred": preferred, "chi2": {names[0]: float(assumed.chi2),
                                                              names[1]: float(other.chi2)},
           "other": {"policy": names[1], "kp": float(other.kp), "alpha": float(other.alpha),
                     "kp_interval": list(other.kp_interval),
                     "alpha_interval": list(other.alpha_interval)}}
    warnings = []
    if delta > AIC_REJECT:
        warnings.append(f"the data reject the assumed activations ({names[0]}): AIC is lower by "
                        f"{delta:.3g} under {names[1]} (> {AIC_REJECT:g}), which gives kp = "
                        f"{other.kp:.4g}, alpha = {other.alpha:.4g}")
    elif delta >= -AIC_REJECT:
        outside = [f"{k} = {getattr(other, k):.4g}" for k in ("kp", "alpha")
                   if not getattr(assumed, f"{k}_interval")[0] <= getattr(other, k)
                   <= getattr(assumed, f"{k}_interval")[1]]
        if outside:
            warnings.append(f"the activation assumption decides the answer: under {names[1]} "
                            f"(delta AIC {delta:+.3g}, not rejected) {', '.join(outside)}, outside "
                            f"this fit's 95 % interval; the intervals hold only if {names[0]} is right")
    return rec, warnings
