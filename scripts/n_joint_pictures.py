"""Pictures of the n-joint arms: a GIF of the two-link arm and a recording of the seven-link arm.

Until `simulate` runs an n-joint scenario, the runs drawn here come from a plain PD with
gravity compensation stepped in MuJoCo (`pd_run`): each joint tracks its own sine, with
tau = qfrc_bias + kp (q_d - q) - kd q_dot, each motor's ctrl clipped to its ctrlrange.
It is a picture of the outputs, not a result of the project's laws.

    MUJOCO_GL=egl .venv/bin/python scripts/n_joint_pictures.py [--out docs/figures]

writes two_link.gif (the two-link arm, 12 fps) and seven_link.rrd (the seven-link arm's
recording). The README's pictures of the seven-link arm are then taken under Xvfb:

    xvfb-run -a -s "-screen 0 1500x1020x24" env MUJOCO_GL=glfw .venv/bin/python \
        scripts/n_joint_pictures.py --mujoco-viewer docs/figures/seven_link_mujoco_viewer.png
    xvfb-run -a -s "-screen 0 1600x1000x24" .venv/bin/rerun seven_link.rrd \
        --window-size 1600x1000 --screenshot-to shot.png
    .venv/bin/python scripts/n_joint_pictures.py --shrink shot.png docs/figures/seven_link_rerun.png

(the last halves the viewer's HiDPI screenshot and gives it a 256-colour palette).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import mujoco
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from arm_control.closed_loop.trace import Trace  # noqa: E402
from arm_control.outputs import bodies  # noqa: E402


@dataclasses.dataclass(frozen=True)
class PdRun:
    """A PD run's per-tick arrays, one column per hinge (dof order).

    Attributes:
        joints: the hinges' names.
        umax: each joint's torque limit (N m), shape (n,).
        t: times (s), shape (T,); the others (T, n): theta, omega, theta_d (rad, rad/s),
            v (the torque asked, N m), u (applied, N m).
    """

    joints: tuple[str, ...]
    umax: np.ndarray
    t: np.ndarray
    theta: np.ndarray
    omega: np.ndarray
    theta_d: np.ndarray
    v: np.ndarray
    u: np.ndarray


def pd_run(
    model: mujoco.MjModel,
    duration: float,
    control_dt: float = 0.01,
    amplitude: float = 0.6,
    seed: int = 0,
    kp: float = 60.0,
    kd: float = 12.0,
) -> PdRun:
    """Each hinge tracks q_d = amplitude sin(w t + phase) (random w in 0.5..1.5 rad/s and
    phase), inside its range if it has one, under a PD with gravity compensation (gains
    per unit of the joint's mass-matrix diagonal), in MuJoCo at the model's timestep."""
    rng = np.random.default_rng(seed)
    ids = bodies.hinges(model)
    n = len(ids)
    adrs, dofs = model.jnt_qposadr[ids], model.jnt_dofadr[ids]
    motor = {int(model.actuator_trnid[a, 0]): a for a in range(model.nu)}
    acts = np.array([motor[int(j)] for j in ids])
    gears = model.actuator_gear[acts, 0]
    ctrl_hi = np.where(model.actuator_ctrllimited[acts], model.actuator_ctrlrange[acts, 1], np.inf)
    umax = np.abs(ctrl_hi * gears)
    w = rng.uniform(0.5, 1.5, n)
    phase = rng.uniform(0, 2 * np.pi, n)
    lo = np.where(model.jnt_limited[ids], model.jnt_range[ids, 0], -np.inf)
    hi = np.where(model.jnt_limited[ids], model.jnt_range[ids, 1], np.inf)
    data = mujoco.MjData(model)
    substeps = max(1, round(control_dt / model.opt.timestep))
    ticks = int(round(duration / control_dt)) + 1
    out = {k: np.zeros((ticks, n)) for k in ("theta", "omega", "theta_d", "v", "u")}
    m_full = np.zeros((model.nv, model.nv))
    data.qpos[adrs] = np.clip(amplitude * np.sin(phase), lo, hi)  # on the reference at t = 0
    for k in range(ticks):
        t = k * control_dt
        mujoco.mj_forward(model, data)
        q, qd = data.qpos[adrs].copy(), data.qvel[dofs].copy()
        target = np.clip(amplitude * np.sin(w * t + phase), lo, hi)
        mujoco.mj_fullM(model, data, m_full)
        scale = np.diag(m_full)[dofs]
        v = data.qfrc_bias[dofs] + scale * (kp * (target - q) - kd * qd)
        u = np.clip(v, -umax, umax)
        data.ctrl[acts] = u / gears
        for name, value in zip(out, (q, qd, target, v, u), strict=True):
            out[name][k] = value
        for _ in range(substeps):
            mujoco.mj_step(model, data)
    return PdRun(
        joints=tuple(mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, int(j)) for j in ids),
        umax=umax,
        t=np.arange(ticks) * control_dt,
        **out,
    )


class NJointTrace(Trace):
    """A Trace of (T, n) channels, as the n-joint loop will give: the shape check of
    today's (T,) Trace is left out, and the scenario is a stand-in naming the model."""

    def __post_init__(self) -> None:
        pass


def as_trace(run: PdRun, model_path: str | os.PathLike[str], name: str, **kw: Any) -> Trace:
    """The run as a trace of controller "pd" on a stand-in scenario of that name."""
    t = run.t
    dt = float(t[1] - t[0]) if len(t) > 1 else 0.01
    scenario = SimpleNamespace(
        name=name,
        model_path=Path(model_path),
        run=SimpleNamespace(duration=float(t[-1]) if len(t) else 0.0, control_dt=dt),
    )
    error = run.theta - run.theta_d
    nan = np.full_like(run.theta, np.nan)
    fields: dict[str, Any] = dict(
        controller="pd", scenario=scenario, umax=run.umax, status="ok", t_diverged=None,
        reason=None, steps=len(t), wall_s=0.0, t=t, theta=run.theta, omega=run.omega,
        theta_d=run.theta_d, error=error, v=run.v, u=run.u, s=10.0 * error + run.omega,
        v_fa=nan, f_hat=nan, g_hat=nan, tau_dist=np.zeros_like(run.theta),
    )  # fmt: skip
    fields.update(kw)
    return NJointTrace(**fields)


def viewer_screenshot(path: Path, model_path: Path, screen: tuple[int, int]) -> Path:
    """A screenshot of MuJoCo's own viewer on the arm at the tick of a PD run where it is
    farthest from its reference, with the reference ghost (as `simulate --viewer` draws
    it). Needs a display (run under xvfb-run); the viewer's window is 2/3 of the screen."""
    import threading
    import time

    import mujoco.viewer
    from PIL import ImageGrab

    from arm_control.outputs import video, viewer

    viewer.check_display()
    model = mujoco.MjModel.from_xml_path(str(model_path))
    run = pd_run(model, duration=3.0, amplitude=0.9, seed=7)
    k = int(np.argmax(np.max(np.abs(run.theta - run.theta_d), axis=1)))
    adrs = model.jnt_qposadr[bodies.hinges(model)]
    data, ghost = mujoco.MjData(model), mujoco.MjData(model)
    data.qpos[adrs], ghost.qpos[adrs] = run.theta[k], run.theta_d[k]
    mujoco.mj_forward(model, data)
    mujoco.mj_kinematics(model, ghost)
    before = set(threading.enumerate())
    handle = mujoco.viewer.launch_passive(model, data, show_left_ui=False, show_right_ui=False)
    drawing = set(threading.enumerate()) - before
    try:
        with handle.lock():
            handle.cam.lookat[:] = (0.0, 0.0, 0.55)
            handle.cam.distance, handle.cam.azimuth, handle.cam.elevation = 2.7, 125.0, -18.0
            video.add_ghost(model, ghost, handle.user_scn)
        for _ in range(20):
            handle.sync()
            time.sleep(0.1)
        shot = ImageGrab.grab(xdisplay=os.environ["DISPLAY"])
    finally:
        handle.close()
        for thread in drawing:
            thread.join(timeout=5.0)
    window = (0, 0, round(screen[0] * 2 / 3), round(screen[1] * 2 / 3))
    shot.crop(window).save(path)
    return path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "figures")
    parser.add_argument("--rrd", type=Path, default=Path("seven_link.rrd"))
    parser.add_argument(
        "--mujoco-viewer",
        type=Path,
        help="only take the MuJoCo viewer's screenshot of the seven-link arm, to this PNG "
        "(under xvfb-run -a -s '-screen 0 1500x1020x24' env MUJOCO_GL=glfw)",
    )
    parser.add_argument(
        "--shrink", nargs=2, type=Path, metavar=("IN", "OUT"),
        help="only write IN at 1600 x 1000 pixels, 256 colours, to OUT",
    )  # fmt: skip
    args = parser.parse_args(argv)
    if args.shrink:
        from PIL import Image

        src, dst = args.shrink
        Image.open(src).convert("RGB").resize((1600, 1000), Image.Resampling.LANCZOS).quantize(
            256
        ).save(dst, optimize=True)
        print(dst)
        return 0
    if args.mujoco_viewer:
        shot = viewer_screenshot(args.mujoco_viewer, ROOT / "models" / "seven_link_scene.xml",
                                 (1500, 1020))  # fmt: skip
        print(shot)
        return 0
    os.environ.setdefault("MUJOCO_GL", "egl")
    from arm_control.outputs import recording, video

    args.out.mkdir(parents=True, exist_ok=True)
    two = ROOT / "models" / "two_link_scene.xml"
    # 6 s at 12 fps and 320 x 240: a few hundred kB.
    model = mujoco.MjModel.from_xml_path(str(two))
    run = pd_run(model, duration=6.0, amplitude=0.8, seed=2)
    info = video.render_gif(
        args.out / "two_link.gif", model, run.t, run.theta, run.theta_d, run.u,
        umax=run.umax, title="pd on the two-link arm", fps=12, size=(320, 240), t0=0.0, t1=6.0,
    )  # fmt: skip
    print(f"{info.path}: {info.frames} frames, {info.bytes / 1e3:.0f} kB")
    seven = ROOT / "models" / "seven_link_scene.xml"
    run7 = pd_run(mujoco.MjModel.from_xml_path(str(seven)), duration=8.0, amplitude=0.7, seed=7)
    path = recording.write_rrd(args.rrd, [as_trace(run7, seven, "seven_link")])
    print(f"{path}: {path.stat().st_size / 1e3:.0f} kB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
