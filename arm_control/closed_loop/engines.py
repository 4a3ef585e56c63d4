"""The engines that step the physics under the one loop: one MuJoCo arm, a MuJoCo batch, RK4.

Each engine does only what its physics needs: it calls the loop's `control(k, t, theta,
omega, acc)` once per tick (inside MuJoCo's control callback for the single MuJoCo arm),
holds the command over the tick's physics steps with each step's disturbance torque,
keeps the acceleration and the joint torque of each tick's first physics step (the
measurement paired with the command, see `closed_loop.core`), and applies the payload.

On n hinges every per-joint quantity is read and written at the hinges' addresses
(`MujocoArm.qpos_adrs`, `dofs`, `actuator_ids`, `gears`); per-link masses and damping go in
as `MujocoArm.set_link_mass_scales` sets them, and a payload scales the last link. A single
hinge keeps its own arithmetic (`MujocoArm.set_params`, the ratio of masses), so that its
bits are today's.
"""

from __future__ import annotations

import contextlib
import ctypes
import operator
import os
from collections.abc import Callable, Iterator
from typing import Any, Protocol

import mujoco
import numpy as np

from arm_control import interrupts
from arm_control.closed_loop.arms import Arms, Plan
from arm_control.control.ops import ARRAY
from arm_control.errors import OptionError
from arm_control.plant.analytic import AnalyticArm
from arm_control.plant.mujoco_arm import MujocoArm, scale_bodies, scale_links
from arm_control.plant.params import ArmParams, saturate
from arm_control.scenario.arm import Plant, make_plant
from arm_control.scenario.spec import Scenario

#: MuJoCo's warnings that mean the state went bad (it then resets the simulation itself).
BAD_WARNINGS = slice(
    int(mujoco.mjtWarning.mjWARN_BADQPOS), int(mujoco.mjtWarning.mjWARN_BADCTRL) + 1
)
RESET_RULE = "MuJoCo reset the simulation (its clock no longer matches the ticks)"
BAD_STATE_RULE = "MuJoCo flagged a bad state and reset it"

Control = Callable[[int, float, Any, Any, Any], Any]


@contextlib.contextmanager
def control_callback(fn: Any) -> Iterator[None]:
    """Install `fn` as MuJoCo's (process-global) control callback for the block.

    `fn` is a Python callable `fn(m, d)` or a C function pointer (a ctypes `CFUNCTYPE`).

    The previous callback is put back on exit, also when the block or `fn` raises.
    """
    previous = mujoco.get_mjcb_control()
    mujoco.set_mjcb_control(fn)
    try:
        yield
    finally:
        mujoco.set_mjcb_control(previous)


def bad_warnings(data: Any) -> int:
    """How many times MuJoCo flagged a bad state (BAD_WARNINGS) on `data` since its reset."""
    w = data.warning
    return sum(int(w[i].number) for i in range(BAD_WARNINGS.start, BAD_WARNINGS.stop))


class Engine(Protocol):
    def advance(self, lo: int, hi: int) -> int:
        """Run ticks lo .. hi - 1; returns the tick reached (hi unless a run stopped)."""
        ...

    def ticks_done(self) -> int:
        """The ticks whose command was applied."""
        ...

    def scale_mass(self, scale: np.ndarray) -> Any:
        """Multiply each arm b's mass by scale[b] (a payload; `scale` is (B,)): a single
        hinge's every moving body, the last link of n hinges; returns the true arms after
        (ArmParams for one hinge, the link mass scales (B, n) for n)."""
        ...

    def finish(self, done: int, health: Any) -> int:
        """Settle the record at the end; returns the ticks that belong to the run."""
        ...


#: The integrators whose mj_step calls the control callback once (RK4 calls it per stage).
ONE_CALL_PER_STEP = frozenset(
    int(i)
    for i in (
        mujoco.mjtIntegrator.mjINT_EULER,
        mujoco.mjtIntegrator.mjINT_IMPLICIT,
        mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    )
)


class _Stop(Exception):
    """Raised in the callback when no arm is left running."""


#: MuJoCo's control callback as a C function pointer: `void (*)(const mjModel*, mjData*)`.
_C_CALLBACK = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)
#: What MujocoSingle saves of the arm when its callback raises, to put it back after.
_STATE_SPEC = int(mujoco.mjtState.mjSTATE_INTEGRATION)


