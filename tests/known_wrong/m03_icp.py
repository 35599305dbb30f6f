"""A known-wrong m03 submission: estimate_normals takes the eigenvector of the LARGEST eigenvalue
(np.linalg.eigh sorts ascending; column -1 is the direction of largest spread, which lies in the
surface). It must lose the visible and the hidden estimate_normals cells and nothing else (no
other graded function uses estimate_normals)."""

FUNCTION = "estimate_normals"
SOURCE = '''
def estimate_normals(points: np.ndarray, k: int = 10) -> np.ndarray:
    P = np.asarray(points, dtype=float)
    if k > len(P):
        raise ValueError(f"k = {k} neighbours requested, but there are only {len(P)} points")
    _, nbr = cKDTree(P).query(P, k=k)
    Q = P[nbr] - P[nbr].mean(axis=1, keepdims=True)
    C = np.einsum("nki,nkj->nij", Q, Q) / k
    _, V = np.linalg.eigh(C)
    normals = V[:, :, -1]
    return normals / np.linalg.norm(normals, axis=1, keepdims=True)
'''
LOSES = ["test_estimate_normals_basic", "test_estimate_normals_hidden"]
