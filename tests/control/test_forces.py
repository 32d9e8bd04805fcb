"""Tests of the ProxSuite contact-force allocation (bt_manip.control.forces)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from bt_manip.control.forces import (
    ContactForceAllocator,
    ForceAllocatorConfig,
    contact_frames,
    grasp_matrix,
    is_force_closure,
    pyramid_edges,
    pyramid_facet_rows,
)

HALF_EXTENTS = np.array([0.01, 0.04, 0.01])  # 2 x 8 x 2 cm cuboid, long axis = object y
MASS = 0.016
GRAVITY_HOLD = np.array([0.0, 0.0, MASS * 9.81, 0.0, 0.0, 0.0])
FACET_TOL = 1e-7  # N: ProxSuite primal accuracy is 1e-9, leave margin for the rotation to world


def pinch_grasp(rng: np.random.Generator, perturbation: float = 0.004):
    """A seed-team pinch on a randomly posed cuboid: (points, normals, centre), world frame.

    One contact centred on the -x long side face, two on the +x face at y = +-2 cm, each moved
    randomly within its face by up to ``perturbation`` [m] (in y and z).
    """
    local_points = np.array([[-0.01, 0.0, 0.0], [0.01, 0.02, 0.0], [0.01, -0.02, 0.0]])
    local_points[:, 1:] += rng.uniform(-perturbation, perturbation, (3, 2))
    local_points[:, 2] = np.clip(local_points[:, 2], -0.009, 0.009)
    local_normals = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
    rotation = Rotation.random(random_state=rng)
    centre = rng.uniform([-0.1, -0.1, 0.01], [0.1, 0.1, 0.1])
    return rotation.apply(local_points) + centre, rotation.apply(local_normals), centre


def random_forces_inside(rng, normals, config: ForceAllocatorConfig, margin: float = 0.9):
    """World forces strictly inside each inner pyramid and the normal-force bounds."""
    t1, t2 = contact_frames(normals)
    low, high = config.min_normal_force, config.max_normal_force
    normal = rng.uniform(low + 0.05 * (high - low), high - 0.05 * (high - low), len(normals))
    # The disc inscribed in the pyramid has radius mu cos(pi / F) per unit normal force.
    radius = margin * config.mu * math.cos(math.pi / config.n_facets) * normal
    angle = rng.uniform(0, 2 * np.pi, len(normals))
    scale = np.sqrt(rng.uniform(0, 1, len(normals))) * radius
    return (
        normal[:, None] * normals
        + (scale * np.cos(angle))[:, None] * t1
        + (scale * np.sin(angle))[:, None] * t2
    )


def assert_admissible(forces, normals, config: ForceAllocatorConfig, tol: float = FACET_TOL):
    """Every facet of the inner pyramid, and the normal-force bounds, hold within ``tol``."""
    rows = pyramid_facet_rows(normals, config.mu, config.n_facets)
    facet_values = np.einsum("ikc,ic->ik", rows, forces)
    assert facet_values.max() <= tol, facet_values.max()
    normal = np.einsum("ic,ic->i", forces, normals)
    assert normal.min() >= config.min_normal_force - tol, normal
    assert normal.max() <= config.max_normal_force + tol, normal
    assert np.linalg.norm(forces, axis=1).max() <= config.max_force + tol
    # And so inside the true Coulomb cone.
    tangential = np.linalg.norm(forces - normal[:, None] * normals, axis=1)
    assert np.all(tangential <= config.mu * normal + tol)


@pytest.mark.parametrize("n_facets", [4, 8])
def test_random_feasible_grasps_meet_wrench_and_cones(n_facets):
    rng = np.random.default_rng(n_facets)
    config = ForceAllocatorConfig(n_facets=n_facets)
    allocator = ContactForceAllocator(config)
    for _ in range(150):
        points, normals, centre = pinch_grasp(rng)
        wrench = grasp_matrix(points, centre) @ random_forces_inside(rng, normals, config).ravel()
        result = allocator.allocate(points, normals, wrench, centre)
        assert result.feasible, result.message
        assert result.forces.shape == (3, 3)
        achieved = grasp_matrix(points, centre) @ result.forces.ravel()
        assert np.max(np.abs(achieved - wrench)) <= 1e-6
        np.testing.assert_allclose(result.wrench_error, achieved - wrench, atol=1e-12)
        assert_admissible(result.forces, normals, config)
        assert result.solve_time_us > 0 and result.total_time_us >= result.solve_time_us


def test_gravity_hold_pinch_squeezes_at_least_min_force():
    config = ForceAllocatorConfig()
    points = np.array([[-0.01, 0.0, 0.01], [0.01, 0.02, 0.01], [0.01, -0.02, 0.01]])
    normals = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
    result = ContactForceAllocator(config).allocate(points, normals, GRAVITY_HOLD, [0, 0, 0.01])
    assert result.feasible
    np.testing.assert_allclose(result.forces.sum(axis=0), GRAVITY_HOLD[:3], atol=1e-8)
    normal = np.einsum("ic,ic->i", result.forces, normals)
    # Two contacts at the minimum squeeze, the single one balancing both.
    np.testing.assert_allclose(normal, [1.0, 0.5, 0.5], atol=1e-6)
    assert_admissible(result.forces, normals, config)


@pytest.mark.parametrize("n_facets", [4, 8])
def test_heavy_lift_uses_friction_up_to_the_pyramid_and_not_beyond(n_facets):
    """A load that needs friction at the pyramid's limit: the answer lies on a facet."""
    config = ForceAllocatorConfig(n_facets=n_facets)
    points = np.array([[-0.01, 0.0, 0.01], [0.01, 0.02, 0.01], [0.01, -0.02, 0.01]])
    normals = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
    wrench = np.array([0.3, 0.4, 1.2, 0.0, 0.0, 0.0])
    result = ContactForceAllocator(config).allocate(points, normals, wrench, [0, 0, 0.01])
    assert result.feasible, result.message
    assert np.max(np.abs(result.wrench_error)) <= 1e-6
    assert_admissible(result.forces, normals, config)
    rows = pyramid_facet_rows(normals, config.mu, config.n_facets)
    assert np.einsum("ikc,ic->ik", rows, result.forces).max() > -1e-6  # active facet


