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
follows a' = (u - a)/tau with tau = 10 ms rising, 40 ms falling. Optional reflex latency
(`physiology.delay`, off by default): a = clip(a0 + s(t - tau)), s = kp x + kv v, exact
(the correction d = s(t - tau) - s(t) an input, s an output) or in Pade form.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from pilotbdft.bondgraph import C, Function, Input, Integrator, Model, MSe, One, Zero
from pilotbdft.physiology.delay import ReflexDelay, pade_state_space
from pilotbdft.physiology.hill import VMAX, clip, reflex_activation
from pilotbdft.physiology.laws import get_law


TAU_ACT, TAU_DEACT = 0.010, 0.040   # s, activation / deactivation (Arm26, MyoArm)


@dataclass(frozen=True)
class MuscleSpec:
    """One muscle's line of action and strength: where it pulls, and how hard it can.

    Parameters
    ----------
    body_a, body_b : body-like
        Origin and insertion bodies; they provide ``point(name, r)`` (a 1-junction of the
        point's velocity), e.g. `mechanics.Ground`, `mechanics.RigidBody`.
    r_a, r_b : array_like or casadi.SX
        Origin point in body_a's frame and insertion point in body_b's frame (m).
    f0 : float or casadi.SX
        Peak isometric force (N).
    l_norm : float or casadi.SX
        Normalising length of the force laws and of the reflex stretch (m).
    ab0 : array_like or casadi.SX
        The vector AB (reference frame) at t = 0 (m); symbolic when the data are parameters.
    vmax : float
        Normalising lengthening speed of f2 and of the reflex (m/s).

    Examples
    --------
    >>> from pilotbdft.bondgraph import Model
    >>> from pilotbdft.mechanics import Ground
    >>> ground = Ground(Model("m"))
    >>> spec = MuscleSpec(ground, (0, 0, 0), ground, (0, 0.3, 0), f0=100.0, l_norm=0.3,
    ...                   ab0=(0, 0.3, 0))
    >>> spec.vmax == VMAX
    True
    """
    body_a: object
    r_a: object
    body_b: object
    r_b: object
    f0: object
    l_norm: object
    ab0: object
    vmax: float = VMAX


@dataclass(frozen=True)
class ReflexLaw:
    """The CNS law of eq. (57): a = clip(a0 + kp x + kv v), x = (l - l_op)/l_norm, v = l'/vmax.

    Parameters
    ----------
    a0 : float or casadi.SX
        Activation at zero stretch and speed.
    kp, kv : float or casadi.SX
        Reflex gains on stretch and on lengthening speed.
    l_op : float, casadi.SX or None
        Length the stretch is measured from (m); None: |ab0|, the reference posture;
        0: the literal normalised length of eq. (57).
    smooth_clip : float or None
        Softplus width of the clip; None: the chapter's hard clip.

    Examples
    --------
    >>> ReflexLaw(0.05, kp=2.0).kv
    0.0
    """
    a0: object
    kp: object = 0.0
    kv: object = 0.0
    l_op: object = None
    smooth_clip: float | None = None


@dataclass(frozen=True)
class MuscleOptions:
    """How a muscle is built: its force law and the optional parts.

    Parameters
    ----------
    law : str or MuscleLaw
        A registered muscle law (`physiology.laws`) or a MuscleLaw.
    activation_dynamics : bool
        The reflex output is an excitation u and a' = (u - a)/tau (10 ms up, 40 ms down).
    a_init : float or None
        Initial activation state with activation dynamics (None: 0).
    with_work : bool
        Add the muscle-work integrator of eq. (55).
    reflex_delay : ReflexDelay or None
        The reflex latency and its form (None or tau = 0: none, the model as without it).

    Examples
    --------
    >>> MuscleOptions(activation_dynamics=True).law
    'chapter'
    """
    law: object = "chapter"
    activation_dynamics: bool = False
    a_init: float | None = None
    with_work: bool = True
    reflex_delay: ReflexDelay | None = None


def _activation_rate(a, s, tau_act=TAU_ACT, tau_deact=TAU_DEACT):
    """First-order excitation -> activation dynamics, faster up than down."""
    u = s["u"]
    return (u - a) / ca.if_else(u > a, tau_act, tau_deact)


def _tension_dir(q):
    return q / ca.norm_2(q)


