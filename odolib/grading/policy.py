"""The shortcut policy: what a graded function may not call to do its job.

An exercise forbids

* the **reference modules of its topic**, whole (``"odolib.alignment"``: every function and
  class there, public or not), because calling any of them hands the job to the reference;
* the **third-party functions that do the same job**, by job (:data:`JOBS`): whole packages
  where the package does nothing else a student needs (``evo``, ``pymap3d``, ``filterpy``),
  single functions where it does (``numpy.linalg.inv``, ``cv2.estimateAffine3D``);

and may **allow** single functions inside a forbidden module where the exercise says so (the
m02 ``umeyama`` inside m04's ``rgbd_motion``). Names of packages that are not installed are
skipped when the policy is resolved (:func:`odolib.grading.guard.resolve`): a student cannot
call them either. The instructor guide lists the policy of every exercise
(``python -m odolib.grading`` prints it).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["JOBS", "Policy", "policy"]

#: Third-party code that does one job of the course, by job.
JOBS: dict[str, tuple[str, ...]] = {
    "rotations": (
        "scipy.spatial.transform", "transforms3d", "pyquaternion", "quaternion", "pytransform3d",
        "spatialmath", "evo.core.transformations", "cv2.Rodrigues", "kornia", "roma",
        "ahrs.common.orientation", "ahrs.common.quaternion", "ahrs.common.dcm", "numpy_quaternion",
    ),
    "matrix inverse": (
        "numpy.linalg.inv", "numpy.linalg.pinv", "numpy.linalg.solve", "numpy.linalg.lstsq",
        "numpy.linalg.tensorinv", "numpy.linalg.tensorsolve", "numpy.matrix", "scipy.linalg.inv",
        "scipy.linalg.pinv", "scipy.linalg.pinvh", "scipy.linalg.solve", "scipy.linalg.lstsq",
        "scipy.linalg.lu_solve", "scipy.linalg.cho_solve", "scipy.linalg.solve_triangular",
        "cv2.invert", "cv2.solve", "sympy",
    ),
    "trajectory metrics": ("evo", "rpg_trajectory_evaluation", "kiss_icp.metrics"),
    "geodesy": ("pymap3d", "pyproj", "geographiclib", "navpy", "utm", "nvector", "geopy"),
    "numerical integration": ("scipy.integrate", "numpy.trapezoid", "numpy.trapz"),
    "rigid alignment": (
        "cv2.estimateAffine3D", "cv2.estimateAffinePartial2D", "cv2.estimateAffine2D",
        "cv2.estimateTranslation3D", "scipy.spatial.transform", "scipy.linalg.orthogonal_procrustes",
        "scipy.spatial.procrustes", "evo.core.geometry", "evo.core.trajectory", "evo.main_ape",
        "open3d.pipelines.registration", "trimesh.registration", "skimage.transform", "small_gicp",
        "kiss_icp", "pytransform3d",
    ),
    "robust fitting": (
        "sklearn.linear_model.RANSACRegressor", "skimage.measure.ransac", "cv2.estimateAffine3D",
        "cv2.findHomography", "cv2.solvePnPRansac", "pyransac3d", "open3d.pipelines.registration",
    ),
    "nearest neighbours": (
        "scipy.spatial.cKDTree", "scipy.spatial.KDTree", "scipy.spatial._ckdtree", "scipy.spatial._kdtree",
        "sklearn.neighbors", "open3d.geometry.KDTreeFlann", "pykdtree", "pynanoflann", "nanoflann",
        "faiss", "annoy", "hnswlib", "kiss_icp", "small_gicp",
    ),
    "point cloud registration": (
        "kiss_icp", "open3d.pipelines", "small_gicp", "probreg", "pycpd", "simpleicp",
        "trimesh.registration", "cv2.ppf_match_3d",
    ),
    "motion compensation": ("kiss_icp",),
    "voxel filters": ("kiss_icp", "small_gicp", "open3d.geometry.PointCloud.voxel_down_sample",
                      "open3d.geometry.VoxelGrid", "pcl", "pyntcloud"),
    "normals": ("open3d.geometry.PointCloud.estimate_normals", "small_gicp", "pcl", "pyntcloud",
                "sklearn.decomposition"),
    "camera models": (
        "cv2.projectPoints", "cv2.undistortPoints", "cv2.undistortPointsIter", "cv2.undistort",
        "cv2.fisheye", "cv2.rgbd", "cv2.reprojectImageTo3D", "cv2.convertPointsFromHomogeneous",
        "kornia", "open3d.camera", "open3d.geometry.PointCloud.create_from_depth_image", "pycolmap",
    ),
    "descriptor matching": (
        "cv2.BFMatcher", "cv2.BFMatcher_create", "cv2.FlannBasedMatcher", "cv2.DescriptorMatcher",
        "cv2.DescriptorMatcher_create", "cv2.batchDistance", "skimage.feature.match_descriptors",
        "sklearn.neighbors", "faiss", "kornia",
    ),
    "epipolar geometry": (
        "cv2.findEssentialMat", "cv2.findFundamentalMat", "cv2.recoverPose", "cv2.decomposeEssentialMat",
        "skimage.transform.EssentialMatrixTransform", "skimage.transform.FundamentalMatrixTransform",
        "kornia", "pycolmap", "pyopengv",
    ),
    "pose solvers": (
        "cv2.solvePnP", "cv2.solvePnPRansac", "cv2.solvePnPRefineLM", "cv2.solvePnPRefineVVS",
        "cv2.solvePnPGeneric", "cv2.solveP3P", "cv2.estimateAffine3D", "cv2.estimateTranslation3D",
        "pycolmap", "pyopengv",
    ),
    "image interpolation": (
        "cv2.remap", "cv2.getRectSubPix", "cv2.warpAffine", "cv2.warpPerspective",
        "scipy.ndimage.map_coordinates", "scipy.ndimage.affine_transform", "scipy.ndimage.shift",
        "scipy.interpolate.RegularGridInterpolator", "scipy.interpolate.interpn",
        "scipy.interpolate.RectBivariateSpline", "scipy.interpolate.griddata", "skimage.transform.warp",
        "kornia",
    ),
    "image alignment": (
        "cv2.findTransformECC", "cv2.calcOpticalFlowPyrLK", "cv2.calcOpticalFlowFarneback", "cv2.rgbd",
        "skimage.registration", "open3d.pipelines.odometry", "kornia",
    ),
    "Kalman filters": ("filterpy", "pykalman", "simdkalman", "stonesoup"),
    "orientation filters": ("ahrs", "imufusion"),
    "Mahalanobis distance": ("scipy.spatial.distance.mahalanobis",),
    "pose graph optimisation": (
        "gtsam", "g2o", "g2opy", "minisam", "symforce", "theseus", "pypose", "pyceres", "mrob",
        "scipy.optimize", "open3d.pipelines.registration.global_optimization",
    ),
    "occupancy mapping": (
        "octomap", "pyoctomap", "skimage.draw", "cv2.line", "cv2.LineIterator", "cv2.polylines",
        "open3d.geometry.VoxelGrid", "open3d.pipelines.integration", "bresenham",
    ),
    "place recognition": ("map_closures", "kiss_slam", "scancontext", "pyscancontext"),
    "automatic differentiation": ("jax", "autograd", "torch", "sympy", "numdifftools",
                                  "scipy.optimize.approx_fprime", "scipy.differentiate"),
}


@dataclass(frozen=True)
class Policy:
    """The resolved lists of an exercise: ``modules`` (odolib reference modules, forbidden
    whole), ``jobs`` (keys of :data:`JOBS`), ``functions`` (single forbidden callables) and
    ``allowed`` (callables allowed inside a forbidden module)."""

    modules: tuple[str, ...] = ()
    jobs: tuple[str, ...] = ()
    functions: tuple[str, ...] = ()
    allowed: tuple[str, ...] = ()

    @property
    def shortcuts(self) -> list[str]:
        """Every forbidden name: the modules, the jobs' entries, the single functions."""
        names = list(self.modules)
        for job in self.jobs:
            names += [n for n in JOBS[job] if n not in names]
        return names + [f for f in self.functions if f not in names]

    def describe(self) -> str:
        """One line for the instructor guide."""
        parts = []
        if self.modules:
            parts.append(", ".join(f"`{m}`" for m in self.modules))
        if self.functions:
            parts.append(", ".join(f"`{f}`" for f in self.functions))
        if self.jobs:
            parts.append("third-party code for " + ", ".join(self.jobs))
        text = "; ".join(parts) or "nothing"
        if self.allowed:
            text += "; allowed: " + ", ".join(f"`{a}`" for a in self.allowed)
        return text


def policy(modules=(), jobs=(), functions=(), allowed=()) -> Policy:
    """An exercise's shortcut policy (see the module docstring); unknown jobs are an error."""
    unknown = [j for j in jobs if j not in JOBS]
    if unknown:
        raise ValueError(f"jobs: unknown job(s) {unknown}; known: {sorted(JOBS)}")
    return Policy(tuple(modules), tuple(jobs), tuple(functions), tuple(allowed))


#: The markers around the table in course/README.md.
TABLE_BEGIN = "<!-- the policy of every exercise: python -m odolib.grading -->"
TABLE_END = "<!-- end of the policy table -->"


def policy_table(modules=("m00", "m01", "m02", "m03", "m04", "m05", "m06")) -> str:
    """The instructor guide's table of what each exercise refuses (markdown, with its markers)."""
    from .core import exercise_ids, get_exercise
    rows = [TABLE_BEGIN, "| exercise | refused while it runs |", "|---|---|"]
    for module in modules:
        for exercise_id in exercise_ids(module):
            rows.append(f"| `{exercise_id}` | {get_exercise(exercise_id).policy.describe()} |")
    return "\n".join(rows + [TABLE_END])

