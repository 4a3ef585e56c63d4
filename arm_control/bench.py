"""Every speed figure of the project, measured in one run on one machine (`arm-control bench`).

Each figure is the median of at least five repeats after a warm-up, so that the ratios hold
on a noisy machine; a pair of figures whose ratio is reported (the loop and MuJoCo's raw
step) is timed in alternation. Every timing of the project is made here.
"""

from __future__ import annotations

import copy
import dataclasses
import os
import platform
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from arm_control import checks
from arm_control.closed_loop.core import simulate
from arm_control.closed_loop.engines import control_callback, local_cpus
from arm_control.control import specialise
from arm_control.control.afsmc import AFSMC
from arm_control.control.law import Law
from arm_control.control.ops import ARRAY
from arm_control.errors import OptionError
from arm_control.experiments import factory
from arm_control.plant.mujoco_arm import MujocoArm, scale_bodies
from arm_control.resources import SHIPPED_WEIGHTS
from arm_control.scenario import spec as scenario_mod
from arm_control.scenario.arm import make_plant
from arm_control.scenario.spec import Scenario


def median_time(fn: Callable[[], Any], repeats: int, warmup: int = 1) -> float:
    """The median wall time of `fn()`, s, over `repeats` calls after `warmup` calls."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def _raw_stepper(sc: Scenario, steps: int) -> Callable[[], None]:
    """A plain Python loop that sets ctrl and calls mj_step on the scenario's model."""
    arm = MujocoArm(sc.model_path, umax=sc.plant.umax, timestep=sc.plant.timestep)
    m, d = arm.model, arm.data
    step = mujoco.mj_step
    ctrl = d.ctrl

    if arm.n_joints > 1:
        inv = 1.0 / arm.gears
        aids = arm.actuator_ids

        def run_joints() -> None:
            # Every motor's ctrl set at every step by one numpy assignment, as the loop
            # sets them.
            mujoco.mj_resetData(m, d)
            for k in range(steps):
                ctrl[aids] = (5.0 + 1e-4 * k) * inv
                step(m, d)

        return run_joints

    def run() -> None:
        mujoco.mj_resetData(m, d)
        for k in range(steps):
            ctrl[0] = 5.0 + 1e-4 * k
            step(m, d)

    return run


def loop_and_raw(sc: Scenario, repeats: int, controller: str = "afsmc") -> dict[str, float]:
    """The full `simulate` path (models, law, loop and .rrd) against raw mj_step, alternated.

    Each repeat times a raw mj_step loop of the same length right before the full path, so
    that their ratio holds even when the machine's speed drifts between repeats.

    Returns:
        mj_step_us, loop_us_per_step, loop_overhead_ratio (the median of the per-repeat
        ratios) and realtime_factor.
    """
    from arm_control.outputs import recording

    steps = sc.ticks * sc.steps_per_tick
    raw = _raw_stepper(sc, steps)
    with tempfile.TemporaryDirectory() as tmp:
        rrd = Path(tmp) / "bench.rrd"

        def full() -> None:
            models = factory.Models.load(sc, [controller])
            law = factory.build(controller, sc, models)
            trace = simulate(sc, law, plant=make_plant(sc))
            recording.write_rrd(rrd, trace)

        raw()
        full()
        raws, fulls = [], []
        for _ in range(repeats):
            raws.append(median_time(raw, 1, warmup=0))
            fulls.append(median_time(full, 1, warmup=0))
    ratios = [f / r for f, r in zip(fulls, raws, strict=True)]
    wall = statistics.median(fulls)
    return {
        "mj_step_us": statistics.median(raws) / steps * 1e6,
        "loop_us_per_step": wall / steps * 1e6,
        "loop_overhead_ratio": statistics.median(ratios),
        "realtime_factor": sc.run.duration / wall,
    }


class _Hold(Law):
    """A trivial law: the adapter and the loop around a law that costs nothing (a
    generated step, as the project's laws run)."""

    name = "hold"
    specialise = True

    def step(self, theta: Any, omega: Any, acc: Any, xd: Any, xd_dot: Any, xd_ddot: Any) -> Any:
        return theta * 0.0 + 5.0