def _reference_line(model, ab0):
    """(l_ref, ab0 as numbers): with data-file numbers as parameters l_ref follows them."""
    if isinstance(ab0, (ca.SX, ca.MX)):
        return ca.norm_2(ab0), np.asarray(model.nominal(ab0), float).ravel()
    ab0 = np.asarray(ab0, float)
    return float(np.linalg.norm(ab0)), ab0


def hill_muscle(model: Model, name: str, spec: MuscleSpec, reflex: ReflexLaw,
                options: MuscleOptions | None = None) -> dict:
    """Add one Hill muscle between `spec.body_a` (point A) and `spec.body_b` (point B).

    Parameters
    ----------
    model : Model
        The bond graph to add to.
    name : str
        Prefix of the muscle's elements and outputs (``{name}.tension``, ``.length``, ``.a``).
    spec : MuscleSpec
        Line of action and strength.
    reflex : ReflexLaw
        The activation law (a0, gains, l_op, clip).
    options : MuscleOptions, optional
        Force law and optional parts (default MuscleOptions()).

    Returns
    -------
    dict
        Its elements: ``PE``, ``CE``, ``activation``, ``force`` (and ``work``), and
        ``l_ref``, the nominal length |ab0| (m).

    Examples
    --------
    >>> import numpy as np
    >>> from pilotbdft.bondgraph import Model, generate
    >>> from pilotbdft.mechanics import Ground, RigidBody
    >>> m = Model("one")
    >>> ground = Ground(m)
    >>> bob = RigidBody(m, "bob", 1.0, np.eye(3) * 0.01, origin0=(0, -0.3, 0))
    >>> spec = MuscleSpec(ground, np.zeros(3), bob, np.zeros(3), 100.0, 0.3,
    ...                   bob.position(np.zeros(3)))
    >>> parts = hill_muscle(m, "mu", spec, ReflexLaw(a0=0.1))
    >>> round(parts["l_ref"], 3), "mu.tension" in generate(m).outputs
    (0.3, True)
    """
    o = options or MuscleOptions()
    law = get_law(o.law)
    l_ref, ab0 = _reference_line(model, spec.ab0)
    l_op = l_ref if reflex.l_op is None else reflex.l_op
    zm = model.add(Zero(f"{name}.force", 3))
    jm = model.add(One(f"{name}.lengthening", 3))
    model.bond(spec.body_b.point(f"{name}_B", spec.r_b), zm)
    model.bond(zm, spec.body_a.point(f"{name}_A", spec.r_a))
    model.bond(zm, jm)
    f0, l_norm, vmax = spec.f0, spec.l_norm, spec.vmax
    pe = model.add(C(f"{name}.PE", size=3, init=ab0,
                     effort=lambda q, s: f0 * law.f3(ca.norm_2(q) / l_norm) * _tension_dir(q)))
    model.bond(jm, pe)
    delay = o.reflex_delay if o.reflex_delay is not None and o.reflex_delay.active else None
    if delay is None:
        cns = model.add(_reflex_block(name, reflex, l_op, l_norm, vmax))
    else:
        cns = _delayed_reflex(model, name, pe, reflex, (l_op, l_norm, vmax), delay)
    ce = model.add(MSe(f"{name}.CE",
                       lambda s: -f0 * law.f1(ca.norm_2(s["q"]) / l_norm)
                       * law.f2(ca.dot(s["q"], s["v_rel"]) / ca.norm_2(s["q"]) / vmax)
                       * s["a"] * _tension_dir(s["q"]),
                       size=3, signal_inputs=("q", "v_rel", "a")))
    for block in ((cns, ce) if delay is None else (ce,)):
        model.connect_signal(pe, "x", block, "q")
        model.connect_signal(pe, "f", block, "v_rel")
    act = _connect_activation(model, name, cns, ce, o)
    model.bond(ce, jm)
    out = {"PE": pe, "CE": ce, "activation": cns, "force": zm, "l_ref": float(np.linalg.norm(ab0))}
    if o.with_work:
        out["work"] = _add_work(model, name, pe, ce)
    _add_outputs(model, name, pe, ce, cns, act)
    return out


def _reflex_block(name, reflex, l_op, l_norm, vmax):
    """The CNS law as a signal block reading the PE state q = AB and its rate."""
    def activation(s):
        q, vrel = s["q"], s["v_rel"]
        length = ca.norm_2(q)
        return reflex_activation(reflex.a0, (length - l_op) / l_norm,
                                 ca.dot(q, vrel) / length / vmax, reflex.kp, reflex.kv,
                                 reflex.smooth_clip)
    return Function(f"{name}.activation", activation, signal_inputs=("q", "v_rel"))


