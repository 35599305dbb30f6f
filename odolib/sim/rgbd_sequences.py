"""Simulated RGB-D streams written in the TUM RGB-D format, and the ``desk-rgbd`` sequence.

On disk (Sturm et al., "A benchmark for the evaluation of RGB-D SLAM systems", IROS 2012,
https://cvg.cit.tum.de/data/datasets/rgbd-dataset/file_formats)::

    rgb/<t>.png        640x480 8-bit colour images (timestamps with 6 decimals, seconds)
    depth/<t>.png      16-bit depth, value = depth [m] x 5000 (0 = no measurement), registered
                       to the colour camera (same pixel grid)
    rgb.txt, depth.txt "timestamp filename" a line, three '#' header lines
    groundtruth.txt    "timestamp tx ty tz qx qy qz qw": the pose T_w_c of the colour camera's
                       optical frame c (x right, y down, z forward) in the world frame w (z up),
                       at every frame time (real TUM: 100 Hz motion capture)
    camera.json        intrinsics (fx, fy, cx, cy, size, plumb-bob distortion), depth scale,
                       frames, the sensor options and the generator's seed (not a TUM file)
    segments.json      named time intervals of the sequence (not a TUM file; desk-rgbd only)

``odolib.datasets.tum_rgbd.TumRgbdSequence`` reads these folders (and real TUM ones).

``desk-rgbd`` (``build_desk_rgbd``): a hand-held camera over the four desks of
``odolib.sim.desk`` at 30 Hz for 25 s (750 frames, 640x480). In the nominal part the camera
moves at 0.38 m/s and 29 deg/s on average (TUM fr1/desk: 0.41 m/s, 23 deg/s). Named segments
(``segments.json``, ``DESK_SEGMENTS``) for the feature-vs-direct robustness table:

================  ===========  ==================================================================
segment           time [s]     what happens
================  ===========  ==================================================================
nominal           0 - 10       sweeps over the desks, textured scene, constant exposure
exposure          10 - 13      same kind of motion; auto-exposure hunting: the gain ramps
                               1.0 -> 1.5 -> 0.8 -> 1.6 -> 1.0 (0.3-0.4 s ramps, offsets of up
                               to 10 grey levels): 3-7 % brightness change per frame on most
                               frames (``DESK_EXPOSURE``)
transition        13 - 14.2    the camera moves down to the rug (about 1.2 m/s; no condition)
low_texture       14.2 - 17    the camera looks down on the plain sand-coloured rug only
transition        17 - 18.2    back up to the desks (no condition)
motion_blur       18.2 - 21.5  nominal motion, each image integrated over a 30 ms exposure
                               (7 sub-frame renders along the true motion)
fast_motion       21.5 - 25    fast sweeps: about 0.65 m/s and 105 deg/s on average, up to
                               250 deg/s (3 deg per frame typical, up to 8)
================  ===========  ==================================================================

A short version (``frames=N``) keeps the first N frames (all in the nominal segment for
N <= 300), so tests stay fast.
"""

from __future__ import annotations

import json
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

import cv2
import numpy as np

from ..camera import T_BODY_OPTICAL, TUM_DEFAULT, PinholeCamera
from ..trajectory import Trajectory, interpolate_poses, write_tum
from ..validation import as_poses, as_timestamps
from .render import RenderOptions, RgbdRenderer

__all__ = [
    "ExposureChange",
    "ExposureProfile",
    "MotionBlur",
    "RgbdStreamOptions",
    "write_rgbd_stream",
    "desk_camera_motion",
    "build_desk_rgbd",
    "DESK_SEGMENTS",
    "DEPTH_SCALE",
]

#: TUM RGB-D depth PNG scale: stored value = depth [m] x 5000.
DEPTH_SCALE = 5000.0


def _smoothstep(u):
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