def own_plant(scenario: Scenario, arms: Arms) -> Plant:
    """The plant of a single-arm run of `arms` (one arm): the scenario's, with that arm's
    mass and damping scales (per link and joint for n hinges)."""
    if arms.joints == 1:
        own = {
            "mass_scale": float(arms.mass_scale[0, 0]),
            "damping_scale": float(arms.damping_scale[0, 0]),
        }
        return make_plant(scenario.replace(plant=own))
    plant = make_plant(scenario.replace(plant={"mass_scale": 1.0, "damping_scale": 1.0}))
    assert isinstance(plant, MujocoArm)
    if not np.all(arms.mass_scale[0] == 1.0):
        plant.set_link_mass_scales(arms.mass_scale[0])
    plant.model.dof_damping[plant.dofs] = (
        plant.model.dof_damping[plant.dofs] * arms.damping_scale[0]
    )
    return plant


class MujocoSingle:
    """One MuJoCo arm, its law run inside MuJoCo's control callback on its (1, n) numbers.

    The law updates exactly once per tick: never at the other physics steps of the tick,
    and never at the extra stages of RK4, which call the callback again. Two ways:

    - one physics step per tick under an integrator that calls the callback once per
      step (Euler, implicit, implicitfast): every call is a tick, and one `mj_step(m, d,
      nstep)` runs a whole stretch of ticks without returning to Python in between;
    - otherwise the loop arms the callback once per tick, calls `mj_step` per physics
      step, and the callback disarms itself when it runs.

    The callback is installed as a C function pointer (ctypes), which MuJoCo calls at
    less than half the cost of a Python callable. For a law with a generated step it reads
    and writes MjData through memoryviews, a fraction of the cost of numpy's scalar
    indexing, and hands the law the hinges' floats as (1, n) nested tuples; for a law on
    its own step, numpy's arrays at the hinges' addresses. An exception cannot
    cross a ctypes callback: the callback keeps the first one (a law's error, Ctrl-C, or
    the end of every arm's run), saves the arm's state, and does nothing more; once
    `mj_step` returns, the state is put back and the exception raised.
    """

    def __init__(self, arm: MujocoArm, p: Plan, arms: Arms, control: Control, rec: Any):
        self.arm, self.p, self.rec, self.control = arm, p, rec, control
        self.joints = n = arms.joints
        self.link_scales = arms.mass_scale.astype(float)
        arm.reset(arms.theta0[0], arms.omega0[0])
        #: Whether the callback runs the law at its next call: always with the chunked
        #: callback until it fails; armed once per tick otherwise.
        self.go = [True]
        self.tick = [0]
        self.error: list[BaseException | None] = [None]
        self.saved = np.zeros(mujoco.mj_stateSize(arm.model, _STATE_SPEC))
        d = arm.data
        nv = arm.model.nv
        #: qacc and joint torque of the last tick's first physics step (n_sub > 1).
        self.stash = (np.zeros(nv), np.zeros(nv))
        arrays: tuple[Any, ...] = (
            d.qpos,
            d.qvel,
            d.qacc,
            d.qfrc_actuator,
            d.ctrl,
            d.qfrc_applied,
            *self.stash,
        )
        self.views = arrays
        self.tau = None if p.tau is None else p.tau[:, 0].reshape(len(p.tau), n)
        self.dof = arm.dofs
        # Where the law's angle and rates are read, the torques and disturbances are read
        # and written, and the motors are set: (1, n) index arrays, one fancy index giving
        # the law's (1, n) row (a copy).
        self.at = (arm.qpos_adrs[None, :], arm.dofs[None, :], arm.dofs)
        self.motors = arm.actuator_ids
        self.inv_gear = 1.0 / arm.gears
        self.callbacks: dict[bool, Any] = {}
        self.clock = [0.0]  # MuJoCo's time at the next call of the chunked callback
        #: Whether MuJoCo flagged the state bad in tick 0 (a reset there leaves the clock
        #: at 0, where tick 0's clock is too, so only its warning tells).
        self.bad_at_start = False

    def _callback(self, chunked: bool) -> Any:
        """The control callback: the law on the arm's (1, n) numbers.

        `chunked`: every call is the first (and only) physics step of tick k, whose
        disturbance it applies; otherwise the loop arms the callback per tick and applies the
        disturbance itself. With one physics step per tick, MjData still holds the previous
        step's qacc and actuator torque when the callback runs (they are computed after it);
        with more, those of the tick's first step are stashed.
        """
        go, tick, error, saved, control = self.go, self.tick, self.error, self.saved, self.control
        qpos, qvel, qacc, torque, ctrl, qfrc, acc_stash, torque_stash = self.views
        at_q, at_v, at_dof = self.at
        motors, inv_gear = self.motors, self.inv_gear
        arm = self.arm
        u = self.rec.u
        one_step = self.p.n_sub == 1
        acc_at = qacc if one_step else acc_stash
        torque_at = torque if one_step else torque_stash
        tau: Any = self.tau if chunked else None
        m, d = arm.model, arm.data
        get_state = mujoco.mj_getState
        ticks = self.p.ticks
        # MuJoCo's clock is read from MjData, except on one hinge with the chunked callback:
        # there it is kept as MuJoCo keeps it (time += timestep at every step), since reading
        # d.time costs more than the rest of the tick. Only in MuJoCo's reset state (qpos0,
        # at rest), where MuJoCo puts the arm when it resets a bad state (and its clock to
        # 0), is it read.
        read_clock = not chunked or self.joints > 1
        clock, h, q0 = self.clock, arm.timestep, float(m.qpos0[arm.qpos_adrs[0]])
        # A law that runs a generated step (`specialise.install`): the states go to it as
        # (1, n) nested tuples of floats read through memoryviews, and its command comes
        # back so, without a numpy call per quantity.
        tuples = bool(getattr(self.rec, "tuples", False))
        # n > 1 hinges (one hinge is read inline below): a tuple of the entries.
        get_q = operator.itemgetter(*arm.qpos_adrs.tolist())
        get_v = operator.itemgetter(*arm.dofs.tolist())
        mv_q, mv_v, mv_acc, mv_ctrl, mv_torque, mv_qfrc = (
            memoryview(a) for a in (qpos, qvel, acc_at, ctrl, torque_at, qfrc)
        )
        ctrl_joints = list(zip(arm.actuator_ids.tolist(), np.ravel(inv_gear).tolist(), strict=True))
        dofs = arm.dofs.tolist()
        # One hinge: its addresses, indexed without a getter's call.
        one = tuples and self.joints == 1
        q_1, v_1, (m_1, inv_1) = int(arm.qpos_adrs[0]), int(arm.dofs[0]), ctrl_joints[0]
        if tuples and tau is not None:
            # Each tick's disturbance as a tuple, set joint by joint through a memoryview.
            tau = [tuple(r) for r in tau.tolist()]

        def callback(m_ptr: int, d_ptr: int) -> None:
            theta: Any
            omega: Any
            acc: Any
            if not go[0]:
                return
            go[0] = chunked
            try:
                k = tick[0]
                if k >= ticks:
                    # MuJoCo reset a bad state inside this stretch and stepped on: more
                    # calls than ticks. `finish` finds the reset from the clock.
                    raise _Stop
                if one:
                    if tau is not None:
                        mv_qfrc[v_1] = tau[k][0]
                    if k:
                        u[k - 1] = mv_torque[v_1]
                    theta, omega, acc = ((mv_q[q_1],),), ((mv_v[v_1],),), ((mv_acc[v_1],),)
                elif tuples:
                    if tau is not None:
                        for dof, tq in zip(dofs, tau[k], strict=True):
                            mv_qfrc[dof] = tq
                    if k:
                        u[k - 1] = get_v(mv_torque)
                    theta, omega, acc = (get_q(mv_q),), (get_v(mv_v),), (get_v(mv_acc),)
                else:
                    if tau is not None:
                        qfrc[at_dof] = tau[k]
                    if k:
                        u[k - 1] = torque_at[at_dof]
                    theta, omega, acc = qpos[at_q], qvel[at_v], acc_at[at_v]
                if read_clock:
                    t = d.time
                else:
                    t = clock[0]
                    if omega[0][0] == 0.0 and theta[0][0] == q0:
                        t = d.time
                    clock[0] = t + h
                v = control(k, t, theta, omega, acc)
                if v is None:
                    raise _Stop
                if one:
                    mv_ctrl[m_1] = v[0][0] * inv_1
                elif tuples:
                    # v * (1 / gear) joint by joint, as numpy multiplies the row.
                    command = v[0]
                    for i, (motor, inv) in enumerate(ctrl_joints):
                        mv_ctrl[motor] = command[i] * inv
                else:
                    # The law's (1, n) row, as (n,): numpy sets n entries from (n,) at a
                    # third of the cost of broadcasting (1, n) into them.
                    ctrl[motors] = v[0] * inv_gear
                tick[0] = k + 1
            except BaseException as exc:
                error[0] = exc
                go[0] = False
                get_state(m, d, saved, _STATE_SPEC)

        return _C_CALLBACK(callback)

    def advance(self, lo: int, hi: int) -> int:
        arm, p = self.arm, self.p
        m, d = arm.model, arm.data
        n_sub = p.n_sub
        chunked = n_sub == 1 and int(m.opt.integrator) in ONE_CALL_PER_STEP
        step = mujoco.mj_step
        callback = self.callbacks.get(chunked)
        if callback is None:
            callback = self.callbacks[chunked] = self._callback(chunked)
        # Ctrl-C and SIGTERM are acted on when the stretch is over, never inside it: Python
        # may raise a signal's exception as the callback is entered, before its own `try`,
        # where ctypes drops it, the tick goes uncounted and MuJoCo steps on (a run cut so
        # was reported as diverged, "MuJoCo reset the simulation"). A stretch is a few
        # milliseconds to a few tens of them.
        with interrupts.held(), control_callback(callback):
            if lo == 0 and hi > 0:
                # Tick 0 on its own: MuJoCo resets a bad initial state (not finite, or past
                # mjMAXVAL) in the first step, to its reset state at t = 0, which no clock
                # tells from tick 0's; its warning does.
                if chunked:
                    self.clock[0] = d.time
                    self.go[0] = True
                    step(m, d, 1)
                else:
                    self._per_step(0, 1, step)
                if self.error[0] is None and bad_warnings(d):
                    self.bad_at_start = True
                    return 0
                lo = 1
            if self.error[0] is None and lo < hi:
                if chunked:
                    self.clock[0] = d.time
                    self.go[0] = True
                    step(m, d, hi - lo)
                else:
                    self._per_step(lo, hi, step)
        exc = self.error[0]
        if exc is not None:
            # The arm as it was when the callback raised: the steps after it held on.
            mujoco.mj_setState(m, d, self.saved, _STATE_SPEC)
            mujoco.mj_forward(m, d)
            self.error[0] = None
            if isinstance(exc, _Stop):
                return self.tick[0]
            raise exc
        # MuJoCo resets its data by itself when the state turns bad; `finish` finds the
        # tick from the recorded clock.
        if abs(d.time - hi * n_sub * p.h) > 0.5 * p.h:
            return self.tick[0]
        return hi

    def _per_step(self, lo: int, hi: int, step: Callable[..., None]) -> None:
        """Ticks lo .. hi - 1, one mj_step per physics step, the callback armed per tick."""
        m, d, p = self.arm.model, self.arm.data, self.p
        go, error = self.go, self.error
        n_sub = p.n_sub
        tau = self.tau
        _, _, qacc, torque, _, qfrc, acc_stash, torque_stash = self.views
        dof = self.dof
        for k in range(lo, hi):
            go[0] = True
            base = k * n_sub
            if tau is not None:
                qfrc[dof] = tau[base]
            step(m, d)
            if error[0] is not None:
                return
            if n_sub > 1:
                acc_stash[dof], torque_stash[dof] = qacc[dof], torque[dof]
            for j in range(base + 1, base + n_sub):
                if tau is not None:
                    qfrc[dof] = tau[j]
                step(m, d)

    def ticks_done(self) -> int:
        return self.tick[0]

    def scale_mass(self, scale: np.ndarray) -> Any:
        if self.joints > 1:
            # The payload lands on the last link.
            self.link_scales = payload_scales(self.link_scales, scale)
            self.arm.set_link_mass_scales(self.link_scales[0])
            return self.link_scales
        after = self.arm.params.scaled(float(scale[0]))
        self.arm.set_params(after)
        return after

    def finish(self, done: int, health: Any) -> int:
        rec, p = self.rec, self.p
        n = rec.ticks
        if n and np.any(np.isnan(rec.u[n - 1])):
            # The last tick's torque, which no later callback stored.
            last = (self.arm.data.qfrc_actuator if p.n_sub == 1 else self.stash[1])[self.dof]
            rec.store_u(n - 1, last)
        if self.bad_at_start:
            health.kill(True, 0, BAD_STATE_RULE)
            return 0
        t = rec.times()
        bad = np.flatnonzero(np.abs(t - np.arange(n) * p.dt) > 0.25 * p.dt)
        warned = bad_warnings(self.arm.data) > 0
        if len(bad) or (warned and health.reason[0] is None):
            k = int(bad[0]) if len(bad) else n
            health.kill(True, k, RESET_RULE if len(bad) else BAD_STATE_RULE)
            return k
        return min(done, n) if health.reason[0] is None else int(health.done[0])


