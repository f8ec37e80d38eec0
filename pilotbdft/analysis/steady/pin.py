"""Which periodic orbit: pinning the conserved quantities in harmonic balance.

The model's redundant states carry exact conservation laws, so its periodic orbits form a
family; the one time marching reaches from the equilibrium keeps the conserved values of
the equilibrium. Harmonic balance fixes the mean harmonic by W^T x(0) = target (W the left
null space of the equilibrium Jacobian A); a pin says where the target is.

* `LeafPin` (exact): the orbit's state at t = 0 lies on the leaf of the equilibrium
  (`bondgraph.invariant_leaf`), found from the generated equations when every invariant
  is of kinematic form (joint quaternions, muscle path vectors, quaternion norms: the
  pilot model's 34 after the linear ones are eliminated). Exact to the leaf's RK4 error
  (~1e-10 on the pilot at 5 m/s^2), whatever the amplitude, with no march.
* `DriftPin` (fallback, e.g. the exactly closed pivot, whose invariants include momenta):
  W^T x(0) = W^T x_from + dn, dn the drift of W^T x during the transient, second order in
  the amplitude (from the modal transient and second derivatives of f), from the
  equilibrium or from a state marched for a while (`prepare`), which leaves the formula
  only the transient that remains.
"""
from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np

from pilotbdft.bondgraph._core import BondGraphError
from pilotbdft.bondgraph.invariant_leaf import invariant_leaf, null_space_support
from pilotbdft.analysis.buffered import Buffered
from pilotbdft.analysis.native import native
from pilotbdft.analysis.solver_errors import SUNDIALS_QUIET

__all__ = ["PINS", "LeafPin", "DriftPin", "conserved_pin"]


PINS = ("auto", "leaf", "drift", "linear")
# RK4 steps along the leaf: on the pilot at 5 m/s^2 its gap along a tight march is 3e-9 with
# 2 steps and 1e-11 with 8 (fourth order), far below the solver's tolerance either way
LEAF_STEPS = 2


def conserved_pin(prob, kind="auto"):
    """The pin for prob (a `PeriodicProblem`): "leaf" (exact; BondGraphError if the
    invariants are not of kinematic form), "drift" (second order), "linear" (W^T x(0) =
    W^T x_eq, first order) or "auto": the leaf if it exists, else the drift."""
    if kind not in PINS:
        raise ValueError(f"pin must be one of {', '.join(PINS)}, got {kind!r}")
    if kind in ("auto", "leaf") and prob.W.shape[1]:
        S = prob.idx[null_space_support(prob.W)]
        try:
            return LeafPin(prob, _leaf_for(prob, S))
        except BondGraphError:
            if kind == "leaf":
                raise
    return DriftPin(prob, second_order=kind != "linear")


def _leaf_for(prob, S):
    """The leaf through prob's equilibrium, found once per point (parameters, equilibrium)
    of an Equations object and kept on it (finding it builds Jacobians of the model:
    ~0.2 s on the pilot), so problems of one setting at other amplitudes share it. Its
    coordinates are chosen at that point: a leaf found at another setting's point and
    reused would make a setting's result depend on which setting came first (a killed and
    resumed population run then differed from the uninterrupted one)."""
    count = prob.W.shape[1]
    point = (prob.pvec.tobytes(), prob.x_eq.tobytes(), count, np.sort(S).tobytes())
    from pilotbdft.bondgraph.memo import memo
    leaves = memo(prob.eq, "invariant_leaves", dict)
    if point not in leaves:
        leaf = _kept_leaf(prob, S, count)
        leaves[point] = dataclasses.replace(leaf, function=native(leaf.function))
    return leaves[point]