@dataclass(frozen=True)
class ExposureChange:
    """A global exposure change: ``I' = gain I + bias`` reached by a smooth ramp.

    t_start: start of the ramp up [s]; t_end: start of the ramp back [s]; ramp: ramp time [s];
    gain [-], bias [grey levels]: the values held between the ramps.
    """

    t_start: float
    t_end: float
    gain: float = 1.6
    bias: float = 10.0
    ramp: float = 0.3

    def __post_init__(self):
        if not self.t_end > self.t_start:
            raise ValueError(f"t_end: must be after t_start ({self.t_start}), got {self.t_end}")
        if not self.gain > 0 or not self.ramp >= 0:
            raise ValueError(f"gain: must be > 0 and ramp >= 0, got gain={self.gain}, ramp={self.ramp}")

    def at(self, t: float) -> tuple[float, float]:
        """(gain, bias) at time t [s]."""
        if self.ramp == 0:
            a = float(self.t_start <= t < self.t_end)
        else:
            a = float(_smoothstep((t - self.t_start) / self.ramp)
                      * (1.0 - _smoothstep((t - self.t_end) / self.ramp)))
        return 1.0 + a * (self.gain - 1.0), a * self.bias


@dataclass(frozen=True)
class ExposureProfile:
    """Exposure as a piecewise-linear function of time (auto-exposure hunting, flicker).

    times: (K,) increasing key times [s]; gains: (K,) gains [-]; biases: (K,) offsets [grey
    levels]. Before the first and after the last key the end values hold.
    """

    times: tuple
    gains: tuple
    biases: tuple

    def __post_init__(self):
        t = np.asarray(self.times, float)
        if t.ndim != 1 or len(t) < 2 or np.any(np.diff(t) <= 0):
            raise ValueError(f"times: expected at least 2 increasing key times, got {self.times!r}")
        if len(self.gains) != len(t) or len(self.biases) != len(t):
            raise ValueError(f"gains, biases: need one value per key time ({len(t)}), got "
                             f"{len(self.gains)} and {len(self.biases)}")
        if min(self.gains) <= 0:
            raise ValueError(f"gains: must be > 0, got {self.gains!r}")

    def at(self, t: float) -> tuple[float, float]:
        """(gain, bias) at time t [s]."""
        return (float(np.interp(t, self.times, self.gains)),
                float(np.interp(t, self.times, self.biases)))


@dataclass(frozen=True)
class MotionBlur:
    """Motion blur between t_start and t_end [s]: each image is the mean of ``subframes``
    renders over an exposure of ``exposure`` seconds centred on the frame time."""

    t_start: float
    t_end: float
    exposure: float = 0.03
    subframes: int = 7

    def __post_init__(self):
        if not self.t_end > self.t_start:
            raise ValueError(f"t_end: must be after t_start ({self.t_start}), got {self.t_end}")
        if not self.exposure > 0 or int(self.subframes) != self.subframes or self.subframes < 2:
            raise ValueError(f"exposure, subframes: need exposure > 0 and an integer >= 2 "
                             f"subframes, got {self.exposure}, {self.subframes}")


@dataclass(frozen=True)
class RgbdStreamOptions:
    """Settings of a simulated RGB-D stream.

    render: the sensor model of every frame (noise, depth range, distortion, ...).
    exposure_changes: ``ExposureChange`` / ``ExposureProfile`` objects (their effects compose:
        gains multiply).
    motion_blur: ``MotionBlur`` intervals.
    png_compression: zlib level of the PNG files (1 = fast; the images are noisy anyway).
    workers: threads that encode PNG files while the next frame renders.
    """

    render: RenderOptions = field(default_factory=RenderOptions)
    exposure_changes: tuple = ()
    motion_blur: tuple = ()
    png_compression: int = 1
    workers: int = 2


def _subframe_poses(i: int, timestamps, T_w_c, pose_fn, blur: MotionBlur) -> np.ndarray:
    t = timestamps[i]
    ts = t + np.linspace(-0.5, 0.5, int(blur.subframes)) * blur.exposure
    if pose_fn is not None:
        return np.asarray(pose_fn(ts), float)
    return interpolate_poses(timestamps, T_w_c, ts)


