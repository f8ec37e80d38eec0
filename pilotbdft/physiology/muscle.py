"""A Hill-type muscle as a multibond-graph component (the chapter's Figure 3-12).

Between point A (on body 1) and point B (on body 2):

    B.v --> 0 --> A.v          0-junction: common force vector, v_rel = v_B - v_A
            |
            v
            1 (v_rel) --> C  parallel element: state q = AB (eq. 52), e = f0 f3(|q|/l_n) q/|q| (eq. 53)
            ^
            MSe              contractile element: e = -f0 f1 f2 a q/|q| (eq. 48)

The length comes from the C element's integrated state (eq. 52), as in the chapter; the
pose-based length is available from the bodies' position/attitude states to check that
the two do not drift apart. The reflex (CNS) law is a signal block reading the muscle's
stretch x = (l - l_op)/l_norm and lengthening speed v = l'/vmax, eq. (57). `l_op` (a number
or a symbolic parameter) is the length the stretch is measured from: the length at the
posture the pilot holds (the operating point), at the reference posture, or 0 (the literal
normalised length of eq. (57), about 1 at rest). Muscle work, eq. (55), is an Integrator of the power on
the MSe and C bonds: W' = P(MSe out) + P(C in). Optional activation dynamics (off by
default, as in the chapter): the reflex output is an excitation u and the activation
follows a' = (u - a)/tau with tau = 10 ms rising, 40 ms falling.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from ..bondgraph import C, Function, Integrator, Model, MSe, One, Zero
from .hill import VMAX, reflex_activation
from .laws import get_law


TAU_ACT, TAU_DEACT = 0.010, 0.040   # s, activation / deactivation (Arm26, MyoArm)


def _activation_rate(a, s, tau_act=TAU_ACT, tau_deact=TAU_DEACT):
    """First-order excitation -> activation dynamics, faster up than down."""
    u = s["u"]
    return (u - a) / ca.if_else(u > a, tau_act, tau_deact)


def hill_muscle(model: Model, name, body_a, r_a, body_b, r_b, f0, l_norm, ab0,
                a0, kp=0.0, kv=0.0, vmax=VMAX, smooth_clip=None, with_work=True,
                activation_dynamics=False, a_init=None, l_op=None, reflex_input=None, law="chapter"):
    """Add one muscle; returns a dict of its elements. `ab0` is the vector AB (reference
    frame) at t = 0; `l_norm` the normalising length; a0, kp, kv, l_op numbers or
    parameters; `l_op` (m) is the length the reflex stretch is measured from (default:
    |ab0|, the reference posture). `reflex_input="length"` (kept for older callers) is
    l_op = 0. Bodies provide `point(name, r)` (a 1-junction of the point's velocity).
    `law`: a registered muscle law (see `laws`) or a MuscleLaw."""
    law = get_law(law)
    if reflex_input not in (None, "stretch", "length"):
        raise ValueError(f"reflex_input must be 'stretch' or 'length', got {reflex_input!r}")
    if isinstance(ab0, (ca.SX, ca.MX)):  # data-file numbers as parameters: l_ref follows them
        l_ref, ab0 = ca.norm_2(ab0), np.asarray(model.nominal(ab0), float).ravel()
    else:
        ab0 = np.asarray(ab0, float)
        l_ref = float(np.linalg.norm(ab0))
    if reflex_input == "length":
        l_op = 0.0
    l_op = l_ref if l_op is None else l_op
    zm = model.add(Zero(f"{name}.force", 3))
    jm = model.add(One(f"{name}.lengthening", 3))
    model.bond(body_b.point(f"{name}_B", r_b), zm)
    model.bond(zm, body_a.point(f"{name}_A", r_a))
    model.bond(zm, jm)

    def tension_dir(q):
        return q / ca.norm_2(q)

    pe = model.add(C(f"{name}.PE", size=3, init=ab0,
                     effort=lambda q, s: f0 * law.f3(ca.norm_2(q) / l_norm) * tension_dir(q)))
    model.bond(jm, pe)

    def kinematics(s):
        q, vrel = s["q"], s["v_rel"]
        length = ca.norm_2(q)
        return length, ca.dot(q, vrel) / length

    cns = model.add(Function(
        f"{name}.activation",
        lambda s: reflex_activation(a0, (kinematics(s)[0] - l_op) / l_norm,
                                    kinematics(s)[1] / vmax, kp, kv, smooth_clip),
        signal_inputs=("q", "v_rel")))
    ce = model.add(MSe(f"{name}.CE",
                       lambda s: -f0 * law.f1(ca.norm_2(s["q"]) / l_norm)
                       * law.f2(ca.dot(s["q"], s["v_rel"]) / ca.norm_2(s["q"]) / vmax)
                       * s["a"] * tension_dir(s["q"]),
                       size=3, signal_inputs=("q", "v_rel", "a")))
    for block in (cns, ce):
        model.connect_signal(pe, "x", block, "q")
        model.connect_signal(pe, "f", block, "v_rel")
    if activation_dynamics:  # the reflex output becomes an excitation u; a lags behind it
        act = model.add(Integrator(f"{name}.activation_state", 1, _activation_rate,
                                   init=[0.0 if a_init is None else a_init], signal_inputs=("u",)))
        model.connect_signal(cns, "y", act, "u")
        model.connect_signal(act, "x", ce, "a")
    else:
        model.connect_signal(cns, "y", ce, "a")
    model.bond(ce, jm)
    out = {"PE": pe, "CE": ce, "activation": cns, "force": zm,
           "l_ref": float(np.linalg.norm(ab0))}
    if with_work:
        work = model.add(Integrator(
            f"{name}.work", 1,
            lambda w, s: ca.dot(s["e_ce"], s["f_ce"]) + ca.dot(s["e_pe"], s["f_pe"]),
            signal_inputs=("e_ce", "f_ce", "e_pe", "f_pe")))
        model.connect_signal(ce, "e", work, "e_ce")
        model.connect_signal(ce, "f", work, "f_ce")
        model.connect_signal(pe, "e", work, "e_pe")
        model.connect_signal(pe, "f", work, "f_pe")
        out["work"] = work
    # total tension, eq. (39): the 1-junction gives e_Z = e_PE - e_CE along AB
    model.add_output(f"{name}.tension", lambda ev, pe=pe, ce=ce:
                     ca.dot(ev.e(pe.p) - ev.e(ce.p), tension_dir(ev.x(pe))))
    model.add_output(f"{name}.length", lambda ev, pe=pe: ca.norm_2(ev.x(pe)))
    if activation_dynamics:
        model.add_output(f"{name}.a", lambda ev, act=act: ev.x(act))
        model.add_output(f"{name}.excitation", lambda ev, cns=cns: cns.signal_out("y", ev))
    else:
        model.add_output(f"{name}.a", lambda ev, cns=cns: cns.signal_out("y", ev))
    return out
