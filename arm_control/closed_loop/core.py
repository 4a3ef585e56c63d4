"""The closed loop: a law run at a fixed control rate with a zero-order hold on a plant.

On the MuJoCo arm the law runs inside MuJoCo's control callback (`mujoco.set_mjcb_control`).
The callback is armed by the loop once per control tick and disarms itself when it runs,
so a stateful law updates exactly once per tick: never at the other physics steps of the
tick, and never at the extra integrator stages of RK4, which call the callback again.
"""

from __future__ import annotations

import contextlib
import dataclasses
import itertools
import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np

from arm_control.control.laws import Law
from arm_control.plant.mujoco_arm import AnalyticArm, MujocoArm, Plant, make_plant
from arm_control.plant.params import ArmParams
from arm_control.scenario.spec import Scenario
from arm_control.signals import disturbance as disturbance_mod
from arm_control.signals import reference as reference_mod

DIVERGED_ANGLE = 100.0  # rad: beyond this |theta| the run is called diverged

#: The channels of a Trace, each an array with one entry per control tick.
CHANNELS = (
    "t", "theta", "omega", "theta_d", "error", "v", "u", "s", "v_fa", "f_hat", "g_hat", "tau_dist"
)  # fmt: skip


@dataclass
class Trace:
    """What one run recorded, one entry per control tick (u is the force applied over it)."""

    controller: str
    scenario: Scenario
    umax: float
    status: str = "ok"  # "ok", "diverged" or "interrupted"
    t_diverged: float | None = None
    steps: int = 0  # physics steps taken
    wall_s: float = 0.0
    data: dict[str, np.ndarray] = field(default_factory=dict)

    def __getattr__(self, name: str) -> np.ndarray:
        if name in CHANNELS and "data" in self.__dict__:
            return self.__dict__["data"][name]
        raise AttributeError(name)

    @property
    def sim_time_s(self) -> float:
        return self.steps * self.scenario.plant.timestep

    def truncate(self, ticks: int) -> None:
        for k in self.data:
            self.data[k] = self.data[k][:ticks]


@contextlib.contextmanager
def control_callback(fn: Callable[[mujoco.MjModel, mujoco.MjData], None]) -> Iterator[None]:
    """Install `fn` as MuJoCo's (process-global) control callback for the block.

    The previous callback is put back on exit, also when the block or `fn` raises.
    """
    previous = mujoco.get_mjcb_control()
    mujoco.set_mjcb_control(fn)
    try:
        yield
    finally:
        mujoco.set_mjcb_control(previous)


class _Buffers:
    """Preallocated trace arrays, one entry per control tick."""

    def __init__(self, ticks: int):
        self.arrays = {name: np.full(ticks, np.nan) for name in CHANNELS}


