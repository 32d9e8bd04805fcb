"""Contact-force allocation: which force each fingertip must push with to exert a desired wrench.

Given the fingertip contact points and inward surface normals on the object, and the wrench the
three contacts together must exert on the object, :class:`ContactForceAllocator` solves a small
dense quadratic programme with ProxSuite (``proxsuite.proxqp.dense``) for one world-frame force per
contact. Those forces are the ``f_j`` of eq. (1) of the seed report (see
:class:`bt_manip.control.command.FingertipSetpoint`).

Conventions
-----------
* World frame, SI units: points [m], forces [N], torques [N m].
* ``normals`` point *into* the object (the direction a fingertip pushes).
* A force is the force the contact exerts *on the object*; the stacked decision variable is
  ``f = (f_0, f_1, f_2)`` in R^9.
* The wrench is ``(F, tau)``: total force and total torque about the reference point ``centre``.
  To hold a 16 g object still against gravity, ``wrench = (0, 0, +m g, 0, 0, 0)``.

The friction model: inner linearised pyramid
--------------------------------------------
The Coulomb cone ``|f_t| <= mu f_n`` is replaced by a pyramid with ``n_facets`` faces whose edges
lie *on* the cone (the pyramid is inscribed in it, so every force the QP may choose is inside the
true cone). Edge ``k`` points along ``n + mu (cos(2 pi k / F) t1 + sin(2 pi k / F) t2)``;
facet ``k`` lies between edges ``k`` and ``k + 1`` and its constraint is

    (cos phi_k t1 + sin phi_k t2) . f  <=  mu cos(pi / F) (n . f),   phi_k = 2 pi k / F + pi / F,

i.e. the facets sit at the distance ``mu cos(pi / F)`` from the cone axis per unit normal force.
The tangent ``t1`` is the projection of world +z onto the contact plane (world +x when the normal is
vertical), so with an even facet count one edge points straight up and straight down: the full
``mu`` is available for lifting against gravity on a vertical face. ``t2 = n x t1``.

Bounds: ``min_normal_force <= n . f <= max_force cos(atan(mu))``. Inside the pyramid
``|f| <= (n . f) sqrt(1 + mu^2)``, so this bounds the force magnitude by ``max_force``.

Cost (exact problem)
--------------------
Deviation from a pure squeeze of ``target_normal_force`` along each normal:

    J(f) = sum_i [ normal_weight (n_i . f_i - s)^2 + tangential_weight |f_i - (n_i . f_i) n_i|^2 ]

with ``s = target_normal_force``, subject to the exact wrench equation ``G f = w`` (``G`` from
:func:`grasp_matrix`), the pyramids and the bounds. With unit weights ``J = sum_i |f_i - s n_i|^2``.

Fallback when the exact problem is infeasible
---------------------------------------------
If ProxSuite does not solve the exact problem, or its answer misses the wrench by more than
``wrench_tolerance``, a second QP keeps the pyramids and bounds hard and minimises the weighted
wrench error plus a small effort term:

    (G f - w)^T diag(wrench_weights) (G f - w) + fallback_effort_weight J(f).

The result then has ``feasible=False``, a ``message`` saying so and the residual ``wrench_error``.

Warm start
----------
Each of the two QPs keeps its ProxSuite object across calls and, after its first successful solve,
starts from the previous solution (``WARM_START_WITH_PREVIOUS_RESULT``). proxsuite 0.8.0 segfaults
if that option is set before the first ``solve()``, so the first solve of every fresh QP object is
a cold (equality-constrained initial guess) one.

Explicit laws
-------------
While the contacts stay the same (same ``points``, ``normals``, ``centre`` and ``up``, compared
exactly), only the wrench changes, and for a fixed active set the optimum is affine in it. After
each ProxSuite solve the allocator builds that law (:mod:`bt_manip.control.active_set`); the next
call
evaluates it and checks the KKT conditions, and calls ProxSuite only when they fail. A law answer
is the exact optimum (``iterations == 0``, ``message`` says so). Posing the problem in the object
frame, as ``HeldObjectCommand`` does, keeps a grasp's contacts constant, so nearly every tick of a
hold or carry takes the explicit path. ``ForceAllocatorConfig(explicit_law=False)`` turns it off.

Speed
-----
The QP is posed in contact-frame coordinates (see :class:`ContactForceAllocator`), so the cost,
pyramids and bounds are constant and only the 6 x 9 wrench matrix and the wrench change per call
(only the wrench while the contacts stay the same), and an explicit-law call skips ProxSuite
altogether. Measured call times: docs/forces_and_motion.md ("Implementation and speed").
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from bt_manip.control.active_set import ActiveSetLaw, active_rows
from bt_manip.validators import (
    finite_array,
    finite_vector,
    integer,
    non_negative_number,
    positive_int,
    positive_number,
)


def _import_portable_proxsuite():  # noqa: ANN202 - the proxsuite module
    """Import proxsuite with its portable (non-vectorised) build.

    proxsuite picks an AVX-512, AVX2 or portable build from the CPU at import. The AVX-512
    build of 0.8.0 returns solutions that depend on heap alignment (identical inputs, two
    answers ~1e-17 N apart, which grow into score differences between processes), which breaks
    bit-for-bit reproducible episodes. The portable build is deterministic and as fast for these
    9-variable problems (docs/forces_and_motion.md). proxsuite has no switch for this, so its
    CPU probe is told it runs on a machine without vector units for the import only. If
    proxsuite was already imported by someone else, that module is used as it is.
    """
    import platform
    import sys

    if "proxsuite" in sys.modules:
        return sys.modules["proxsuite"]
    machine = platform.machine
    platform.machine = lambda: "arm-portable-build"  # type: ignore[assignment]
    try:
        import proxsuite
    finally:
        platform.machine = machine  # type: ignore[assignment]
    return proxsuite


proxsuite = _import_portable_proxsuite()

_ProxQP = proxsuite.proxqp.dense.QP
_SOLVED = proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
_WARM = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
_COLD = proxsuite.proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS

#: Default wrench weights: 1 per N of force error, 1 / (0.02 m)^2 per (N m)^2 of torque error, so
#: that a torque error of 1 mN m costs as much as a force error of 50 mN (0.02 m is the cuboid's
#: short side, the typical lever arm of a fingertip about the cuboid centre).
DEFAULT_WRENCH_WEIGHTS = (1.0, 1.0, 1.0, 2500.0, 2500.0, 2500.0)


@dataclass(frozen=True)
class ForceAllocatorConfig:
    """Parameters of the contact-force QP.

    Attributes:
        mu: Coulomb friction coefficient between fingertip and object [-]. In this simulation the
            effective fingertip-cuboid friction is 0.5 (cuboid lateral friction 1.0 times the
            finger links' default 0.5, see TASK.md); the inner pyramid already leaves a margin of
            ``1 - cos(pi / n_facets)`` on the facets, pass a smaller mu for more.
        n_facets: Facet count of the inner linearised friction pyramid (>= 3); 4 or 8 typical.
        min_normal_force: Minimum normal force per contact, the squeeze [N].
        max_force: Maximum force magnitude per contact [N] (the TriFingerPro tip can push about
            2-3 N at the +-0.397 N m torque limit in typical grasp postures).
        target_normal_force: The normal force each contact is pulled towards by the cost [N].
        normal_weight: Weight of the normal-force deviation in the cost [1/N^2].
        tangential_weight: Weight of the tangential (friction) force in the cost [1/N^2].
        wrench_weights: (6,) weights of the force [1/N^2] and torque [1/(N m)^2] errors in the
            fallback problem.
        fallback_effort_weight: Weight of the effort cost relative to the wrench error in the
            fallback problem (small: the wrench comes first; > 0 keeps the answer unique).
        wrench_tolerance: Largest wrench residual (max abs over the 6 components, N and N m) that
            still counts as meeting the wrench exactly.
        eps_abs: ProxSuite absolute accuracy (primal and dual residuals).
        max_iter: ProxSuite outer-iteration cap per solve. Feasible problems here need at most
            about 20 (cold); the cap bounds the time spent on infeasible ones, where ProxSuite's
            infeasibility detection sometimes fails and runs to the cap (times per cap:
            docs/forces_and_motion.md).
        max_iter_in: ProxSuite inner-iteration cap per outer iteration.
        update_preconditioner: Recompute ProxSuite's Ruiz preconditioner at every call (an
            extra cost per call, docs/forces_and_motion.md); by default the one computed at the
            first call is kept, which is only a scaling and does not change the solution.
        explicit_law: While the contact geometry is unchanged, first try the explicit solution
            of the last active set (:mod:`bt_manip.control.active_set`), which is the exact optimum
            whenever its KKT check passes, and call ProxSuite only when it does not. False:
            ProxSuite at every call.
    """

    mu: float = 0.5
    n_facets: int = 4
    min_normal_force: float = 0.5
    max_force: float = 2.0
    target_normal_force: float = 0.5
    normal_weight: float = 1.0
    tangential_weight: float = 1.0
    wrench_weights: tuple[float, ...] = DEFAULT_WRENCH_WEIGHTS
    fallback_effort_weight: float = 1e-4
    wrench_tolerance: float = 1e-6
    eps_abs: float = 1e-9
    max_iter: int = 50
    max_iter_in: int = 50
    update_preconditioner: bool = False
    explicit_law: bool = True

    def __post_init__(self) -> None:
        non_negative_number(self.mu, "ForceAllocatorConfig.mu")
        integer(self.n_facets, "ForceAllocatorConfig.n_facets", low=3)
        non_negative_number(self.min_normal_force, "ForceAllocatorConfig.min_normal_force")
        positive_number(self.max_force, "ForceAllocatorConfig.max_force")
        non_negative_number(self.target_normal_force, "ForceAllocatorConfig.target_normal_force")
        positive_number(self.normal_weight, "ForceAllocatorConfig.normal_weight")
        positive_number(self.tangential_weight, "ForceAllocatorConfig.tangential_weight")
        positive_number(self.fallback_effort_weight, "ForceAllocatorConfig.fallback_effort_weight")
        positive_number(self.wrench_tolerance, "ForceAllocatorConfig.wrench_tolerance")
        positive_number(self.eps_abs, "ForceAllocatorConfig.eps_abs")
        for name in ("max_iter", "max_iter_in"):
            positive_int(getattr(self, name), f"ForceAllocatorConfig.{name}")
        weights = finite_vector(self.wrench_weights, 6, "ForceAllocatorConfig.wrench_weights")
        if np.any(weights <= 0):
            raise ValueError(
                f"ForceAllocatorConfig.wrench_weights must be 6 finite values > 0, "
                f"got {self.wrench_weights!r}"
            )
        object.__setattr__(self, "wrench_weights", tuple(float(w) for w in weights))
        if self.min_normal_force > self.max_normal_force:
            raise ValueError(
                f"ForceAllocatorConfig.min_normal_force ({self.min_normal_force} N) exceeds the "
                f"normal force allowed by max_force ({self.max_normal_force:.4g} N = max_force "
                f"cos(atan(mu)))"
            )

    @property
    def max_normal_force(self) -> float:
        """Upper bound on each normal force [N]: ``max_force cos(atan(mu))``."""
        return self.max_force / math.sqrt(1.0 + self.mu**2)


@dataclass(frozen=True)
class ForceAllocation:
    """Result of one allocation.

    Attributes:
        forces: (n, 3) force each contact exerts on the object, world frame [N].
        feasible: True when ``forces`` meet the requested wrench within ``wrench_tolerance`` while
            satisfying the pyramids and bounds.
        wrench_error: (6,) achieved minus requested wrench, (N, N m) about ``centre``.
        solve_time_us: Wall time of the ProxSuite update + solve calls [us] (both QPs when the
            fallback ran). Diagnostic only.
        message: What happened, in one line.
        iterations: ProxSuite iterations (summed over both QPs when the fallback ran).
        total_time_us: Wall time of the whole ``allocate`` call, matrix building included [us].
    """

    forces: NDArray[np.float64]
    feasible: bool
    wrench_error: NDArray[np.float64]
    solve_time_us: float
    message: str
    iterations: int
    total_time_us: float = field(default=0.0)


def _max_abs(vector: NDArray[np.float64]) -> float:
    """``max |v_i|`` of a short vector, as ``np.max(np.abs(v))`` (NaN propagates) but cheaper."""
    values = vector.tolist()
    if math.isfinite(sum(values)):
        return max(map(abs, values))
    return float(np.max(np.abs(vector)))


_WORLD_UP = (0.0, 0.0, 1.0)


def _unit_up(up: ArrayLike) -> tuple[float, float, float]:
    """``up`` as a unit (3,) tuple of floats; ValueError for a wrong shape, NaN or zero."""
    x, y, z = finite_array(up, (3,), "up").tolist()
    norm = math.sqrt(x * x + y * y + z * z)
    if not norm > 1e-9:
        raise ValueError(f"up must be a non-zero vector, got {[x, y, z]}")
    return (x / norm, y / norm, z / norm)


def _unit_normals(normals: ArrayLike, n_contacts: int) -> NDArray[np.float64]:
    array = finite_array(normals, (n_contacts, 3), "normals")
    norms = np.sqrt(np.einsum("ij,ij->i", array, array))
    if np.max(np.abs(norms - 1.0)) > 1e-3:
        raise ValueError(f"normals must be unit vectors, got norms {norms.tolist()}")
    return array / norms[:, None]


def _skew(vectors: NDArray[np.float64]) -> NDArray[np.float64]:
    """(n, 3) vectors -> (n, 3, 3) cross-product matrices, ``skew(a) @ b == a x b``."""
    out = np.zeros((len(vectors), 3, 3))
    x, y, z = vectors[:, 0], vectors[:, 1], vectors[:, 2]
    out[:, 0, 1], out[:, 0, 2] = -z, y
    out[:, 1, 0], out[:, 1, 2] = z, -x
    out[:, 2, 0], out[:, 2, 1] = -y, x
    return out


def grasp_matrix(points: ArrayLike, centre: ArrayLike) -> NDArray[np.float64]:
    """Grasp matrix ``G`` (6, 3n) mapping stacked contact forces to the wrench about ``centre``.

    Args:
        points: (n, 3) contact points, world frame [m].
        centre: (3,) reference point of the torque, world frame [m].

    Returns:
        ``G`` with ``G @ f = (sum f_i, sum (p_i - centre) x f_i)`` for ``f = (f_0, ..., f_{n-1})``.
    """
    points_array = np.asarray(points, dtype=float)
    if points_array.ndim != 2 or points_array.shape[1] != 3:
        raise ValueError(f"points must have shape (n, 3), got {points_array.shape}")
    centre_array = finite_array(centre, (3,), "centre")
    n = len(points_array)
    matrix = np.empty((6, 3 * n))
    matrix[:3] = np.tile(np.eye(3), n)
    matrix[3:] = _skew(points_array - centre_array).transpose(1, 0, 2).reshape(3, 3 * n)
    return matrix


def contact_frames(normals: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Tangent bases ``(t1, t2)``, each (n, 3), for unit normals (n, 3).

    ``t1`` is world +z projected onto the contact plane (world +x for near-vertical normals),
    ``t2 = n x t1``; ``(t1, t2, n)`` is right-handed. Closed form: with
    ``s = sqrt(nx^2 + ny^2)``, ``t1 = (e_z - nz n) / s`` and ``t2 = (ny, -nx, 0) / s``.
    """
    nx, ny, nz = normals[:, 0], normals[:, 1], normals[:, 2]
    planar = np.sqrt(nx * nx + ny * ny)
    if planar.min() < 1e-6:
        return _contact_frames_general(normals)
    t1 = normals * (-nz / planar)[:, None]
    t1[:, 2] += 1.0 / planar
    t2 = np.zeros_like(normals)
    t2[:, 0] = ny / planar
    t2[:, 1] = -nx / planar
    return t1, t2


