"""A known-wrong m01 submission: wheel_odometry with Euler steps (a straight segment along the
heading at the start of each step) instead of the exact arc — the classic shortcut. It must lose
the visible and the hidden wheel_odometry cells and nothing else."""

FUNCTION = "wheel_odometry"
SOURCE = '''
def wheel_odometry(t, omega_left, omega_right, wheel_radius: float, track_width: float,
                   pose0=(0.0, 0.0, 0.0)) -> np.ndarray:
    t = np.asarray(t, dtype=float)
    wl = np.asarray(omega_left, dtype=float)
    wr = np.asarray(omega_right, dtype=float)
    if not (t.shape == wl.shape == wr.shape):
        raise ValueError("t, omega_left, omega_right: different lengths")
    if np.any(np.diff(t) <= 0):
        raise ValueError("t: timestamps must increase")
    v = wheel_radius * (wr + wl) / 2.0
    w = wheel_radius * (wr - wl) / track_width
    poses = np.zeros((len(t), 3))
    poses[0] = pose0
    for k in range(len(t) - 1):
        dt = t[k + 1] - t[k]
        x, y, th = poses[k]
        poses[k + 1] = x + v[k] * dt * np.cos(th), y + v[k] * dt * np.sin(th), th + w[k] * dt
    return poses
'''
LOSES = ["test_wheel_odometry_basic", "test_wheel_odometry_hidden"]
