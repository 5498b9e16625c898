"""Continuous pose and velocity of a track: a Kalman filter over the model's per-frame pose.

The network regresses, per expert and frame, a position (metres, world frame of the
calibration) and for ground robots a heading, each with a standard deviation when the
model was trained with the likelihood loss. This module turns a track's sequence of
those measurements into a pose and velocity with their uncertainty:

* **Ground robots** (planar tasks): a unicycle, state ``(x, y, yaw, v, omega)``; the
  position and heading follow ``v`` and ``omega``, which change by white-noise
  accelerations. An extended Kalman filter (the motion is non-linear in ``yaw``).
  Heading measurements more than ``gate`` standard deviations away are not used, and a
  front/back flip of one frame moves the estimate little; ``flip_after`` measurements in
  a row nearer the opposite heading turn the state round (``yaw + pi``, ``-v``: the same path driven the other way),
  since then it is the filter that is wrong.
* **End effectors** (cartesian tasks): constant velocity in 3D, a linear Kalman filter.

:class:`PoseFilter` runs causally (the live path: one :meth:`~PoseFilter.update` per
frame), :func:`smooth_track` over a whole track (Rauch-Tung-Striebel: every estimate
also sees the frames after it; ``sanet predict`` and the offline evaluation).
A frame without a measurement (a coasted box) is predicted only.

Both return :class:`PoseEstimate` records whose :meth:`~PoseEstimate.pose` and
:meth:`~PoseEstimate.velocity` are the result schema's ``pose`` and ``velocity``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from sanet.settings import from_dict


@dataclass(frozen=True)
class PoseFilterConfig:
    """Noise levels of the track pose filter (SI units).

    Attributes:
        accel: standard deviation of the linear acceleration (m/s^2) the filter allows.
        angular_accel: standard deviation of the angular acceleration (rad/s^2; ground
            robots) while the model does not see a turn.
        turn_angular_accel: the same while it sees one (weighted by the measurement's
            ``turning`` probability): a turn on the spot starts and ends within a frame.
        position_sigma: the position measurement's standard deviation (m) for a model
            that does not give one.
        yaw_sigma: the heading measurement's standard deviation (rad) for a model that
            does not give one.
        model_scale_xy: the factor on the model's position standard deviations before the
            filter uses them.
        model_scale_yaw: the same for its heading standard deviations.
        report_scale_xy: the factor on the filter's position standard deviations in what
            it reports (``sigma_xy``, ``sigma_xyz``; a calibration, see
            ``docs/design/pose.md``).
        report_scale_yaw: the same for ``sigma_yaw``.
        gate: a heading measurement further than this many standard deviations of its
            innovation from the prediction is not used.
        flip_after: this many heading measurements in a row more than 90 degrees from the
            prediction turn the state round.
        init_speed_sigma: prior standard deviation of a new track's speed (m/s per axis).
        init_omega_sigma: prior standard deviation of a new track's turn rate (rad/s).
    """

    accel: float = 0.3
    angular_accel: float = 0.25
    turn_angular_accel: float = 3.0
    position_sigma: float = 0.015
    yaw_sigma: float = 1.0
    model_scale_xy: float = 0.5
    model_scale_yaw: float = 2.0
    report_scale_xy: float = 0.65
    report_scale_yaw: float = 0.35
    gate: float = 3.0
    flip_after: int = 4
    init_speed_sigma: float = 0.3
    init_omega_sigma: float = 1.0

    def __post_init__(self) -> None:
        for k, v in asdict(self).items():
            if not (isinstance(v, int | float) and v > 0):
                raise ValueError(f"PoseFilterConfig.{k} must be a positive number, got {v!r}")

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PoseFilterConfig:
        return from_dict(cls, d)


@dataclass
class PoseMeasurement:
    """One frame's regressed pose: ``position`` (ndim,) metres; ``yaw`` radians or None;
    their standard deviations (``position_sigma`` (ndim,) metres; None: the filter config's
    defaults); ``turning``: the model's probability that the robot turns in this frame
    (its action head; ground robots)."""

    position: np.ndarray
    yaw: float | None = None
    position_sigma: np.ndarray | None = None
    yaw_sigma: float | None = None
    turning: float = 0.0

    def pose(self) -> dict[str, float]:
        """The result schema's ``measured``: like :meth:`PoseEstimate.pose`, the sigmas
        only where the model gives them."""
        p = np.asarray(self.position, float)
        d = {k: float(v) for k, v in zip(("x", "y", "z"), p, strict=False)}
        if self.yaw is not None:
            d["yaw"] = float(self.yaw)
        if self.position_sigma is not None:
            sig = np.asarray(self.position_sigma, float)
            key = "sigma_xy" if self.yaw is not None or len(p) == 2 else "sigma_xyz"
            d[key] = float(np.sqrt(np.mean(sig**2)))
        if self.yaw_sigma is not None:
            d["sigma_yaw"] = float(self.yaw_sigma)
        return d

    def _position_var(self, cfg: PoseFilterConfig, d: int) -> np.ndarray:
        if self.position_sigma is None:
            return np.full(d, cfg.position_sigma**2)
        return (cfg.model_scale_xy * np.asarray(self.position_sigma, float)[:d]) ** 2

    def _yaw_sigma(self, cfg: PoseFilterConfig) -> float:
        if self.yaw_sigma is None:
            return cfg.yaw_sigma
        return cfg.model_scale_yaw * self.yaw_sigma


@dataclass
class PoseEstimate:
    """The filter's state at one frame: mean ``x`` and covariance ``P`` (see the module
    docstring for the state of each motion); ``scale``: the report factors of the position
    and heading standard deviations (:class:`PoseFilterConfig`)."""

    planar: bool
    x: np.ndarray
    P: np.ndarray
    scale: tuple[float, float] = (1.0, 1.0)

    def pose(self) -> dict[str, float]:
        """``{"x", "y", "yaw", "sigma_xy", "sigma_yaw"}`` (ground robots) or ``{"x", "y",
        "z", "sigma_xyz"}`` (end effectors); sigma_xy is the root mean square of the x and y
        standard deviations."""
        if self.planar:
            return {
                "x": float(self.x[0]),
                "y": float(self.x[1]),
                "yaw": float(wrap(self.x[2])),
                "sigma_xy": self.scale[0] * float(np.sqrt((self.P[0, 0] + self.P[1, 1]) / 2)),
                "sigma_yaw": self.scale[1] * float(np.sqrt(self.P[2, 2])),
            }
        return {
            "x": float(self.x[0]),
            "y": float(self.x[1]),
            "z": float(self.x[2]),
            "sigma_xyz": self.scale[0] * float(np.sqrt(np.trace(self.P[:3, :3]) / 3)),
        }

    def velocity(self) -> dict[str, float]:
        """``{"v", "omega", "sigma_v", "sigma_omega"}`` (m/s along the heading, rad/s
        counter-clockwise) or ``{"vx", "vy", "vz", "sigma_v"}`` (m/s, world frame; sigma_v
        the root mean square of the axes' standard deviations)."""
        P = self.P
        if self.planar:
            return {
                "v": float(self.x[3]),
                "omega": float(self.x[4]),
                "sigma_v": float(np.sqrt(P[3, 3])),
                "sigma_omega": float(np.sqrt(P[4, 4])),
            }
        d = len(self.x) // 2
        out = {k: float(v) for k, v in zip(("vx", "vy", "vz"), self.x[d:], strict=False)}
        out["sigma_v"] = float(np.sqrt(np.trace(P[d:, d:]) / d))
        return out


def wrap(a: float | np.ndarray) -> float | np.ndarray:
    """An angle in [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


class PoseFilter:
    """The causal filter of one track (see the module docstring). ``keep_history`` keeps
    every step's prediction and estimate for :func:`smooth_track` (a live track keeps
    none: its memory stays flat however long it runs)."""

    def __init__(
        self,
        planar: bool,
        ndim: int = 2,
        cfg: PoseFilterConfig | None = None,
        keep_history: bool = False,
    ):
        self.planar, self.cfg = planar, cfg or PoseFilterConfig()
        self.scale = (self.cfg.report_scale_xy, self.cfg.report_scale_yaw)
        self.ndim = 2 if planar else ndim
        self.n = 5 if planar else 2 * self.ndim
        self.x: np.ndarray | None = None
        self.P: np.ndarray | None = None
        self.stamp: float | None = None
        self.flips = 0
        self.keep_history = keep_history
        self.history: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []

    # -- motion -------------------------------------------------------------------------
    def _transition(self, x: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """The predicted state and the motion's Jacobian."""
        F = np.eye(self.n)
        if self.planar:
            _, _, th, v, om = x
            c, s = np.cos(th), np.sin(th)
            x2 = x + np.array([v * c * dt, v * s * dt, om * dt, 0.0, 0.0])
            F[0, 2], F[0, 3] = -v * s * dt, c * dt
            F[1, 2], F[1, 3] = v * c * dt, s * dt
            F[2, 4] = dt
            return x2, F
        d = self.ndim
        F[:d, d:] = dt * np.eye(d)
        return F @ x, F

    def _noise(self, x: np.ndarray, dt: float, turning: float = 0.0) -> np.ndarray:
        """Process noise of ``dt`` seconds of white-noise acceleration (``turning``: the
        probability that the robot turns)."""
        a2, q = self.cfg.accel**2, np.zeros((self.n, self.n))
        block = np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
        if self.planar:
            c, s = np.cos(x[2]), np.sin(x[2])
            # the speed's noise enters the position along the heading
            G = np.zeros((self.n, 2))
            G[[0, 1, 3], 0] = [c * dt / 2, s * dt / 2, 1.0]
            G[[2, 4], 1] = [dt / 2, 1.0]
            c2 = (1 - turning) * self.cfg.angular_accel**2
            c2 += turning * self.cfg.turn_angular_accel**2
            w = np.diag([a2 * dt, c2 * dt])
            q = G @ w @ G.T
            q[0, 0] += a2 * dt**3 / 12  # sideways slip, a little
            q[1, 1] += a2 * dt**3 / 12
            return q
        d = self.ndim
        for i in range(d):
            q[np.ix_([i, d + i], [i, d + i])] = a2 * block
        return q

    # -- one frame ----------------------------------------------------------------------
    def _init(self, z: PoseMeasurement) -> None:
        c, d = self.cfg, self.ndim
        var = z._position_var(c, d)
        if self.planar:
            yaw = z.yaw if z.yaw is not None else 0.0
            sy = z._yaw_sigma(c) if z.yaw is not None else np.pi
            self.x = np.array([z.position[0], z.position[1], yaw, 0.0, 0.0])
            self.P = np.diag([*var, sy**2, c.init_speed_sigma**2, c.init_omega_sigma**2])
        else:
            self.x = np.concatenate([np.asarray(z.position[:d], float), np.zeros(d)])
            self.P = np.diag([*var] + [c.init_speed_sigma**2] * d)

    def update(self, stamp: float, z: PoseMeasurement | None) -> PoseEstimate | None:
        """Advance to ``stamp`` (seconds) and use ``z`` (None: predict only); the estimate,
        or None before the track's first measurement."""
        if self.x is None:
            if z is None:
                return None
            self._init(z)
            self.stamp = stamp
            est = PoseEstimate(self.planar, self.x.copy(), self.P.copy(), self.scale)
            if self.keep_history:
                self.history.append(
                    (self.x.copy(), self.P.copy(), self.x.copy(), self.P.copy(), np.eye(self.n))
                )
            return est
        dt = max(0.0, stamp - (self.stamp or stamp))
        self.stamp = stamp
        xp, F = self._transition(self.x, dt)
        Pp = F @ self.P @ F.T + self._noise(self.x, dt, z.turning if z is not None else 0.0)
        x, P = xp.copy(), Pp.copy()
        self._turned = False
        if z is not None:
            x, P = self._correct(x, P, z)
        if self._turned:  # this frame's prediction turned round with the rest
            (xp, Pp), F = _turn_round(xp, Pp), _J @ F @ _J
        if self.planar:
            x[2] = wrap(x[2])
        self.x, self.P = x, P
        if self.keep_history:
            self.history.append((xp, Pp, x.copy(), P.copy(), F))
        return PoseEstimate(self.planar, x.copy(), P.copy(), self.scale)

    def _correct(
        self, x: np.ndarray, P: np.ndarray, z: PoseMeasurement
    ) -> tuple[np.ndarray, np.ndarray]:
        c, d = self.cfg, self.ndim
        H = np.zeros((d, self.n))
        H[:, :d] = np.eye(d)
        R = np.diag(z._position_var(c, d))
        x, P = _kalman(x, P, H, np.asarray(z.position[:d], float) - x[:d], R)
        if self.planar and z.yaw is not None:
            sy = z._yaw_sigma(c)
            H = np.zeros((1, self.n))
            H[0, 2] = 1.0
            r = float(wrap(z.yaw - x[2]))
            self.flips = self.flips + 1 if abs(r) > np.pi / 2 else 0
            if self.flips >= c.flip_after:  # the filter is the one that is wrong
                self.flips, self._turned = 0, True
                x, P = _turn_round(x, P)
                self.history = [
                    (*_turn_round(xp, Pp), *_turn_round(xf, Pf), _J @ F @ _J)
                    for xp, Pp, xf, Pf, F in self.history
                ]
                r = float(wrap(z.yaw - x[2]))
            if abs(r) <= c.gate * np.sqrt(P[2, 2] + sy**2):
                x, P = _kalman(x, P, H, np.array([r]), np.array([[sy**2]]))
        return x, P


