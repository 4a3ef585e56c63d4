"""Tracking metrics of a trace: e = theta - theta_d in rad, with the 0.01 rad band.

`compute` judges one joint; on n hinges `per_joint` judges each, and `aggregate` gives the
arm's figure: the integrals (IAE, ISE, ITAE and the control's total variation) summed
over the joints, every other figure (the errors after 1 s, the times, the saturated share,
max |u|) the worst joint's. For one hinge the aggregate is that joint's figure.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from arm_control.closed_loop.trace import Trace

BAND = 0.01  # rad
SETTLE_FROM = 1.0  # s: the "after 1 s" metrics start here

METRIC_KEYS = (
    "iae", "ise", "itae", "rms_error_after_1s", "max_error_after_1s", "t_reach", "t_settle",
    "saturation_fraction", "max_abs_u", "control_tv",
)  # fmt: skip


def compute(
    t: np.ndarray, error: np.ndarray, v: np.ndarray, u: np.ndarray, umax: float, duration: float
) -> dict[str, float | None]:
    """The metrics of one run.

    Args:
        t: tick times, s, (N,).
        error: e = theta - theta_d, rad, (N,).
        v: controller output, N m, (N,).
        u: the applied joint torque, N m, (N,).
        umax: the saturation at the joint, N m.
        duration: the run's intended length, s (the control's total variation is per s of it).

    Returns:
        iae, ise, itae (rectangle rule over the ticks), rms and max |e| after 1 s, t_reach (the
        first time |e| <= 0.01, None if never), t_settle (the time after which |e| stays
        <= 0.01 to the end, None if it is outside at the last tick: the event did not
        happen, and no number stands in for it), saturation_fraction (share of ticks with
        |v| > umax), max_abs_u, and control_tv (total variation of u over the duration).
    """
    n = len(t)
    if n == 0:
        return {k: None for k in METRIC_KEYS}
    dt = float(t[1] - t[0]) if n > 1 else duration
    ae = np.abs(error)
    late = t >= SETTLE_FROM
    inside = ae <= BAND
    reach = np.flatnonzero(inside)
    outside = np.flatnonzero(~inside)
    t_settle: float | None
    if len(outside) == 0:
        t_settle = float(t[0])
    elif outside[-1] == n - 1:
        t_settle = None
    else:
        t_settle = float(t[outside[-1] + 1])
    u_ok = u[np.isfinite(u)]
    return {
        "iae": float(np.sum(ae) * dt),
        "ise": float(np.sum(ae**2) * dt),
        "itae": float(np.sum(t * ae) * dt),
        "rms_error_after_1s": float(np.sqrt(np.mean(error[late] ** 2))) if late.any() else None,
        "max_error_after_1s": float(np.max(ae[late])) if late.any() else None,
        "t_reach": float(t[reach[0]]) if len(reach) else None,
        "t_settle": t_settle,
        "saturation_fraction": float(np.mean(np.abs(v) > umax)),
        "max_abs_u": float(np.max(np.abs(u_ok))) if len(u_ok) else None,
        "control_tv": float(np.sum(np.abs(np.diff(u_ok))) / duration) if len(u_ok) > 1 else 0.0,
    }


#: The metrics summed over the joints; every other one is the worst joint's (`aggregate`).
SUMMED = ("iae", "ise", "itae", "control_tv")


def per_joint(
    t: np.ndarray, error: Any, v: Any, u: Any, umax: Any, duration: float
) -> list[dict[str, float | None]]:
    """`compute` of each joint: error, v, u (T, n) (or (T,) for one), umax a number or (n,)."""
    e = np.asarray(error)
    n = e.shape[1] if e.ndim == 2 else 1
    e2 = e.reshape(len(t), n)
    v2, u2 = np.asarray(v).reshape(len(t), n), np.asarray(u).reshape(len(t), n)
    lim = np.broadcast_to(np.asarray(umax, dtype=np.float64), (n,))
    return [compute(t, e2[:, i], v2[:, i], u2[:, i], float(lim[i]), duration) for i in range(n)]


def aggregate(joints: list[dict[str, float | None]]) -> dict[str, float | None]:
    """The arm's metrics from its joints': SUMMED summed, the others the worst (the largest;
    a time is None if it is None at any joint: that event did not happen there)."""
    if len(joints) == 1:
        return dict(joints[0])
    out: dict[str, float | None] = {}
    for key in METRIC_KEYS:
        values = [j[key] for j in joints]
        if any(x is None for x in values):
            out[key] = None
        else:
            nums = [float(x) for x in values if x is not None]
            out[key] = float(sum(nums)) if key in SUMMED else max(nums)
    return out


def transpose(joints: list[dict[str, float | None]]) -> dict[str, list[float | None]]:
    """Per-joint metrics as figure -> [one value per joint] (the JSON's metrics_per_joint)."""
    return {key: [j[key] for j in joints] for key in METRIC_KEYS}


def of_trace_per_joint(trace: Trace) -> list[dict[str, float | None]]:
    """per_joint() on a Trace."""
    return per_joint(
        trace.t, trace.error, trace.v, trace.u, trace.umax, trace.scenario.run.duration
    )


def of_trace(trace: Trace) -> dict[str, float | None]:
    """The arm's metrics of a Trace (`aggregate` of its joints'), against its scenario's
    duration; for one hinge, compute() of its ticks."""
    return aggregate(of_trace_per_joint(trace))


def band_times(t: np.ndarray, error: np.ndarray, duration: float) -> dict[str, float | None]:
    """t_reach and t_settle as the loop's metrics define them, and t_leave: the first time
    after t_reach at which |e| leaves the band again (None if it never does, or never
    reached it). For the bound, t_leave is where the saturated stretch begins to cost."""
    m = compute(t, error, np.zeros_like(t), np.zeros_like(t), math.inf, duration)
    t_leave = None
    if m["t_reach"] is not None:
        after = (t > m["t_reach"]) & (np.abs(error) > BAND)
        idx = np.flatnonzero(after)
        t_leave = float(t[idx[0]]) if len(idx) else None
    return {"t_reach": m["t_reach"], "t_settle": m["t_settle"], "t_leave": t_leave}
