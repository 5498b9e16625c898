"""The track pose filter on seeded synthetic tracks with known truth."""

import numpy as np
import pytest

from sanet.decoding.pose import (
    PoseFilter,
    PoseFilterConfig,
    PoseMeasurement,
    filter_track,
    smooth_track,
    wrap,
)


def patrol_truth(fps=3.0):
    """Drive 0.3 m/s east for 4 s, turn left on the spot (1.5 rad/s) for ~1 s, stop 2 s,
    drive north 4 s: (times, x, y, yaw, v, omega)."""
    dt, rows = 1 / fps, []
    x = y = yaw = 0.0
    t = 0.0

    def step(v, om, n):
        nonlocal x, y, yaw, t
        for _ in range(n):
            rows.append((t, x, y, yaw, v, om))
            t += dt
            x += v * np.cos(yaw) * dt
            y += v * np.sin(yaw) * dt
            yaw = float(wrap(yaw + om * dt))

    step(0.3, 0.0, 12)
    step(0.0, np.pi / 2 / (3 * dt), 3)  # 90 degrees in three frames
    step(0.0, 0.0, 6)
    step(0.3, 0.0, 12)
    return np.array(rows)


def measure(truth, rng, pos_sd=0.012, yaw_sd=0.2, flips=()):
    out = []
    for i, (_, x, y, yaw, _, _) in enumerate(truth):
        z_yaw = yaw + rng.normal(0, yaw_sd) + (np.pi if i in flips else 0.0)
        out.append(PoseMeasurement(np.array([x, y]) + rng.normal(0, pos_sd, 2), float(wrap(z_yaw))))
    return out


def errors(est, truth):
    pos = [np.hypot(e.x[0] - r[1], e.x[1] - r[2]) for e, r in zip(est, truth, strict=True)]
    yaw = [abs(float(wrap(e.x[2] - r[3]))) for e, r in zip(est, truth, strict=True)]
    return np.array(pos), np.degrees(yaw)


def test_filter_and_smoother_beat_the_measurements():
    truth = patrol_truth()
    rng = np.random.default_rng(0)
    z = measure(truth, rng)
    est, _ = filter_track(list(truth[:, 0]), z, planar=True)
    smooth = smooth_track(list(truth[:, 0]), z, planar=True)
    raw_yaw = np.degrees([abs(float(wrap(m.yaw - r[3]))) for m, r in zip(z, truth, strict=True)])
    _, f_yaw = errors(est, truth)
    s_pos, s_yaw = errors(smooth, truth)
    assert np.median(s_yaw) < np.median(f_yaw) < np.median(raw_yaw)
    assert np.median(s_pos) < 0.012
    # the speed and the turn rate, which no frame measures, are recovered on the straights
    moving = truth[:, 4] > 0
    v = np.array([e.velocity()["v"] for e in smooth])
    assert np.median(np.abs(v[moving] - 0.3)) < 0.05
    assert est[0].pose().keys() == {"x", "y", "yaw", "sigma_xy", "sigma_yaw"}


def test_a_flipped_frame_is_ignored_and_a_wrong_start_is_turned_round():
    truth = patrol_truth()
    t = list(truth[:, 0])
    # one flipped heading in the middle of a straight: the estimate stays
    z = measure(truth, np.random.default_rng(1), flips={6})
    est, _ = filter_track(t, z, planar=True)
    assert abs(np.degrees(wrap(est[6].x[2] - truth[6, 3]))) < 30
    # a track that starts with three flipped headings: the filter turns round, and the
    # smoothed track is right from its first frame on
    z = measure(truth, np.random.default_rng(2), flips={0, 1, 2})
    _, yaw = errors(smooth_track(t, z, planar=True), truth)
    assert np.max(yaw[:10]) < 30


def test_a_coasted_frame_is_predicted_and_uncertainty_grows():
    truth = patrol_truth()
    z = measure(truth, np.random.default_rng(3))
    z[5] = None
    est, _ = filter_track(list(truth[:, 0]), z, planar=True)
    assert est[5].pose()["sigma_xy"] > est[4].pose()["sigma_xy"]
    assert np.hypot(est[5].x[0] - truth[5, 1], est[5].x[1] - truth[5, 2]) < 0.05


def test_end_effector_constant_velocity():
    rng = np.random.default_rng(4)
    t = np.arange(20) / 3.0
    p = np.stack([0.1 * t, -0.05 * t, 0.2 + 0.0 * t], 1)
    z = [PoseMeasurement(q + rng.normal(0, 0.005, 3)) for q in p]
    est = smooth_track(list(t), z, planar=False, ndim=3)
    vel = np.array([[e.velocity()[k] for k in ("vx", "vy", "vz")] for e in est])
    assert np.median(np.abs(vel[5:-5] - [0.1, -0.05, 0.0])) < 0.015
    assert est[0].pose().keys() == {"x", "y", "z", "sigma_xyz"}


def test_filter_needs_a_first_measurement_and_validates_its_config():
    f = PoseFilter(planar=True)
    assert f.update(0.0, None) is None
    with pytest.raises(ValueError, match="accel"):
        PoseFilterConfig(accel=0)
    with pytest.raises(ValueError, match="unknown"):
        PoseFilterConfig.from_dict({"speed": 1})


def test_a_live_filter_keeps_no_history():
    truth = patrol_truth()
    f = PoseFilter(planar=True)
    for t, z in zip(truth[:, 0], measure(truth, np.random.default_rng(5)), strict=True):
        f.update(float(t), z)
    assert f.history == []  # memory flat however long the track runs
