"""The reflex muscle by muscle: what each muscle's reflex alone does to the linear BDFT.

The reflex enters the rates only through each muscle's clip argument, so the linear pilot's
Jacobian splits exactly into the pilot without reflex and one rank-one term per muscle:

    A = A0 + sum_i s_i g_i c_i^T

(s_i the clip slope of the rule, g_i the rates' response to the muscle's activation, c_i the
gradient of its clip argument). `reflex_by_muscle` gives each muscle its term alone and
reports the stick gain against the pilot without reflex. Whether the reflex lowers the gain
below resonance is a computed result of this model, not a law: the input is an inertial load
on several bodies and the output is the stick angle, so an added stiffness may raise it.
"""
from __future__ import annotations

import numpy as np

__all__ = ["reflex_by_muscle"]


def reflex_by_muscle(lp, freqs=(0.8,)) -> dict:
    """Each muscle's reflex alone: the stick gain with only that muscle's reflex term.

    Parameters
    ----------
    lp : LinearPilot
        The linear pilot (`analysis.linear.pilot.linear_pilot`).
    freqs : sequence of float
        Frequencies (Hz).

    Returns
    -------
    dict
        Plain JSON: the frequencies, the gain without reflex and with all of it, and per
        muscle (by label) its clip slope, its gains alone and their relative change from the
        gain without reflex; `split_residual`, how far A0 is from the Jacobian generated
        with the reflex off (kp = kv = 0, a0 set to each clip's argument, so every
        activation stays), relative to the norm of the rule's Jacobian.

    Examples
    --------
    >>> from pilotbdft.pilot.assembly import build_pilot_model
    >>> from pilotbdft.analysis.linear.pilot import linear_pilot
    >>> pm = build_pilot_model()
    >>> lp = linear_pilot(pm, pm.equations().param_vector({"kp": 1.25, "a0": [0.05] * 16}))
    >>> table = reflex_by_muscle(lp)
    >>> len(table["muscles"]), table["split_residual"] < 1e-6
    (16, True)
    """
    from pilotbdft.analysis.linear.modal import (_feedback_states, input_direction,
                                                 jacobian_function, transfer)
    from pilotbdft.analysis.linear.clips import ClipLinearisation
    pm, eq = lp.pm, lp.pm.equations()
    idx = _feedback_states(eq)
    A, B = lp.jacobians()
    A, b = A[np.ix_(idx, idx)], B[idx] @ input_direction(eq)
    c_out = (idx == eq.state_slices[pm.stick_state].start).astype(float)
    clips = ClipLinearisation(pm, lp.x, lp.p, states=idx)
    C, G = clips.gradients, clips.columns * lp.slopes
    A0 = A - G @ C
    off = np.array(lp.p, float)   # the reflex off, every activation kept
    off[eq.param_slices["a0"]] = clips.arguments
    off[eq.param_slices["kp"]] = off[eq.param_slices["kv"]] = 0.0
    A_off = np.array(jacobian_function(eq)(0.0, lp.x, np.zeros(eq.u.numel()), off)[0])[np.ix_(idx, idx)]
    gain = lambda M: np.abs(transfer(M, b, c_out, freqs))
    g_none = gain(A0)
    rows = {}
    for i, mu in enumerate(pm.muscles):
        g_i = gain(A0 + np.outer(G[:, i], C[i])) if lp.slopes[i] else g_none
        rows[mu["label"]] = {"clip_slope": float(lp.slopes[i]), "gain": g_i.tolist(),
                             "relative_change": (g_i / g_none - 1.0).tolist()}
    return {"frequencies_hz": [float(f) for f in freqs], "gain_without_reflex": g_none.tolist(),
            "gain_with_reflex": gain(A).tolist(), "muscles": rows,
            "units": {"gain": "rad/(m/s^2)", "relative_change": "1"},
            "split_residual": float(np.linalg.norm(A0 - A_off) / np.linalg.norm(A))}