def test_cost_is_deviation_from_target_squeeze():
    """J = sum_i |f_i - s n_i|^2 (unit weights), checked against closed-form optima."""
    config = ForceAllocatorConfig(min_normal_force=0.2, target_normal_force=0.9)
    # Two opposite contacts, zero wrench: the pure squeeze s n_i has zero cost and is admissible.
    two = ContactForceAllocator(config, n_contacts=2)
    result = two.allocate(
        [[-0.01, 0, 0], [0.01, 0, 0]], [[1.0, 0, 0], [-1.0, 0, 0]], [0] * 6, [0] * 3
    )
    assert result.feasible
    np.testing.assert_allclose(result.forces, [[0.9, 0, 0], [-0.9, 0, 0]], atol=1e-7)
    # Pinch (1 against 2), zero wrench: c0 = 2 c, minimise (2c - s)^2 + 2 (c - s)^2 -> c = 2 s / 3.
    points = np.array([[-0.01, 0.0, 0.0], [0.01, 0.02, 0.0], [0.01, -0.02, 0.0]])
    normals = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
    result = ContactForceAllocator(config).allocate(points, normals, np.zeros(6), np.zeros(3))
    assert result.feasible
    np.testing.assert_allclose(result.forces, [[1.2, 0, 0], [-0.6, 0, 0], [-0.6, 0, 0]], atol=1e-7)


