"""Named sequences: generated deterministically on first use, cached on disk, read lazily.

``load_sequence("campus-drive")`` returns a :class:`~odolib.datasets.sequence.Sequence`; the
first call generates the data into the cache (a few minutes for the full sequences, seconds
for short versions such as ``frames=20``), later calls read it from there.

=======================  ==========================================================================
name                     content
=======================  ==========================================================================
``campus-drive``         a car once around a ~536 m city-block loop on terrain with relief, curbs
                         and a 4 m hill (about 95 s, two stops): LiDAR 64 x 1024 at 10 Hz (KITTI
                         odometry layout), IMU 200 Hz, wheel encoders 50 Hz (a wet stretch),
                         GNSS 5 Hz (an outage, outliers), ground truth 200 Hz
``campus-drive-flat``    the first 30 s of the same drive (driving off, the first corner, the
                         east street; ~190 m) on perfectly flat ground (no relief, hill or
                         curbs) through an open campus (the buildings and trees, no parked cars
                         or street furniture): the ring pattern of the scans pulls
                         point-to-point ICP towards zero motion (measured: KISS-ICP estimates 4 %
                         of the 189 m; on the relief of ``campus-drive`` it is within 0.3 %)
``campus-drive-skewed``  the first 40 s of ``campus-drive`` (two corners, up to 10 m/s) with
                         motion distortion: column j of a sweep fires at
                         ``t + (j / 1024 - 1/2) / 10 Hz`` from the pose at that instant, and each
                         point is in the sensor frame at its own firing time, as a real spinning
                         LiDAR reports it; ``velodyne_times/NNNNNN.bin`` holds each point's time
                         (float32 seconds after the scan time in ``times.txt``)
``tunnel-drive``         the campus car's LiDAR through a straight 200 m tunnel (a 10 m x 6 m
                         bore with smooth walls and a flat ceiling, the road with 6 cm relief;
                         buildings, trees and poles outside), 300 m in 33 s from rest, slowing
                         from 12.5 to 6 m/s inside: registration can hardly observe the motion
                         along the tunnel (ground truth and LiDAR only; ``odolib.sim.tunnel``)
``lab-robot``            a differential-drive robot for 120 s in a 10 m x 10 m lab: wheel encoders
                         100 Hz, IMU 200 Hz, magnetometer 50 Hz, RGB-D camera 10 Hz at 320 x 240
                         (TUM RGB-D layout in ``rgbd/``), ground truth 200 Hz; no GNSS indoors
``desk-rgbd``            a hand-held RGB-D camera over desks at 30 Hz with named segments (exposure
                         change, low texture, motion blur, fast motion); built by
                         ``odolib.sim.rgbd_sequences.build_desk_rgbd``
=======================  ==========================================================================

Cache: the folder ``$ODOLIB_DATA`` if set, else ``$XDG_CACHE_HOME/odolib`` or
``~/.cache/odolib``; one sub-folder per name (``campus-drive``, ``campus-drive-frames20``, ...).
A file lock (``fcntl.flock``) makes concurrent processes generate a sequence once; generation
writes into a temporary folder that is renamed into place when complete, so a crash never
leaves a half-written sequence; a version stamp (``.odolib-sequence.json``) regenerates a
sequence whose generator changed. The same seed gives the same bytes.

Frames of the sequence folders (all sensors share the simulator's world frame ``w``, East-North-
Up at the GNSS origin; the body frame ``b`` is x forward, y left, z up at the rear/drive axle
centre, and the IMU and magnetometer are at the body origin with the body axes):

* ``state_groundtruth_estimate0/data.csv``: ``T_w_b`` and the world velocity of the body;
* ``poses.txt`` (KITTI): poses of the virtual ``cam0`` in the first scan's cam0 frame;
  ``calib.txt``'s ``Tr`` is ``T_cam0_lidar``, so ``Tr^-1 P_i Tr`` are the LiDAR poses in the
  first LiDAR frame (``Sequence.lidar.lidar_poses``); ``sensors.yaml`` has ``T_b_lidar``;
* ``rgbd/groundtruth.txt`` (TUM): ``T_w_c`` of the optical camera frame.

Builders are registered by dotted path ``"module:function"`` with the signature
``build(out_dir, frames=None, seed=0, **kwargs) -> Path``; an optional attribute
``build.version`` (a string) is part of the version stamp.
"""