class _Taping(Law):
    """A law's inputs taped tick by tick while the law runs (to replay it alone)."""

    def __init__(self, inner: Law):
        self.inner, self.name = inner, inner.name
        self.tape: list[tuple[Any, ...]] = []

    def reset(self, n: Any, dt: float, ops: Any = ARRAY) -> None:
        super().reset(n, dt, ops)
        self.inner.reset(n, dt, ops)
        self.tape = []

    def step(self, theta: Any, omega: Any, acc: Any, xd: Any, xd_dot: Any, xd_ddot: Any) -> Any:
        self.tape.append((theta, omega, acc, xd, xd_dot, xd_ddot))
        v = self.inner.step(theta, omega, acc, xd, xd_dot, xd_ddot)
        self.s, self.v_fa = self.inner.s, self.inner.v_fa
        self.f_hat, self.g_hat = self.inner.f_hat, self.inner.g_hat
        return v


#: The parts of `breakdown`, in the order of the loop.
BREAKDOWN_PARTS = ("mj_step", "stepping", "callback", "adapter", "law", "setup", "recording")


def breakdown(sc: Scenario, repeats: int, controller: str = "afsmc") -> dict[str, float]:
    """Where the full `simulate` path's time goes, us per physics step, parts alternated.

    Each repeat times every part once, in turn; each figure is the median over the repeats:

    - mj_step: a raw Python loop of `mj_step` (as `loop_and_raw`);
    - stepping: the same steps as one `mj_step(m, d, nstep)` per 1% of the run, as the loop
      takes them, less mj_step (negative: the steps run without Python in between);
    - callback: those steps with an empty C-pointer (ctypes) control callback installed,
      as the loop installs its own, less the steps without it;
    - adapter: `simulate` of a law that returns a constant (the callback's body, the loop's
      rules, the record and the trace), less the steps with the empty callback;
    - law: the law alone, replayed on the inputs it saw in a run as the loop hands them
      (its reset and the generation of its step included), per physics step;
    - setup: loading the models, building the law and the plant;
    - recording: writing the run's .rrd.

    Returns:
        The parts (keys of BREAKDOWN_PARTS), their sum `parts`, the full path `total`
        (timed in the same repeats) and `unexplained` = total - parts, us per physics step.
    """
    import ctypes

    from arm_control.outputs import recording

    steps = sc.ticks * sc.steps_per_tick
    raw = _raw_stepper(sc, steps)
    arm = MujocoArm(sc.model_path, umax=sc.plant.umax, timestep=sc.plant.timestep)
    m, d = arm.model, arm.data
    stretch = max(1, steps // 100)
    empty = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)(lambda m, d: None)

    def stepping(callback: Any = None) -> None:
        mujoco.mj_resetData(m, d)
        step = mujoco.mj_step
        with control_callback(callback):
            for lo in range(0, steps, stretch):
                step(m, d, min(stretch, steps - lo))

    plant = make_plant(sc)
    models = factory.Models.load(sc, [controller])
    taping = _Taping(factory.build(controller, sc, models))
    trace = simulate(sc, taping, plant=plant)
    tape = taping.tape
    law = factory.build(controller, sc, models)
    # The inputs as the loop hands them to a generated step: (1, n) nested tuples.
    rows = [tuple(_nested(a) for a in args) for args in tape]
    shape = (1, sc.arm.n_joints)

    def adapter() -> None:
        simulate(sc, _Hold(), plant=plant)

    def law_alone() -> None:
        law.reset(shape, sc.run.control_dt, ARRAY)
        specialise.install(law, (shape,) * 6)
        for args in rows:
            law.step(*args)
        specialise.settle(law)

    def setup() -> None:
        mm = factory.Models.load(sc, [controller])
        factory.build(controller, sc, mm)
        make_plant(sc)

    with tempfile.TemporaryDirectory() as tmp:
        rrd = Path(tmp) / "bench.rrd"

        def record() -> None:
            recording.write_rrd(rrd, trace)

        def full() -> None:
            mm = factory.Models.load(sc, [controller])
            law = factory.build(controller, sc, mm)
            recording.write_rrd(rrd, simulate(sc, law, plant=make_plant(sc)))

        parts: dict[str, Callable[[], None]] = {
            "raw": raw,
            "stepping": stepping,
            "empty": lambda: stepping(empty),
            "hold": adapter,
            "law": law_alone,
            "setup": setup,
            "recording": record,
            "total": full,
        }
        times: dict[str, list[float]] = {k: [] for k in parts}
        for fn in parts.values():
            fn()
        for _ in range(repeats):
            for key, fn in parts.items():
                times[key].append(median_time(fn, 1, warmup=0))
    med = {k: statistics.median(v) / steps * 1e6 for k, v in times.items()}
    out = {
        "mj_step": med["raw"],
        "stepping": med["stepping"] - med["raw"],
        "callback": med["empty"] - med["stepping"],
        "adapter": med["hold"] - med["empty"],
        "law": med["law"],
        "setup": med["setup"],
        "recording": med["recording"],
    }
    out["parts"] = sum(out[k] for k in BREAKDOWN_PARTS)
    out["total"] = med["total"]
    out["unexplained"] = out["total"] - out["parts"]
    return out