def _contact_frames_general(
    normals: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """:func:`contact_frames` for any normals, including vertical ones (reference: +z, else +x)."""
    reference = np.zeros_like(normals)
    planar = np.hypot(normals[:, 0], normals[:, 1])
    reference[planar >= 1e-6, 2] = 1.0
    reference[planar < 1e-6, 0] = 1.0
    t1 = reference - np.sum(reference * normals, axis=1)[:, None] * normals
    t1 /= np.linalg.norm(t1, axis=1)[:, None]
    return t1, np.cross(normals, t1)


def pyramid_facet_rows(
    normals: NDArray[np.float64], mu: float, n_facets: int
) -> NDArray[np.float64]:
    """Facet rows ``a`` (n, F, 3) of the inner pyramid: ``f_i`` is allowed iff ``a[i] @ f_i <= 0``.

    ``normals`` are (n, 3) unit normals, world frame; see the module docstring for the geometry.
    """
    t1, t2 = contact_frames(normals)
    phi = 2.0 * np.pi * np.arange(n_facets) / n_facets + np.pi / n_facets
    directions = (
        np.cos(phi)[None, :, None] * t1[:, None, :] + np.sin(phi)[None, :, None] * t2[:, None, :]
    )
    return directions - mu * math.cos(math.pi / n_facets) * normals[:, None, :]


def pyramid_edges(normals: NDArray[np.float64], mu: float, n_facets: int) -> NDArray[np.float64]:
    """Edge directions (n, F, 3) of the inner pyramid (on the cone surface, unit normal part)."""
    t1, t2 = contact_frames(normals)
    theta = 2.0 * np.pi * np.arange(n_facets) / n_facets
    tangents = (
        np.cos(theta)[None, :, None] * t1[:, None, :]
        + np.sin(theta)[None, :, None] * t2[:, None, :]
    )
    return normals[:, None, :] + mu * tangents


def is_force_closure(points: ArrayLike, normals: ArrayLike, mu: float, n_facets: int = 4) -> bool:
    """Whether the contacts, with friction limited to the inner pyramid, form a force closure.

    The grasp is force closure iff the wrenches of the pyramid edges positively span R^6: the
    (6, n F) edge-wrench matrix has rank 6 and some strictly positive combination of its columns
    is zero (an LP: find ``lambda >= 1`` with ``W lambda = 0``, solved with scipy's HiGHS). The
    torque rows are scaled by 1 / (0.02 m) so the rank test does not depend on the units. Being
    based on the inner pyramid, the test is conservative.

    Args:
        points: (n, 3) contact points, world frame [m].
        normals: (n, 3) inward unit normals, world frame.
        mu: friction coefficient (>= 0).
        n_facets: pyramid facet count (>= 3).
    """
    from scipy.optimize import linprog

    points_array = np.asarray(points, dtype=float)
    if (
        points_array.ndim != 2
        or points_array.shape[1] != 3
        or not np.all(np.isfinite(points_array))
    ):
        raise ValueError(f"points must be a finite (n, 3) array, got shape {points_array.shape}")
    unit_normals = _unit_normals(normals, len(points_array))
    non_negative_number(mu, "mu")
    integer(n_facets, "n_facets", low=3)
    edges = pyramid_edges(unit_normals, float(mu), int(n_facets))
    centre = points_array.mean(axis=0)
    lever = (points_array - centre) / 0.02
    torques = np.cross(lever[:, None, :], edges)
    wrenches = np.concatenate([edges, torques], axis=2).reshape(-1, 6).T
    if np.linalg.matrix_rank(wrenches, tol=1e-9) < 6:
        return False
    n_columns = wrenches.shape[1]
    result = linprog(
        c=np.zeros(n_columns),
        A_eq=wrenches,
        b_eq=np.zeros(6),
        bounds=[(1.0, None)] * n_columns,
        method="highs",
    )
    return bool(result.status == 0)


def _wrench_matrix_in_contact_frames(
    points: list[list[float]],
    normals: list[list[float]],
    centre: list[float],
    up: tuple[float, float, float] = (0.0, 0.0, 1.0),
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``A = G R`` (6, 3n) and the contact frames (n, 3 axes (t1, t2, n), 3), from Python lists.

    See :func:`_wrench_matrix_and_frame_rows`, which returns the frames as Python floats.
    """
    matrix, frames = _wrench_matrix_and_frame_rows(points, normals, centre, up)
    return matrix, np.array(frames)


def _wrench_matrix_and_frame_rows(
    points: list[list[float]],
    normals: list[list[float]],
    centre: list[float],
    up: tuple[float, float, float] = (0.0, 0.0, 1.0),
) -> tuple[NDArray[np.float64], list[tuple[tuple[float, float, float], ...]]]:
    """``A = G R`` (6, 3n) and the contact frames ``[(t1, t2, n), ...]`` as Python floats.

    Column ``3 i + j`` of ``A`` is the wrench about ``centre`` of a unit force along axis ``j`` of
    contact ``i``. Normals are checked (unit within 1e-3) and renormalised. ``t1`` is the unit
    vector ``up`` projected onto the contact plane (when ``up`` is within 1e-6 of the normal: the
    coordinate axis least aligned with the normal, projected), ``t2 = n x t1``; with the default
    ``up`` (+z of the points' frame) these are the frames of :func:`contact_frames`.

    This runs on Python floats on purpose: for three contacts that is faster than the same
    arithmetic as vectorised numpy on (3, 3) arrays, because every numpy call on a tiny array has
    a fixed overhead and there is no large array to amortise it (docs/forces_and_motion.md).
    """
    cx, cy, cz = centre
    ux, uy, uz = up
    force_rows: tuple[list[float], ...] = ([], [], [])
    torque_rows: tuple[list[float], ...] = ([], [], [])
    frames = []
    for index, ((px, py, pz), (nx, ny, nz)) in enumerate(zip(points, normals, strict=True)):
        norm = math.sqrt(nx * nx + ny * ny + nz * nz)
        if abs(norm - 1.0) > 1e-3:
            raise ValueError(f"normals must be unit vectors, normals[{index}] has norm {norm:.6g}")
        nx, ny, nz = nx / norm, ny / norm, nz / norm
        along = ux * nx + uy * ny + uz * nz
        tx, ty, tz = ux - along * nx, uy - along * ny, uz - along * nz
        planar = math.sqrt(tx * tx + ty * ty + tz * tz)
        if planar <= 1e-6:  # up is (anti)parallel to the normal: use the least aligned axis
            magnitudes = (abs(nx), abs(ny), abs(nz))
            axis = magnitudes.index(min(magnitudes))
            reference = [0.0, 0.0, 0.0]
            reference[axis] = 1.0
            along = (nx, ny, nz)[axis]
            tx, ty, tz = (
                reference[0] - along * nx,
                reference[1] - along * ny,
                reference[2] - along * nz,
            )
            planar = math.sqrt(tx * tx + ty * ty + tz * tz)
        inverse = 1.0 / planar
        t1 = (tx * inverse, ty * inverse, tz * inverse)
        t2 = (ny * t1[2] - nz * t1[1], nz * t1[0] - nx * t1[2], nx * t1[1] - ny * t1[0])
        rx, ry, rz = px - cx, py - cy, pz - cz
        for ax, ay, az in (t1, t2, (nx, ny, nz)):
            force_rows[0].append(ax)
            force_rows[1].append(ay)
            force_rows[2].append(az)
            torque_rows[0].append(ry * az - rz * ay)
            torque_rows[1].append(rz * ax - rx * az)
            torque_rows[2].append(rx * ay - ry * ax)
        frames.append((t1, t2, (nx, ny, nz)))
    return np.array(force_rows + torque_rows), frames


class _WarmQP:
    """One ProxSuite dense QP whose constant data is set once and that warm-starts after its
    first successful solve (never before: proxsuite 0.8.0 segfaults)."""

    def __init__(
        self, dims: tuple[int, int, int], config: ForceAllocatorConfig, **constant: NDArray
    ) -> None:
        self._dims = dims
        self._config = config
        self._constant = constant
        self.reset()

    def reset(self) -> None:
        """Drop the ProxSuite object: the next solve initialises a fresh one, cold-started."""
        self.qp = _ProxQP(*self._dims)
        self.qp.settings.eps_abs = self._config.eps_abs
        self.qp.settings.eps_rel = 0.0
        self.qp.settings.max_iter = int(self._config.max_iter)
        self.qp.settings.max_iter_in = int(self._config.max_iter_in)
        self.qp.settings.initial_guess = _COLD
        self._initialised = False
        self._warm = False

    @property
    def initialised(self) -> bool:
        """Whether the ProxSuite object holds data (``solve`` then updates only what changed)."""
        return self._initialised

    def solve(self, **changing: NDArray) -> tuple[NDArray[np.float64], str, int]:
        """Solve with new values of the ``changing`` data; return ``(x, status, iterations)``.

        ``status`` is ProxSuite's status name, ``"PROXQP_SOLVED"`` on success.
        """
        if self._initialised:
            self.qp.update(**changing, update_preconditioner=self._config.update_preconditioner)
        else:
            self.qp.init(**self._constant, **changing)
            self._initialised = True
        self.qp.solve()
        info = self.qp.results.info
        iterations = int(info.iter)
        if info.status != _SOLVED and self._warm:
            # Warm starts from a very different previous problem (e.g. a new grasp) can make
            # ProxSuite report a feasible problem as primal infeasible (how often:
            # docs/forces_and_motion.md). Retry from a cold start before believing it.
            self.qp.settings.initial_guess = _COLD
            self.qp.solve()
            info = self.qp.results.info
            iterations += int(info.iter)
            self.qp.settings.initial_guess = _WARM
        solved = info.status == _SOLVED
        if solved and not self._warm:
            # Only after a first successful solve is warm-starting safe (proxsuite 0.8.0).
            self.qp.settings.initial_guess = _WARM
            self._warm = True
        x = np.array(self.qp.results.x)
        status = info.status.name
        if not solved and self._warm:
            # A failed solve's iterate is no start point for the next tick.
            self.reset()
        return x, status, iterations


class ContactForceAllocator:
    """Allocate contact forces for a desired object wrench with a warm-started ProxSuite QP.

    See the module docstring for the exact problem, the fallback and the friction model.

    Implementation: the decision variable of contact ``i`` is its force in the contact frame,
    ``x_i = (f . t1_i, f . t2_i, f . n_i)``. In those coordinates the pyramids, the normal-force
    bounds and the effort cost are the same constant matrices at every call; only the wrench
    equation ``A x = w`` with ``A = G R`` (``R`` the block-diagonal contact frames) changes. So a
    call computes the frames and ``A`` with a handful of vectorised numpy operations and updates
    only ``A`` and ``b`` in ProxSuite.

    Args:
        config: QP parameters.
        n_contacts: number of contacts (3 for the TriFinger).
    """

    def __init__(self, config: ForceAllocatorConfig | None = None, n_contacts: int = 3) -> None:
        if config is None:
            config = ForceAllocatorConfig()
        if not isinstance(config, ForceAllocatorConfig):
            raise TypeError(f"config must be a ForceAllocatorConfig, got {type(config).__name__}")
        positive_int(n_contacts, "n_contacts")
        self.config = config
        self.n_contacts = n = n_contacts
        facets = config.n_facets
        n_var = 3 * n
        # Constant contact-frame matrices: cost, pyramids, bounds.
        per_contact_h = 2.0 * np.array(
            [config.tangential_weight, config.tangential_weight, config.normal_weight]
        )
        self._H = np.diag(np.tile(per_contact_h, n))
        self._g = np.tile([0.0, 0.0, -2.0 * config.normal_weight * config.target_normal_force], n)
        phi = 2.0 * np.pi * np.arange(facets) / facets + np.pi / facets
        facet_block = np.column_stack(
            [np.cos(phi), np.sin(phi), np.full(facets, -config.mu * math.cos(math.pi / facets))]
        )
        self._C = np.vstack(
            [np.kron(np.eye(n), facet_block), np.kron(np.eye(n), [[0.0, 0.0, 1.0]])]
        )
        self._lower = np.concatenate(
            [np.full(n * facets, -np.inf), np.full(n, config.min_normal_force)]
        )
        self._upper = np.concatenate([np.zeros(n * facets), np.full(n, config.max_normal_force)])
        self._weights = np.asarray(config.wrench_weights)
        n_in = len(self._C)
        bounds = {"C": self._C, "l": self._lower, "u": self._upper}
        self._exact = _WarmQP((n_var, 6, n_in), config, H=self._H, g=self._g, **bounds)
        self._fallback = _WarmQP((n_var, 0, n_in), config, **bounds)
        # Geometry cache: the last (points, normals, centre) as lists, its wrench matrix and
        # frames, whether the exact QP holds that matrix, and the explicit laws of its active sets.
        self._geometry: tuple[list, list, list, tuple[float, float, float]] | None = None
        self._matrix = np.zeros((6, n_var))
        self._frames: list[tuple[tuple[float, float, float], ...]] = []
        self._matrix_in_qp = False
        self._laws: dict[tuple[tuple[int, ...], tuple[int, ...]], ActiveSetLaw | None] = {}
        self._law: ActiveSetLaw | None = None

    def reset_warm_start(self) -> None:
        """Forget previous solutions: the next solve of each QP is a cold ProxSuite start (the
        explicit laws of the current geometry are forgotten too)."""
        self._exact.reset()
        self._fallback.reset()
        self._matrix_in_qp = False
        self._laws.clear()
        self._law = None

    def _set_geometry(
        self, points: list, normals: list, centre: list, up: tuple[float, float, float]
    ) -> None:
        """Build the wrench matrix and frames of new contacts; forget the old laws."""
        self._matrix, self._frames = _wrench_matrix_and_frame_rows(points, normals, centre, up)
        self._geometry = (points, normals, centre, up)
        self._matrix_in_qp = False
        self._laws.clear()
        self._law = None

    def _learn_active_set(self, x: NDArray[np.float64], wrench: NDArray[np.float64]) -> None:
        """Make the law of ``x``'s active set (a ProxSuite optimum) the one tried next."""
        key = active_rows(self._C @ x, self._lower, self._upper)
        if key not in self._laws:
            try:
                law: ActiveSetLaw | None = ActiveSetLaw(
                    np.diag(self._H), self._g, self._matrix, self._C, self._lower, self._upper, *key
                )
            except ValueError:  # dependent active rows: no unique explicit law, keep ProxSuite
                law = None
            if law is not None:
                check = law.solve(wrench)
                # A law that disagrees with the solution it was read from is never used.
                if check is not None and _max_abs(check - x) > 1e-6:
                    law = None
            self._laws[key] = law
        self._law = self._laws[key]

    @staticmethod
    def _world_forces(
        x: NDArray[np.float64], frames: list[tuple[tuple[float, float, float], ...]]
    ) -> NDArray[np.float64]:
        """Contact-frame solution (3n,) -> world forces (n, 3): ``f_i = sum_a x_ia axis_ia``.

        ``frames`` are the per-contact axes ``(t1, t2, n)`` from
        :func:`_wrench_matrix_and_frame_rows` (Python floats: cheaper than an einsum here).
        """
        values = x.tolist()
        forces = []
        for i, ((ax, ay, az), (bx, by, bz), (nx, ny, nz)) in enumerate(frames):
            u, v, w = values[3 * i : 3 * i + 3]
            forces.append(
                (u * ax + v * bx + w * nx, u * ay + v * by + w * ny, u * az + v * bz + w * nz)
            )
        return np.array(forces)

    def _met(
        self,
        x: NDArray[np.float64],
        frames: list[tuple[tuple[float, float, float], ...]],
        error: NDArray[np.float64],
        solve_us: float,
        message: str,
        iterations: int,
        start: float,
    ) -> ForceAllocation:
        """The result of a solve that met the wrench exactly (``start``: perf_counter at entry)."""
        return ForceAllocation(
            forces=self._world_forces(x, frames),
            feasible=True,
            wrench_error=error,
            solve_time_us=solve_us,
            message=message,
            iterations=iterations,
            total_time_us=(time.perf_counter() - start) * 1e6,
        )

    def allocate(
        self,
        points: ArrayLike,
        normals: ArrayLike,
        wrench: ArrayLike,
        centre: ArrayLike,
        *,
        up: ArrayLike | None = None,
    ) -> ForceAllocation:
        """Forces (n, 3) the contacts must exert on the object to produce ``wrench``.

        All vectors are in one frame, the world frame unless the caller poses the problem in
        another (``HeldObjectCommand`` uses the object frame, where a grasp's contacts are
        constant, so the explicit laws stay valid for the whole grasp); ``forces`` and
        ``wrench_error`` come back in that frame.

        Args:
            points: (n, 3) contact points [m].
            normals: (n, 3) inward unit normals (pointing into the object).
            wrench: (6,) desired total force [N] and torque about ``centre`` [N m].
            centre: (3,) torque reference point [m] (e.g. the object centre).
            up: (3,) unit direction the pyramids' first edge is turned towards (the world's up
                direction expressed in the problem's frame); default +z.
        """
        start = time.perf_counter()
        n = self.n_contacts
        wrench_array = finite_array(wrench, (6,), "wrench")
        geometry = (
            finite_array(points, (n, 3), "points").tolist(),
            finite_array(normals, (n, 3), "normals").tolist(),
            finite_array(centre, (3,), "centre").tolist(),
            _WORLD_UP if up is None else _unit_up(up),
        )
        if geometry != self._geometry:
            self._set_geometry(*geometry)
        matrix, frames = self._matrix, self._frames
        tolerance = self.config.wrench_tolerance

        solve_start = time.perf_counter()
        law = self._law if self.config.explicit_law else None
        x = None if law is None else law.solve(wrench_array)
        if x is not None:
            solve_us = (time.perf_counter() - solve_start) * 1e6
            error = matrix @ x - wrench_array
            if _max_abs(error) <= tolerance:
                message = "exact wrench met (explicit law of the last active set)"
                return self._met(x, frames, error, solve_us, message, 0, start)
        if self._matrix_in_qp and self._exact.initialised:
            x, status, iterations = self._exact.solve(b=wrench_array)
        else:
            x, status, iterations = self._exact.solve(A=matrix, b=wrench_array)
        self._matrix_in_qp = self._exact.initialised  # False again after a failed solve's reset
        solved = status == _SOLVED.name
        solve_us = (time.perf_counter() - solve_start) * 1e6
        error = matrix @ x - wrench_array
        worst = _max_abs(error)
        if solved and worst <= tolerance:
            if self.config.explicit_law:
                self._learn_active_set(x, wrench_array)
            return self._met(x, frames, error, solve_us, "exact wrench met", iterations, start)

        reason = status if not solved else f"residual {worst:.3g}"
        weighted = matrix.T * self._weights
        effort = self.config.fallback_effort_weight
        fallback_start = time.perf_counter()
        x, fallback_status, fallback_iterations = self._fallback.solve(
            H=2.0 * weighted @ matrix + effort * self._H,
            g=-2.0 * weighted @ wrench_array + effort * self._g,
        )
        solve_us += (time.perf_counter() - fallback_start) * 1e6
        if not np.all(np.isfinite(x)):
            x = np.tile([0.0, 0.0, self.config.min_normal_force], n)
        error = matrix @ x - wrench_array
        worst = _max_abs(error)
        feasible = worst <= tolerance
        message = (
            f"wrench infeasible under the friction pyramids and force bounds ({reason}); "
            f"best effort (fallback {fallback_status}): max wrench error {worst:.3g}"
        )
        if feasible:
            message = f"exact QP failed ({reason}); fallback met the wrench within tolerance"
        return ForceAllocation(
            forces=self._world_forces(x, frames),
            feasible=feasible,
            wrench_error=error,
            solve_time_us=solve_us,
            message=message,
            iterations=iterations + fallback_iterations,
            total_time_us=(time.perf_counter() - start) * 1e6,
        )