class _Adapter:
    """The thin MuJoCo callback: read the sensors, call the law, write ctrl, record.

    It runs the law's single-arm path on Python floats, reads MjData through bound methods
    taken once, keeps its per-tick state in closure variables (cheaper to reach than
    attributes), and appends one tuple a tick to a list, so that everything around the law
    costs about a microsecond a tick. `flags[0]` arms it for one tick; `flags[1]` is set
    when the run diverges.
    """

    #: The fields of each recorded row; u is the force applied over the previous tick.
    ROW = ("t", "theta", "omega", "v", "s", "v_fa", "f_hat", "g_hat", "u_prev")

    def __init__(
        self,
        arm: MujocoArm,
        law: Law,
        signals: dict[str, np.ndarray],
        noise: np.ndarray | None,
        tick_dt: float,
    ):
        self.arm, self.law = arm, law
        self.aid = arm.actuator_id
        # Lists index faster than arrays and give Python floats, which the scalar path needs.
        self.xd = signals["xd"].tolist()
        self.xd_dot = signals["xd_dot"].tolist()
        self.xd_ddot = signals["xd_ddot"].tolist()
        self.noise = None if noise is None else noise.tolist()
        self.tick_dt = tick_dt
        self.rows: list[tuple[float, ...]] = []
        self.flags = [False, False]  # armed, diverged
        self.callback, self.state = self._make()

    @property
    def diverged(self) -> bool:
        return self.flags[1]

    def _make(self) -> tuple[Callable[[mujoco.MjModel, mujoco.MjData], None], Callable[[], tuple]]:
        arm, law, flags = self.arm, self.law, self.flags
        d, m = arm.data, arm.model
        qadr = int(m.jnt_qposadr[arm.joint_id])
        dadr = int(m.jnt_dofadr[arm.joint_id])
        aid = self.aid
        qpos, qvel, qacc = d.qpos.item, d.qvel.item, d.qacc.item
        force = d.actuator_force.item
        ctrl = d.ctrl
        inv_gear = 1.0 / arm.gear
        xd, xd_dot, xd_ddot, noise = self.xd, self.xd_dot, self.xd_ddot, self.noise
        tick_dt = self.tick_dt
        append = self.rows.append
        step = law.step
        isfinite = math.isfinite
        tick, entered, entry_force, omega_prev = 0, -1, 0.0, 0.0

        def callback(m: mujoco.MjModel, d: mujoco.MjData) -> None:
            nonlocal tick, entered, entry_force, omega_prev
            if not flags[0]:
                return
            flags[0] = False
            k = entered = tick
            u_prev = entry_force = force(aid)
            theta = qpos(qadr)
            if not (abs(theta) <= DIVERGED_ANGLE):  # also catches NaN
                flags[1] = True
                return
            if noise is None:
                omega = qvel(dadr)
                acc = qacc(dadr)
            else:
                omega = qvel(dadr) + noise[k]
                # An encoder-only arm: the acceleration is the difference of measured velocity.
                acc = (omega - omega_prev) / tick_dt if k > 0 else 0.0
                omega_prev = omega
            v = step(theta, omega, acc, xd[k], xd_dot[k], xd_ddot[k])
            if not isfinite(v):
                flags[1] = True
                return
            ctrl[aid] = v * inv_gear
            append((d.time, theta, omega, v, law.s, law.v_fa, law.f_hat, law.g_hat, u_prev))
            tick = k + 1

        def state() -> tuple[int, int, float]:
            """(ticks done, the last tick whose callback began, the force as it began)."""
            return tick, entered, entry_force

        return callback, state

    def fill(self, arrays: dict[str, np.ndarray], last_force: float) -> int:
        """Copy the rows into the trace arrays; returns the number of ticks recorded."""
        n = len(self.rows)
        if n == 0:
            return 0
        rec = np.fromiter(
            itertools.chain.from_iterable(self.rows), float, count=n * len(self.ROW)
        ).reshape(n, len(self.ROW))
        for j, name in enumerate(self.ROW[:-1]):
            arrays[name][:n] = rec[:, j]
        arrays["u"][: n - 1] = rec[1:, -1]
        arrays["u"][n - 1] = last_force
        arrays["theta_d"][:n] = self.xd[:n]
        arrays["error"][:n] = rec[:, 1] - arrays["theta_d"][:n]
        return n


@dataclass
class _Run:
    """What one run needs, prepared by simulate() for the plant-specific loops."""

    scenario: Scenario
    signals: dict[str, np.ndarray]  # xd, xd_dot, xd_ddot per tick
    tau: np.ndarray  # the disturbance per physics step, N m
    noise: np.ndarray | None  # velocity noise per tick, rad/s
    n_sub: int  # physics steps per tick
    ticks: int
    payload_tick: int  # the tick at which the payload lands (beyond `ticks` if never)
    after: ArmParams  # the plant after the payload
    progress: Callable[[float], None] | None
    bufs: _Buffers
    trace: Trace

    def fields(self) -> tuple[Any, ...]:
        """The fields in their order, to unpack at the top of a loop."""
        return tuple(getattr(self, f.name) for f in dataclasses.fields(self))