class AnalyticStepper:
    """The analytic arm of eq. (30), RK4 substeps with the saturated command held."""

    def __init__(self, plant: AnalyticArm, p: Plan, arms: Arms, control: Control, rec: Any):
        self.plant, self.p, self.rec, self.control = plant, p, rec, control
        self.theta, self.omega = float(arms.theta0[0, 0]), float(arms.omega0[0, 0])
        self.acc = 0.0
        self.tick = 0

    def advance(self, lo: int, hi: int) -> int:
        plant, p = self.plant, self.p
        tau = None if p.tau is None else p.tau[:, 0].tolist()
        umax = plant.params.umax
        theta, omega, acc = self.theta, self.omega, self.acc
        h, n_sub, dt = p.h, p.n_sub, p.dt
        clip = ARRAY.clip
        u_rec = self.rec.u
        # The law runs on one arm of one hinge: (1, 1) nested tuples for a generated step,
        # (1, 1) arrays for its own.
        tuples = bool(getattr(self.rec, "tuples", False))
        row = (lambda x: ((x,),)) if tuples else (lambda x: np.full((1, 1), x))
        try:
            for k in range(lo, hi):
                v = self.control(k, k * dt, row(theta), row(omega), row(acc))
                if v is None:
                    return k
                u = float(saturate(float(v[0][0]), umax, clip))
                u_rec[k] = u
                for j in range(n_sub):
                    tq = 0.0 if tau is None else tau[k * n_sub + j]
                    if j == 0:
                        acc = plant.accel(theta, omega, u, tq)
                    theta, omega = plant.rk4(theta, omega, u, tq, h)
                self.tick = k + 1
        finally:
            self.theta, self.omega, self.acc = theta, omega, acc
        return hi

    def ticks_done(self) -> int:
        return self.tick

    def scale_mass(self, scale: np.ndarray) -> ArmParams:
        after = self.plant.params.scaled(float(scale[0]))
        self.plant.set_params(after)
        return after

    def finish(self, done: int, health: Any) -> int:
        return min(done, self.rec.ticks)