from __future__ import annotations

import contextlib
import fcntl
import importlib
import json
import os
import shutil
import tempfile
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Callable

import numpy as np

__all__ = [
    "SequenceSpec", "SEQUENCES", "GENERATOR_VERSION", "CAR_LIDAR_AZIMUTH_STEPS",
    "list_sequences", "describe_sequences",
    "data_root", "sequence_path", "load_sequence", "make_sequence",
    "build_campus_drive", "build_lab_robot", "CAR_LIDAR_MOUNT", "ROBOT_CAMERA_MOUNT",
]

#: Bump when the output of the simulator's builders changes (regenerates every cached sequence).
GENERATOR_VERSION = "2"


@dataclass(frozen=True)
class SequenceSpec:
    """A named sequence: ``builder`` "module:function", a one-line ``description``, extra
    keyword arguments for the builder, and the version of its output."""

    name: str
    builder: str
    description: str
    kwargs: tuple[tuple[str, object], ...] = ()
    version: str = "1"


SEQUENCES = MappingProxyType({s.name: s for s in (
    SequenceSpec("campus-drive", "odolib.sim.sequences:build_campus_drive",
                 "car, 536 m city loop with relief, curbs and a hill: LiDAR 10 Hz (KITTI), IMU, "
                 "wheels, GNSS (EuRoC-style CSV), ground truth"),
    SequenceSpec("campus-drive-flat", "odolib.sim.sequences:build_campus_drive",
                 "the campus drive on perfectly flat ground through an open campus (ICP "
                 "ring-pattern undershoot)",
                 kwargs=(("flat_ground", True), ("parked_cars", False), ("street_furniture", False),
                         ("duration", 30.0))),
    SequenceSpec("campus-drive-skewed", "odolib.sim.sequences:build_campus_drive",
                 "the first 40 s of the campus drive with motion distortion: each LiDAR column "
                 "fires at its own time within the sweep (per-point times in velodyne_times/)",
                 kwargs=(("motion_distortion", True), ("duration", 40.0),
                         ("name", "campus-drive-skewed"))),
    SequenceSpec("tunnel-drive", "odolib.sim.tunnel:build_tunnel_drive",
                 "the car through a straight 200 m tunnel (smooth walls, flat ceiling, 6 cm road relief), "
                 "slowing down inside it: LiDAR 10 Hz (KITTI) and ground truth; degenerate registration"),
    SequenceSpec("lab-robot", "odolib.sim.sequences:build_lab_robot",
                 "differential-drive robot, 120 s in a 10 m x 10 m lab: wheels, IMU, "
                 "magnetometer, RGB-D 10 Hz 320x240 (TUM), ground truth; no GNSS"),
    SequenceSpec("desk-rgbd", "odolib.sim.rgbd_sequences:build_desk_rgbd",
                 "hand-held RGB-D camera over desks, 30 Hz (TUM), segments: exposure change, "
                 "low texture, motion blur, fast motion"),
)})


def list_sequences() -> list[str]:
    """The names of the registered sequences."""
    return sorted(SEQUENCES)


def describe_sequences() -> dict[str, str]:
    """``{name: description}`` of every registered sequence."""
    return {k: SEQUENCES[k].description for k in list_sequences()}


def _spec(name: str) -> SequenceSpec:
    if not isinstance(name, str):
        raise TypeError(f"name: expected a sequence name (str), got {type(name).__name__}")
    if name not in SEQUENCES:
        raise ValueError(f"name: unknown sequence {name!r}; known sequences: {', '.join(list_sequences())}")
    return SEQUENCES[name]


def _check_frames(frames) -> int | None:
    if frames is None:
        return None
    if isinstance(frames, bool) or int(frames) != frames or frames < 1:
        raise ValueError(f"frames: expected a positive whole number of frames or None, got {frames!r}")
    return int(frames)