def test_inner_pyramid_is_inside_the_true_cone():
    rng = np.random.default_rng(3)
    for n_facets in (3, 4, 6, 8):
        mu = 0.5
        normals = Rotation.random(20, random_state=rng).apply([0.0, 0.0, 1.0])
        normals[0] = [0.0, 0.0, -1.0]  # vertical normals take the other tangent reference
        t1, t2 = contact_frames(normals)
        # Orthonormal right-handed frames.
        np.testing.assert_allclose(np.einsum("ic,ic->i", t1, normals), 0, atol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(t1, axis=1), 1, atol=1e-12)
        np.testing.assert_allclose(np.cross(t1, t2), normals, atol=1e-12)
        # Edges lie on the cone surface and satisfy every facet (two with equality).
        edges = pyramid_edges(normals, mu, n_facets)
        rows = pyramid_facet_rows(normals, mu, n_facets)
        edge_normal = np.einsum("ikc,ic->ik", edges, normals)
        edge_tangent = np.linalg.norm(edges - edge_normal[..., None] * normals[:, None], axis=2)
        np.testing.assert_allclose(edge_tangent, mu * edge_normal, rtol=1e-12)
        assert np.einsum("ijc,ikc->ijk", rows, edges).max() <= 1e-12
        # Random forces allowed by the pyramid are inside the true cone ...
        forces = rng.normal(size=(20, 4000, 3))
        allowed = np.all(np.einsum("ikc,inc->ink", rows, forces) <= 0, axis=2)
        normal = np.einsum("inc,ic->in", forces, normals)
        tangent = np.linalg.norm(forces - normal[..., None] * normals[:, None], axis=2)
        assert allowed.sum() > 1000
        assert np.all(tangent[allowed] <= mu * normal[allowed] + 1e-12)
        # ... and the pyramid is the inscribed one: its facets touch the disc of radius
        # mu cos(pi / F), with nothing outside that disc's tangent planes allowed.
        phi = 2 * np.pi * np.arange(n_facets) / n_facets + np.pi / n_facets
        mids = normals[:, None] + mu * math.cos(math.pi / n_facets) * (
            np.cos(phi)[None, :, None] * t1[:, None] + np.sin(phi)[None, :, None] * t2[:, None]
        )
        np.testing.assert_allclose(np.einsum("ikc,ikc->ik", rows, mids), 0, atol=1e-12)


def test_infeasible_requests_are_reported_with_best_effort():
    config = ForceAllocatorConfig()
    allocator = ContactForceAllocator(config)
    points = np.array([[-0.01, 0.0, 0.01], [0.01, 0.02, 0.01], [0.01, -0.02, 0.01]])
    normals = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
    centre = np.array([0.0, 0.0, 0.01])
    one_face_points = np.array([[0.01, 0.0, 0.01], [0.01, 0.02, 0.01], [0.01, -0.02, 0.01]])
    one_face_normals = np.tile([-1.0, 0.0, 0.0], (3, 1))
    cases = [
        # A 5 N push along -x needs more than the two +x-face contacts can give under max_force.
        (points, normals, np.array([-5.0, 0, 0, 0, 0, 0])),
        # Lifting 3 N needs more friction than max_force allows.
        (points, normals, np.array([0, 0, 3.0, 0, 0, 0])),
        # All contacts on one face cannot balance their own squeeze.
        (one_face_points, one_face_normals, GRAVITY_HOLD),
    ]
    for case_points, case_normals, wrench in cases:
        result = allocator.allocate(case_points, case_normals, wrench, centre)
        assert not result.feasible
        assert "infeasible" in result.message
        # Iteration caps bound the time (without them one solve took ~190 ms, now ~1 ms).
        assert result.total_time_us < 20_000
        assert np.all(np.isfinite(result.forces))
        achieved = grasp_matrix(case_points, centre) @ result.forces.ravel()
        np.testing.assert_allclose(result.wrench_error, achieved - wrench, atol=1e-12)
        assert np.max(np.abs(result.wrench_error)) > 0.01
        assert_admissible(result.forces, case_normals, config, tol=1e-6)
        # Best effort: no admissible forces do better on the weighted error than ~ the answer;
        # at least, it beats the plain squeeze.
        squeeze = config.min_normal_force * case_normals
        squeeze_error = grasp_matrix(case_points, centre) @ squeeze.ravel() - wrench
        weights = np.asarray(config.wrench_weights)
        assert weights @ result.wrench_error**2 <= weights @ squeeze_error**2 + 1e-9
        # A feasible request afterwards is solved again.
        recovered = allocator.allocate(points, normals, GRAVITY_HOLD, centre)
        assert recovered.feasible, recovered.message