def _write_list(path: Path, what: str, name: str, stamps, files) -> None:
    lines = [f"# {what}\n", f"# file: '{name}' (simulated by odolib)\n", "# timestamp filename\n"]
    lines += [f"{t:.6f} {f}\n" for t, f in zip(stamps, files)]
    path.write_text("".join(lines))


def write_rgbd_stream(world, timestamps, T_w_c, camera: PinholeCamera, out_dir,
                      options: RgbdStreamOptions | RenderOptions | None = None, seed: int = 0, *,
                      pose_fn: Callable | None = None, segments: list | None = None,
                      name: str = "simulated", renderer: RgbdRenderer | None = None) -> Path:
    """Render a camera path through a world and write it as a TUM RGB-D folder.

    world: a world of ``odolib.sim.world`` (or a list of render facets).
    timestamps: (N,) frame times [s], strictly increasing.
    T_w_c: (N,4,4) poses of the optical camera frame in the world at those times (for a body
        pose ``T_w_b`` and a mounted camera ``T_b_c``: ``T_w_b @ T_b_c``; a camera looking
        along the body x axis has ``T_b_c = T_BODY_OPTICAL`` plus its lever arm).
    camera: ``PinholeCamera`` intrinsics (the image size).
    out_dir: folder to write (created; existing files of the same names are overwritten).
    options: ``RgbdStreamOptions`` (or just ``RenderOptions``; default: realistic noise).
    seed: seed of the scene's textures and of the per-frame noise (frame i uses [seed, i]).
    pose_fn: optional ``t -> (..., 4, 4) T_w_c`` for the sub-frame poses of motion blur
        (default: geodesic interpolation between neighbouring frames).
    segments: optional list of dicts ``{"name", "t_start", "t_end", ...}`` written to
        ``segments.json`` with the frame index range of each.
    name: the sequence name written into the list files' headers.
    renderer: an existing ``RgbdRenderer`` for this world and camera (saves building one).

    Returns the folder's Path.
    """
    t = as_timestamps("timestamps", timestamps)
    P = as_poses("T_w_c", T_w_c, size=4)
    if len(P) != len(t):
        raise ValueError(f"timestamps and T_w_c: mismatched lengths ({len(t)} timestamps, "
                         f"{len(P)} poses); they need one pose per frame")
    if len(t) == 0:
        raise ValueError("timestamps: no frames to write")
    if not isinstance(camera, PinholeCamera):
        raise TypeError(f"camera: expected a PinholeCamera, got {type(camera).__name__}")
    if options is None:
        options = RgbdStreamOptions()
    elif isinstance(options, RenderOptions):
        options = RgbdStreamOptions(render=options)
    elif not isinstance(options, RgbdStreamOptions):
        raise TypeError(f"options: expected RgbdStreamOptions or RenderOptions, got "
                        f"{type(options).__name__}")
    out = Path(out_dir)
    (out / "rgb").mkdir(parents=True, exist_ok=True)
    (out / "depth").mkdir(parents=True, exist_ok=True)
    if renderer is None:
        renderer = RgbdRenderer(world, camera, options.render, seed=seed)
    elif renderer.camera != camera:
        raise ValueError("renderer: was built for another camera than `camera`")

    names = [f"{ti:.6f}.png" for ti in t]
    if len(set(names)) != len(names):
        raise ValueError("timestamps: two frames closer than 1 us get the same file name")
    png = [cv2.IMWRITE_PNG_COMPRESSION, int(options.png_compression)]

    def save(i: int, rgb: np.ndarray, depth: np.ndarray) -> None:
        d16 = np.clip(np.round(depth * DEPTH_SCALE), 0, 65535).astype(np.uint16)
        if not cv2.imwrite(str(out / "rgb" / names[i]), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), png):
            raise OSError(f"{out / 'rgb' / names[i]}: could not write the image")
        if not cv2.imwrite(str(out / "depth" / names[i]), d16, png):
            raise OSError(f"{out / 'depth' / names[i]}: could not write the depth image")

    with ThreadPoolExecutor(max_workers=max(1, int(options.workers))) as pool:
        pending = []
        for i in range(len(t)):
            gain, bias = 1.0, 0.0
            for ev in options.exposure_changes:
                g, b = ev.at(float(t[i]))
                gain, bias = gain * g, bias * g + b
            blur = next((b for b in options.motion_blur if b.t_start <= t[i] < b.t_end), None)
            poses = P[i] if blur is None else _subframe_poses(i, t, P, pose_fn, blur)
            rgb, depth = renderer.render(poses, np.random.default_rng([int(seed), i]),
                                         gain=gain * options.render.gain,
                                         bias=bias + options.render.bias)
            pending.append(pool.submit(save, i, rgb, depth))
            if len(pending) > 8:
                pending.pop(0).result()
        for f in pending:
            f.result()

    _write_list(out / "rgb.txt", "color images", name, t, [f"rgb/{n}" for n in names])
    _write_list(out / "depth.txt", "depth maps", name, t, [f"depth/{n}" for n in names])
    write_tum(out / "groundtruth.txt", Trajectory(t.copy(), P.copy()))
    meta = {
        "name": name,
        "camera": camera.to_dict(),
        "depth_scale": DEPTH_SCALE,
        "frames": {
            "groundtruth": "T_w_c: pose of the colour camera's optical frame c (x right, y down, "
                           "z forward) in the world frame w (z up)",
            "depth": "z in the camera frame [m] = PNG value / depth_scale, 0 = missing",
            "rgb": "8-bit RGB (PNG stores it as usual; cv2.imread returns BGR)",
        },
        "seed": int(seed),
        "render_options": asdict(options.render),
        "exposure_changes": [asdict(e) for e in options.exposure_changes],
        "motion_blur": [asdict(b) for b in options.motion_blur],
        "generator": "odolib.sim.rgbd_sequences.write_rgbd_stream",
    }
    (out / "camera.json").write_text(json.dumps(meta, indent=2))
    if segments is not None:
        segs = []
        for s in segments:
            idx = np.flatnonzero((t >= s["t_start"]) & (t < s["t_end"]))
            if len(idx):
                segs.append({**s, "first_frame": int(idx[0]), "last_frame": int(idx[-1])})
        (out / "segments.json").write_text(json.dumps(segs, indent=2))
    return out