def _builder(spec: SequenceSpec) -> Callable:
    module, _, func = spec.builder.partition(":")
    try:
        return getattr(importlib.import_module(module), func)
    except (ImportError, AttributeError) as exc:
        raise ValueError(f"{spec.name}: its builder {spec.builder!r} cannot be imported ({exc})") from None


def data_root() -> Path:
    """The cache folder: ``$ODOLIB_DATA``, else ``$XDG_CACHE_HOME/odolib``, else
    ``~/.cache/odolib`` (created if missing)."""
    env = os.environ.get("ODOLIB_DATA")
    if env:
        root = Path(env).expanduser()
    else:
        base = os.environ.get("XDG_CACHE_HOME") or (Path.home() / ".cache")
        root = Path(base) / "odolib"
    root.mkdir(parents=True, exist_ok=True)
    return root


def _stamp(spec: SequenceSpec, frames: int | None, seed: int) -> dict:
    builder = _builder(spec)
    return {"name": spec.name, "frames": frames, "seed": seed, "builder": spec.builder,
            "kwargs": [list(kv) for kv in spec.kwargs], "version": spec.version,
            "builder_version": str(getattr(builder, "version", "")),
            "generator_version": GENERATOR_VERSION}


_STAMP = ".odolib-sequence.json"


def _read_stamp(folder: Path) -> dict | None:
    try:
        return json.loads((folder / _STAMP).read_text())
    except (OSError, ValueError):
        return None


@contextlib.contextmanager
def _locked(lock_file: Path):
    with open(lock_file, "a+") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def make_sequence(name: str, out_dir, frames: int | None = None, seed: int = 0) -> Path:
    """Generate sequence ``name`` into ``out_dir`` (no cache, no lock; the folder is created and
    files in it are overwritten). Returns the folder."""
    spec = _spec(name)
    frames = _check_frames(frames)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    _builder(spec)(out, frames=frames, seed=seed, **dict(spec.kwargs))
    (out / _STAMP).write_text(json.dumps(_stamp(spec, frames, seed), indent=1) + "\n")
    return out


def sequence_path(name: str, frames: int | None = None, seed: int = 0) -> Path:
    """The cached folder of sequence ``name`` (``frames``: a short version with the first N
    frames of its main sensor), generated first if it is missing or out of date."""
    spec = _spec(name)
    frames = _check_frames(frames)
    root = data_root()
    label = name + (f"-frames{frames}" if frames is not None else "") + (f"-seed{seed}" if seed else "")
    final = root / label
    want = _stamp(spec, frames, seed)
    if _read_stamp(final) == want:
        return final
    with _locked(root / f".{label}.lock"):
        if _read_stamp(final) == want:  # another process made it while we waited
            return final
        tmp = Path(tempfile.mkdtemp(prefix=f".{label}.tmp-", dir=root))
        try:
            make_sequence(name, tmp, frames, seed)
            if final.exists():
                trash = Path(tempfile.mkdtemp(prefix=f".{label}.old-", dir=root))
                os.replace(final, trash / "old")
                shutil.rmtree(trash, ignore_errors=True)
            os.chmod(tmp, 0o755)
            os.replace(tmp, final)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
    return final


def load_sequence(name: str, frames: int | None = None, seed: int = 0):
    """The :class:`~odolib.datasets.sequence.Sequence` of a named sequence (generated and
    cached on first use; see :func:`sequence_path`)."""
    from ..datasets.sequence import Sequence

    return Sequence(sequence_path(name, frames, seed), name=name)


# --------------------------------------------------------------------------------------------
# The builders of campus-drive and lab-robot
# --------------------------------------------------------------------------------------------

def _mount(translation, R=None) -> np.ndarray:
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    T[:3, 3] = translation
    return T


#: LiDAR on the car's roof: 0.8 m ahead of the rear axle, 1.42 m above it (1.73 m above the
#: road, as KITTI's Velodyne).
CAR_LIDAR_MOUNT = _mount([0.8, 0.0, 1.42])

#: The campus drive's LiDAR: the HDL-64-like elevation table with 1024 columns per sweep (as an
#: Ouster OS1-64 in its 1024x10 mode; KISS-ICP's drift is the same as with 1800 columns, and the
#: sequence is half the size and time). ``LidarConfig()`` alone gives 1800 columns.
CAR_LIDAR_AZIMUTH_STEPS = 1024