def test_warm_start_gives_the_same_answer_in_fewer_iterations_and_less_time():
    rng = np.random.default_rng(7)
    config = ForceAllocatorConfig()
    points, normals, centre = pinch_grasp(rng)
    base = grasp_matrix(points, centre) @ random_forces_inside(rng, normals, config, 0.5).ravel()
    # A slowly varying wrench, as from a controller ticking at 1 kHz.
    wrenches = [
        base + 0.02 * np.sin(0.05 * k) * np.array([1, 1, 1, 0.01, 0.01, 0.01]) for k in range(300)
    ]
    warm = ContactForceAllocator(config)
    cold = ContactForceAllocator(config)
    warm_results, cold_results = [], []
    for wrench in wrenches:
        warm_results.append(warm.allocate(points, normals, wrench, centre))
        cold.reset_warm_start()
        cold_results.append(cold.allocate(points, normals, wrench, centre))
    for w, c in zip(warm_results, cold_results, strict=True):
        assert w.feasible and c.feasible
        np.testing.assert_allclose(w.forces, c.forces, atol=1e-6)
    warm_iterations = np.median([r.iterations for r in warm_results[1:]])
    cold_iterations = np.median([r.iterations for r in cold_results[1:]])
    warm_us = np.median([r.solve_time_us for r in warm_results[1:]])
    cold_us = np.median([r.solve_time_us for r in cold_results[1:]])
    print(
        f"warm: {warm_iterations} it {warm_us:.1f} us; cold: {cold_iterations} it {cold_us:.1f} us"
    )
    assert warm_iterations < cold_iterations
    assert warm_us < cold_us


def test_grasp_matrix_and_force_closure():
    rng = np.random.default_rng(11)
    points = rng.normal(size=(3, 3))
    forces = rng.normal(size=(3, 3))
    centre = rng.normal(size=3)
    wrench = grasp_matrix(points, centre) @ forces.ravel()
    np.testing.assert_allclose(wrench[:3], forces.sum(axis=0))
    np.testing.assert_allclose(wrench[3:], np.cross(points - centre, forces).sum(axis=0))

    points, normals, _ = pinch_grasp(rng, perturbation=0.0)
    assert is_force_closure(points, normals, mu=0.5, n_facets=4)
    assert is_force_closure(points, normals, mu=0.5, n_facets=8)
    assert not is_force_closure(points, normals, mu=0.0, n_facets=4)  # frictionless
    one_face = np.array([[0.01, 0.0, 0.0], [0.01, 0.02, 0.0], [0.01, -0.02, 0.0]])
    assert not is_force_closure(one_face, np.tile([-1.0, 0, 0], (3, 1)), mu=0.5)
    # Three collinear contacts cannot resist a torque about their line.
    collinear = np.array([[-0.01, 0.0, 0.0], [0.01, 0.0, 0.0], [0.01, 0.0, 0.0]])
    normals = np.array([[1.0, 0, 0], [-1.0, 0, 0], [-1.0, 0, 0]])
    assert not is_force_closure(collinear, normals, mu=0.5)