# ------------------------------------------------------------------------------------------
# desk-rgbd
# ------------------------------------------------------------------------------------------

#: Auto-exposure hunting in desk-rgbd's exposure segment: ramps of 0.3-0.4 s between gains
#: 1.5, 0.8 and 1.6 (with offsets), i.e. 3-7 % brightness change from one frame to the next on
#: more than half of the frames of the segment.
DESK_EXPOSURE = ExposureProfile(
    times=(10.0, 10.4, 10.8, 11.15, 11.5, 11.9, 12.3, 12.7),
    gains=(1.0, 1.5, 1.5, 0.8, 0.8, 1.6, 1.6, 1.0),
    biases=(0.0, 8.0, 8.0, -5.0, -5.0, 10.0, 10.0, 0.0))

#: The named segments of desk-rgbd (times in seconds from the first frame).
DESK_SEGMENTS = (
    {"name": "nominal", "t_start": 0.0, "t_end": 10.0,
     "description": "sweeps over the desks, textured scene, constant exposure"},
    {"name": "exposure", "t_start": 10.0, "t_end": 13.0,
     "description": "auto-exposure hunting: the gain ramps between 1.0, 1.5, 0.8 and 1.6 "
                    "(0.3-0.4 s ramps, 3-7 % brightness change per frame on most frames)"},
    {"name": "transition", "t_start": 13.0, "t_end": 14.2,
     "description": "the camera moves down to the rug (not part of a test condition)"},
    {"name": "low_texture", "t_start": 14.2, "t_end": 17.0,
     "description": "the camera sees only the plain sand-coloured rug"},
    {"name": "transition", "t_start": 17.0, "t_end": 18.2,
     "description": "the camera moves back up to the desks (not part of a test condition)"},
    {"name": "motion_blur", "t_start": 18.2, "t_end": 21.5,
     "description": "30 ms exposure: each image averages 7 sub-frame renders"},
    {"name": "fast_motion", "t_start": 21.5, "t_end": 25.0,
     "description": "fast sweeps, about 0.65 m/s and 105 deg/s on average, up to 250 deg/s"},
)