def _rollout_models(sc: Scenario, arms: Any) -> tuple[list[mujoco.MjModel], np.ndarray, float]:
    """Each arm's own MjModel (its mass, inertia and damping, set as the batch sets them)
    and initial state (mjSTATE_FULLPHYSICS rows), and the joint torque per unit of ctrl."""
    arm = make_plant(sc.replace(plant={"mass_scale": 1.0, "damping_scale": 1.0}))
    assert isinstance(arm, MujocoArm)
    params = arms.params(arm.nominal, single=False)
    spec = int(mujoco.mjtState.mjSTATE_FULLPHYSICS)
    d = mujoco.MjData(arm.model)
    state = np.zeros((len(arms), mujoco.mj_stateSize(arm.model, spec)))
    models = []
    for b in range(len(arms)):
        m = copy.copy(arm.model)
        ratio = float(params.mass[b] / arm.nominal.mass)
        scale_bodies(m.body_mass, m.body_inertia, arm.moving_bodies, ratio)
        m.dof_damping[arm.dof] = float(params.damping[b])
        mujoco.mj_setConst(m, mujoco.MjData(m))
        models.append(m)
        mujoco.mj_resetData(m, d)
        d.qpos[arm.qpos_adr] = float(arms.theta0[b, 0])
        d.qvel[arm.dof] = float(arms.omega0[b, 0])
        mujoco.mj_getState(m, d, state[b], spec)
    return models, state, arm.gear


def sweep_and_floor(
    sc: Scenario, repeats: int, arms: int = 0, duration: float = 2.0, threads: int = 0
) -> dict[str, float]:
    """The batched afsmc sweep against `mujoco.rollout`'s open-loop floor, alternated.

    Each repeat runs one chunk of the sweep (`experiments.sweep.run_chunk`: `arms` episodes
    of `duration` s, afsmc, a seed per repeat) and then `mujoco.rollout.rollout` on the same
    arms: each arm's own model (its mass, inertia and damping) and initial state, a fixed
    control sequence (the ramp of `_raw_stepper`) for the same number of physics steps, on
    the same number of threads. Both are timed over their stepping only (the sweep's
    stepping loop, rollout's call) and divided by arms x physics steps.

    Args:
        arms: arms in the chunk, 0 for a sweep's default chunk (`sweep.DEFAULT_CHUNK`).
        threads: threads for both, 0 for every core this process may run on.

    Returns:
        sweep_us_per_arm_step and rollout_us_per_arm_step (medians over the repeats),
        sweep_over_rollout_floor, the median of the per-repeat ratios, and sweep_arms.
    """
    from mujoco import rollout

    from arm_control.experiments.sweep import DEFAULT_CHUNK, SweepSpec, load_models, run_chunk

    arms = arms or DEFAULT_CHUNK

    n_thread = threads or local_cpus()
    sc = sc.replace(run={"duration": duration})
    steps = sc.ticks * sc.steps_per_tick
    first = SweepSpec(sc, ("afsmc",), n=arms, seed=0, chunk=arms)
    models = load_models(first)
    sweeps, floors = [], []
    for k in range(repeats + 1):
        spec = SweepSpec(sc, ("afsmc",), n=arms, seed=k, chunk=arms)
        r = run_chunk(spec, 0, "afsmc", models=models, threads=n_thread)
        ms, state, gear = _rollout_models(sc, spec.episodes().subset(spec.rows(0)).arms(sc))
        datas = [mujoco.MjData(ms[0]) for _ in range(n_thread)]
        ramp = (5.0 + 1e-4 * np.arange(steps)) / gear
        ctrl = np.ascontiguousarray(np.broadcast_to(ramp[None, :, None], (arms, steps, 1)))
        start = time.perf_counter()
        rollout.rollout(ms, datas, state, ctrl)
        floor = time.perf_counter() - start
        if k == 0:
            continue  # the warm-up
        sweeps.append(r.wall_s / r.arm_steps * 1e6)
        floors.append(floor / (arms * steps) * 1e6)
    ratios = [s / f for s, f in zip(sweeps, floors, strict=True)]
    return {
        "sweep_us_per_arm_step": statistics.median(sweeps),
        "rollout_us_per_arm_step": statistics.median(floors),
        "sweep_over_rollout_floor": statistics.median(ratios),
        "sweep_threads": float(n_thread),
        "sweep_arms": float(arms),
    }