def test_bad_input_raises_clear_errors():
    with pytest.raises(ValueError, match="mu"):
        ForceAllocatorConfig(mu=-0.1)
    with pytest.raises(ValueError, match="n_facets"):
        ForceAllocatorConfig(n_facets=2)
    with pytest.raises(TypeError, match="n_facets"):
        ForceAllocatorConfig(n_facets=4.0)
    with pytest.raises(ValueError, match="min_normal_force"):
        ForceAllocatorConfig(min_normal_force=3.0, max_force=2.0)
    with pytest.raises(ValueError, match="wrench_weights"):
        ForceAllocatorConfig(wrench_weights=(1.0, 1.0))
    allocator = ContactForceAllocator()
    points = np.zeros((3, 3))
    normals = np.tile([1.0, 0, 0], (3, 1))
    with pytest.raises(ValueError, match="points"):
        allocator.allocate(np.zeros((2, 3)), normals, np.zeros(6), np.zeros(3))
    with pytest.raises(ValueError, match="normals"):
        allocator.allocate(points, 2 * normals, np.zeros(6), np.zeros(3))
    with pytest.raises(ValueError, match="wrench"):
        allocator.allocate(points, normals, [0, 0, np.nan, 0, 0, 0], np.zeros(3))
    with pytest.raises(ValueError, match="centre"):
        allocator.allocate(points, normals, np.zeros(6), np.zeros(2))


def test_per_call_wrench_matrix_matches_grasp_matrix_and_frames():
    """The fast Python-float builder agrees with grasp_matrix and contact_frames."""
    from bt_manip.control.forces import _wrench_matrix_in_contact_frames

    rng = np.random.default_rng(13)
    for trial in range(20):
        points = rng.normal(size=(3, 3))
        normals = Rotation.random(3, random_state=rng).apply([1.0, 0.0, 0.0])
        if trial == 0:
            normals[1] = [0.0, 0.0, 1.0]  # vertical normals use the x reference
            normals[2] = [0.0, 0.0, -1.0]
        centre = rng.normal(size=3)
        matrix, frames = _wrench_matrix_in_contact_frames(
            points.tolist(), normals.tolist(), centre.tolist()
        )
        t1, t2 = contact_frames(normals)
        np.testing.assert_allclose(frames[:, 0], t1, atol=1e-12)
        np.testing.assert_allclose(frames[:, 1], t2, atol=1e-12)
        np.testing.assert_allclose(frames[:, 2], normals, atol=1e-12)
        rotation = np.zeros((9, 9))
        for i in range(3):
            rotation[3 * i : 3 * i + 3, 3 * i : 3 * i + 3] = frames[i].T
        np.testing.assert_allclose(matrix, grasp_matrix(points, centre) @ rotation, atol=1e-12)


def test_portable_proxsuite_build_is_loaded():
    """bt_manip.control.forces loads proxsuite's portable build (the AVX-512 one is not
    deterministic)."""
    import proxsuite

    import bt_manip.control.forces  # noqa: F401 - imported for its side effect on proxsuite

    assert proxsuite._submodule.__name__ == "proxsuite.proxsuite_pywrap"


def test_explicit_law_gives_the_qp_optimum_for_a_fixed_grasp() -> None:
    """With fixed contacts the allocator answers from explicit active-set laws where their KKT
    check passes; those answers meet the wrench, every facet, and match a cold ProxSuite."""
    rng = np.random.default_rng(11)
    points, normals, centre = pinch_grasp(rng)
    config = ForceAllocatorConfig()
    fast = ContactForceAllocator(config)
    reference = ContactForceAllocator(ForceAllocatorConfig(explicit_law=False))
    explicit = 0
    for k in range(600):
        wrench = GRAVITY_HOLD + rng.normal(0.0, 0.03, 6) * [1, 1, 1, 0.01, 0.01, 0.01]
        result = fast.allocate(points, normals, wrench, centre)
        reference.reset_warm_start()
        cold = reference.allocate(points, normals, wrench, centre)
        assert result.feasible == cold.feasible, k
        if not result.feasible:
            continue
        assert np.abs(result.wrench_error).max() < 1e-9
        assert_admissible(result.forces, normals, config)
        if "explicit" in result.message:
            explicit += 1
            # Same optimum (measured: at most 2.3e-10 N apart, ProxSuite's accuracy).
            assert np.abs(result.forces - cold.forces).max() < 1e-8, k
    assert explicit > 500  # most calls take the explicit path (measured: 599 of 600)