_J = np.diag([1.0, 1.0, 1.0, -1.0, 1.0])  # a unicycle state turned round: v -> -v


def _turn_round(x: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The same path driven the other way: heading + pi, speed negated."""
    x = _J @ x
    x[2] = wrap(x[2] + np.pi)
    return x, _J @ P @ _J


def _kalman(x, P, H, innovation, R):
    S = H @ P @ H.T + R
    K = np.linalg.solve(S, H @ P).T  # P H^T S^-1 (S, P symmetric)
    x = x + K @ innovation
    IKH = np.eye(len(x)) - K @ H
    P = IKH @ P @ IKH.T + K @ R @ K.T  # Joseph form: stays symmetric, positive
    return x, P


def filter_track(
    stamps: list[float],
    measurements: list[PoseMeasurement | None],
    planar: bool,
    ndim: int = 2,
    cfg: PoseFilterConfig | None = None,
) -> tuple[list[PoseEstimate | None], PoseFilter]:
    """The causal estimates of one track (None before its first measurement)."""
    f = PoseFilter(planar, ndim, cfg, keep_history=True)
    return [f.update(t, z) for t, z in zip(stamps, measurements, strict=True)], f


def smooth_track(
    stamps: list[float],
    measurements: list[PoseMeasurement | None],
    planar: bool,
    ndim: int = 2,
    cfg: PoseFilterConfig | None = None,
) -> list[PoseEstimate | None]:
    """The estimates of one track given all its frames (Rauch-Tung-Striebel smoothing of
    the causal filter; None before its first measurement)."""
    est, f = filter_track(stamps, measurements, planar, ndim, cfg)
    hist = f.history
    if not hist:
        return est
    xs, Ps = hist[-1][2].copy(), hist[-1][3].copy()
    out: list[PoseEstimate] = [PoseEstimate(planar, xs.copy(), Ps.copy(), f.scale)]
    for k in range(len(hist) - 2, -1, -1):
        xf, Pf = hist[k][2], hist[k][3]
        xp, Pp, F = hist[k + 1][0], hist[k + 1][1], hist[k + 1][4]
        C = np.linalg.solve(Pp.T, (Pf @ F.T).T).T  # Pf F^T Pp^-1
        diff = xs - xp
        if planar:
            diff[2] = wrap(diff[2])
        xs = xf + C @ diff
        if planar:
            xs[2] = wrap(xs[2])
        Ps = Pf + C @ (Ps - Pp) @ C.T
        out.append(PoseEstimate(planar, xs.copy(), Ps.copy(), f.scale))
    out.reverse()
    first = next(i for i, e in enumerate(est) if e is not None)
    return [None] * first + out