def _kept_leaf(prob, S, count):
    """`invariant_leaf` of prob's point, kept between processes (`io.kept`,
    keyed by the problem's point and S): its gap function as its serialized form (finding
    the leaf builds two Jacobians of the reduced model, ~0.25 s on the pilot; reading it
    back ~0.05 s)."""
    from pilotbdft.io.kept import kept_arrays
    from pilotbdft.bondgraph.invariant_leaf import InvariantLeaf
    key = getattr(prob, "point_key", None)

    def find():
        leaf = invariant_leaf(prob.eq, prob.pvec, prob.x_eq, states=S, count=count,
                              steps=LEAF_STEPS)
        return {"states": leaf.states, "eliminated": leaf.eliminated, "kept": leaf.kept,
                "x_ref": leaf.x_ref, "steps": leaf.steps,   # the text as UTF-8 bytes
                "function": np.frombuffer(leaf.function.serialize().encode(), np.uint8)}
    if key is None:   # a problem without a point key: found here, not kept
        got = find()
    else:
        got = kept_arrays("steady", "leaf", f"{key} {np.sort(S).tolist()} {count} {LEAF_STEPS}", find)
    return InvariantLeaf(np.asarray(got["states"], int), np.asarray(got["eliminated"], int),
                         np.asarray(got["kept"], int), np.asarray(got["x_ref"], float),
                         int(got["steps"]), ca.Function.deserialize(got["function"].tobytes().decode()))


class LeafPin:
    """W^T x(0) on the equilibrium's leaf: near it W^T d = W_E^T (d_E - T d_K), so the
    target is W^T x0 - W_E^T gap(x0) for the current guess x0 (a Newton step on the gap)."""
    exact, kind = True, "leaf"

    def __init__(self, prob, leaf):
        self.prob, self.leaf = prob, leaf
        self.W_E = prob.W[np.searchsorted(prob.idx, leaf.eliminated), :]
        self._gap = Buffered(leaf.function)     # leaf.gap, without conversion overhead
        self._gap.set(1, leaf.x_ref)
        self._gap.set(2, prob.pvec)

    def prepare(self, freq, *march):
        """Nothing to prepare: the leaf does not depend on the frequency."""

    def target(self, x0, X1, w):
        """Target of W^T x(0) for the feedback states x0 at t = 0."""
        p = self.prob
        x = p.x_eq.copy()
        x[p.idx] = x0
        return p.W.T @ x0 - self.W_E.T @ self._gap(x, None, None)[0].ravel()