def _robot_camera_mount() -> np.ndarray:
    from ..camera import T_BODY_OPTICAL
    from ..geometry import rot_y

    # 0.15 m ahead of the axle, 0.35 m above it (0.45 m above the floor), pitched 10 deg down
    T = _mount([0.15, 0.0, 0.35], rot_y(np.radians(10.0)))
    return T @ T_BODY_OPTICAL


ROBOT_CAMERA_MOUNT = _robot_camera_mount()

# virtual KITTI cam0: optical axes, 0.27 m ahead of and 0.08 m below the LiDAR
_R_OPT = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])  # optical <- body axes
T_CAM0_LIDAR = _mount(-_R_OPT @ np.array([0.27, 0.0, -0.08]), _R_OPT)


def _rng(seed: int, stream: int, *more: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([seed, stream, *more]))


def _lidar_worker(args, world=None, motion=None) -> int:
    """Generate and write the scans ``indices`` of a campus drive (in a worker process, which
    rebuilds the deterministic world and motion, or in-process with the given ones); with motion
    distortion also each point's firing time, as float32 seconds after the scan time, in
    ``velodyne_times/NNNNNN.bin``."""
    out_dir, seed, flat_ground, parked_cars, furniture, times, indices, distortion = args
    from ..datasets.kitti import write_point_times, write_velodyne_bin
    from .lidar import Lidar, LidarConfig
    from .motion import car_loop_motion
    from .world import urban_world

    if world is None:
        world = urban_world(seed, flat_ground=flat_ground, parked_cars=parked_cars,
                            street_furniture=furniture)
        motion = car_loop_motion(world)
    lidar = Lidar(LidarConfig(azimuth_steps=CAR_LIDAR_AZIMUTH_STEPS, motion_distortion=distortion),
                  T_b_l=CAR_LIDAR_MOUNT)
    for k in indices:
        scan = lidar.scan(world, motion, times[k], _rng(seed, 101, k))
        write_velodyne_bin(Path(out_dir) / "velodyne" / f"{k:06d}.bin", scan.as_kitti())
        if distortion:
            write_point_times(Path(out_dir) / "velodyne_times" / f"{k:06d}.bin", scan.timestamps - scan.time)
    return len(indices)


def _default_workers() -> int:
    env = os.environ.get("ODOLIB_SIM_WORKERS")
    if env:
        return max(1, int(env))
    return max(1, min(2, os.cpu_count() or 1))


def _plain(x):
    """Numpy scalars and arrays, tuples -> plain Python for YAML."""
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, np.ndarray):
        return _plain(x.tolist())
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, float):
        return float(np.round(x, 12))
    return x


def _write_yaml(path: Path, data: dict) -> None:
    import yaml

    path.write_text(yaml.safe_dump(_plain(data), sort_keys=False, default_flow_style=None, width=100))


def _euroc_sensor_yaml(path: Path, sensor_type: str, comment: str, T_BS, rate_hz: float, extra: dict) -> None:
    data = {"sensor_type": sensor_type, "comment": comment,
            "T_BS": {"cols": 4, "rows": 4, "data": np.asarray(T_BS, float).ravel().round(12).tolist()},
            "rate_hz": float(rate_hz)}
    data.update(extra)
    path.parent.mkdir(parents=True, exist_ok=True)
    _write_yaml(path, data)


def _write_ground_truth(out: Path, motion, t_end: float, rate: float = 200.0) -> None:
    from ..trajectory import write_euroc_groundtruth

    t = np.arange(0.0, t_end + 0.5 / rate, 1.0 / rate)
    t = t[t <= motion.t1]
    write_euroc_groundtruth(out / "state_groundtruth_estimate0" / "data.csv", motion.sample(t))