def _signals(scenario: Scenario, ticks: int) -> dict[str, np.ndarray]:
    t = np.arange(ticks) * scenario.run.control_dt
    xd, xd_dot, xd_ddot = reference_mod.evaluate(scenario.reference, t)
    return {"t": t, "xd": xd, "xd_dot": xd_dot, "xd_ddot": xd_ddot}


def simulate(
    scenario: Scenario,
    law: Law,
    *,
    plant: Plant | None = None,
    progress: Callable[[float], None] | None = None,
) -> Trace:
    """Run `law` on the scenario's plant for the scenario's duration.

    A run whose state turns NaN or leaves |theta| <= 100 rad stops with status "diverged";
    one interrupted with Ctrl-C stops with status "interrupted". Either way the trace holds
    every tick simulated until then.

    Args:
        scenario: what to run.
        law: the controller; it is reset here.
        plant: the plant, or None to build the scenario's.
        progress: called now and then with the fraction done.

    Returns:
        The trace.
    """
    plant = make_plant(scenario) if plant is None else plant
    run = scenario.run
    n_sub = scenario.steps_per_tick
    ticks = int(round(run.duration / run.control_dt))
    signals = _signals(scenario, ticks)
    steps_t = np.arange(ticks * n_sub) * plant.timestep
    tau = disturbance_mod.torque(scenario.disturbance, steps_t)
    rng = np.random.default_rng(run.seed)
    sigma = scenario.sensor.velocity_noise
    noise = rng.normal(0.0, sigma, ticks) if sigma > 0 else None
    law.reset(1, run.control_dt, scalar=True)
    bufs = _Buffers(ticks)
    trace = Trace(law.name, scenario, plant.params.umax)
    payload = scenario.payload
    payload_tick = (
        int(math.ceil(payload.time / run.control_dt - 1e-9))
        if payload.mass_scale != 1.0 and payload.time < run.duration
        else ticks + 1
    )
    after = plant.params.scaled(payload.mass_scale) if payload_tick <= ticks else plant.params
    r = _Run(
        scenario, signals, tau, noise, n_sub, ticks, payload_tick, after, progress, bufs, trace
    )
    start = time.perf_counter()
    try:
        if isinstance(plant, MujocoArm):
            done = _run_mujoco(plant, law, r)
        else:
            done = _run_analytic(plant, law, r)
    except KeyboardInterrupt:
        trace.status = "interrupted"
        done = trace.steps // n_sub
    trace.wall_s = time.perf_counter() - start
    bufs.arrays["tau_dist"][:] = tau[::n_sub][:ticks]
    trace.data = bufs.arrays
    trace.truncate(done)
    return trace


