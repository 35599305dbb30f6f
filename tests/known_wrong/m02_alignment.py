"""A known-wrong m02 submission: ransac_rigid without the final refit (the classic slip: the best
3-point hypothesis is returned as it is). Its transform is fitted to three noisy pairs, so it must
lose the visible and the hidden ransac_rigid cells and nothing else (no other graded function
calls ransac_rigid)."""

FUNCTION = "ransac_rigid"
SOURCE = '''
def ransac_rigid(src: np.ndarray, dst: np.ndarray, threshold: float, iterations: int = 200,
                 seed=None) -> tuple:
    X = np.asarray(src, dtype=float)
    Y = np.asarray(dst, dtype=float)
    if X.ndim != 2 or X.shape[1] != 3 or Y.shape != X.shape:
        raise ValueError("src, dst: expected two (N,3) arrays of the same shape")
    if len(X) < 3:
        raise ValueError("src: needs at least 3 point pairs")
    if not threshold > 0:
        raise ValueError("threshold: must be positive")
    rng = np.random.default_rng(seed)
    best = None
    for _ in range(iterations):
        sample = rng.choice(len(X), size=3, replace=False)
        try:
            R, t, _ = umeyama(X[sample], Y[sample])
        except ValueError:
            continue
        inliers = np.linalg.norm(Y - (X @ R.T + t), axis=1) < threshold
        if best is None or inliers.sum() > best[2].sum():
            best = (R, t, inliers)
    return best
'''
LOSES = ["test_ransac_rigid_basic", "test_ransac_rigid_hidden"]