# keyframes (t [s], camera position [m], look-at point [m]) of the desk motion
_DESK_KEYS = [
    (0.0, (-1.2, -1.35, 1.45), (-1.0, -0.1, 0.80)),      # nominal
    (1.25, (-0.9, -1.30, 1.50), (-0.2, 0.3, 0.80)),
    (2.5, (-0.4, -1.25, 1.50), (-0.9, 0.2, 0.80)),
    (3.75, (0.1, -1.30, 1.45), (0.5, 0.0, 0.80)),
    (5.0, (0.6, -1.30, 1.40), (0.0, 0.4, 0.80)),
    (6.25, (1.0, -1.25, 1.50), (1.2, -0.1, 0.80)),
    (7.5, (0.6, -1.20, 1.55), (0.1, 0.3, 0.85)),
    (8.75, (0.0, -1.30, 1.45), (0.6, 0.2, 0.80)),
    (10.0, (-0.5, -1.30, 1.45), (-0.6, 0.0, 0.80)),      # exposure
    (11.25, (-1.0, -1.35, 1.40), (-0.3, 0.3, 0.80)),
    (12.5, (-0.8, -1.40, 1.35), (-1.2, 0.0, 0.80)),
    (13.0, (-0.7, -1.50, 1.30), (-0.9, -0.3, 0.70)),     # transition down to the rug
    (14.2, (0.0, -2.65, 0.85), (0.05, -2.25, 0.0)),      # low texture
    (15.6, (0.3, -2.60, 0.85), (0.35, -2.20, 0.0)),
    (17.0, (-0.3, -2.65, 0.90), (-0.30, -2.25, 0.0)),    # transition up to the desks
    (18.2, (0.1, -1.50, 1.35), (0.3, -0.2, 0.80)),       # motion blur
    (19.3, (0.8, -1.30, 1.45), (0.3, 0.3, 0.80)),
    (20.4, (1.1, -1.25, 1.50), (1.2, -0.1, 0.80)),
    (21.5, (0.4, -1.30, 1.45), (0.0, 0.3, 0.80)),        # fast motion
    (21.9, (0.15, -1.30, 1.45), (-0.9, 0.0, 0.80)),
    (22.35, (0.45, -1.25, 1.50), (1.1, 0.3, 0.80)),
    (22.8, (0.15, -1.35, 1.40), (-1.0, -0.1, 0.80)),
    (23.25, (0.5, -1.25, 1.50), (1.2, 0.3, 0.85)),
    (23.7, (0.15, -1.30, 1.45), (-0.8, 0.1, 0.80)),
    (24.15, (0.45, -1.25, 1.50), (0.9, 0.3, 0.80)),
    (24.6, (0.15, -1.30, 1.45), (-0.3, 0.1, 0.80)),
    (25.1, (0.2, -1.30, 1.45), (0.0, 0.2, 0.80)),
]


