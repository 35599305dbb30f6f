"""Lazy reader of TUM RGB-D sequences, real or simulated.

The TUM RGB-D benchmark (Sturm, Engelhard, Endres, Burgard & Cremers, "A benchmark for the
evaluation of RGB-D SLAM systems", IROS 2012) records a Kinect at 30 Hz with motion-capture
ground truth. Real data: https://cvg.cit.tum.de/data/datasets/rgbd-dataset/download - one
``.tgz`` per sequence (e.g. ``rgbd_dataset_freiburg1_desk.tgz``, 360 MB); extract it and pass
the folder. The layout, which ``odolib.sim.rgbd_sequences`` writes too::

    rgb/<timestamp>.png     640x480 colour (8-bit, 3 channels)
    depth/<timestamp>.png   640x480 depth, 16-bit, value / 5000 = depth z [m], 0 = missing
    rgb.txt, depth.txt      'timestamp filename' a line, '#' comments
    groundtruth.txt         'timestamp tx ty tz qx qy qz qw': pose of the colour camera's
                            optical frame in the motion-capture world frame (T_w_c), 100 Hz
    camera.json             (simulated sequences only) intrinsics, depth scale, frames
    segments.json           (simulated desk-rgbd only) named time intervals

Colour and depth are not taken at the same instants in real recordings: frames are pairs of
an rgb and a depth image associated by TUM's rule (nearest first, at most 20 ms apart;
``odolib.trajectory.associate``). Intrinsics: ``camera.json`` if present, otherwise TUM's
published calibration by the folder name (``freiburg1`` / ``fr1`` -> ``TUM_FR1`` etc., whose
fr1/fr2 images are *not* undistorted: the camera carries the distortion coefficients), otherwise
the ROS default (525 px). Images are read only when asked for (``frame(i)``), so a sequence of
any length costs only its list files in memory.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import cv2
import numpy as np

from ..camera import TUM_DEFAULT, TUM_FR1, TUM_FR2, TUM_FR3, PinholeCamera
from ..trajectory import Trajectory, associate, read_tum

__all__ = ["TumRgbdSequence", "read_tum_list", "camera_for_folder"]

TUM_DEPTH_SCALE = 5000.0


def read_tum_list(path) -> tuple[np.ndarray, list[str]]:
    """Read ``rgb.txt`` / ``depth.txt``: (timestamps (N,) [s], relative file names).

    Lines are 'timestamp filename'; '#' starts a comment. A malformed line raises ValueError
    naming the file and the line number.
    """
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"{p}: list file not found (a TUM RGB-D folder has rgb.txt and "
                                f"depth.txt)")
    stamps, files = [], []
    for no, line in enumerate(p.read_text().splitlines(), start=1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.split()
        if len(parts) != 2:
            raise ValueError(f"{p}, line {no}: expected 'timestamp filename', got {line!r}")
        try:
            t = float(parts[0])
        except ValueError:
            raise ValueError(f"{p}, line {no}: timestamp {parts[0]!r} is not a number") from None
        if not np.isfinite(t):
            raise ValueError(f"{p}, line {no}: timestamp {parts[0]!r} is not finite")
        stamps.append(t)
        files.append(parts[1])
    t = np.array(stamps, dtype=float)
    if len(t) == 0:
        raise ValueError(f"{p}: no entries")
    bad = np.flatnonzero(np.diff(t) <= 0)
    if len(bad):
        raise ValueError(f"{p}: timestamps must increase; entry {bad[0] + 2} ({t[bad[0] + 1]!r}) "
                         f"follows {t[bad[0]]!r}")
    return t, files


def camera_for_folder(path) -> PinholeCamera:
    """TUM's published intrinsics for a folder named after its sequence (freiburg1/2/3 or
    fr1/fr2/fr3), else the ROS/OpenNI default (fx = fy = 525, 640x480)."""
    name = Path(path).name.lower()
    m = re.search(r"(?:freiburg|fr)([123])", name)
    return {"1": TUM_FR1, "2": TUM_FR2, "3": TUM_FR3}.get(m.group(1), TUM_DEFAULT) if m else TUM_DEFAULT


class TumRgbdSequence:
    """A TUM RGB-D folder, read lazily.

    path: the sequence folder (with rgb.txt, depth.txt, optionally groundtruth.txt).
    camera: intrinsics to use instead of camera.json / the folder-name default.
    max_difference: largest rgb-depth time difference of a frame pair [s] (TUM: 0.02).

    ``len(seq)`` frames; ``seq.frame(i) -> (rgb (H,W,3) uint8 RGB, depth (H,W) float32 [m],
    timestamp [s])`` (timestamp of the rgb image); ``seq.gray(i)``; iteration over frames;
    ``seq.timestamps`` (N,); ``seq.ground_truth`` (Trajectory of T_w_c, or None);
    ``seq.ground_truth_at_frames()``; ``seq.segments`` (list of dicts; empty for real data).
    """

    def __init__(self, path, camera: PinholeCamera | None = None, max_difference: float = 0.02):
        self.path = Path(path)
        if not self.path.is_dir():
            raise FileNotFoundError(f"{self.path}: TUM RGB-D folder not found")
        self.name = self.path.name
        meta_path = self.path / "camera.json"
        self.meta: dict = {}
        if meta_path.is_file():
            try:
                self.meta = json.loads(meta_path.read_text())
            except json.JSONDecodeError as exc:
                raise ValueError(f"{meta_path}: not valid JSON ({exc})") from None
            self.name = self.meta.get("name", self.name)
        if camera is not None:
            if not isinstance(camera, PinholeCamera):
                raise TypeError(f"camera: expected a PinholeCamera, got {type(camera).__name__}")
            self.camera = camera
        elif "camera" in self.meta:
            try:
                self.camera = PinholeCamera.from_dict(self.meta["camera"])
            except (ValueError, TypeError) as exc:
                raise ValueError(f"{meta_path}: bad camera description ({exc})") from None
        else:
            self.camera = camera_for_folder(self.path)
        self.depth_scale = float(self.meta.get("depth_scale", TUM_DEPTH_SCALE))
        t_rgb, f_rgb = read_tum_list(self.path / "rgb.txt")
        t_depth, f_depth = read_tum_list(self.path / "depth.txt")
        ia, ib = associate(t_rgb, t_depth, max_difference=max_difference)
        if len(ia) == 0:
            raise ValueError(f"{self.path}: no rgb/depth pair within {max_difference} s "
                             f"(rgb.txt {t_rgb[0]:.3f}..{t_rgb[-1]:.3f} s, depth.txt "
                             f"{t_depth[0]:.3f}..{t_depth[-1]:.3f} s)")
        self.timestamps = t_rgb[ia]
        self.depth_timestamps = t_depth[ib]
        self._rgb_files = [f_rgb[i] for i in ia]
        self._depth_files = [f_depth[i] for i in ib]
        gt = self.path / "groundtruth.txt"
        self.ground_truth: Trajectory | None = read_tum(gt) if gt.is_file() else None
        seg = self.path / "segments.json"
        self.segments: list = json.loads(seg.read_text()) if seg.is_file() else []

    def __len__(self) -> int:
        return len(self.timestamps)

    def __repr__(self) -> str:
        return (f"TumRgbdSequence({str(self.path)!r}, {len(self)} frames, "
                f"{self.camera.width}x{self.camera.height}, ground truth: "
                f"{'yes' if self.ground_truth is not None else 'no'})")

    def _index(self, i) -> int:
        if not isinstance(i, (int, np.integer)):
            raise TypeError(f"i: expected an integer frame index, got {type(i).__name__}")
        n = len(self)
        if not -n <= i < n:
            raise IndexError(f"i: frame {i} out of range for {n} frames")
        return int(i) % n

    def rgb_path(self, i: int) -> Path:
        return self.path / self._rgb_files[self._index(i)]

    def depth_path(self, i: int) -> Path:
        return self.path / self._depth_files[self._index(i)]

    def _read(self, p: Path, flags: int) -> np.ndarray:
        if not p.is_file():
            raise FileNotFoundError(f"{p}: image listed in the sequence's list file is missing")
        img = cv2.imread(str(p), flags)
        if img is None:
            raise ValueError(f"{p}: cannot decode the image (corrupt or truncated file?)")
        if img.shape[:2] != self.camera.shape:
            raise ValueError(f"{p}: image is {img.shape[1]}x{img.shape[0]}, the camera expects "
                             f"{self.camera.width}x{self.camera.height}")
        return img

    def rgb(self, i: int) -> np.ndarray:
        """(H,W,3) uint8 colour image of frame i, channels in RGB order."""
        img = self._read(self.rgb_path(i), cv2.IMREAD_COLOR)
        return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)

    def gray(self, i: int) -> np.ndarray:
        """(H,W) uint8 grey image of frame i (ITU-R 601 luma, as cv2.COLOR_RGB2GRAY)."""
        return cv2.cvtColor(self.rgb(i), cv2.COLOR_RGB2GRAY)

    def depth(self, i: int) -> np.ndarray:
        """(H,W) float32 depth of frame i [m] (z in the camera frame), 0 = missing."""
        p = self.depth_path(i)
        d = self._read(p, cv2.IMREAD_UNCHANGED)
        if d.dtype != np.uint16 or d.ndim != 2:
            raise ValueError(f"{p}: expected a 16-bit single-channel depth PNG, got {d.dtype} "
                             f"with shape {d.shape}")
        return d.astype(np.float32) / np.float32(self.depth_scale)

    def frame(self, i: int) -> tuple[np.ndarray, np.ndarray, float]:
        """(rgb (H,W,3) uint8 RGB, depth (H,W) float32 [m], timestamp of the rgb image [s])."""
        i = self._index(i)
        return self.rgb(i), self.depth(i), float(self.timestamps[i])

    def __getitem__(self, i):
        return self.frame(i)

    def __iter__(self):
        for i in range(len(self)):
            yield self.frame(i)

    def ground_truth_at_frames(self, max_difference: float = 0.02) -> tuple[np.ndarray, Trajectory]:
        """Ground truth associated to the frames: (frame indices (K,), Trajectory of the K
        matched ground-truth poses T_w_c, stamped with the frames' timestamps).

        Frames without a ground-truth pose within ``max_difference`` [s] are left out (real
        TUM ground truth starts and ends at slightly different times than the images)."""
        if self.ground_truth is None:
            raise ValueError(f"{self.path / 'groundtruth.txt'}: the sequence has no ground truth")
        ia, ib = associate(self.timestamps, self.ground_truth.timestamps,
                           max_difference=max_difference)
        return ia, Trajectory(self.timestamps[ia].copy(), self.ground_truth.poses[ib].copy())

    def segment(self, name: str) -> list[range]:
        """Frame index ranges of the segments called ``name`` (simulated sequences)."""
        out = [range(s["first_frame"], min(s["last_frame"] + 1, len(self)))
               for s in self.segments if s["name"] == name and s["first_frame"] < len(self)]
        if not out:
            known = sorted({s["name"] for s in self.segments})
            raise KeyError(f"name: no segment {name!r} in {self.path} (segments: {known})")
        return out