class DriftPin:
    """W^T x(0) = W^T x_from + dn (second-order drift over the transient from x_from).
    `exact` only when there is nothing to pin (no conserved quantities: the bare stick)."""

    def __init__(self, prob, second_order=True):
        self.prob, self.x_from, self._march = prob, None, {}
        self.tables = self._second_order_tables() if (second_order and prob.W.shape[1]) else None
        self.exact = not prob.W.shape[1]
        self.kind = "none" if self.exact else ("drift" if second_order else "linear")

    def prepare(self, freq, pin_cycles=0, pin_seconds=0.0, pin_decay=0.0, pin_rtol=1e-5):
        """Take the conserved values from the state marched `pin_cycles` periods from the
        equilibrium (at least `pin_seconds`, and at least as long as the slowest dynamic
        mode of A takes to decay by `pin_decay`); none of them: from the equilibrium.
        A model without conserved quantities (the bare stick) has nothing to pin: no march."""
        if not self.prob.W.shape[1]:
            self.x_from = None
            return
        eig = self.prob.split.eigvals
        if pin_decay and eig.size:
            slowest = float(np.min(-eig.real))
            pin_seconds = max(pin_seconds, np.log(1.0 / pin_decay) / max(slowest, 1e-12))
        cycles = max(int(pin_cycles), int(np.ceil(float(pin_seconds) * float(freq))))
        self.x_from = self.marched_state(freq, cycles, pin_rtol) if cycles else None

    def target(self, x0, X1, w):
        """Target of W^T x(0) for the feedback states x0 at t = 0 and first harmonic X1."""
        p = self.prob
        base = p.x_eq[p.idx] if self.x_from is None else self.x_from
        return p.W.T @ base + self.offset(X1, x0, w, self.x_from)

    def _second_order_tables(self):
        """K_i = W^T f_xx[v_i, .] and S_i = W^T f_xu[v_i, d] for the dynamic modes v_i
        at the equilibrium, by central differences of the exact Jacobian (h^2 ~ 1e-10)."""
        p = self.prob
        sp, J = p.split, p.jacobian_fn()
        u0 = np.zeros(p.eq.u.numel())
        V = sp.right
        K, S = [], []
        scale = max(1e-3, float(np.max(np.abs(p.x_eq[p.idx]))))
        for i in range(V.shape[1]):
            dJ, dB = 0j, 0j
            for part, unit in ((V[:, i].real, 1.0), (V[:, i].imag, 1j)):
                nrm = np.max(np.abs(part))
                if nrm == 0:
                    continue
                h = 1e-5 * scale / nrm
                xp, xm = p.x_eq.copy(), p.x_eq.copy()
                xp[p.idx] += h * part
                xm[p.idx] -= h * part
                Jp, Bp = (np.array(m) for m in J(0.0, xp, u0, p.pvec))
                Jm, Bm = (np.array(m) for m in J(0.0, xm, u0, p.pvec))
                dJ = dJ + unit * (Jp - Jm)[np.ix_(p.idx, p.idx)] / (2 * h)
                dB = dB + unit * ((Bp - Bm)[p.idx] @ p.u_dir) / (2 * h)
            K.append(p.W.T @ dJ)
            S.append(p.W.T @ dB)
        K, S = np.array(K), np.array(S)
        lam = sp.eigvals
        KV = np.einsum("imn,nj->mij", K, V)                          # W^T f_xx[v_i, v_j]
        return K, S, KV * (-1.0 / (lam[:, None] + lam[None, :]))

    def offset(self, X1, x_start, w, x_from=None):
        """dn: drift of W^T x over the transient from x_from (default the equilibrium; a
        state at t = 0 of some period) to the orbit whose first harmonic is X1 and state
        at t = 0 is x_start (second order in the transient and the response)."""
        p = self.prob
        if self.tables is None:
            return np.zeros(p.W.shape[1])
        K, S, KVG = self.tables
        lam, Wl = p.split.eigvals, p.split.left
        x_from = p.x_eq[p.idx] if x_from is None else x_from
        beta = Wl.conj().T @ (x_from - x_start)                  # transient, modal
        U1 = p.amp / 2j
        dn = 0j
        for k, Xk, Uk in ((1, X1, U1), (-1, X1.conj(), np.conj(U1))):
            g = -1.0 / (lam + 1j * k * w)
            dn = dn + ((beta * g) @ K.reshape(K.shape[0], -1)).reshape(K.shape[1:]) @ Xk \
                + (S.T @ (beta * g)) * Uk
        dn = dn + 0.5 * (KVG.reshape(KVG.shape[0], -1) @ np.outer(beta, beta).ravel())
        return dn.real

    def marched_state(self, freq, cycles, rtol=1e-7):
        """Feedback states after `cycles` periods marched from the equilibrium (CVODES on
        the deviation from it scaled by the amplitude, as in `compiled.cycle_integrator`;
        one integrator per tolerance, time scaled by the number of periods)."""
        p = self.prob
        if rtol not in self._march:
            s_, eta = ca.MX.sym("s"), ca.MX.sym("eta", p.eq.nx)
            pf = ca.MX.sym("pf", p.pvec.size + 2)          # p, frequency, periods
            freq_s, k = pf[-2], pf[-1]
            amp = max(abs(p.amp), 1e-300)
            tau = k * s_                                       # time in periods
            u = ca.DM(p.u_dir) * p.amp * ca.sin(2 * ca.pi * tau)
            x = ca.DM(p.x_eq) + amp * eta
            ode = k * p.eq.function()(tau / freq_s, x, u, pf[:-2]) / (freq_s * amp)
            self._march[rtol] = ca.integrator("march", "cvodes", {"x": eta, "p": pf, "t": s_,
                                                                  "ode": ode}, 0.0, 1.0,
                                              {"abstol": rtol * 1e-2, "reltol": rtol,
                                               "max_num_steps": 200000, **SUNDIALS_QUIET})
        out = self._march[rtol](x0=np.zeros(p.eq.nx),
                                p=np.concatenate([p.pvec, [float(freq), float(cycles)]]))
        x = p.x_eq + abs(p.amp) * np.array(out["xf"]).ravel()
        return x[p.idx]