class TorchEstimator:
    """The identified network evaluated by torch at every call: what the loop avoids."""

    def __init__(self, network: Any):
        self.network = network

    def fg(self, theta: Any, omega: Any, o: Any) -> tuple[Any, Any]:
        p = self.network.predict(np.ravel(theta), np.ravel(omega), 0.0)
        return np.full((1, 1), p["f_hat"][0]), np.full((1, 1), p["g_hat"][0])

    def phi(self, theta: Any, omega: Any, v: Any, o: Any) -> Any:
        phi = self.network.predict(np.ravel(theta), np.ravel(omega), np.ravel(v))["phi_hat"][0]
        return np.full((1, 1), phi)


def _nested(a: Any) -> Any:
    """One arm's (1, n) numbers as the nested tuples of floats a generated step takes."""
    return tuple(map(tuple, np.asarray(a, dtype=np.float64).reshape(1, -1).tolist()))


def controller_step_us(sc: Scenario, repeats: int, calls: int = 2000) -> dict[str, float]:
    """One call of the afsmc law on one hinge: the generated step the loop runs, the law's
    own step on (1, 1) arrays, and torch."""
    from arm_control.identification import weights

    net = weights.load(SHIPPED_WEIGHTS, sc)
    rng = np.random.default_rng(0)
    th, om = rng.uniform(-1, 1, calls), rng.uniform(-2, 2, calls)
    acc, xd = rng.uniform(-5, 5, calls), rng.uniform(-1, 1, calls)
    arrays = [
        tuple(np.full((1, 1), x) for x in (th[k], om[k], acc[k], xd[k], 0.5, -0.2))
        for k in range(calls)
    ]
    nested = [tuple(_nested(a) for a in args) for args in arrays]
    out = {}
    for key, est, generated, n in (
        ("controller_step_us", net.estimator(), True, calls),
        ("controller_step_us_numpy_b1", net.estimator(), False, calls),
        ("controller_step_us_torch", TorchEstimator(net), False, calls // 10),
    ):
        law = AFSMC(sc.controller.afsmc, est)
        args = nested[:n] if generated else arrays[:n]

        def run(law: AFSMC = law, args: list[Any] = args, generated: bool = generated) -> None:
            law.reset((1, 1), sc.run.control_dt, ARRAY)
            if generated:
                specialise.install(law, ((1, 1),) * 6)
            # Looked up per call, as the loop does: the generated step replaces itself as
            # it grows (`control.specialise`).
            for a in args:
                law.step(*a)
            specialise.settle(law)

        out[key] = median_time(run, repeats) / n * 1e6
    return out


def de_generation(sc: Scenario, repeats: int) -> dict[str, float]:
    """One generation of our DE and of scipy's on the default identification objective."""
    t = time_generation(sc, repeats=repeats)
    return {
        "de_generation_ms": t["ours_ms"],
        "scipy_de_generation_ms": t["scipy_ms"],
        "de_speedup_vs_scipy": t["scipy_ms"] / t["ours_ms"],
    }


def time_generation(
    scenario: Scenario | None = None,
    *,
    mode: str = "hybrid",
    population: int | None = None,
    generations: int = 20,
    repeats: int = 1,
    seed: int = 0,
) -> dict[str, float]:
    """Seconds per DE generation: ours against scipy's DE on the same objective.

    Both run DE/rand/1/bin with the default identification's F, C and population from
    the same initial population, on the same batched objective (scipy's vectorized call
    receives (D, S) and is handed the transpose). A repeat runs `generations` generations
    of each; its cost per generation is the mean over them (the initial population not
    counted), and the figure is the median over the repeats. Torch uses the
    identification's thread count.

    Args:
        scenario: the scenario; the shipped default if None.
        mode: "hybrid" or "faithful".
        population: NP; the identification's default if None.
        generations: generations per repeat, >= 2.
        repeats: repeats, >= 1.
        seed: seeds the data and the initial population.

    Returns:
        ours_s and scipy_s (seconds per generation), the same as ours_ms and scipy_ms,
        and the population, dimension and training samples of the objective.

    Raises:
        OptionError: generations < 2 or repeats < 1.
    """
    from scipy.optimize import differential_evolution as scipy_de

    from arm_control.identification import de, excitation
    from arm_control.identification.fit import IdentifyOptions, Objective, bounds, torch_threads
    from arm_control.identification.network import Normalisation

    checks.integer(generations, "time_generation's generations", minimum=2, error=OptionError)
    checks.integer(repeats, "time_generation's repeats", minimum=1, error=OptionError)
    sc = scenario if scenario is not None else scenario_mod.load(None)
    opts = IdentifyOptions(mode=mode, seed=seed, generations=generations)
    if population is not None:
        opts = dataclasses.replace(opts, population=population)
    data = excitation.collect(sc, opts.excitation_options())
    tr = data.train
    norm = Normalisation.from_data(tr.theta, tr.omega, tr.v, tr.acc)
    lo, hi = bounds(mode, opts.arch)
    init = lo + (hi - lo) * np.random.default_rng(seed).random((opts.population, lo.size))
    ours_s: list[float] = []
    scipy_s: list[float] = []
    stamps: list[float] = []
    with torch_threads(opts.threads):
        objective = Objective(tr, opts.arch, norm, mode, opts.ridge)
        objective(init)  # warm up
        for k in range(repeats):
            ours = de.differential_evolution(
                objective,
                (lo, hi),
                population=opts.population,
                F=opts.F,
                C=opts.C,
                generations=generations,
                seed=seed + k,
                init=init,
            )
            ours_s.append((ours.trace[-1].wall_s - ours.trace[0].wall_s) / generations)
            # scipy calls back after each generation: the gaps are the generations' costs.
            stamps.clear()
            scipy_de(
                lambda X: objective(X.T),
                list(zip(lo, hi, strict=True)),
                strategy="rand1bin",
                maxiter=generations,
                tol=0.0,
                atol=0.0,
                mutation=opts.F,
                recombination=opts.C,
                rng=seed + k,
                polish=False,
                init=init,
                vectorized=True,
                updating="deferred",
                callback=lambda *a, **kw: stamps.append(time.perf_counter()),
            )
            scipy_s.append((stamps[-1] - stamps[0]) / (len(stamps) - 1))
    ours_med, scipy_med = float(np.median(ours_s)), float(np.median(scipy_s))
    return {
        "ours_s": ours_med,
        "scipy_s": scipy_med,
        "ours_ms": 1e3 * ours_med,
        "scipy_ms": 1e3 * scipy_med,
        "population": float(opts.population),
        "dimension": float(lo.size),
        "samples": float(len(tr)),
    }


#: The n-hinge arms of the bench (the single hinge is the default scenario's): the model,
#: and the laws timed on it.
JOINT_MODELS = {2: "two_link_scene.xml", 7: "seven_link_scene.xml"}
JOINT_LAWS = ("pd", "smc")


def _joint_arms(n: int, B: int, seed: int) -> Any:
    """B arms of n hinges nobody tuned: per-link masses x U[0.8, 1.2], damping x U[0.7,
    1.3], initial angles U[-0.2, 0.2] rad."""
    from arm_control.closed_loop.arms import Arms

    rng = np.random.default_rng(seed)
    return Arms(
        mass_scale=rng.uniform(0.8, 1.2, (B, n)),
        damping_scale=rng.uniform(0.7, 1.3, (B, n)),
        theta0=rng.uniform(-0.2, 0.2, (B, n)),
        omega0=np.zeros((B, n)),
        disturbances=((scenario_mod.DisturbanceSpec(),),) * B,
        noise_seeds=np.arange(B),
    )


def joints_figures(
    n: int, repeats: int, *, duration: float = 2.0, arms: int = 256, threads: int = 0
) -> dict[str, Any]:
    """The loop and batch figures of an n-hinge arm against its own model's floors.

    - loop_overhead_ratio[law]: `simulate` of the law (its law on (1, n) arrays in MuJoCo's
      control callback; no recording) over a raw Python loop of `mj_step` on the same
      model that sets every motor's ctrl, alternated per repeat, the median of the ratios;
    - sweep_over_rollout_floor[law]: `run_batch` of `arms` arms (their own link masses and
      damping, `_joint_arms`) over `mujoco.rollout` of the same arms' models, open loop,
      as many physics steps and threads, per arm-step, the median of the ratios.
    """
    from mujoco import rollout

    from arm_control.closed_loop.core import run_batch
    from arm_control.control.estimators import RigidBodyEstimator

    sc = scenario_mod.load().replace(
        plant={"model": JOINT_MODELS[n], "umax": None}, run={"duration": duration}
    )
    steps = sc.ticks * sc.steps_per_tick
    raw = _raw_stepper(sc, steps)
    models = factory.Models.load(sc, list(JOINT_LAWS))
    n_thread = threads or local_cpus()
    batch_arms = _joint_arms(n, arms, seed=0)
    arm = make_plant(sc)
    assert isinstance(arm, MujocoArm)
    # Each arm's own model for the floor, as the batch sets it (the rigid-body estimator's
    # copies are made with the plant's arithmetic).
    own = RigidBodyEstimator.of_arm(arm, batch_arms.mass_scale, batch_arms.damping_scale)
    spec = int(mujoco.mjtState.mjSTATE_FULLPHYSICS)
    state = np.zeros((arms, mujoco.mj_stateSize(arm.model, spec)))
    d = mujoco.MjData(arm.model)
    for b, m in enumerate(own.models):
        mujoco.mj_resetData(m, d)
        d.qpos[arm.qpos_adrs] = batch_arms.theta0[b]
        mujoco.mj_getState(m, d, state[b], spec)
    ramp = (5.0 + 1e-4 * np.arange(steps))[None, :, None] / arm.gears[None, None, :]
    ctrl = np.ascontiguousarray(np.broadcast_to(ramp, (arms, steps, arm.model.nu)))
    ctrl = ctrl[:, :, np.argsort(arm.actuator_ids)]
    out: dict[str, Any] = {
        "model": JOINT_MODELS[n],
        "n_joints": n,
        "duration": duration,
        "arms": arms,
        "threads": n_thread,
        "loop_overhead_ratio": {},
        "loop_us_per_step": {},
        "sweep_over_rollout_floor": {},
        "sweep_us_per_arm_step": {},
    }
    raws, floors = [], []
    for law_name in JOINT_LAWS:
        ratios, loops, sweeps, sweep_ratios = [], [], [], []
        for k in range(repeats + 1):
            r = median_time(raw, 1, warmup=0)
            law = factory.build(law_name, sc, models)
            start = time.perf_counter()
            simulate(sc, law, plant=arm)
            loop = time.perf_counter() - start
            blaw = factory.build(law_name, sc, models, arms=batch_arms)
            bt = run_batch(sc, blaw, batch_arms, threads=n_thread)
            datas = [mujoco.MjData(own.models[0]) for _ in range(n_thread)]
            start = time.perf_counter()
            rollout.rollout(own.models, datas, state, ctrl)
            floor = time.perf_counter() - start
            if k == 0:
                continue  # the warm-up
            raws.append(r / steps * 1e6)
            floors.append(floor / (arms * steps) * 1e6)
            ratios.append(loop / r)
            loops.append(loop / steps * 1e6)
            sweep = bt.wall_s / (arms * bt.physics_steps) * 1e6
            sweeps.append(sweep)
            sweep_ratios.append(sweep / floors[-1])
        out["loop_overhead_ratio"][law_name] = statistics.median(ratios)
        out["loop_us_per_step"][law_name] = statistics.median(loops)
        out["sweep_over_rollout_floor"][law_name] = statistics.median(sweep_ratios)
        out["sweep_us_per_arm_step"][law_name] = statistics.median(sweeps)
    out["mj_step_us"] = statistics.median(raws)
    out["rollout_us_per_arm_step"] = statistics.median(floors)
    return out


def measure(repeats: int = 5, *, quick: bool = False) -> dict[str, Any]:
    """Every figure of the benchmark, in one dict."""
    checks.integer(repeats, "--repeats", minimum=1 if quick else 5, error=OptionError)
    sc = scenario_mod.load()
    if quick:
        sc = sc.replace(run={"duration": 1.0})
    r: dict[str, Any] = {"machine": machine(), "repeats": repeats, "quick": quick}
    r.update(loop_and_raw(sc, repeats))
    r["breakdown_us"] = breakdown(sc, repeats)
    r.update(controller_step_us(sc, repeats))
    r.update(de_generation(sc, repeats))
    r.update(sweep_and_floor(sc, repeats, duration=0.5 if quick else 2.0))
    r["joints"] = {
        str(n): joints_figures(
            n, repeats, duration=0.2 if quick else 1.0, arms=64 if quick else 256
        )
        for n in JOINT_MODELS
    }
    return r


def machine() -> dict[str, Any]:
    """What the figures were measured on."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "mujoco": mujoco.__version__,
        "numpy": np.__version__,
    }


#: (key, label, floor, check) of every figure, in the order of the table.
ROWS: tuple[tuple[str, str, str, Callable[[float], bool] | None], ...] = (
    ("mj_step_us", "raw mj_step from Python (us)", "", None),
    ("loop_us_per_step", "simulate, afsmc + recording (us a step)", "", None),
    ("loop_overhead_ratio", "loop / mj_step", "<= 3.5 (aim 3)", lambda v: v <= 3.5),
    ("realtime_factor", "real-time factor of simulate", ">= 50", lambda v: v >= 50),
    ("controller_step_us", "afsmc law, float path (us a call)", "<= 20", lambda v: v <= 20),
    ("controller_step_us_numpy_b1", "afsmc law, numpy B = 1 (us a call)", "", None),
    ("controller_step_us_torch", "afsmc law, torch forward (us a call)", "", None),
    ("de_generation_ms", "one DE generation, ours (ms)", "", None),
    ("scipy_de_generation_ms", "one DE generation, scipy (ms)", "", None),
    ("de_speedup_vs_scipy", "scipy / ours", ">= 1", lambda v: v >= 1),
    (
        "sweep_us_per_arm_step",
        "sweep, a default chunk of arms, afsmc (us an arm-step)",
        "<= 10",
        lambda v: v <= 10,
    ),
    ("rollout_us_per_arm_step", "mujoco.rollout, the same arms, open loop (us)", "", None),
    (
        "sweep_over_rollout_floor",
        "sweep / rollout",
        "<= 1.5",
        lambda v: v <= 1.5,
    ),
)


def markdown(r: dict[str, Any]) -> str:
    """The figures as a markdown table, with the machine they were measured on."""
    lines = ["| figure | value | floor | met |", "|---|---|---|---|"]
    for key, label, floor, ok in ROWS:
        if key not in r:
            continue
        v = r[key]
        met = "" if ok is None else ("yes" if ok(v) else "**no**")
        lines.append(f"| {label} (`{key}`) | {v:.4g} | {floor} | {met} |")
    b = r.get("breakdown_us")
    if b:
        lines += ["", "| where a physics step of `simulate` goes | us |", "|---|---|"]
        for key in (*BREAKDOWN_PARTS, "unexplained", "total"):
            lines.append(f"| {key} | {b[key]:.3g} |")
    for n, j in r.get("joints", {}).items():
        lines += [
            "",
            f"| n = {n} ({j['model']}) | mj_step us | loop / mj_step | batch / rollout |",
            "|---|---|---|---|",
        ]
        for law in j["loop_overhead_ratio"]:
            lines.append(
                f"| {law} | {j['mj_step_us']:.3g} | {j['loop_overhead_ratio'][law]:.3g} | "
                f"{j['sweep_over_rollout_floor'][law]:.3g} |"
            )
    m = r["machine"]
    lines.append("")
    lines.append(
        f"Measured on {m['cpu']}, {m['cores']} cores, Python {m['python']}, "
        f"MuJoCo {m['mujoco']}, median of {r['repeats']} repeats."
    )
    return "\n".join(lines)
