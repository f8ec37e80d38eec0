"""The full model behind harmonic balance's solved states: their expansion to the full
state, and the full model's native rates and Jacobian, built once per model and kept on
its Equations (every setting, reduction and pilot of the model shares them)."""
from __future__ import annotations

import numpy as np

from pilotbdft.bondgraph.reduction import ReducedEquations
from pilotbdft.analysis.linear.modal import jacobian_function
from pilotbdft.analysis.native import native

__all__ = ["FullSpace", "kept", "model_jacobian", "prepare_model", "native_functions",
           "jacobian_library"]


class FullSpace:
    """The full model's state from the solved (feedback) states X: x = x_base + P_idx X
    (a reduction's expansion x = P x_r + Q c, or the identity), the full model's rates as
    native code (one library for every reduction, setting and pilot of a model), and the
    rows of the solved rates among the full ones."""

    def __init__(self, eq, x_eq, pvec, idx):
        if isinstance(eq, ReducedEquations):
            self.base, self.rows = eq.full, eq.kept[idx]
            self.p_full = pvec[:int(eq.full.p.numel())]      # the rest is c
            x_full, self.P_idx = eq.expand_state(x_eq, pvec), eq.expansion()[0][:, idx]
        else:
            self.base, self.rows, self.p_full = eq, idx, pvec
            x_full, self.P_idx = x_eq.copy(), np.eye(eq.nx)[:, idx]
        self.x_base = x_full - self.P_idx @ x_eq[idx]
        base = self.base
        self.rates = kept(base, "_native_rates", lambda: native(base.function()))

    def expand(self, X):
        return self.x_base[:, None] + self.P_idx @ X


def model_jacobian(eq):
    """The model's Jacobian function, native unless native code is off (see jacobian_fn)."""
    base = eq.full if isinstance(eq, ReducedEquations) else eq
    # kept whatever native() returns: it compiles on first need, and does not try again
    # in this process after a failure
    fn = kept(base, "_native_jacobian", lambda: _native_jacobian(base))
    if base is eq:
        return fn
    return kept(eq, "_jacobian_through", lambda: eq.jacobian_through(fn))


def _native_jacobian(base):
    """``native(jacobian_function(base))``, without building the symbolic Jacobian when
    its library is in the cache: the library is keyed by what determines the function
    (`jacobian_library`), not by its serialized form, whose building and serialising cost
    ~0.25 s each on the pilot, a new process's largest setup cost."""
    import casadi as ca

    from pilotbdft.analysis.native import native_library
    path = native_library(*jacobian_library(base))
    return ca.external("lin", path) if path else jacobian_function(base)


def jacobian_library(base):
    """The native library of base's Jacobian function (`analysis.linear.modal
    .jacobian_function`), keyed by what determines it: the model's rates (the sha256 of
    its serialized ``ode`` function), CasADi's version and the source hash of the code
    that builds it (`pilotbdft._code`).

    Parameters
    ----------
    base : Equations
        The full model.

    Returns
    -------
    analysis.native.Library
        Named "lin"; its functions are built only when it is compiled.

    Examples
    --------
    >>> from pilotbdft.pilot.assembly import build_pilot_model
    >>> eq = build_pilot_model(with_pilot=False).equations()
    >>> lib = jacobian_library(eq)
    >>> lib.name, len(lib.key), lib.key == jacobian_library(eq).key
    ('lin', 64, True)
    """
    import hashlib

    import casadi as ca

    from pilotbdft._code import source_hash
    from pilotbdft.analysis.native import Library
    from pilotbdft.analysis.steady.setup_cache import rates_digest
    key = hashlib.sha256("\n".join([rates_digest(base), ca.__version__,
                                    source_hash("pilotbdft.analysis.linear.modal")]).encode())
    return Library("lin", key.hexdigest(), lambda: [jacobian_function(base)])


def kept(obj, name, make, keep_if=None):
    """make(), kept on obj under `name` when keep_if holds (`bondgraph.memo.memo`)."""
    from pilotbdft.bondgraph.memo import memo
    return memo(obj, name, make, keep_if)


def prepare_model(eq):
    """Build (kept on eq) the Jacobian and the native rates every `PeriodicProblem` of eq
    evaluates, so that one set up later, on any thread, only evaluates (~0.5 s, pilot,
    when the Jacobian's library is not in the cache yet: `jacobian_library`)."""
    model_jacobian(eq)
    kept(eq, "_native_rates", lambda: native(eq.function()))


def native_functions(eq) -> list:
    """The libraries `prepare_model` loads for eq (the full model's Jacobian and eq's
    rates), named and keyed as it asks for them, for `analysis.native.beside` to compile
    them ahead of their first use.

    Parameters
    ----------
    eq : Equations or ReducedEquations
        The model.

    Returns
    -------
    list of analysis.native.Library

    Examples
    --------
    >>> from pilotbdft.pilot.assembly import build_pilot_model
    >>> [lib.name for lib in native_functions(build_pilot_model(with_pilot=False).equations())]
    ['lin', 'ode']
    """
    from pilotbdft.analysis.native import Library
    base = eq.full if isinstance(eq, ReducedEquations) else eq
    return [jacobian_library(base), Library.of(eq.function())]