def desk_camera_motion(seed: int = 0):
    """The hand-held motion of desk-rgbd as a ``SmoothTrajectory`` of the body pose T_w_b
    (body x = viewing direction; the optical frame is ``T_w_b @ T_BODY_OPTICAL``).

    Keyframes of position and look-at point (``_DESK_KEYS``) are joined by monotone cubic
    (PCHIP) curves, a small hand tremor is added (about 4 mm and 0.4 deg at 0.7 - 2.3 Hz,
    deterministic in ``seed``), and the result is sampled every 0.05 s as the knots of the
    quintic ``odolib.sim.motion.SmoothTrajectory``.
    """
    from scipy.interpolate import PchipInterpolator

    from .motion import SmoothTrajectory

    keys_t = np.array([k[0] for k in _DESK_KEYS])
    keys_p = np.array([k[1] for k in _DESK_KEYS])
    keys_q = np.array([k[2] for k in _DESK_KEYS])
    t = np.arange(0.0, keys_t[-1] + 1e-9, 0.05)
    pos = PchipInterpolator(keys_t, keys_p)(t)
    target = PchipInterpolator(keys_t, keys_q)(t)
    rng = np.random.default_rng(np.random.SeedSequence([seed, 5005]))
    f = rng.uniform(0.7, 2.3, (6, 2))
    ph = rng.uniform(0, 2 * np.pi, (6, 2))
    # six unit-variance tremor channels, each a sum of two sinusoids
    tremor = np.sin(2 * np.pi * f[:, :, None] * t + ph[:, :, None]).sum(axis=1)   # (6, N)
    pos = pos + 0.004 * tremor[:3].T
    d = target - pos
    yaw = np.unwrap(np.arctan2(d[:, 1], d[:, 0])) + np.radians(0.4) * tremor[3]
    pitch = -np.arctan2(d[:, 2], np.hypot(d[:, 0], d[:, 1])) + np.radians(0.4) * tremor[4]
    roll = np.radians(3.0) * np.sin(2 * np.pi * 0.11 * t + ph[5, 0]) + np.radians(0.4) * tremor[5]
    return SmoothTrajectory(t, pos, np.column_stack([roll, pitch, yaw]))


def build_desk_rgbd(out_dir, frames: int | None = None, seed: int = 0,
                    camera: PinholeCamera | None = None, noise: bool = True,
                    rate: float = 30.0) -> Path:
    """Generate the ``desk-rgbd`` sequence (see the module docstring) into ``out_dir``.

    out_dir: folder to write; frames: keep only the first N frames (None = all 720);
    seed: seed of the scene, tremor and noise; camera: intrinsics (default: the TUM/ROS Kinect
    default, 525 px, 640x480); noise: realistic sensor noise (False: exact images and depth);
    rate: frame rate [Hz].
    Returns the folder's Path.
    """
    from .desk import desk_world

    motion = desk_camera_motion(seed)
    cam = TUM_DEFAULT if camera is None else camera
    t_end = DESK_SEGMENTS[-1]["t_end"]
    t = np.arange(0.0, t_end - 0.5 / rate, 1.0 / rate)
    if frames is not None:
        if int(frames) != frames or frames < 1:
            raise ValueError(f"frames: expected a positive number of frames, got {frames!r}")
        t = t[: int(frames)]
    T_w_c = motion.pose(t) @ T_BODY_OPTICAL
    render = RenderOptions() if noise else RenderOptions(noise=False)
    seg = {s["name"]: s for s in DESK_SEGMENTS}
    exposure = DESK_EXPOSURE
    blur = MotionBlur(seg["motion_blur"]["t_start"], seg["motion_blur"]["t_end"], 0.03, 7)
    options = RgbdStreamOptions(render=render, exposure_changes=(exposure,), motion_blur=(blur,))
    pose_fn = lambda ts: motion.pose(np.clip(ts, motion.t0, motion.t1)) @ T_BODY_OPTICAL
    return write_rgbd_stream(desk_world(seed), t, T_w_c, cam, out_dir, options, seed,
                             pose_fn=pose_fn, segments=list(DESK_SEGMENTS), name="desk-rgbd")


#: Bumped whenever the output of build_desk_rgbd changes (the sequence cache regenerates).
build_desk_rgbd.version = "3"