def _write_imu(out: Path, motion, t_end: float, seed: int, config) -> None:
    from ..datasets.euroc import write_imu_csv
    from .imu import simulate_imu

    imu = simulate_imu(motion, config, 0.0, t_end, _rng(seed, 201))
    write_imu_csv(out / "imu0" / "data.csv", imu.t, imu.gyro, imu.accel)
    _euroc_sensor_yaml(out / "imu0" / "sensor.yaml", "imu",
                       "simulated consumer MEMS IMU (BMI088 noise densities), at the body origin",
                       np.eye(4), config.rate_hz,
                       {"gyroscope_noise_density": config.gyro_noise_density,
                        "gyroscope_random_walk": config.gyro_bias_random_walk,
                        "accelerometer_noise_density": config.accel_noise_density,
                        "accelerometer_random_walk": config.accel_bias_random_walk,
                        "gyroscope_bias_std": float(config.gyro_bias_std),
                        "accelerometer_bias_std": float(config.accel_bias_std)})


def _write_wheels(out: Path, motion, geometry, t_end: float, seed: int, config) -> None:
    from ..datasets.euroc import write_wheels_csv
    from .wheels import simulate_wheels

    w = simulate_wheels(motion, geometry, config, 0.0, t_end, _rng(seed, 202))
    write_wheels_csv(out / "wheels0" / "data.csv", w.t, w.omega_left, w.omega_right, w.ticks_left, w.ticks_right)
    _euroc_sensor_yaml(out / "wheels0" / "sensor.yaml", "wheel_encoders",
                       "rear axle (car) / drive axle (robot) encoders; nominal geometry below, the "
                       "true one differs by the documented radius and track-width errors",
                       np.eye(4), config.rate_hz,
                       {"wheel_radius": geometry.wheel_radius, "track_width": geometry.track_width,
                        "ticks_per_revolution": config.ticks_per_revolution})


def _config_dict(cfg) -> dict:
    d = asdict(cfg)
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items()}


