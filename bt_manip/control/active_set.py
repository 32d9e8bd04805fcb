"""Explicit solution of the contact-force QP for one active set (the QP's fast path).

The contact-force QP of :mod:`bt_manip.control.forces` is, in contact-frame coordinates ``x``::

    min 1/2 x^T H x + g^T x   s.t.   A x = b,   l <= C x <= u

with ``H`` diagonal and, for a fixed grasp geometry, ``H, g, A, C, l, u`` constant: only the
wrench ``b`` changes from tick to tick. For a fixed *active set* S (the inequality rows that hold
with equality at the optimum, each at its lower or upper bound) the optimum solves the
equality-constrained problem with ``E = [A; C_S]``, ``e = [b; bound_S]``::

    mu = -(E H^-1 E^T)^-1 (e + E H^-1 g),      x = -H^-1 (g + E^T mu)

(stationarity ``H x + g + E^T mu = 0``), so ``x`` and the multipliers ``mu`` are affine in ``b``.
:class:`ActiveSetLaw` precomputes those two affine maps once. Evaluating it costs one small
matrix-vector product; its answer is *the* QP optimum exactly when the KKT conditions hold:

* every inactive row satisfies ``l - tol <= C x <= u + tol`` (primal feasibility);
* every upper-active multiplier is ``>= -tol``, every lower-active one ``<= tol`` (dual
  feasibility; the QP is strictly convex, so a KKT point is the unique optimum).

When they do not hold the law returns None and the caller solves the QP with ProxSuite, then
builds the law of the new active set (:func:`active_rows`). During a hold or a carry the active
set rarely changes, so most ticks take the explicit path. This is the online half of explicit
MPC; nothing is approximated: a law answer satisfies the same constraints and the same wrench
equation as ProxSuite's, to rounding rather than to ProxSuite's ``eps_abs``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

#: Feasibility tolerance of the KKT check (N, same units as the constraints and multipliers).
KKT_TOLERANCE = 1e-9
#: Rows within this distance of a bound (N) count as active when reading ProxSuite's solution.
ACTIVE_TOLERANCE = 1e-7
#: Largest condition number of ``E H^-1 E^T`` for which a law is built.
MAX_CONDITION = 1e10


def active_rows(
    values: NDArray[np.float64],
    lower: NDArray[np.float64],
    upper: NDArray[np.float64],
    tolerance: float = ACTIVE_TOLERANCE,
) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """Indices of the inequality rows at their lower and at their upper bound.

    Args:
        values: ``C x`` at a solution.
        lower, upper: the bounds ``l`` and ``u`` (``-inf`` / ``+inf`` for absent ones).
        tolerance: distance to a bound that still counts as on it.

    Returns:
        ``(lower_active, upper_active)``; a row at both (``l == u``) is listed as upper only.
    """
    at_upper = np.flatnonzero(values >= upper - tolerance)
    at_lower = np.flatnonzero(values <= lower + tolerance)
    upper_set = set(at_upper.tolist())
    return tuple(i for i in at_lower.tolist() if i not in upper_set), tuple(at_upper.tolist())


class ActiveSetLaw:
    """``x(b)`` and ``mu(b)`` of the QP for one active set, with the KKT check.

    Args:
        h_diagonal: (n,) diagonal of ``H`` (all > 0).
        g: (n,) linear cost.
        A: (m, n) equality matrix (the wrench map), m = 6 here.
        C: (p, n) inequality matrix.
        lower, upper: (p,) inequality bounds.
        lower_active, upper_active: the active set, row indices of ``C``.

    Raises:
        ValueError: the active constraints and the equalities are (numerically) dependent, so
            the multipliers are not unique (``E H^-1 E^T`` has a condition number above
            :data:`MAX_CONDITION`); the caller then keeps using ProxSuite.
    """

    def __init__(
        self,
        h_diagonal: NDArray[np.float64],
        g: NDArray[np.float64],
        A: NDArray[np.float64],  # noqa: N803 - the QP's own name
        C: NDArray[np.float64],  # noqa: N803
        lower: NDArray[np.float64],
        upper: NDArray[np.float64],
        lower_active: tuple[int, ...],
        upper_active: tuple[int, ...],
    ) -> None:
        self.lower_active = tuple(lower_active)
        self.upper_active = tuple(upper_active)
        active = list(self.lower_active + self.upper_active)
        m = len(A)
        E = np.vstack([A, C[active]])  # noqa: N806
        h_inverse = 1.0 / np.asarray(h_diagonal, dtype=float)
        weighted = E * h_inverse  # E H^-1
        normal = weighted @ E.T
        if np.linalg.cond(normal) > MAX_CONDITION:
            raise ValueError(
                f"active set lower={self.lower_active} upper={self.upper_active} is degenerate"
            )
        inverse = np.linalg.inv(normal)
        bounds = np.concatenate([lower[list(self.lower_active)], upper[list(self.upper_active)]])
        # mu = mu0 + K_mu b,  x = x0 + K_x b.
        mu0 = -inverse @ (np.concatenate([np.zeros(m), bounds]) + weighted @ g)
        k_mu = -inverse[:, :m]
        x0 = -h_inverse * (g + E.T @ mu0)
        k_x = -(h_inverse[:, None] * (E.T @ k_mu))
        # One stacked map v = c + K b: rows x (n), mu of the active rows (k), C x of the inactive
        # rows; and the box lo <= v <= hi that the KKT conditions put on it.
        inactive = [i for i in range(len(C)) if i not in set(active)]
        n_lower = len(self.lower_active)
        self._n = len(g)
        self._offset = np.concatenate([x0, mu0[m:], C[inactive] @ x0])
        self._gain = np.vstack([k_x, k_mu[m:], C[inactive] @ k_x])
        n_active = len(active)
        self._low = np.concatenate(
            [
                np.full(self._n, -np.inf),
                np.full(n_lower, -np.inf),  # lower-active multipliers <= tol
                np.full(n_active - n_lower, -KKT_TOLERANCE),  # upper-active multipliers >= -tol
                lower[inactive] - KKT_TOLERANCE,
            ]
        )
        self._high = np.concatenate(
            [
                np.full(self._n, np.inf),
                np.full(n_lower, KKT_TOLERANCE),
                np.full(n_active - n_lower, np.inf),
                upper[inactive] + KKT_TOLERANCE,
            ]
        )

    def solve(self, b: NDArray[np.float64]) -> NDArray[np.float64] | None:
        """The QP optimum ``x`` for wrench ``b`` if this active set is optimal there, else None."""
        v = self._gain @ b
        v += self._offset
        if (v >= self._low).all() and (v <= self._high).all():
            return v[: self._n]
        return None
