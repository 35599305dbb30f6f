"""The pinhole camera: intrinsics, plumb-bob lens distortion, projection and back-projection.

Frames and pixels (the *optical* convention of OpenCV, ROS ``*_optical_frame`` and TUM RGB-D):

* camera frame ``c``: x to the right, y down, z forward along the optical axis [m];
* pixel coordinates ``(u, v)``: u to the right, v down [px]; integer values are pixel *centres*
  (pixel (0, 0) covers [-0.5, 0.5] x [-0.5, 0.5]), as in ``cv2.projectPoints``;
* depth is the z coordinate of a point in the camera frame, *not* the range along the ray.

A vehicle or robot body frame is x forward, y left, z up; ``R_BODY_OPTICAL`` (= ``R_b_c``) maps
optical-frame coordinates into that body frame, so a camera looking along the body's x axis
has ``T_w_c = T_w_b @ T_BODY_OPTICAL``.

Projection (Hartley & Zisserman, *Multiple View Geometry*, 2nd ed. 2004, eq. 6.5): with
``K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`` a point ``X = (x, y, z)`` lands on
``(u, v) = (fx x/z + cx, fy y/z + cy)``; back-projection inverts it for a known depth z:
``X = z K^-1 (u, v, 1)``.

Lens distortion is the plumb-bob (Brown-Conrady) model of OpenCV and ROS (Brown 1966; Bradski &
Kaehler, *Learning OpenCV*, 2008, ch. 11), on normalised coordinates ``(x, y) = (X/Z, Y/Z)``
with ``r^2 = x^2 + y^2``::

    x_d = x (1 + k1 r^2 + k2 r^4 + k3 r^6) + 2 p1 x y + p2 (r^2 + 2 x^2)
    y_d = y (1 + k1 r^2 + k2 r^4 + k3 r^6) + p1 (r^2 + 2 y^2) + 2 p2 x y

The coefficients are ordered ``(k1, k2, p1, p2, k3)`` as OpenCV's ``distCoeffs``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .validation import as_array, as_points

__all__ = [
    "PinholeCamera",
    "R_BODY_OPTICAL",
    "T_BODY_OPTICAL",
    "project_points",
    "backproject",
    "distort_normalized",
    "undistort_normalized",
    "distort_points",
    "undistort_points",
    "TUM_FR1",
    "TUM_FR2",
    "TUM_FR3",
    "TUM_DEFAULT",
]


def _readonly(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


#: Rotation ``R_b_c`` from the optical frame (x right, y down, z forward) into a body frame
#: (x forward, y left, z up): its columns are the optical axes seen from the body.
R_BODY_OPTICAL: np.ndarray = _readonly(np.array([[0.0, 0.0, 1.0],
                                                 [-1.0, 0.0, 0.0],
                                                 [0.0, -1.0, 0.0]]))

#: The same as a (4,4) pose ``T_b_c`` with zero translation (a camera at the body origin).
T_BODY_OPTICAL: np.ndarray = _readonly(np.block([[R_BODY_OPTICAL, np.zeros((3, 1))],
                                                 [np.zeros((1, 3)), np.ones((1, 1))]]))


def _as_K(K) -> np.ndarray:
    K = as_array("K", K, shape=(3, 3))
    if K[0, 0] <= 0 or K[1, 1] <= 0:
        raise ValueError(f"K: focal lengths fx = K[0,0] and fy = K[1,1] must be > 0, "
                         f"got {K[0, 0]!r} and {K[1, 1]!r}")
    if not np.allclose(K[2], [0.0, 0.0, 1.0]) or K[1, 0] != 0:
        raise ValueError(f"K: expected [[fx, s, cx], [0, fy, cy], [0, 0, 1]], got {K.tolist()}")
    return K


def _as_dist(dist) -> np.ndarray:
    d = as_array("dist", dist, ndim=None).ravel()
    if d.size not in (4, 5):
        raise ValueError(f"dist: expected 4 or 5 plumb-bob coefficients (k1, k2, p1, p2[, k3]), "
                         f"got {d.size}")
    if d.size == 4:
        d = np.concatenate([d, [0.0]])
    return d


def project_points(K, points_cam) -> np.ndarray:
    """Pixel coordinates of 3-D points in the camera frame (ideal pinhole, no distortion).

    K: (3,3) intrinsic matrix ``[[fx, s, cx], [0, fy, cy], [0, 0, 1]]`` [px].
    points_cam: (N,3) points in the optical camera frame (x right, y down, z forward) [m];
        every point must lie in front of the camera (z > 0).

    Returns (N,2) pixel coordinates ``[u, v]`` with ``u = fx x/z + s y/z + cx`` and
    ``v = fy y/z + cy`` (Hartley & Zisserman 2004, eq. 6.5).
    """
    K = _as_K(K)
    P = as_points("points_cam", points_cam)
    z = P[:, 2]
    if np.any(z <= 0):
        n = int(np.count_nonzero(z <= 0))
        raise ValueError(f"points_cam: {n} point(s) have z <= 0 (on or behind the camera plane); "
                         f"only points with z > 0 project")
    uvw = P @ K.T
    return uvw[:, :2] / uvw[:, 2:3]


def backproject(K, uv, depth) -> np.ndarray:
    """3-D points in the camera frame from pixel coordinates and depth.

    K: (3,3) intrinsic matrix [px].
    uv: (N,2) pixel coordinates ``[u, v]`` [px].
    depth: (N,) depth z of each pixel's point [m] (the z coordinate, not the range along the
        ray), > 0; a scalar is broadcast to all pixels.

    Returns (N,3) points ``X = z K^-1 [u, v, 1]^T`` in the optical camera frame [m].
    """
    K = _as_K(K)
    uv = as_points("uv", uv, dim=2)
    z = as_array("depth", depth)
    if z.ndim == 0:
        z = np.full(len(uv), float(z))
    if z.shape != (len(uv),):
        raise ValueError(f"depth: expected shape ({len(uv)},) (one depth per pixel of uv), "
                         f"got {z.shape}")
    if np.any(z <= 0):
        raise ValueError(f"depth: {int(np.count_nonzero(z <= 0))} value(s) <= 0; depth 0 marks a "
                         f"missing measurement in depth images, drop those pixels first")
    rays = np.column_stack([uv, np.ones(len(uv))]) @ np.linalg.inv(K).T
    rays /= rays[:, 2:3]
    return rays * z[:, None]


def distort_normalized(xy, dist) -> np.ndarray:
    """Apply the plumb-bob model to (N,2) normalised coordinates ``(X/Z, Y/Z)``.

    xy: (N,2) ideal normalised image coordinates [-].
    dist: (5,) or (4,) coefficients ``(k1, k2, p1, p2[, k3])`` in OpenCV's order.

    Returns (N,2) distorted normalised coordinates (equations in the module docstring).
    """
    xy = as_points("xy", xy, dim=2)
    return _distort(xy, _as_dist(dist))


def _distort(xy: np.ndarray, d: np.ndarray) -> np.ndarray:
    k1, k2, p1, p2, k3 = d
    x, y = xy[:, 0], xy[:, 1]
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    return np.column_stack([xd, yd])


def _distort_jacobian(xy: np.ndarray, d: np.ndarray) -> np.ndarray:
    """(N,2,2) Jacobian of ``_distort`` with respect to (x, y)."""
    k1, k2, p1, p2, k3 = d
    x, y = xy[:, 0], xy[:, 1]
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    dradial = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)   # d radial / d r2
    J = np.empty((len(xy), 2, 2))
    J[:, 0, 0] = radial + x * dradial * 2 * x + 2 * p1 * y + p2 * 6 * x
    J[:, 0, 1] = x * dradial * 2 * y + 2 * p1 * x + p2 * 2 * y
    J[:, 1, 0] = y * dradial * 2 * x + p1 * 2 * x + 2 * p2 * y
    J[:, 1, 1] = radial + y * dradial * 2 * y + p1 * 6 * y + 2 * p2 * x
    return J


def undistort_normalized(xy_distorted, dist, iterations: int = 20, tol: float = 1e-12) -> np.ndarray:
    """Invert the plumb-bob model: ideal normalised coordinates from distorted ones.

    xy_distorted: (N,2) distorted normalised coordinates [-].
    dist: (5,) or (4,) coefficients ``(k1, k2, p1, p2[, k3])``.
    iterations: maximum number of Newton steps; tol: stop when every step is below tol.

    There is no closed form; Newton's method on ``distort(xy) - xy_d = 0`` starting from
    ``xy = xy_d`` converges in a few steps inside the image (OpenCV's ``undistortPoints`` uses
    a fixed-point iteration with 5 steps by default instead, which is less exact for strong
    distortion; ``cv2.undistortPoints`` with a tight termination criterion (its ``criteria`` argument) agrees with this function).
    """
    xyd = as_points("xy_distorted", xy_distorted, dim=2)
    d = _as_dist(dist)
    xy = xyd.copy()
    for _ in range(int(iterations)):
        f = _distort(xy, d) - xyd
        J = _distort_jacobian(xy, d)
        step = np.linalg.solve(J, f[:, :, None])[:, :, 0]
        xy -= step
        if np.all(np.abs(step) < tol):
            break
    return xy


def distort_points(xy, dist, K=None) -> np.ndarray:
    """Distorted image coordinates of ideal normalised coordinates.

    xy: (N,2) ideal normalised coordinates ``(X/Z, Y/Z)`` [-].
    dist: (5,) or (4,) plumb-bob coefficients.
    K: optional (3,3) intrinsics; if given the result is in pixels (what ``cv2.projectPoints``
        returns for the points ``(x, y, 1)`` with zero rotation and translation), otherwise in
        distorted normalised coordinates.
    """
    xyd = distort_normalized(xy, dist)
    if K is None:
        return xyd
    K = _as_K(K)
    return np.column_stack([xyd, np.ones(len(xyd))]) @ K[:2].T


def undistort_points(uv, K, dist, P=None, iterations: int = 20) -> np.ndarray:
    """Ideal coordinates of distorted pixels (the inverse of ``distort_points``).

    uv: (N,2) distorted pixel coordinates [px].
    K: (3,3) intrinsics of the distorted image.
    dist: (5,) or (4,) plumb-bob coefficients.
    P: optional (3,3) new intrinsics; if given the result is in ideal pixels ``P (x, y, 1)``,
        otherwise in ideal normalised coordinates (as ``cv2.undistortPoints(uv, K, dist)``).
    iterations: maximum Newton steps (see ``undistort_normalized``).
    """
    K = _as_K(K)
    uv = as_points("uv", uv, dim=2)
    Kinv = np.linalg.inv(K)
    xyd = (np.column_stack([uv, np.ones(len(uv))]) @ Kinv.T)[:, :2]
    xy = undistort_normalized(xyd, dist, iterations=iterations)
    if P is None:
        return xy
    P = _as_K(P)
    return np.column_stack([xy, np.ones(len(xy))]) @ P[:2].T


@dataclass(frozen=True)
class PinholeCamera:
    """Intrinsics of a pinhole camera with optional plumb-bob distortion.

    fx, fy: focal lengths [px]; cx, cy: principal point [px] (pixel-centre convention, so the
    centre of a W x H image is ((W-1)/2, (H-1)/2)); width, height: image size [px];
    k1, k2, p1, p2, k3: plumb-bob distortion coefficients (OpenCV order; all zero = ideal).
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    k1: float = 0.0
    k2: float = 0.0
    p1: float = 0.0
    p2: float = 0.0
    k3: float = 0.0

    def __post_init__(self):
        for name in ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3"):
            v = getattr(self, name)
            if not np.isfinite(float(v)):
                raise ValueError(f"{name}: must be finite, got {v!r}")
            object.__setattr__(self, name, float(v))
        if self.fx <= 0 or self.fy <= 0:
            raise ValueError(f"fx, fy: focal lengths must be > 0, got {self.fx}, {self.fy}")
        for name in ("width", "height"):
            v = getattr(self, name)
            if int(v) != v or v < 1:
                raise ValueError(f"{name}: expected a positive integer number of pixels, got {v!r}")
            object.__setattr__(self, name, int(v))

    @property
    def K(self) -> np.ndarray:
        """(3,3) intrinsic matrix ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]``."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def dist(self) -> np.ndarray:
        """(5,) distortion coefficients ``(k1, k2, p1, p2, k3)`` as OpenCV's ``distCoeffs``."""
        return np.array([self.k1, self.k2, self.p1, self.p2, self.k3])

    @property
    def has_distortion(self) -> bool:
        return bool(np.any(self.dist != 0.0))

    @property
    def shape(self) -> tuple[int, int]:
        """Image array shape ``(height, width)``."""
        return (self.height, self.width)

    def undistorted(self) -> "PinholeCamera":
        """The same intrinsics without distortion."""
        return replace(self, k1=0.0, k2=0.0, p1=0.0, p2=0.0, k3=0.0)

    def scaled(self, factor: float) -> "PinholeCamera":
        """Intrinsics of the image resized by ``factor`` (0.5 = one pyramid level down).

        Pixel centres map as ``u' = (u + 0.5) factor - 0.5`` (the convention of ``cv2.resize``
        and of 2x2 block averaging), so ``fx' = factor fx`` and ``cx' = (cx + 0.5) factor - 0.5``;
        the size is rounded to whole pixels. Distortion coefficients act on normalised
        coordinates and are unchanged.
        """
        f = float(factor)
        if not np.isfinite(f) or f <= 0:
            raise ValueError(f"factor: expected a positive scale factor, got {factor!r}")
        return replace(self, fx=self.fx * f, fy=self.fy * f,
                       cx=(self.cx + 0.5) * f - 0.5, cy=(self.cy + 0.5) * f - 0.5,
                       width=max(1, int(round(self.width * f))),
                       height=max(1, int(round(self.height * f))))

    def project(self, points_cam) -> tuple[np.ndarray, np.ndarray]:
        """Project (N,3) optical-frame points, with this camera's distortion.

        Returns ``(uv (N,2) [px], valid (N,) bool)``; valid means z > 0 and the pixel lies in
        the image (-0.5 <= u < width - 0.5, same for v). Invalid rows hold NaN where z <= 0.
        """
        P = as_points("points_cam", points_cam)
        z = P[:, 2]
        front = z > 0
        xy = np.full((len(P), 2), np.nan)
        xy[front] = P[front, :2] / z[front, None]
        if self.has_distortion:
            xy[front] = _distort(xy[front], self.dist)
        uv = np.column_stack([self.fx * xy[:, 0] + self.cx, self.fy * xy[:, 1] + self.cy])
        with np.errstate(invalid="ignore"):
            inside = ((uv[:, 0] >= -0.5) & (uv[:, 0] < self.width - 0.5)
                      & (uv[:, 1] >= -0.5) & (uv[:, 1] < self.height - 0.5))
        return uv, front & inside

    def backproject(self, uv, depth) -> np.ndarray:
        """(N,3) optical-frame points from (N,2) (possibly distorted) pixels and depth z [m]."""
        uv = as_points("uv", uv, dim=2)
        if self.has_distortion:
            uv = undistort_points(uv, self.K, self.dist, P=self.K)
        return backproject(self.K, uv, depth)

    def pixel_grid(self) -> tuple[np.ndarray, np.ndarray]:
        """Pixel-centre coordinates ``(u, v)``, each (height, width) float arrays."""
        return np.meshgrid(np.arange(self.width, dtype=float), np.arange(self.height, dtype=float))

    def to_dict(self) -> dict:
        return {"fx": self.fx, "fy": self.fy, "cx": self.cx, "cy": self.cy,
                "width": self.width, "height": self.height,
                "distortion_model": "plumb_bob",
                "distortion": [self.k1, self.k2, self.p1, self.p2, self.k3]}

    @classmethod
    def from_K(cls, K, width: int, height: int, dist=None) -> "PinholeCamera":
        """A camera from a (3,3) intrinsic matrix (zero skew), an image size [px] and optional
        (5,) or (4,) plumb-bob coefficients."""
        K = _as_K(K)
        if K[0, 1] != 0:
            raise ValueError(f"K: PinholeCamera has no skew, got K[0,1] = {K[0, 1]!r}")
        d = np.zeros(5) if dist is None else _as_dist(dist)
        return cls(K[0, 0], K[1, 1], K[0, 2], K[1, 2], width, height, *d)

    @classmethod
    def from_dict(cls, d: dict) -> "PinholeCamera":
        """Inverse of ``to_dict`` (also accepts k1..k3 as separate keys)."""
        try:
            kw = {k: d[k] for k in ("fx", "fy", "cx", "cy", "width", "height")}
        except KeyError as exc:
            raise ValueError(f"camera description: missing key {exc.args[0]!r}") from None
        if "distortion" in d:
            dist = list(d["distortion"]) + [0.0] * (5 - len(d["distortion"]))
            kw.update(zip(("k1", "k2", "p1", "p2", "k3"), dist))
        else:
            kw.update({k: d.get(k, 0.0) for k in ("k1", "k2", "p1", "p2", "k3")})
        return cls(**kw)


# Calibrations published with the TUM RGB-D benchmark (Sturm et al., IROS 2012,
# https://cvg.cit.tum.de/data/datasets/rgbd-dataset/file_formats). The depth images are
# registered to the colour camera. fr3 images are already undistorted by the recording driver.
TUM_FR1 = PinholeCamera(517.306408, 516.469215, 318.643040, 255.313989, 640, 480,
                        0.262383, -0.953104, -0.005358, 0.002628, 1.163314)
TUM_FR2 = PinholeCamera(520.908620, 521.007327, 325.141442, 249.701764, 640, 480,
                        0.231222, -0.784899, -0.003257, -0.000105, 0.917205)
TUM_FR3 = PinholeCamera(535.4, 539.2, 320.1, 247.6, 640, 480)
#: The ROS/OpenNI default of the Kinect (what the TUM tools use when no calibration is given).
TUM_DEFAULT = PinholeCamera(525.0, 525.0, 319.5, 239.5, 640, 480)
