"""EKF fusion of wheel odometry, gyro, GNSS, heading and visual odometry for a planar vehicle.

The pipeline reads as its steps (:func:`ekf_fusion`)::

    inputs  = wheel_inputs(...)            # 1. u_k = (v_k, ω_k) at the wheel epochs
    events  = measurement_events(...)      # 2. GNSS, heading and VO measurements, time-ordered
    for each wheel interval [t_k, t_k+1):  # 3. the filter, asynchronous and multi-rate:
        for each event inside it:          #    predict to the event's time, update (gated)
        predict to t_k+1, record x, P

**State** ``x = [x, y, θ]`` (position [m], heading [rad] in the world frame), optionally with
the gyro bias ``b`` [rad/s] as a fourth state (``FusionConfig.gyro_bias``): the yaw rate used is
``ω − b`` and ``b`` follows a random walk. **Motion model**: the unicycle's exact arc
(:mod:`odolib.motion_models`) with input noise ``Q_u = diag(σ_v², σ_ω²)`` per step, propagated
as ``F_u Q_u F_uᵀ`` (Thrun, Burgard & Fox, *Probabilistic Robotics*, 2005, Table 3.3).

**Measurement models** (each a row of ``z = h(x) + v``):

* GNSS position: ``h(x) = [x, y]``, ``H = [I₂ 0]``, ``R = σ_gnss² I₂`` (the receiver's
  reported standard deviation unless configured), gated with the χ²(2) test of
  :mod:`odolib.consistency` (multipath outliers);
* heading (compass, or the Madgwick filter's yaw): ``h(x) = θ``, ``H = [0 0 1]``; the innovation
  is wrapped into (−π, π];
* visual odometry as a *relative* pose: the filter keeps a copy (a clone) of the pose at the
  previous camera frame, ``x_c``, with its full cross-covariance (stochastic cloning,
  Roumeliotis & Burdick, ICRA 2002). The VO increment measures the current pose in the frame
  of the clone, ``h(x, x_c) = [R(θ_c)ᵀ (p − p_c); θ − θ_c]``; after the update the clone is
  replaced by the current pose.

Asynchronous, multi-rate sensors are handled by predicting to each measurement's own time
with the input of the interval it falls into, so no measurement is moved in time.
The thesis seed (001) fuses wheel odometry, visual odometry and MARG/Madgwick orientation in
an EKF in this way (its "state vector", "prediction", "measurement residual", "residual
covariance" and "Kalman gain" are the x, x⁻, y, S and K here).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .consistency import chi2_gate
from .filters import UpdateResult, symmetrize, update_core
from .fusion_inputs import MotionInputs, gnss_positions, wheel_inputs
from .geometry import wrap_angle
from .motion_models import unicycle_jacobian, unicycle_model
from .validation import as_array, as_timestamps

__all__ = ["FusionConfig", "PlanarEKF", "Measurement", "measurement_events", "FusionResult",
           "run_filter", "ekf_fusion", "HeadingStream", "RelativeStream", "absolute_errors"]


@dataclass(frozen=True)
class FusionConfig:
    """Settings of :func:`ekf_fusion` (units SI; defaults for the course's simulated sensors).

    sigma_v [m/s], sigma_omega [rad/s]: standard deviation of the speed and yaw-rate inputs of
        one step (white, per step);
    gyro_bias: estimate the gyro's yaw-rate bias as a fourth state; sigma_bias0 [rad/s]: its
        initial uncertainty; bias_random_walk [rad/s/√s]: its random walk;
    use_gyro: take the yaw rate from the gyro (mean over each wheel interval) instead of the wheels;
    gnss: use the GNSS fixes if the sequence has them; gnss_sigma [m]: their standard deviation
        (None: the receiver's reported one); gnss_gate: gate probability (None: no gating);
    heading_sigma [rad]: standard deviation of heading measurements; heading_gate;
    vo_sigma: (3,) standard deviation of one VO increment [m, m, rad]; vo_gate;
    P0: (n,) initial standard deviations [m, m, rad(, rad/s)] (None: 0.1 m, 0.1 m, 1°, sigma_bias0).
    """

    sigma_v: float = 0.05
    sigma_omega: float = 0.01
    gyro_bias: bool = False
    sigma_bias0: float = np.radians(0.5)
    bias_random_walk: float = 2e-5
    use_gyro: bool = True
    gnss: bool = True
    gnss_sigma: float | None = None
    gnss_gate: float | None = 0.999
    heading_sigma: float = np.radians(2.0)
    heading_gate: float | None = 0.999
    vo_sigma: tuple[float, float, float] = (0.01, 0.01, np.radians(0.3))
    vo_gate: float | None = 0.999
    P0: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        for name in ("sigma_v", "sigma_omega", "sigma_bias0", "bias_random_walk", "heading_sigma"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name}: must be >= 0, got {getattr(self, name)!r}")


class PlanarEKF:
    """The EKF of a planar vehicle: state [x, y, θ] (and the gyro bias b), an optional clone of
    the pose for relative (VO) measurements.

    x0: (n,) initial state (n = 3, or 4 with the bias); P0: (n,n) its covariance.
    Attributes ``x`` (n,) and ``P`` (n,n) are the core state (the clone is kept separately).
    """

    def __init__(self, x0, P0) -> None:
        x0 = as_array("x0", x0, ndim=1)
        if x0.size not in (3, 4):
            raise ValueError(f"x0: expected [x, y, θ] or [x, y, θ, b], got {x0.size} values")
        P0 = as_array("P0", P0, shape=(x0.size, x0.size))
        self.n = x0.size
        self._x = x0.copy()              # core state, then the clone (3) if any
        self._P = symmetrize(P0)
        self._cloned = False

    # -- state access ---------------------------------------------------------------------------
    @property
    def x(self) -> np.ndarray:
        return self._x[: self.n].copy()

    @property
    def P(self) -> np.ndarray:
        return self._P[: self.n, : self.n].copy()

    @property
    def has_clone(self) -> bool:
        return self._cloned

    # -- prediction -----------------------------------------------------------------------------
    def predict(self, u, dt: float, Q_u, Q_bias: float = 0.0) -> None:
        """Drive ``dt`` seconds with input ``u = [v, ω]`` (ω as measured; the bias state, if
        any, is subtracted); Q_u (2,2) input noise; Q_bias: variance added to the bias."""
        if dt <= 0:
            return
        v, w = float(u[0]), float(u[1])
        core = self._x[: self.n]
        if self.n == 4:
            w = w - core[3]
        F_x3, F_u = unicycle_jacobian(core[:3], [v, w], dt)
        N = self._x.size
        F = np.eye(N)
        F[:3, :3] = F_x3
        G = np.zeros((N, 2))
        G[:3] = F_u
        if self.n == 4:
            F[:3, 3] = -F_u[:, 1]        # ∂f/∂b = −∂f/∂ω
        self._x[:3] = unicycle_model(core[:3], [v, w], dt)
        P = F @ self._P @ F.T + G @ Q_u @ G.T
        if self.n == 4:
            P[3, 3] += Q_bias
        self._P = symmetrize(P)

    # -- updates --------------------------------------------------------------------------------
    def _update(self, y, H, R, gate=None) -> UpdateResult:
        res = update_core(self._x, self._P, y, H, np.asarray(R, dtype=float), gate)
        if res.accepted:
            self._x = res.x
            self._P = res.P
        return res

    def update_position(self, xy, R, gate: float | None = None) -> UpdateResult:
        """Position measurement ``z = [x, y] + v``, R (2,2)."""
        H = np.zeros((2, self._x.size))
        H[0, 0] = H[1, 1] = 1.0
        return self._update(np.asarray(xy, float) - self._x[:2], H, R, gate)

    def update_heading(self, heading: float, R, gate: float | None = None) -> UpdateResult:
        """Heading measurement ``z = θ + v`` [rad], R (1,1); the innovation is wrapped."""
        H = np.zeros((1, self._x.size))
        H[0, 2] = 1.0
        return self._update(np.array([wrap_angle(heading - self._x[2])]), H, np.atleast_2d(R), gate)

    def clone(self) -> None:
        """Keep a copy of the current pose (with its correlations) for a relative measurement."""
        n = self.n
        core_x, core_P = self._x[:n], self._P[:n, :n]
        J = np.vstack([np.eye(n), np.eye(3, n)])                   # [x; pose] = J x
        self._x = J @ core_x
        self._P = symmetrize(J @ core_P @ J.T)
        self._cloned = True

    def update_relative(self, increment, R, gate: float | None = None) -> UpdateResult:
        """Relative pose since the clone, ``z = [R(θ_c)ᵀ (p − p_c); θ − θ_c] + v`` (3,), R (3,3);
        the clone is then replaced by the current pose."""
        if not self._cloned:
            raise ValueError("update_relative: no clone; call clone() at the previous frame")
        n = self.n
        p, th = self._x[:2], self._x[2]
        pc, thc = self._x[n:n + 2], self._x[n + 2]
        c, s = np.cos(thc), np.sin(thc)
        Rt = np.array([[c, s], [-s, c]])                            # R(θ_c)ᵀ
        d = p - pc
        z_pred = np.array([*(Rt @ d), th - thc])
        H = np.zeros((3, self._x.size))
        H[:2, :2] = Rt
        H[:2, n:n + 2] = -Rt
        H[:2, n + 2] = [-s * d[0] + c * d[1], -c * d[0] - s * d[1]]  # ∂(R(θ_c)ᵀ d)/∂θ_c
        H[2, 2] = 1.0
        H[2, n + 2] = -1.0
        z = np.asarray(increment, float)
        y = np.array([z[0] - z_pred[0], z[1] - z_pred[1], wrap_angle(z[2] - z_pred[2])])
        res = self._update(y, H, R, gate)
        self._x = self._x[:n].copy()
        self._P = self._P[:n, :n].copy()
        self._cloned = False
        self.clone()
        return res


# --------------------------------------------------------------------------------------------
# Measurement streams and events
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class HeadingStream:
    """Heading measurements: ``t`` (N,) [s], ``heading`` (N,) [rad] (yaw of R_w_b), and the name
    of the source (e.g. "compass", "madgwick")."""

    t: np.ndarray
    heading: np.ndarray
    name: str = "heading"


@dataclass(frozen=True)
class RelativeStream:
    """Relative-pose measurements between frames: ``t`` (N,) frame times [s]; ``increments``
    (N−1,3) body motion from frame k to k+1 [Δx, Δy, Δθ]; ``valid`` (N−1,) which increments
    to use (e.g. not the VO's constant-velocity fallbacks); ``covariances`` (N−1,3,3) each
    increment's own covariance [m², m², rad²] (e.g. a registration's, large along a degenerate
    direction: ``odolib.degeneracy.registration_covariance``), or None for the fixed ``vo_sigma``
    of :func:`measurement_events`."""

    t: np.ndarray
    increments: np.ndarray
    valid: np.ndarray | None = None
    name: str = "vo"
    covariances: np.ndarray | None = None


@dataclass(frozen=True, order=True)
class Measurement:
    """One measurement event: time ``t`` [s], ``kind`` ("gnss", "heading", "vo", "vo-start"),
    the value ``z`` and its covariance ``R`` (order: by time, then by kind)."""

    t: float
    kind: str
    z: np.ndarray = field(compare=False)
    R: np.ndarray = field(compare=False)


def measurement_events(gnss=None, gnss_sigma: float | None = None, headings: HeadingStream | None = None,
                       heading_sigma: float = np.radians(2.0), vo: RelativeStream | None = None,
                       vo_sigma=(0.01, 0.01, np.radians(0.3))) -> list[Measurement]:
    """All measurements of a run as time-ordered events.

    gnss: ``GnssPositions`` (from :func:`odolib.fusion_inputs.gnss_positions`) or None;
    gnss_sigma: their standard deviation [m] (None: each fix's reported std);
    headings: a :class:`HeadingStream` or None; heading_sigma [rad];
    vo: a :class:`RelativeStream` or None: a "vo-start" event at its first frame (clone the
    pose), then one "vo" event per valid increment, at the time of the later frame (an invalid
    increment restarts the chain with a new clone); vo_sigma: (3,) [m, m, rad], used for every
    increment unless the stream carries its own ``covariances`` (each symmetric and positive
    definite; a ValueError names the first that is not).
    """
    events: list[Measurement] = []
    if gnss is not None:
        for t, xy, s in zip(gnss.t, gnss.xy, gnss.std):
            sig = float(s) if gnss_sigma is None else float(gnss_sigma)
            events.append(Measurement(float(t), "gnss", np.asarray(xy, float), sig**2 * np.eye(2)))
    if headings is not None:
        ht = as_timestamps("headings.t", headings.t)
        hv = as_array("headings.heading", headings.heading, shape=(len(ht),))
        for t, h in zip(ht, hv):
            events.append(Measurement(float(t), "heading", np.array([h]), np.array([[heading_sigma**2]])))
    if vo is not None:
        vt = as_timestamps("vo.t", vo.t)
        inc = as_array("vo.increments", vo.increments, shape=(len(vt) - 1, 3))
        ok = np.ones(len(inc), bool) if vo.valid is None else np.asarray(vo.valid, bool)
        Rv = np.diag(np.asarray(vo_sigma, float) ** 2)
        Rk = None
        if vo.covariances is not None:
            Rk = as_array("vo.covariances", vo.covariances, shape=(len(inc), 3, 3))
            for k, C in enumerate(Rk):
                if np.abs(C - C.T).max() > 1e-12 * max(1.0, np.abs(C).max()) or np.linalg.eigvalsh(C).min() <= 0:
                    raise ValueError(f"vo.covariances: entry {k} is not symmetric positive definite")
        events.append(Measurement(float(vt[0]), "vo-start", np.zeros(3), Rv))
        for k in range(len(inc)):
            kind = "vo" if ok[k] else "vo-start"
            events.append(Measurement(float(vt[k + 1]), kind, inc[k], Rv if Rk is None else Rk[k]))
    events.sort(key=lambda e: (e.t, e.kind))
    return events


# --------------------------------------------------------------------------------------------
# Running the filter
# --------------------------------------------------------------------------------------------

@dataclass
class FusionResult:
    """Output of :func:`run_filter` / :func:`ekf_fusion`.

    t: (N,) the wheel epochs [s]; x: (N,n) state after all measurements up to t_k; P: (N,n,n);
    updates: {kind: dict of arrays "t", "nis", "accepted"} for every measurement kind used.
    """

    t: np.ndarray
    x: np.ndarray
    P: np.ndarray
    updates: dict[str, dict[str, np.ndarray]]

    @property
    def poses(self) -> np.ndarray:
        """(N,3) [x, y, θ]."""
        return self.x[:, :3]

    def nis(self, kind: str) -> np.ndarray:
        """NIS values of the accepted and rejected measurements of one kind."""
        return self.updates[kind]["nis"]


def run_filter(inputs: MotionInputs, events: list[Measurement], x0, P0, config: FusionConfig) -> FusionResult:
    """The asynchronous EKF loop over the wheel intervals (step 3 of the module docstring).

    inputs: motion inputs at the wheel epochs; events: time-ordered measurements
    (:func:`measurement_events`); x0: (n,) state at ``inputs.t[0]``; P0: (n,n); config: noise
    and gates. A measurement at t with t_k < t <= t_k+1 is applied during interval k after a
    prediction to t (measurements at or before t_0 are skipped).
    """
    t = inputs.t
    ekf = PlanarEKF(x0, P0)
    Q_u = np.diag([config.sigma_v**2, config.sigma_omega**2])
    gates = {"gnss": config.gnss_gate, "heading": config.heading_gate, "vo": config.vo_gate}
    gate_value = {k: (chi2_gate({"gnss": 2, "heading": 1, "vo": 3}[k], p) if p is not None else None)
                  for k, p in gates.items()}
    log: dict[str, dict[str, list]] = {}
    X = np.empty((len(t), ekf.n))
    P = np.empty((len(t), ekf.n, ekf.n))
    X[0], P[0] = ekf.x, ekf.P
    j = 0
    while j < len(events) and events[j].t <= t[0]:
        if events[j].kind == "vo-start":       # a chain that starts at t_0 is cloned now
            ekf.clone()
        j += 1

    def q_bias(dt: float) -> float:
        return config.bias_random_walk**2 * dt if ekf.n == 4 else 0.0

    def q_input(dt: float, interval: float) -> np.ndarray:
        # The error of a held input acts over its whole interval: a partial prediction of
        # length dt carries Q_u * interval / dt, so that the pieces of one interval add up to
        # what one full step adds (F_u grows with dt, so F_u Q F_uᵀ ∝ dt · interval).
        return Q_u * (interval / dt)

    for k in range(len(t) - 1):
        u = (inputs.v[k], inputs.omega[k])
        now = t[k]
        while j < len(events) and events[j].t <= t[k + 1]:
            ev = events[j]
            dt = ev.t - now
            if dt > 0:
                ekf.predict(u, dt, q_input(dt, t[k + 1] - t[k]), q_bias(dt))
                now = ev.t
            if ev.kind == "vo-start":
                if ekf.has_clone:
                    ekf._x = ekf._x[: ekf.n].copy()
                    ekf._P = ekf._P[: ekf.n, : ekf.n].copy()
                ekf.clone()
                j += 1
                continue
            if ev.kind == "gnss":
                res = ekf.update_position(ev.z, ev.R, gate_value["gnss"])
            elif ev.kind == "heading":
                res = ekf.update_heading(float(ev.z[0]), ev.R, gate_value["heading"])
            elif ev.kind == "vo":
                if not ekf.has_clone:
                    ekf.clone()
                    j += 1
                    continue
                res = ekf.update_relative(ev.z, ev.R, gate_value["vo"])
            else:
                raise ValueError(f"events: unknown measurement kind {ev.kind!r}")
            rec = log.setdefault(ev.kind, {"t": [], "nis": [], "accepted": []})
            rec["t"].append(ev.t)
            rec["nis"].append(res.nis)
            rec["accepted"].append(res.accepted)
            j += 1
        dt = t[k + 1] - now
        if dt > 0:
            ekf.predict(u, dt, q_input(dt, t[k + 1] - t[k]), q_bias(dt))
        X[k + 1], P[k + 1] = ekf.x, ekf.P
    updates = {k: {name: np.asarray(v) for name, v in rec.items()} for k, rec in log.items()}
    return FusionResult(t.copy(), X, P, updates)


def _initial_covariance(config: FusionConfig, n: int) -> np.ndarray:
    if config.P0 is not None:
        s = np.asarray(config.P0, float)
        if s.shape != (n,):
            raise ValueError(f"P0: expected {n} standard deviations, got {s.shape}")
        return np.diag(s**2)
    s = [0.1, 0.1, np.radians(1.0)] + ([config.sigma_bias0] if n == 4 else [])
    return np.diag(np.square(s))


def ekf_fusion(sequence, pose0, config: FusionConfig | None = None, headings: HeadingStream | None = None,
               vo: RelativeStream | None = None, inputs: MotionInputs | None = None) -> FusionResult:
    """EKF fusion of a sequence's wheels and gyro with GNSS, headings and visual odometry.

    sequence: a Sequence (``odolib.sim.sequences.load_sequence``) or any object with ``wheels``,
    ``imu``, ``gnss`` (or None), ``gnss_origin`` and ``calib["vehicle"]`` (wheel_radius,
    track_width); pose0: (3,) [x, y, θ] at the first wheel epoch; config: :class:`FusionConfig`;
    headings: optional :class:`HeadingStream` (compass or Madgwick yaw); vo: optional
    :class:`RelativeStream` (e.g. from ``odolib.fusion_inputs.camera_odometry``); inputs:
    motion inputs to use instead of the wheels/gyro of the sequence.
    Returns a :class:`FusionResult` (states at the wheel epochs).
    """
    config = config or FusionConfig()
    # 1. motion inputs u_k = (v_k, ω_k)
    if inputs is None:
        vehicle = sequence.calib["vehicle"]
        inputs = wheel_inputs(sequence.wheels, float(vehicle["wheel_radius"]), float(vehicle["track_width"]),
                              sequence.imu if config.use_gyro else None)
    # 2. measurements, time-ordered
    gnss = None
    if config.gnss and getattr(sequence, "gnss", None) is not None:
        gnss = gnss_positions(sequence.gnss, sequence.gnss_origin)
    events = measurement_events(gnss, config.gnss_sigma, headings, config.heading_sigma, vo, config.vo_sigma)
    # 3. the filter
    pose0 = as_array("pose0", pose0, shape=(3,))
    n = 4 if config.gyro_bias else 3
    x0 = np.concatenate([pose0, [0.0]]) if n == 4 else pose0
    return run_filter(inputs, events, x0, _initial_covariance(config, n), config)


# --------------------------------------------------------------------------------------------
# Evaluation against ground truth
# --------------------------------------------------------------------------------------------

def absolute_errors(ground_truth, t, xy=None, rpy=None) -> dict[str, np.ndarray]:
    """Errors of an estimate against a ground-truth trajectory, per axis, at the estimate's times.

    ground_truth: a Trajectory of ``T_w_b`` (e.g. ``sequence.ground_truth``); t: (N,) times of
    the estimate [s] (inside the ground truth's span); xy: (N,2) estimated positions [m] or None;
    rpy: (N,3) estimated roll, pitch, yaw [rad] or None (a column of NaN = not estimated).
    Returns {"x", "y"} [m] and {"roll", "pitch", "yaw"} [rad, wrapped into (−π, π]]: signed
    errors estimate − truth (positions and yaw linearly interpolated in time, roll and pitch of
    the nearest ground-truth pose) for what was given. The thesis seed's table reports the mean
    of their absolute values.
    """
    t = as_array("t", t, ndim=1)
    gt_t = ground_truth.timestamps
    if t.min() < gt_t[0] - 1e-6 or t.max() > gt_t[-1] + 1e-6:
        raise ValueError(f"t: times must lie inside the ground truth's span [{gt_t[0]:.3f}, {gt_t[-1]:.3f}] s")
    P = ground_truth.poses
    out: dict[str, np.ndarray] = {}
    if xy is not None:
        xy = as_array("xy", xy, shape=(len(t), 2))
        out["x"] = xy[:, 0] - np.interp(t, gt_t, P[:, 0, 3])
        out["y"] = xy[:, 1] - np.interp(t, gt_t, P[:, 1, 3])
    if rpy is not None:
        rpy = as_array("rpy", rpy, shape=(len(t), 3), finite=False)
        R = P[:, :3, :3]
        yaw = np.unwrap(np.arctan2(R[:, 1, 0], R[:, 0, 0]))
        idx = np.clip(np.searchsorted(gt_t, t), 0, len(gt_t) - 1)
        roll = np.arctan2(R[idx, 2, 1], R[idx, 2, 2])
        pitch = np.arcsin(np.clip(-R[idx, 2, 0], -1.0, 1.0))
        for k, (name, truth) in enumerate((("roll", roll), ("pitch", pitch), ("yaw", np.interp(t, gt_t, yaw)))):
            if np.all(np.isfinite(rpy[:, k])):
                out[name] = wrap_angle(rpy[:, k] - truth)
    return out
