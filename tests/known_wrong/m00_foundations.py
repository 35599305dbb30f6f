"""A known-wrong m00 submission: matrix_to_rpy with atan instead of atan2 (and no gimbal-lock
branch). It must lose the visible and the hidden matrix_to_rpy cells and nothing else."""

FUNCTION = "matrix_to_rpy"
SOURCE = '''
def matrix_to_rpy(R: np.ndarray) -> tuple:
    R = np.asarray(R, dtype=float)
    roll = np.arctan(R[2, 1] / R[2, 2])
    pitch = np.arcsin(-R[2, 0])
    yaw = np.arctan(R[1, 0] / R[0, 0])
    return float(roll), float(pitch), float(yaw)
'''
LOSES = ["test_matrix_to_rpy_basic", "test_matrix_to_rpy_hidden"]
