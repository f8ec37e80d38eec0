"""The pilot's right arm on the cyclic stick, assembled from mechanics and physiology parts.

Bodies: humerus and forearm (free rigid bodies), the stick (hinged to the airframe, hand
lumped in). Spherical shoulder (airframe-humerus), elbow, wrist (forearm-stick) joints with
rotational stiffness and damping (9 DOF). The loop airframe-arm-stick-airframe is broken at
the stick pivot: its translational constraint is a stiff C + R (singular perturbation).

The airframe is the reference frame; its acceleration a(t) (input `airframe_accel`, m/s^2,
airframe axes) enters as d'Alembert forces -m a on every body; input `grip_force` (N,
airframe axes) is an external force on the stick at the grip, and output `grip.force` the
force of the forearm on hand + stick at the wrist (for coupling). Symbolic parameters:
`alpha` (scales stiffness and damping of `params.alpha_joints`), `kp`, `kv` (reflex gains),
`a0` (one initial activation per muscle) and `l_op` (one length per muscle, m: the length
the reflex stretch is measured from), so one compiled model serves every setting and every
reflex reading (`REFLEX_REFERENCES`):

* ``"operating_point"`` (default): x = (l - l_op)/l_norm with l_op the muscle's length at
  the posture the pilot holds (the static equilibrium that a0 holds against gravity and the
  stick). l_op depends on a0; `pilotbdft.analysis.operating.operating_point` solves the two
  together. At that equilibrium the stretch is zero, so a = a0.
* ``"reference"``: l_op = the length at the unloaded reference posture.
* ``"length"``: l_op = 0, eq. (57) read literally (x = l/l_norm, about 1 at rest).

Option `reflex_delay` (s, default 0: eq. 57 as the chapter has it) gives the reflex a
latency, a = clip(a0 + s(t - tau)) with s = kp x + kv v (`physiology.delay`); the sourced
short-latency value is `params.reflex_latency()`. `reflex_delay_form` "exact" makes the
delay an input the harmonic balance and the delay march supply (`pm.equations().delay_line`
names it), "pade" adds `reflex_delay_pade` states per muscle for the linear tools
(`PilotModel.pade`).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from pilotbdft.bondgraph import Input, Model, MSe, generate
from pilotbdft.bondgraph.operations import constrain, soften
from pilotbdft.mechanics import Ground, HingedBody, RigidBody, rotational_spring
from pilotbdft.mechanics.bodies import Hinge, MassProperties
from pilotbdft.mechanics.rotations import np_matrix_to_quat, np_rotvec_matrix
from pilotbdft.physiology.delay import DELAY_FORMS, DelayLine, ReflexDelay, pade_state_space
from pilotbdft.physiology.muscle import MuscleOptions, MuscleSpec, ReflexLaw, hill_muscle
from pilotbdft.pilot.params import CHAIN, PilotParams, load_pilot
from pilotbdft.pilot.symbolic import Quantities

NORMALISATIONS = ("reference", "mobl")
REFLEX_REFERENCES = ("operating_point", "reference", "length")


def _reflex_reference(reflex_reference, reflex_input):
    """The reading of eq. (57); `reflex_input` is the older name ("stretch" means the
    stretch from `reflex_reference`, "length" the literal reading)."""
    if reflex_input in REFLEX_REFERENCES:
        reflex_reference = reflex_input
    elif reflex_input == "length":
        reflex_reference = "length"
    elif reflex_input not in (None, "stretch"):
        raise ValueError(f"reflex_input must be 'stretch' or 'length', got {reflex_input!r}")
    if reflex_reference not in REFLEX_REFERENCES:
        raise ValueError(f"reflex_reference must be one of {REFLEX_REFERENCES}, "
                         f"got {reflex_reference!r}")
    return reflex_reference


@dataclass
class PilotModel:
    """A built (not yet generated) pilot model with handles on its parts (from `build`).

    Parameters
    ----------
    params : PilotParams
        The data it was built from.
    model : Model
        The bond graph.
    bodies, joint_springs : dict
        Its bodies and joint springs by name.
    muscles : list
        One dict of elements per muscle.
    with_pilot, soft_pivot : bool
        Whether the arm holds the stick, and whether the pivot is the soft C + R.
    pivot_C : object
        The soft pivot's C element (None with the exact constraint).
    options : ModelOptions
        The options it was built with.
    quantities : object
        The data-file numbers (or symbols) used (`pilot.symbolic.Quantities`).

    Examples
    --------
    >>> pm = build_pilot_model(muscles=False)
    >>> pm.equations().nx > 0
    True
    """
    params: PilotParams
    model: Model
    bodies: dict
    joint_springs: dict
    muscles: list
    with_pilot: bool
    soft_pivot: bool
    pivot_C: object = None
    options: "ModelOptions" = None
    quantities: object = None   # pilot.symbolic.Quantities: the numbers (or symbols) used
    _eq: object = field(default=None, init=False, repr=False)   # generated on first use

    @property
    def stick_state(self) -> str:
        return self.bodies["stick"].spring.name

    @property
    def muscle_labels(self) -> list:
        return [m["label"] for m in self.muscles]

    def equations(self):
        if self._eq is None:
            self._eq = generate(self.model, bond_outputs=False)
            line = self.delay_line
            if line is not None:   # the analyses that supply the delay find it here
                self._eq.delay_line = line
        return self._eq

    @property
    def delay_line(self):
        """The exact-form reflex delay's signals and inputs (`physiology.delay.DelayLine`),
        or None (no delay, or the Pade form)."""
        o = self.options
        if not self.muscles or o is None or not o.reflex_delay > 0 or o.reflex_delay_form != "exact":
            return None
        return DelayLine(float(o.reflex_delay), tuple(f"{m['name']}.reflex_signal" for m in self.muscles),
                         tuple(f"{m['name']}.reflex_delay" for m in self.muscles))

    def pade_arguments(self, x, a0, args) -> np.ndarray:
        """The clip arguments with the reflex delay in Pade form, a0 + C z + D s (z the
        muscle's Pade states at state x, s = args - a0 its undelayed signal); else args."""
        o = self.options
        if o is None or not o.reflex_delay > 0 or o.reflex_delay_form != "pade":
            return args
        _, _, C, D = pade_state_space(o.reflex_delay, o.reflex_delay_pade)
        eq, x = self.equations(), np.asarray(x, float)
        z = [x[eq.state_slices[f"{mu['name']}.reflex_pade"]] for mu in self.muscles]
        return np.array([a + C @ zi + D * (s - a) for a, zi, s in zip(a0, z, args)])

    def pade(self, order: int | None = None) -> "PilotModel":
        """This pilot with its reflex delay in Pade form (order: `reflex_delay_pade`), the
        model the linear tools take (`linear_pilot`, `linearize_pilot`)."""
        changes = {"reflex_delay_form": "pade"}
        if order is not None:
            changes["reflex_delay_pade"] = int(order)
        return self.rebuild(**changes)

    @property
    def reflex_reference(self) -> str:
        """The reading of the reflex stretch this model was built with."""
        return self.options.reflex_reference

    @property
    def symbolic_paths(self) -> list:
        """The data-file quantities that are parameters of the equations."""
        return list(self.quantities.symbolic) if self.quantities is not None else []

    def rebuild(self, **changes) -> "PilotModel":
        """The same pilot built with some options changed (see ModelOptions)."""
        return build_pilot_model(self.params, self.options, **changes)

    def muscle_lengths(self, x) -> np.ndarray:
        """Each muscle's origin-insertion length (m) in the state vector x."""
        eq = self.equations()
        x = np.asarray(x, float)
        return np.array([np.linalg.norm(x[eq.state_slices[mu["PE"].name]]) for mu in self.muscles])

    def initial_state(self, stick_angle: float = 0.0) -> dict:
        """States of a kinematically consistent pose with the stick at `stick_angle` (rad),
        at rest. The arm follows the stick with the least joint-spring energy (solved once
        per model and angle: a constrained minimisation of about 0.3 s)."""
        from pilotbdft.bondgraph.memo import memo
        cache = memo(self, "poses", dict)
        key = float(stick_angle)
        if key not in cache:
            cache[key] = consistent_pose(self, key)
        return {k: np.array(v, float) for k, v in cache[key].items()}


@dataclass(frozen=True)
class ModelOptions:
    """How the arm + stick is built: the modelling choices, not the data.

    Parameters
    ----------
    with_pilot : bool
        False: the bare stick.
    soft_pivot : bool
        The chapter's stiff C + R at the stick pivot (False: an exact multiplier).
    gravity : bool
        Gravity on the bodies.
    muscles : bool
        False: the passive arm.
    normalisation : str
        Normalising length of the muscle length (one of NORMALISATIONS).
    smooth_clip : float or None
        Softplus width of the activation clip (None: the chapter's hard clip).
    with_work : bool
        Muscle-work integrators of eq. (55).
    activation_dynamics : bool
        First-order activation dynamics (10 ms up, 40 ms down).
    reflex_reference : str
        The reading of eq. (57) (one of REFLEX_REFERENCES).
    muscle_law : str
        A registered muscle law (`physiology.laws`).
    symbolic : object
        Data-file quantities made parameters (None, "all" or paths; `pilot.symbolic`).
    reflex_delay : float
        Reflex latency tau (s): a = clip(a0 + s(t - tau)); 0 (default): the chapter's
        eq. (57), the model built exactly as without the option. The sourced value is
        `pilot.params.reflex_latency()`.
    reflex_delay_form : str
        "exact" (the delay an input that harmonic balance and the delay march supply) or
        "pade" (Pade states, for the linear tools).
    reflex_delay_pade : int
        Order of the Pade form (3: phase error 0.012 deg at 10 Hz for tau = 25 ms).

    Examples
    --------
    >>> ModelOptions(muscles=False).checked().reflex_reference
    'operating_point'
    """
    with_pilot: bool = True
    soft_pivot: bool = True
    gravity: bool = True
    muscles: bool = True
    normalisation: str = "reference"
    smooth_clip: float | None = None
    with_work: bool = True
    activation_dynamics: bool = False
    reflex_reference: str = "operating_point"
    muscle_law: str = "chapter"
    symbolic: object = None
    reflex_delay: float = 0.0
    reflex_delay_form: str = "exact"
    reflex_delay_pade: int = 3

    def checked(self) -> "ModelOptions":
        """The options, validated (ValueError naming the bad one)."""
        from pilotbdft.physiology import get_law
        if self.normalisation not in NORMALISATIONS:
            raise ValueError(f"normalisation must be one of {NORMALISATIONS}, got {self.normalisation!r}")
        if self.reflex_reference not in REFLEX_REFERENCES:
            raise ValueError(f"reflex_reference must be one of {REFLEX_REFERENCES}, "
                             f"got {self.reflex_reference!r}")
        get_law(self.muscle_law)
        tau = self.reflex_delay
        if isinstance(tau, bool) or not (isinstance(tau, (int, float, np.integer, np.floating))
                                         and np.isfinite(tau) and tau >= 0):
            raise ValueError(f"reflex_delay must be a finite number of seconds >= 0, got {tau!r}")
        if self.reflex_delay_form not in DELAY_FORMS:
            raise ValueError(f"reflex_delay_form must be one of {DELAY_FORMS}, "
                             f"got {self.reflex_delay_form!r}")
        n = self.reflex_delay_pade
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ValueError(f"reflex_delay_pade must be an integer >= 1, got {n!r}")
        if tau > 0 and self.reflex_delay_form == "pade" and self.reflex_reference != "operating_point":
            raise ValueError("the Pade form of the reflex delay needs the operating-point reading "
                             "(its states are zero at rest only where the reflex signal is)")
        return self


def build_pilot_model(params: PilotParams | None = None, options: ModelOptions | None = None,
                      **changes) -> PilotModel:
    """Build the bond graph of the arm + stick (or the bare stick with `with_pilot=False`).

    Parameters
    ----------
    params : PilotParams, optional
        The pilot's data (default: the bundled pilot).
    options : ModelOptions, optional
        How to build it (default `ModelOptions()`).
    **changes
        Option fields set on top, e.g. ``muscles=False``; `reflex_input` is the older
        name of `reflex_reference` ("stretch" keeps it, "length" is the literal reading);
        `symbolic` (None, "all" or quantity paths) makes data-file numbers CasADi
        parameters named by their path (`eq.param_slices[path]` locates each).

    Returns
    -------
    PilotModel
        The built model; `pm.equations()` generates its equations.

    Examples
    --------
    >>> pm = build_pilot_model(with_pilot=False)
    >>> pm.with_pilot
    False
    """
    p = params if params is not None else load_pilot()
    options = options or ModelOptions()
    if "reflex_input" in changes:
        changes["reflex_reference"] = _reflex_reference(changes.get("reflex_reference", options.reflex_reference),
                                                        changes.pop("reflex_input"))
    try:
        options = dataclasses.replace(options, **changes).checked()
    except TypeError as exc:  # an unknown option name
        raise ValueError(f"unknown model option: {exc}") from None
    o = options
    with_pilot, soft_pivot, gravity = o.with_pilot, o.soft_pivot, o.gravity
    symbolic = o.symbolic
    m = Model("pilot" if with_pilot else "bare_stick")
    q = Quantities(m, p, symbolic if with_pilot else None)
    g = q("gravity", np.asarray(p.gravity, float)) if gravity else None
    accel = m.add(Input("airframe_accel", 3, unit="m/s^2"))
    alpha = m.param("alpha", 1.0, "-", "scales stiffness and damping of " + ", ".join(p.alpha_joints))
    ground = Ground(m)
    st, sb = p.stick, p.bodies["stick"]
    if not with_pilot:  # bare stick: lever only, no hand
        mass, com, J = st.lever_mass + st.grip_mass, *_bare_lever(st)
    else:
        mass, com, J = (q("bodies.stick.mass", sb.mass), q("bodies.stick.com", sb.com),
                        q("bodies.stick.inertia", sb.inertia))
    hinge = Hinge(st.axis, q("stick.pivot", st.pivot), q("stick.spring", st.spring),
                  q("stick.damping", st.damping))
    stick = HingedBody(m, "stick", MassProperties(mass, J, com), hinge, gravity=g, frame_accel=accel)
    bodies = {"airframe": ground, "stick": stick}
    _add_grip_force(m, stick, q("stick.grip_in_stick", st.grip_in_stick))
    pivot = m.bond(ground.point("pivot"), stick.point("pivot", np.zeros(3)), name="pivot")
    pivot_C = None
    if soft_pivot:   # singular perturbation (the chapter's Figure 3-9)
        pivot_C, _ = soften(m, pivot, q("stick.pivot_stiffness", st.pivot_stiffness),
                            q("stick.pivot_damping", st.pivot_damping), name="pivot_soft")
        m.add_output("pivot.deflection", lambda ev: ca.norm_2(ev.x(pivot_C)))
    elif with_pilot:  # exact: the loop closes here, through a Lagrange multiplier
        constrain(m, pivot, name="pivot_exact")
    springs, muscle_list = {}, []
    if with_pilot:
        for name in ("humerus", "forearm"):
            b, key = p.bodies[name], f"bodies.{name}"
            R0, o0 = q.reference_pose(name)
            bodies[name] = RigidBody(m, name, q(f"{key}.mass", b.mass), q(f"{key}.inertia", b.inertia),
                                     q(f"{key}.com", b.com), R0, o0, gravity=g, frame_accel=accel)
        for jname, j in p.joints.items():
            par, chi = bodies[j.parent], bodies[j.child]
            key = f"joints.{jname}"
            child_key = "stick.grip_in_stick" if jname == "wrist" else f"{key}.position_in_child"
            joint = m.bond(par.point(jname, q(f"{key}.position_in_parent", j.position_in_parent)),
                           chi.point(jname, q(child_key, j.position_in_child)),
                           name=f"{jname}.constraint")
            if jname == "wrist":  # force of the forearm on hand + stick, airframe axes, N
                m.add_output("grip.force", lambda ev, b=joint: ev.e(b.head))
            scale = alpha if jname in p.alpha_joints else 1.0
            springs[jname] = rotational_spring(m, jname, par, chi,
                                               scale * q(f"{key}.stiffness", ca.DM(j.stiffness)),
                                               scale * q(f"{key}.damping", ca.DM(j.damping)))
        if o.muscles:
            muscle_list = _add_muscles(m, p, bodies, o, q)
        for jname, spring in springs.items():  # small-angle joint rotation vector, rad
            m.add_output(f"{jname}.rotation", lambda ev, c=spring: 2 * ev.x(c)[1:4])
    return PilotModel(p, m, bodies, springs, muscle_list, with_pilot, soft_pivot, pivot_C,
                      options, q)


def _add_grip_force(m, stick, grip):
    """Input `grip_force` (N, airframe axes): an external force on the stick at the grip
    point, e.g. from a force-feel system or a vehicle model coupled at the stick."""
    u = m.add(Input("grip_force", 3, unit="N"))
    src = m.add(MSe("stick.grip_force", lambda s: s["F"], size=3, signal_inputs=("F",)))
    m.connect_signal(u, "u", src, "F")
    m.bond(src, stick.point("grip_load", grip))


def _bare_lever(st):
    """Bare stick: the lever (and grip head) without the hand, about its COM."""
    com = np.asarray(st.lever_com, float)
    return com, np.asarray(st.lever_inertia, float)


def _add_muscles(m, p, bodies, o: ModelOptions, q):
    enabled = p.enabled_muscles
    a0 = m.param("a0", np.zeros(len(enabled)), "-", "initial activation per muscle")
    kp = m.param("kp", 0.0, "-", "reflex gain on stretch")
    kv = m.param("kv", 0.0, "-", "reflex gain on lengthening speed")
    lines = []
    for mu in enabled:
        key = f"muscles.{mu.label}"
        r_a, r_b = q(f"{key}.origin", mu.origin), q(f"{key}.insertion", mu.insertion)
        lines.append((r_a, r_b, bodies[mu.insertion_body].position(r_b)
                      - bodies[mu.origin_body].position(r_a)))
    # default l_op: the reference lengths (0 for the literal reading); the operating-point
    # reading overwrites them with the equilibrium lengths (analysis.operating)
    l_ref = [np.linalg.norm(np.asarray(m.nominal(ab), float)) for _, _, ab in lines]
    l_default = np.zeros(len(enabled)) if o.reflex_reference == "length" else np.array(l_ref)
    l_op = m.param("l_op", l_default, "m", f"muscle length the reflex stretch is measured "
                   f"from ({o.reflex_reference} reading)")
    delay = ReflexDelay(float(o.reflex_delay), o.reflex_delay_form, int(o.reflex_delay_pade))
    build = MuscleOptions(law=o.muscle_law, activation_dynamics=o.activation_dynamics,
                          with_work=o.with_work, reflex_delay=delay if delay.active else None)
    out = []
    for i, mu in enumerate(enabled):
        A, B = bodies[mu.origin_body], bodies[mu.insertion_body]
        r_a, r_b, ab0 = lines[i]
        key = f"muscles.{mu.label}"
        if o.normalisation == "reference":
            l_norm = ca.norm_2(ab0) if isinstance(ab0, ca.SX) else float(np.linalg.norm(ab0))
        else:
            l_norm = q(f"{key}.l0", mu.l0) + q(f"{key}.tendon_slack", mu.tendon_slack)
        name = f"m{mu.number:02d}_{mu.label}"
        spec = MuscleSpec(A, r_a, B, r_b, q(f"{key}.f0", mu.f0), l_norm, ab0)
        reflex = ReflexLaw(a0[i], kp, kv, l_op=l_op[i], smooth_clip=o.smooth_clip)
        parts = hill_muscle(m, name, spec, reflex, build)
        parts.update(label=mu.label, number=mu.number, name=name, l_norm=float(m.nominal(l_norm)),
                     muscle=mu)
        out.append(parts)
    return out


# ----------------------------------------------------------------------------- poses


def _stick_R(axis, theta):
    return np_rotvec_matrix(np.asarray(axis, float) * theta)


def consistent_pose(pm: PilotModel, theta: float) -> dict:
    """Rotate humerus and forearm (rotation vectors dh, df about the reference posture) so
    the wrist meets the grip of a stick at angle theta, minimising joint-spring energy."""
    from scipy.optimize import minimize

    p, st = pm.params, pm.params.stick
    x0 = {pm.stick_state: theta}
    if not pm.with_pilot:
        return x0
    post = p.posture
    Rh0, oh = post.pose("humerus")
    Rf0, _ = post.pose("forearm")
    Rs = _stick_R(st.axis, theta)
    grip = st.pivot + Rs @ st.grip_in_stick
    je, jw = p.joints["elbow"], p.joints["wrist"]
    K = {n: np.asarray(j.stiffness, float) for n, j in p.joints.items()}

    def poses(z):
        Rh = np_rotvec_matrix(z[:3]) @ Rh0
        Rf = np_rotvec_matrix(z[3:]) @ Rf0
        elbow = oh + Rh @ je.position_in_parent
        return Rh, Rf, elbow, elbow + Rf @ jw.position_in_parent

    def energy(z):
        Rh, Rf, _, _ = poses(z)
        e = 0.0
        for name, Rp, Rc, Rp0, Rc0 in (("shoulder", np.eye(3), Rh, np.eye(3), Rh0),
                                       ("elbow", Rh, Rf, Rh0, Rf0),
                                       ("wrist", Rf, Rs, Rf0, np.eye(3))):
            v = np_matrix_to_quat(Rp.T @ Rc @ (Rp0.T @ Rc0).T)[1:]
            e += 2 * v @ (K[name] * v)
        return e

    cons = {"type": "eq", "fun": lambda z: poses(z)[3] - grip}
    sol = minimize(energy, np.zeros(6), constraints=[cons], method="SLSQP",
                   options={"ftol": 1e-14, "maxiter": 500})
    # the grip constraint is what matters; the energy only picks one posture among many
    if np.linalg.norm(poses(sol.x)[3] - grip) > 1e-7:
        raise ValueError(f"no arm posture reaches the grip at stick angle {theta} rad "
                         f"({sol.message})")
    Rh, Rf, elbow, _ = poses(sol.x)
    R = {"humerus": Rh, "forearm": Rf, "stick": Rs, "airframe": np.eye(3)}
    org = {"humerus": oh, "forearm": elbow, "stick": st.pivot, "airframe": np.zeros(3)}
    for name in ("humerus", "forearm"):
        body = pm.bodies[name]
        x0[body.att.name] = np_matrix_to_quat(R[name])
        x0[body.pos.name] = org[name] + R[name] @ body.com
    x0[pm.bodies["stick"].pos.name] = st.pivot + Rs @ pm.bodies["stick"].com
    for name, (pa, ch) in CHAIN.items():
        Rp0 = post.pose(pa)[0] if pa != "airframe" else np.eye(3)
        Rc0 = post.pose(ch)[0] if ch != "stick" else np.eye(3)
        x0[pm.joint_springs[name].name] = np_matrix_to_quat(R[pa].T @ R[ch] @ (Rp0.T @ Rc0).T)
    for mu in pm.muscles:
        spec = mu["muscle"]
        a = org[spec.origin_body] + R[spec.origin_body] @ spec.origin
        b = org[spec.insertion_body] + R[spec.insertion_body] @ spec.insertion
        x0[mu["PE"].name] = b - a
    return x0
