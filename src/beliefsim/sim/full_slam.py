"""The full-SLAM smoother of a SLAM record (``filter.smooth`` with ``estimate_landmarks``):
a nonlinear least-squares solution over every pose and landmark at once (GTSAM's
Levenberg-Marquardt, the `slam` extra), started from the filter's estimate.

The factors: a prior on the first pose (the initial covariance's pose block); between
each step's poses the motion the filter's own model predicts from the filtered pose and
the step's input (``f``), with its noise ``Q`` (F_w Sigma_w F_w^T) taken into the first
pose's frame; each sighting of a landmark the filter placed (update, deferred, rejected
and new_landmark rows alike: the smoother sees them all) a range or bearing-range factor
with a Huber loss at 2 sigma. The states beyond the pose (a range bias and scale, the
odometry's heading-rate bias) are held at the filter's final estimate: the ranges are
corrected by them and the motion's turn by the heading-rate bias (the filter's f does
it). The smoothed record holds each step's pose with its marginal covariance (the other
states and their variances as the filter ended), and the smoothed map.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from beliefsim.errors import ScenarioError
from beliefsim.record.model import PREDICT, UPDATE, RunRecord

Array = NDArray[np.float64]

#: The Huber loss's threshold, in sigmas, of every sighting's factor.
HUBER = 2.0
#: A floor (variance) under each step's motion noise in every direction: a robot that
#: cannot slide sideways has none across its heading, which leaves the system too poorly
#: conditioned for the marginals (0.1 mm and 0.1 mrad: far below any noise of the data).
FLOOR = 1e-8


def require_gtsam() -> Any:
    try:
        import gtsam
    except ImportError:
        raise ScenarioError(
            "filter.smooth",
            "the full-SLAM smoother needs GTSAM: pip install 'beliefsim[slam]'",
        ) from None
    return gtsam


def smooth_map(record: RunRecord) -> tuple[tuple[Array, Array], tuple[Array, Array]]:
    """((means (K+1, n), covariances (K+1, n, n)) at each step's end, (the map's means
    (L, 2), covariances (L, 2, 2), NaN where never placed)) of the full-SLAM solution."""
    gtsam = require_gtsam()
    from gtsam.symbol_shorthand import L, X

    sc = record.scenario
    mp = record.slam
    assert mp is not None and sc.slam_sensor is not None
    j_map = sc.slam_sensor
    ends = record.step_end()
    K = len(ends) - 1
    final = record.mean[-1]
    graph = gtsam.NonlinearFactorGraph()
    init = gtsam.Values()
    poses = record.mean[ends]
    for k in range(K + 1):
        init.insert(X(k), gtsam.Pose2(*poses[k, :3].tolist()))
    P0 = sc.initial_covariance()[:3, :3] + FLOOR * np.eye(3)
    graph.add(gtsam.PriorFactorPose2(X(0), gtsam.Pose2(*poses[0, :3].tolist()),
                                     gtsam.noiseModel.Gaussian.Covariance(P0)))  # fmt: skip
    pred = np.flatnonzero(record.event == PREDICT)
    dts = np.diff(record.t[ends])
    motions: dict[float, Any] = {}
    for k in range(1, K + 1):
        dt = float(dts[k - 1])
        motion = motions.get(dt) or motions.setdefault(dt, sc.filter_motion(dt))
        x = final.copy()
        x[:3] = poses[k - 1, :3]  # the filtered pose, the other states as the filter ended
        u = record.u[pred[k - 1]]
        nxt = np.asarray(motion.f(x, u), dtype=np.float64)
        a = gtsam.Pose2(*x[:3].tolist())
        b = gtsam.Pose2(*nxt[:3].tolist())
        c, s = math.cos(x[2]), math.sin(x[2])
        Rt = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])  # world to a's frame
        Q = Rt @ np.asarray(motion.Q(x, u))[:3, :3] @ Rt.T + FLOOR * np.eye(3)
        graph.add(gtsam.BetweenFactorPose2(X(k - 1), X(k), a.between(b),
                                           gtsam.noiseModel.Gaussian.Covariance(Q)))  # fmt: skip
    for j in np.flatnonzero(mp.placed).tolist():
        init.insert(L(j), gtsam.Point2(*mp.mean[j].tolist()))
    spec = sc.sensors[j_map]
    f = sc.filter
    R = f.measurement_noise_scale * np.array(f.measurement_noise_cov[j_map])
    huber = gtsam.noiseModel.mEstimator.Huber.Create(HUBER)
    sighted = (record.sensor == j_map) & (record.event >= UPDATE)
    truly = record.true_landmark
    assert truly is not None
    lm_of = np.where(truly >= 0, truly, record.landmark)
    if spec.type == "range":
        b_i, s_i = sc._bias_index(j_map), sc._scale_index(j_map)
        bias = spec.bias + (0.0 if b_i is None else float(final[b_i]))
        k_s = 1.0 + (0.0 if s_i is None else float(final[s_i]))
        noise = gtsam.noiseModel.Robust.Create(
            huber, gtsam.noiseModel.Isotropic.Sigma(1, math.sqrt(float(R[0, 0])) / k_s)
        )
    else:
        noise = gtsam.noiseModel.Robust.Create(huber, gtsam.noiseModel.Gaussian.Covariance(R))
    cols = list(sc.measurement_columns(j_map))
    for e in np.flatnonzero(sighted).tolist():
        j = int(lm_of[e])
        if j < 0 or not mp.placed[j]:
            continue
        k, z = int(record.k[e]), record.z[e, cols]
        if spec.type == "range":
            graph.add(gtsam.RangeFactor2D(X(k), L(j), (float(z[0]) - bias) / k_s, noise))
        elif spec.type == "bearing":
            graph.add(gtsam.BearingFactor2D(X(k), L(j), gtsam.Rot2(float(z[0])), noise))
        else:
            graph.add(gtsam.BearingRangeFactor2D(X(k), L(j), gtsam.Rot2(float(z[1])),
                                                 float(z[0]), noise))  # fmt: skip
    result = gtsam.LevenbergMarquardtOptimizer(
        graph, init, gtsam.LevenbergMarquardtParams()
    ).optimize()
    marginals = gtsam.Marginals(graph, result)
    n = len(sc.state_names)
    ms = np.tile(final, (K + 1, 1))
    Ps = np.tile(record.cov[-1], (K + 1, 1, 1))
    Ps[:, :3, :] = 0.0
    Ps[:, :, :3] = 0.0
    for k in range(K + 1):
        pose = result.atPose2(X(k))
        ms[k, :3] = (pose.x(), pose.y(), pose.theta())
        # GTSAM's Pose2 covariance is in the pose's own frame (x, y along its heading):
        # into the world frame, as the filter's
        c, s = math.cos(pose.theta()), math.sin(pose.theta())
        Rw = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        Ps[k, :3, :3] = Rw @ marginals.marginalCovariance(X(k)) @ Rw.T
    Lm = len(mp.placed)
    M = np.full((Lm, 2), math.nan)
    C = np.full((Lm, 2, 2), math.nan)
    for j in np.flatnonzero(mp.placed).tolist():
        M[j] = np.asarray(result.atPoint2(L(j)), dtype=np.float64)
        C[j] = marginals.marginalCovariance(L(j))
    assert ms.shape == (K + 1, n)
    return (ms, Ps), (M, C)