def payload_scales(link_scales: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """The link mass scales (B, n) after a payload of factor scale (B,) on the last link."""
    after = np.array(link_scales, dtype=np.float64)
    after[:, -1] = after[:, -1] * np.asarray(scale, dtype=np.float64)
    return after


def single(plant: Any, p: Plan, arms: Arms, control: Control, rec: Any) -> Engine:
    """The engine of a single-arm run on `plant`."""
    if isinstance(plant, MujocoArm):
        return MujocoSingle(plant, p, arms, control, rec)
    return AnalyticStepper(plant, p, arms, control, rec)


#: Arms a thread of the batch engine needs before it pays for itself: a thread's hand-off
#: costs about as much as stepping 128 arms (measured, afsmc, 2 cores: 30 arms 11.7 us an
#: arm-step on 1 thread against 22.7 on 2; 128 arms 6.9 against 7.1; 256 arms 6.2
#: against 4.6).
ARMS_PER_THREAD = 128


def local_cpus() -> int:
    """The cores this process may run on (its affinity: taskset, a cgroup's cpuset)."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def batch_threads(arms: int, threads: int) -> int:
    """The threads to step `arms` arms on: at most `threads` (0 for every core), and one
    per ARMS_PER_THREAD arms. The arms' results do not depend on it."""
    return max(1, min(threads or local_cpus(), arms // ARMS_PER_THREAD))


class MujocoBatch:
    """B MuJoCo arms stepped together by `mujoco.batch.Batch`, the law called between steps.

    A Python control callback makes the batch raise, so the law is called from the loop
    on (B, n) arrays, once per tick. Per-arm masses, inertias and damping go in through
    `expand` with the arithmetic of `MujocoArm.set_params`, then `set_const`.
    """

    def __init__(
        self, arm: MujocoArm, p: Plan, arms: Arms, control: Control, rec: Any, threads: int
    ):
        # Imported here: mujoco.batch builds its field tables on import.
        from mujoco.batch import Batch

        self.arm, self.p, self.arms, self.control, self.rec = arm, p, arms, control, rec
        B = self.B = len(arms)
        self.joints = n = arms.joints
        self.batch = batch = Batch(arm.model, B, nthread=batch_threads(B, threads))
        if n == 1:
            nominal = arm.nominal
            self.params: Any = arms.params(nominal, single=False)
            # As MujocoArm.set_params: the ratio of the new to the old mass.
            scale_bodies(
                batch.expand("body_mass"),
                batch.expand("body_inertia"),
                arm.moving_bodies,
                self.params.mass / nominal.mass,
            )
            batch.expand("dof_damping")[:, arm.dof] = self.params.damping
        else:
            # As MujocoArm.set_link_mass_scales: each link's bodies from the model file's.
            self.link_scales = arms.mass_scale.astype(float)
            self._set_links(self.link_scales)
            damping = batch.expand("dof_damping")
            damping[:, arm.dofs] = arm.model.dof_damping[arm.dofs] * arms.damping_scale
        batch.set_const()
        batch.reset(stage=mujoco.mjtStage.mjSTAGE_NONE.value)
        self.adrs, self.dofs = arm.qpos_adrs, arm.dofs
        self.qpos_all, self.qvel_all = qpos_all, qvel_all = batch.bind("qpos"), batch.bind("qvel")
        qpos_all[:, self.adrs] = arms.theta0
        qvel_all[:, self.dofs] = arms.omega0
        batch.bind("ctrl")[:] = 0.0
        batch.bind("qfrc_applied")[:] = 0.0
        batch.forward()
        # The live arrays, read and written at the hinges' columns (B, n) at each tick.
        self.qfrc_all = batch.bind("qfrc_applied")
        self.ctrl_all = batch.bind("ctrl")
        self.qacc_all = batch.bind("qacc")
        self.torque_all = batch.bind("qfrc_actuator")
        self.aids = arm.actuator_ids
        self.inv_gears = 1.0 / arm.gears
        self.clock = batch.bind("time")
        self.warn = batch.warning[:, BAD_WARNINGS, 1]
        self.acc = self.qacc_all[:, self.dofs]
        self.tick = 0
        self.health: Any = None

    def _set_links(self, scales: np.ndarray) -> None:
        b, arm = self.batch, self.arm
        mass, inertia = b.expand("body_mass"), b.expand("body_inertia")
        mass[:] = arm.file_body_mass
        inertia[:] = arm.file_body_inertia
        scale_links(mass, inertia, arm.link_bodies, scales)

    def advance(self, lo: int, hi: int) -> int:
        from mujoco.batch import SimulationError

        p, B, rec = self.p, self.B, self.rec
        health = self.health
        n_sub, h = p.n_sub, p.h
        inv_gears = self.inv_gears
        adrs, dofs, aids = self.adrs, self.dofs, self.aids
        qpos_all, qvel_all, ctrl_all = self.qpos_all, self.qvel_all, self.ctrl_all
        qfrc_all, qacc_all, torque_all = self.qfrc_all, self.qacc_all, self.torque_all
        clock = self.clock
        u_rec = rec.arrays["u"]
        qfrc_spec = int(mujoco.mjtState.mjSTATE_QFRC_APPLIED)
        nv = self.arm.model.nv
        ctl = np.zeros((B, n_sub, nv)) if n_sub > 1 else None
        tau = p.tau
        if tau is not None and tau.ndim == 2:
            tau = tau[:, :, None]  # one hinge: (steps, B, 1)
        with np.errstate(all="ignore"):
            for k in range(lo, hi):
                ids = None if not health.any_dead else np.flatnonzero(health.alive)
                ref = 0 if ids is None else int(ids[0])
                # Copies (fancy indexing), not views: a law may keep its inputs.
                v = self.control(
                    k, float(clock[ref]), qpos_all[:, adrs], qvel_all[:, dofs], self.acc
                )
                if v is None:
                    return k
                ctrl_all[:, aids] = v * inv_gears
                ids = None if not health.any_dead else np.flatnonzero(health.alive).astype(np.int32)
                base = k * n_sub
                try:
                    if ctl is None:
                        if tau is not None:
                            qfrc_all[:, dofs] = tau[base]
                        self.batch.step(ids)
                        self.acc = qacc_all[:, dofs]
                        u_rec[k] = torque_all[:, dofs]
                    else:
                        if tau is not None:
                            ctl[:, :, dofs] = tau[base : base + n_sub].transpose(1, 0, 2)
                        c = ctl if ids is None else ctl[ids]
                        out = self.batch.rollout(
                            n_sub,
                            control=c,
                            control_spec=qfrc_spec,
                            record=("qacc", "qfrc_actuator"),
                            ids=ids,
                        )
                        rows = slice(None) if ids is None else ids
                        self.acc = self.acc.copy()
                        self.acc[rows] = out["qacc"][:, 0][:, dofs]
                        u_rec[k, rows] = out["qfrc_actuator"][:, 0][:, dofs]
                except SimulationError as exc:
                    health.kill(np.isin(np.arange(B), exc.ids), k, f"MuJoCo error: {exc}")
                self.tick = k + 1
                # MuJoCo resets a simulation whose state turns bad, with a warning: the
                # reset shows as a warning or as a clock that no longer matches the ticks.
                late = np.abs(clock - (base + n_sub) * h) > 0.5 * h
                if late.any() and (late & health.alive).any():
                    health.kill(late, k, RESET_RULE)
                if self.warn.any():
                    flagged = self.warn.any(axis=1)
                    if (flagged & health.alive).any():
                        health.kill(flagged, k, BAD_STATE_RULE)
                if health.any_dead:
                    if not health.alive.any():
                        return k + 1
                    ctrl_all[~health.alive] = 0.0
        return hi

    def ticks_done(self) -> int:
        return self.tick

    def scale_mass(self, scale: np.ndarray) -> Any:
        if self.joints > 1:
            # The payload lands on the last link.
            self.link_scales = payload_scales(self.link_scales, scale)
            self._set_links(self.link_scales)
            self.batch.set_const()
            return self.link_scales
        after = self.params.scaled(scale.astype(float))
        b = self.batch
        # As MujocoArm.set_params: the ratio of the new mass to the current one.
        scale_bodies(
            b.expand("body_mass"),
            b.expand("body_inertia"),
            self.arm.moving_bodies,
            after.mass / self.params.mass,
        )
        b.set_const()
        self.params = after
        return after

    def finish(self, done: int, health: Any) -> int:
        return done


def batch(
    scenario: Scenario,
    p: Plan,
    arms: Arms,
    control: Control,
    rec: Any,
    threads: int,
    health: Any,
) -> MujocoBatch:
    """The engine of a batch of MuJoCo arms of the scenario's model file.

    Raises:
        OptionError: the scenario's plant is not the MuJoCo arm.
    """
    if scenario.plant.kind != "mujoco":
        raise OptionError(
            f"a batch steps the MuJoCo arm with mujoco.batch; the scenario's plant is "
            f'{scenario.plant.kind!r} (set [plant] kind = "mujoco")'
        )
    arm = make_plant(scenario.replace(plant={"mass_scale": 1.0, "damping_scale": 1.0}))
    assert isinstance(arm, MujocoArm)
    engine = MujocoBatch(arm, p, arms, control, rec, threads)
    engine.health = health
    return engine