def build_campus_drive(out_dir, frames: int | None = None, seed: int = 0, flat_ground: bool = False,
                       parked_cars: bool = True, street_furniture: bool = True,
                       duration: float | None = None, workers: int | None = None,
                       motion_distortion: bool = False, name: str | None = None) -> Path:
    """Generate ``campus-drive`` (flat ground, no parked cars: ``campus-drive-flat``) into out_dir.

    frames: keep the first N LiDAR scans (and every other sensor up to the last scan's time);
    seed: world layout and noise; flat_ground, parked_cars, street_furniture: see ``urban_world``;
    duration: keep only the first ``duration`` seconds of the drive (None: all of it);
    motion_distortion: fire each LiDAR column at its own time from the pose at that instant
    (``campus-drive-skewed``) and write the per-point times (``velodyne_times/``);
    name: the sequence name written into ``sensors.yaml`` (default from ``flat_ground``);
    workers: processes for the LiDAR (default 2, or ``$ODOLIB_SIM_WORKERS``).
    """
    from ..datasets.kitti import write_kitti_sequence_metadata
    from ..geometry import invert_pose
    from .gnss import GNSS_ORIGIN_GARCHING, GnssConfig, simulate_gnss
    from .imu import ImuConfig
    from .lidar import LidarConfig
    from .motion import CAR_GEOMETRY, car_loop_motion
    from .wheels import WheelEncoderConfig
    from ..datasets.euroc import write_gnss_csv

    out = Path(out_dir)
    world_seed = seed
    from .world import urban_world

    world = urban_world(world_seed, flat_ground=flat_ground, parked_cars=parked_cars,
                        street_furniture=street_furniture)
    motion = car_loop_motion(world)
    rate = LidarConfig().rate_hz
    times = np.arange(0.0, motion.t1 + 1e-9, 1.0 / rate)
    if duration is not None:
        times = times[times <= duration + 1e-9]
    if frames is not None:
        times = times[:frames]
    t_end = float(times[-1])
    # LiDAR: KITTI odometry layout
    (out / "velodyne").mkdir(parents=True, exist_ok=True)
    n_workers = workers or _default_workers()
    if n_workers == 1 or len(times) < 8:
        _lidar_worker((str(out), seed, flat_ground, parked_cars, street_furniture, times,
                       list(range(len(times))), motion_distortion), world, motion)
    else:
        chunks = [list(range(i, len(times), n_workers)) for i in range(n_workers)]
        jobs = [(str(out), seed, flat_ground, parked_cars, street_furniture, times, c, motion_distortion)
                for c in chunks]
        import multiprocessing as mp

        with ProcessPoolExecutor(len(jobs), mp_context=mp.get_context("fork")) as pool:
            list(pool.map(_lidar_worker, jobs))
    T_w_l = motion.pose(times) @ CAR_LIDAR_MOUNT
    write_kitti_sequence_metadata(out, times, invert_pose(T_w_l[0]) @ T_w_l, T_CAM0_LIDAR)
    # proprioceptive sensors and GNSS: EuRoC-style CSV folders
    imu_cfg = ImuConfig()
    wheel_cfg = WheelEncoderConfig(rate_hz=50.0, ticks_per_revolution=96, wet_interval=(60.0, 68.0))
    gnss_cfg = GnssConfig(outages=((40.0, 52.0),))
    # a skewed sweep's last columns fire up to half a sweep after its scan time: cover them
    _write_ground_truth(out, motion, min(t_end + 0.5 / rate, motion.t1) if motion_distortion else t_end)
    _write_imu(out, motion, t_end, seed, imu_cfg)
    _write_wheels(out, motion, CAR_GEOMETRY, t_end, seed, wheel_cfg)
    g = simulate_gnss(motion, gnss_cfg, GNSS_ORIGIN_GARCHING, 0.0, t_end, _rng(seed, 203))
    write_gnss_csv(out / "gnss0" / "data.csv", g.t, g.lat, g.lon, g.alt, g.horizontal_std, g.vertical_std)
    _euroc_sensor_yaml(out / "gnss0" / "sensor.yaml", "gnss", "antenna on the roof above the rear axle",
                       _mount(gnss_cfg.lever_arm), gnss_cfg.rate_hz,
                       {"origin": {"lat": GNSS_ORIGIN_GARCHING[0], "lon": GNSS_ORIGIN_GARCHING[1],
                                   "alt": GNSS_ORIGIN_GARCHING[2]}})
    name = name or ("campus-drive-flat" if flat_ground else "campus-drive")
    _write_yaml(out / "sensors.yaml", {
        "sequence": name,
        "description": SEQUENCES[name].description,
        "seed": seed, "frames": frames, "duration_s": t_end,
        "world": {"name": world.name, "flat_ground": flat_ground, "parked_cars": parked_cars,
                  "street_furniture": street_furniture},
        "frames_doc": {
            "world": "East-North-Up at gnss_origin [m]",
            "body": "x forward, y left, z up; origin at the rear-axle centre (wheel-axle height)",
            "ground_truth": "state_groundtruth_estimate0/data.csv: T_w_b and world velocity",
            "poses.txt": "KITTI: cam0 poses in the first cam0 frame; Tr = T_cam0_lidar (calib.txt)",
        },
        "gnss_origin": {"lat": GNSS_ORIGIN_GARCHING[0], "lon": GNSS_ORIGIN_GARCHING[1],
                        "alt": GNSS_ORIGIN_GARCHING[2]},
        "vehicle": _config_dict(CAR_GEOMETRY),
        "extrinsics": {"T_b_lidar": CAR_LIDAR_MOUNT.tolist(), "T_b_imu": np.eye(4).tolist(),
                       "T_b_gnss": _mount(gnss_cfg.lever_arm).tolist(),
                       "T_cam0_lidar": T_CAM0_LIDAR.tolist()},
        "lidar": _config_dict(LidarConfig(azimuth_steps=CAR_LIDAR_AZIMUTH_STEPS,
                                          motion_distortion=motion_distortion)),
        "imu": _config_dict(imu_cfg), "wheels": _config_dict(wheel_cfg), "gnss": _config_dict(gnss_cfg),
        "gravity": [0.0, 0.0, -9.81],
    })
    return out


build_campus_drive.version = "3"


