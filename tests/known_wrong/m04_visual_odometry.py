"""A known-wrong m04 submission: the normalised eight-point algorithm without the final
enforcement of the essential-matrix constraints (rank 2, two equal singular values) - the
classic slip. Exact data still pass; every noisy case fails. It must lose the visible and the
hidden essential_eight_point cells and nothing else."""

FUNCTION = "essential_eight_point"
NOTEBOOK = "m04_visual_odometry.ipynb"
SOURCE = '''
def essential_eight_point(x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    a = np.asarray(x1, dtype=float)
    b = np.asarray(x2, dtype=float)
    if a.shape != b.shape or a.ndim != 2 or a.shape[1] != 2 or len(a) < 8:
        raise ValueError("x1, x2: expected two (N,2) arrays with N >= 8")

    def normalization(x):
        c = x.mean(axis=0)
        s = np.sqrt(2.0) / np.linalg.norm(x - c, axis=1).mean()
        return np.array([[s, 0.0, -s * c[0]], [0.0, s, -s * c[1]], [0.0, 0.0, 1.0]])

    T1, T2 = normalization(a), normalization(b)
    h1 = np.column_stack([a, np.ones(len(a))]) @ T1.T
    h2 = np.column_stack([b, np.ones(len(b))]) @ T2.T
    A = np.array([np.kron(q, p) for p, q in zip(h1, h2)])
    E = np.linalg.svd(A)[2][-1].reshape(3, 3)
    return T2.T @ E @ T1          # the linear solution, constraints not enforced
'''
LOSES = ["test_essential_eight_point_basic", "test_essential_eight_point_hidden"]