def _run_mujoco(arm: MujocoArm, law: Law, r: _Run) -> int:
    """The MuJoCo loop: the law inside the control callback, armed once per tick."""
    scenario, signals, tau, noise, n_sub, ticks, payload_tick, after, progress, bufs, trace = (
        r.fields()
    )
    init = scenario.initial
    arm.reset(init.theta, init.omega)
    adapter = _Adapter(arm, law, signals, noise, scenario.run.control_dt)
    flags = adapter.flags
    m, d = arm.model, arm.data
    qfrc, dof = d.qfrc_applied, int(m.jnt_dofadr[arm.joint_id])
    has_tau = bool(np.any(tau))
    step = mujoco.mj_step
    h = arm.timestep
    # The run goes in chunks between progress reports and the payload change, so that the
    # per-tick loop does nothing but arm the callback and step.
    report = max(1, ticks // 100)
    cuts = {*range(0, ticks, report), ticks}
    if payload_tick < ticks:
        cuts.add(payload_tick)
    bounds = sorted(cuts)
    try:
        with control_callback(adapter.callback):
            for lo, hi in zip(bounds[:-1], bounds[1:], strict=True):
                if lo == payload_tick:
                    arm.set_params(after)
                    law.on_plant_change(after)
                if n_sub == 1 and not has_tau:
                    for _ in range(lo, hi):
                        flags[0] = True
                        step(m, d)
                        if flags[1]:
                            break
                else:
                    for k in range(lo, hi):
                        flags[0] = True
                        for j in range(k * n_sub, (k + 1) * n_sub):
                            if has_tau:
                                qfrc[dof] = tau[j]
                            step(m, d)
                        if flags[1]:
                            break
                # A MuJoCo reset puts the clock back; _finish finds the tick it happened.
                if adapter.diverged or abs(d.time - hi * n_sub * h) > 0.5 * h:
                    break
                if progress is not None:
                    progress(hi / ticks)
    except KeyboardInterrupt:
        trace.status = "interrupted"
    return _finish(adapter, bufs, d, n_sub, trace, scenario.run.control_dt)


def _finish(
    adapter: _Adapter, bufs: _Buffers, d: mujoco.MjData, n_sub: int, trace: Trace, control_dt: float
) -> int:
    """Move the callback's rows into the trace and settle where the run stopped."""
    n = len(adapter.rows)
    # If a tick began but did not finish (divergence or Ctrl-C inside the law), the force
    # over the last finished tick was read as that tick began; otherwise it is current.
    _, entered, entry_force = adapter.state()
    last = entry_force if entered == n else float(d.actuator_force[adapter.aid])
    done = adapter.fill(bufs.arrays, last)
    # MuJoCo resets the data itself when its state turns bad: a tick whose time is not
    # k * control_dt is where that happened.
    t = bufs.arrays["t"][:done]
    bad = np.flatnonzero(np.abs(t - np.arange(done) * control_dt) > 0.25 * control_dt)
    if len(bad):
        done = int(bad[0])
    if (adapter.diverged or len(bad)) and trace.status == "ok":
        trace.status = "diverged"
        trace.t_diverged = done * control_dt
    trace.steps = done * n_sub
    return done


def _run_analytic(plant: AnalyticArm, law: Law, r: _Run) -> int:
    """The analytic loop: RK4 substeps with the command held over each tick."""
    scenario, signals, tau, noise, n_sub, ticks, payload_tick, after, progress, bufs, trace = (
        r.fields()
    )
    init = scenario.initial
    theta, omega = float(init.theta), float(init.omega)
    acc = 0.0
    umax = plant.params.umax
    dt, h = scenario.run.control_dt, plant.timestep
    a = bufs.arrays
    xd_l, xdd_l, xddd_l = (signals[k].tolist() for k in ("xd", "xd_dot", "xd_ddot"))
    tau_l = tau.tolist()
    noise_l = None if noise is None else noise.tolist()
    omega_prev = 0.0
    report = max(1, ticks // 100)
    for k in range(ticks):
        if k == payload_tick:
            plant.set_params(after)
            law.on_plant_change(after)
        if not (abs(theta) <= DIVERGED_ANGLE):
            trace.status, trace.t_diverged = "diverged", k * dt
            return k
        om = omega
        if noise_l is not None:
            om = omega + noise_l[k]
            acc = (om - omega_prev) / dt if k > 0 else 0.0
            omega_prev = om
        v = law.step(theta, om, acc, xd_l[k], xdd_l[k], xddd_l[k])
        if not math.isfinite(v):
            trace.status, trace.t_diverged = "diverged", k * dt
            return k
        u = min(max(v, -umax), umax)
        a["t"][k], a["theta"][k], a["omega"][k] = k * dt, theta, om
        a["theta_d"][k], a["error"][k] = xd_l[k], theta - xd_l[k]
        a["v"][k], a["u"][k] = v, u
        a["s"][k], a["v_fa"][k] = law.s, law.v_fa
        a["f_hat"][k], a["g_hat"][k] = law.f_hat, law.g_hat
        for j in range(n_sub):
            tq = tau_l[k * n_sub + j]
            measured = plant.accel(theta, omega, u, tq)
            theta, omega = plant.rk4(theta, omega, u, tq, h)
            trace.steps += 1
        if noise_l is None:
            acc = measured
        if progress is not None and k % report == 0:
            progress(k / ticks)
    return ticks
