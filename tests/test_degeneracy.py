"""Degeneracy: the point-to-plane Hessian against finite differences of its residuals, planes and
corridors whose unobservable directions are known, the tunnel of ``tunnel-drive`` seen by the
simulated LiDAR, and input errors."""

from __future__ import annotations

import numpy as np
import pytest

from odolib.degeneracy import degeneracy, point_to_plane_hessian
from odolib.geometry import se3_exp


def _plane(n_pts, normal, offset, rng):
    normal = np.asarray(normal, float) / np.linalg.norm(normal)
    a = np.cross(normal, [1.0, 0.3, 0.1]); a /= np.linalg.norm(a)
    b = np.cross(normal, a)
    uv = rng.uniform(-10, 10, (n_pts, 2))
    return offset * normal + uv[:, :1] * a + uv[:, 1:] * b, np.tile(normal, (n_pts, 1))


def test_hessian_is_the_gauss_newton_of_the_residuals():
    rng = np.random.default_rng(0)
    P = rng.normal(0, 5, (50, 3))
    n = rng.normal(0, 1, (50, 3)); n /= np.linalg.norm(n, axis=1, keepdims=True)
    q = P + rng.normal(0, 0.01, P.shape)

    def residuals(xi):
        T = se3_exp(xi)
        return np.einsum("ij,ij->i", n, P @ T[:3, :3].T + T[:3, 3] - q)

    eps = 1e-6
    J = np.column_stack([(residuals(eps * e) - residuals(-eps * e)) / (2 * eps) for e in np.eye(6)])
    np.testing.assert_allclose(point_to_plane_hessian(P, n), J.T @ J, rtol=1e-6, atol=1e-6)


def test_a_plane_constrains_only_its_normal_translation():
    rng = np.random.default_rng(1)
    P, n = _plane(400, [0, 0, 1], -1.7, rng)
    d = degeneracy(point_to_plane_hessian(P, n), len(P))
    np.testing.assert_allclose(d.translation_eigenvalues, [0, 0, 1], atol=1e-12)
    assert abs(d.translation_directions[2, 2]) == pytest.approx(1.0)        # the constrained one: z
    assert d.is_degenerate()
    assert abs(d.weakest_translation[2]) < 1e-9                              # the weakest lies in the plane


def test_a_corridor_hides_its_axis_and_a_corner_does_not():
    rng = np.random.default_rng(2)
    walls = [_plane(300, [0, 1, 0], 5.0, rng), _plane(300, [0, -1, 0], 5.0, rng), _plane(300, [0, 0, 1], -1.7, rng)]
    P = np.vstack([w[0] for w in walls]); n = np.vstack([w[1] for w in walls])
    d = degeneracy(point_to_plane_hessian(P, n), len(P))
    assert d.translation_eigenvalues[0] < 1e-12 and abs(d.weakest_translation[0]) == pytest.approx(1.0)
    assert d.is_degenerate()
    end_wall = _plane(100, [-1, 0, 0], 20.0, rng)
    P2, n2 = np.vstack([P, end_wall[0]]), np.vstack([n, end_wall[1]])
    d2 = degeneracy(point_to_plane_hessian(P2, n2), len(P2))
    assert not d2.is_degenerate() and d2.translation_eigenvalues[0] == pytest.approx(100 / 1000)


@pytest.mark.parametrize("call, match", [
    (lambda: point_to_plane_hessian(np.ones((3, 2)), np.ones((3, 3))), "points"),
    (lambda: point_to_plane_hessian(np.ones((3, 3)), np.ones((4, 3))), "normals"),
    (lambda: degeneracy(np.ones((5, 5)), 3), "H"),
    (lambda: degeneracy(np.triu(np.ones((6, 6))), 3), "symmetric"),
    (lambda: degeneracy(np.eye(6), 0), "count"),
])
def test_bad_input(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_tunnel_drive_is_degenerate_only_inside_the_tunnel():
    """The simulated LiDAR in ``tunnel-drive``: the weakest translation is along the tunnel and
    its eigenvalue per point drops by more than 10x inside, away from the openings."""
    from odolib.normals import estimate_normals
    from odolib.sampling import voxel_downsample
    from odolib.sim.sequences import load_sequence
    from odolib.sim.tunnel import TUNNEL_LENGTH

    seq = load_sequence("tunnel-drive")
    L = seq.lidar
    x = seq.ground_truth.poses[:, 0, 3]
    t_gt = seq.ground_truth.timestamps
    out = {}
    for where, x_target in (("open", -37.0), ("inside", TUNNEL_LENGTH / 2)):
        k = int(np.argmin(np.abs(np.interp(L.times, t_gt, x) - x_target)))
        P = voxel_downsample(L.points(k), 0.5)
        P = P[np.linalg.norm(P, axis=1) < 40.0]
        out[where] = degeneracy(point_to_plane_hessian(P, estimate_normals(P, k=20)), len(P))
    assert out["inside"].translation_eigenvalues[0] < 0.1 * out["open"].translation_eigenvalues[0]
    assert out["inside"].is_degenerate() and not out["open"].is_degenerate()
    assert abs(out["inside"].weakest_translation[0]) > 0.99                 # along the tunnel (x)


def test_registration_covariance_replaces_the_blind_direction():
    from odolib.degeneracy import registration_covariance

    rng = np.random.default_rng(3)
    walls = [_plane(300, [0, 1, 0], 5.0, rng), _plane(300, [0, -1, 0], 5.0, rng), _plane(300, [0, 0, 1], -1.7, rng),
             _plane(300, [0, 0, -1], 4.0, rng)]
    P = np.vstack([w[0] for w in walls]); n = np.vstack([w[1] for w in walls])
    H = point_to_plane_hessian(P, n) + 1e-9 * np.eye(6)       # a corridor: x is blind
    C = registration_covariance(H, len(P), sigma=0.015, blind_std=2.0)
    np.testing.assert_allclose(C, C.T, atol=1e-15)
    assert C[0, 0] == pytest.approx(4.0) and np.allclose(C[0, 1:], 0.0)
    assert np.all(np.linalg.eigvalsh(C) > 0)
    # off the blind direction it is sigma^2 H^-1 of the constrained problem
    keep = [1, 2, 3, 4, 5]
    np.testing.assert_allclose(C[np.ix_(keep, keep)], 0.015**2 * np.linalg.inv(H[np.ix_(keep, keep)]), rtol=1e-6)
    # nothing blind: exactly sigma^2 H^-1
    end_wall = _plane(300, [-1, 0, 0], 20.0, rng)
    H2 = point_to_plane_hessian(np.vstack([P, end_wall[0]]), np.vstack([n, end_wall[1]]))
    np.testing.assert_allclose(registration_covariance(H2, len(P) + 300, 0.015), 0.015**2 * np.linalg.inv(H2),
                               rtol=1e-9, atol=1e-15)
    with pytest.raises(ValueError, match="sigma"):
        registration_covariance(H2, 10, 0.0)
    with pytest.raises(ValueError, match="blind_std"):
        registration_covariance(H2, 10, 0.01, blind_std=-1.0)