def _delayed_reflex(model, name, pe, reflex, scales, delay: ReflexDelay):
    """The CNS law with a latency: a block computing s = kp x + kv v (output
    ``{name}.reflex_signal``) and a = clip(a0 + s(t - tau)), with s(t - tau) = s + d, d the
    input ``{name}.reflex_delay`` (exact form), or the output of n Pade states
    ``{name}.reflex_pade`` driven by s (Pade form). Returns the activation block."""
    l_op, l_norm, vmax = scales

    def signal(s):
        q, vrel = s["q"], s["v_rel"]
        length = ca.norm_2(q)
        return (reflex.kp * (length - l_op) / l_norm
                + reflex.kv * ca.dot(q, vrel) / length / vmax)
    sig = model.add(Function(f"{name}.reflex_signal", signal, signal_inputs=("q", "v_rel")))
    model.connect_signal(pe, "x", sig, "q")
    model.connect_signal(pe, "f", sig, "v_rel")
    model.add_output(f"{name}.reflex_signal", lambda ev: sig.signal_out("y", ev))
    if delay.form == "exact":
        d = model.add(Input(f"{name}.reflex_delay", 1, unit="-"))
        cns = model.add(Function(f"{name}.activation", lambda s: clip(
            reflex.a0 + s["s"] + s["d"], 0.0, 1.0, reflex.smooth_clip), signal_inputs=("s", "d")))
        model.connect_signal(d, "u", cns, "d")
    elif delay.form == "pade":
        A, B, Cp, D = (ca.DM(np.atleast_2d(m)) if np.ndim(m) else float(m)
                       for m in pade_state_space(delay.tau, delay.pade_order))
        pade = model.add(Integrator(f"{name}.reflex_pade", delay.pade_order,
                                    lambda z, s: ca.mtimes(A, z) + B.T * s["s"],
                                    signal_inputs=("s",)))
        model.connect_signal(sig, "y", pade, "s")
        cns = model.add(Function(f"{name}.activation", lambda s: clip(
            reflex.a0 + ca.mtimes(Cp, s["z"]) + D * s["s"], 0.0, 1.0, reflex.smooth_clip),
            signal_inputs=("s", "z")))
        model.connect_signal(pade, "x", cns, "z")
    else:
        raise ValueError(f"reflex delay form must be 'exact' or 'pade', got {delay.form!r}")
    model.connect_signal(sig, "y", cns, "s")
    return cns


def _connect_activation(model, name, cns, ce, o):
    """Reflex output -> CE activation, through the activation state if asked (returned)."""
    if not o.activation_dynamics:
        model.connect_signal(cns, "y", ce, "a")
        return None
    act = model.add(Integrator(f"{name}.activation_state", 1, _activation_rate,
                               init=[0.0 if o.a_init is None else o.a_init], signal_inputs=("u",)))
    model.connect_signal(cns, "y", act, "u")
    model.connect_signal(act, "x", ce, "a")
    return act


def _add_work(model, name, pe, ce):
    """Muscle work, eq. (55): W' = P(MSe out) + P(C in)."""
    work = model.add(Integrator(
        f"{name}.work", 1,
        lambda w, s: ca.dot(s["e_ce"], s["f_ce"]) + ca.dot(s["e_pe"], s["f_pe"]),
        signal_inputs=("e_ce", "f_ce", "e_pe", "f_pe")))
    for el, tag in ((ce, "ce"), (pe, "pe")):
        model.connect_signal(el, "e", work, f"e_{tag}")
        model.connect_signal(el, "f", work, f"f_{tag}")
    return work


def _add_outputs(model, name, pe, ce, cns, act):
    # total tension, eq. (39): the 1-junction gives e_Z = e_PE - e_CE along AB
    model.add_output(f"{name}.tension", lambda ev:
                     ca.dot(ev.e(pe.p) - ev.e(ce.p), _tension_dir(ev.x(pe))))
    model.add_output(f"{name}.length", lambda ev: ca.norm_2(ev.x(pe)))
    if act is not None:
        model.add_output(f"{name}.a", lambda ev: ev.x(act))
        model.add_output(f"{name}.excitation", lambda ev: cns.signal_out("y", ev))
    else:
        model.add_output(f"{name}.a", lambda ev: cns.signal_out("y", ev))
