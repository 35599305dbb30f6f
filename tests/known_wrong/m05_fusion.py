"""A known-wrong m05 submission: kf_update whose innovation covariance forgets the measurement
noise, S = H P Hᵀ (the classic slip: the filter then treats every measurement as exact and
jumps onto it). It must lose the visible and the hidden kf_update cells and nothing else (the
solution's ekf_fusion does its own update and does not call kf_update)."""

FUNCTION = "kf_update"
NOTEBOOK = "m05_fusion.ipynb"
SOURCE = '''
def kf_update(x, P, z, H, R) -> tuple[np.ndarray, np.ndarray]:
    x = np.asarray(x, dtype=float)
    P = np.asarray(P, dtype=float)
    z = np.atleast_1d(np.asarray(z, dtype=float))
    H = np.asarray(H, dtype=float)
    R = np.asarray(R, dtype=float)
    n, m = x.size, z.size
    if x.shape != (n,) or P.shape != (n, n) or H.shape != (m, n) or R.shape != (m, m):
        raise ValueError("x (n,), P (n,n), z (m,), H (m,n), R (m,m): shapes do not fit")
    y = z - H @ x
    S = H @ P @ H.T                    # R forgotten
    K = P @ H.T @ np.linalg.inv(S)
    A = np.eye(n) - K @ H
    P_new = A @ P @ A.T + K @ R @ K.T
    return x + K @ y, 0.5 * (P_new + P_new.T)
'''
LOSES = ["test_kf_update_basic", "test_kf_update_hidden"]