def build_lab_robot(out_dir, frames: int | None = None, seed: int = 0, camera_rate: float = 10.0,
                    image_scale: float = 0.5) -> Path:
    """Generate ``lab-robot`` into out_dir.

    frames: keep the first N camera frames (and every other sensor up to that time); seed: the
    lab's furniture and the noise; camera_rate: RGB-D frame rate [Hz]; image_scale: of the
    640 x 480 Kinect-like camera (0.5: 320 x 240, which keeps the 1200 frames quick to render
    and small on disk).
    """
    from ..camera import TUM_DEFAULT
    from ..datasets.euroc import write_magnetometer_csv
    from .imu import ImuConfig, MagnetometerConfig, simulate_magnetometer
    from .motion import ROBOT_GEOMETRY, lab_robot_motion
    from .wheels import WheelEncoderConfig
    from .world import lab_world

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    world = lab_world(seed)
    motion = lab_robot_motion(world)
    times = np.arange(0.0, motion.t1 + 1e-9, 1.0 / camera_rate)
    if frames is not None:
        times = times[:frames]
    t_end = float(times[-1])
    imu_cfg = ImuConfig()
    mag_cfg = MagnetometerConfig()
    wheel_cfg = WheelEncoderConfig(rate_hz=100.0, ticks_per_revolution=4096, radius_error_left=0.001,
                                   radius_error_right=-0.0005, track_width_error=0.01,
                                   slip_per_accel=0.001, slip_std=0.001)
    _write_ground_truth(out, motion, t_end)
    _write_imu(out, motion, t_end, seed, imu_cfg)
    _write_wheels(out, motion, ROBOT_GEOMETRY, t_end, seed, wheel_cfg)
    mag = simulate_magnetometer(motion, mag_cfg, 0.0, t_end, _rng(seed, 204))
    write_magnetometer_csv(out / "mag0" / "data.csv", mag.t, mag.field)
    _euroc_sensor_yaml(out / "mag0" / "sensor.yaml", "magnetometer", "at the IMU, body axes [uT]",
                       np.eye(4), mag_cfg.rate_hz, {"noise_std_uT": mag_cfg.noise_std_uT,
                                                     "field_w_uT": list(mag_cfg.field_w_uT)})
    camera_note = "rgbd/ (TUM RGB-D layout)"
    try:
        from .rgbd_sequences import write_rgbd_stream
    except ImportError:  # pragma: no cover - the camera module is optional
        write_rgbd_stream = None
        camera_note = "skipped: odolib.sim.rgbd_sequences.write_rgbd_stream is not available"
    cam = TUM_DEFAULT.scaled(image_scale) if image_scale != 1.0 else TUM_DEFAULT
    if write_rgbd_stream is not None:
        T_w_c = motion.pose(times) @ ROBOT_CAMERA_MOUNT
        pose_fn = lambda ts: motion.pose(np.clip(ts, motion.t0, motion.t1)) @ ROBOT_CAMERA_MOUNT  # noqa: E731
        write_rgbd_stream(world, times, T_w_c, cam, out / "rgbd", None, seed, pose_fn=pose_fn,
                          name="lab-robot")
    _write_yaml(out / "sensors.yaml", {
        "sequence": "lab-robot", "description": SEQUENCES["lab-robot"].description,
        "seed": seed, "frames": frames, "duration_s": t_end,
        "frames_doc": {
            "world": "the lab: x, y in [-5, 5] m, z up, floor at z = 0 (ENU-like; no GNSS)",
            "body": "x forward, y left, z up; origin at the drive-axle centre, 0.0975 m above the floor",
            "ground_truth": "state_groundtruth_estimate0/data.csv: T_w_b and world velocity",
            "camera": "rgbd/groundtruth.txt: T_w_c of the optical frame (x right, y down, z forward)",
        },
        "vehicle": _config_dict(ROBOT_GEOMETRY),
        "extrinsics": {"T_b_camera": ROBOT_CAMERA_MOUNT.tolist(), "T_b_imu": np.eye(4).tolist(),
                       "T_b_magnetometer": np.eye(4).tolist()},
        "camera": {"fx": cam.fx, "fy": cam.fy, "cx": cam.cx, "cy": cam.cy, "width": cam.width,
                   "height": cam.height, "rate_hz": camera_rate, "depth_scale": 5000.0, "note": camera_note},
        "imu": _config_dict(imu_cfg), "wheels": _config_dict(wheel_cfg),
        "magnetometer": _config_dict(mag_cfg), "gravity": [0.0, 0.0, -9.81],
    })
    return out


build_lab_robot.version = "2"
