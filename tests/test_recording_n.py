"""The recording of arms of several hinges: every body's geoms where MuJoCo's kinematics put
them, the reference arm as a ghost at theta_d, one series per joint, a view of the reach."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest
from arms import random_arm
from n_joint_runs import SEVEN_LINK, TWO_LINK, PdRun, as_trace, pd_run, pictures
from numpy.testing import assert_allclose, assert_array_equal
from random_arms import random_arm_xml
from rerun.chunk import RrdReader

from arm_control.errors import ModelError, OptionError
from arm_control.outputs import bodies, recording

# float32: rerun stores translations and quaternions so; 1 m has a spacing of 1.2e-7.
FLOAT32_ATOL = 2e-6


@pytest.fixture(scope="module", params=["two_link", "seven_link"])
def shipped(request):
    path = TWO_LINK if request.param == "two_link" else SEVEN_LINK
    model = mujoco.MjModel.from_xml_path(str(path))
    return path, model, pd_run(model, duration=0.4, seed=3)


def mujoco_geoms(model: mujoco.MjModel, q: np.ndarray, ids: list[int]):
    """MuJoCo's own world centres and frames of the geoms `ids` at the joint angles q."""
    data = mujoco.MjData(model)
    data.qpos[model.jnt_qposadr[bodies.hinges(model)]] = q
    mujoco.mj_kinematics(model, data)
    return data.geom_xpos[ids].copy(), data.geom_xmat[ids].reshape(-1, 3, 3).copy()


def static_geoms(path, prefix: str) -> dict[str, np.ndarray]:
    """Centre (m) of each static shape under prefix/<body>/<geom>, as the file holds it."""
    reader = RrdReader(path)
    (store,) = reader.recordings()
    out = {}
    for chunk in reader.stream(store=store):
        entity = chunk.entity_path
        if not (chunk.is_static and entity.startswith(prefix + "/")):
            continue
        batch = chunk.to_record_batch()
        cols = {n.split(":")[1]: batch.column(n).to_pylist()[0] for n in batch.schema.names
                if ":" in n}  # fmt: skip
        if "translations" in cols:  # a capsule: its start, and its axis from the quaternion
            start, q, length = cols["translations"][0], cols["quaternions"][0], cols["lengths"][0]
            axis = bodies.quat_matrix(q)[:, 2]
            out[entity] = np.asarray(start) + 0.5 * length * axis
        elif "centers" in cols:
            out[entity] = np.asarray(cols["centers"][0])
    return out


def test_shipped_arm_is_drawn_where_mujoco_puts_it(tmp_path, shipped):
    path, model, run = shipped
    trace = as_trace(run, path, path.stem)
    out = recording.write_rrd(tmp_path / "run.rrd", [trace])
    (rec,) = recording.read_rrd(out).values()
    geo = recording.arm_geometry(path)
    names = [s.geom for s in geo.moving]
    # Every moving body is drawn; the links' capsules, at their MJCF sizes.
    assert {model.body(b).name for b in geo.bodies} == {
        model.body(int(model.jnt_bodyid[j])).name for j in range(model.njnt)
    }
    assert all(s.kind == "capsule" for s in geo.moving)
    assert rec.joints == run.joints == tuple(model.joint(j).name for j in range(model.njnt))
    # One column per joint, exactly as the trace holds them.
    assert_array_equal(rec.scalars["theta"], run.theta)
    assert_array_equal(rec.scalars["theta_d"], run.theta_d)
    assert_array_equal(rec.scalars["u"], run.u)
    assert_array_equal(rec.scalars["umax/upper"], [run.umax, run.umax])
    assert_array_equal(rec.scalars["umax/lower"], [-run.umax, -run.umax])
    poses = recording.arm_ticks(run.t)
    # In float64, the drawing's motions put each geom where mj_kinematics does.
    for which, q in (("arm", run.theta), ("reference", run.theta_d)):
        trans, quat = geo.motions(q[poses])
        centres, frames = geo.geom_poses(geo.moving, trans, quat)
        for k, tick in enumerate(poses):
            xpos, xmat = mujoco_geoms(model, q[tick], names)
            assert_allclose(centres[k], xpos, rtol=0, atol=1e-12)
            assert_allclose(frames[k], xmat, rtol=0, atol=1e-12)
        # What the file holds: the same, to float32 rounding, statics and motions alike.
        statics = static_geoms(out, f"/world/base/{which}")
        body_of = dict(zip(geo.bodies, geo.body_names, strict=True))
        for shape in geo.moving:
            entity = f"/world/base/{which}/{body_of[shape.body]}/{shape.name}"
            assert_allclose(statics[entity], shape.pos, rtol=0, atol=FLOAT32_ATOL)
            logged = rec.poses[f"{which}/{body_of[shape.body]}"]
            assert_array_equal(logged.ticks, poses)
            rot = bodies.quat_matrix(logged.quaternion)
            world = geo.pivot + logged.translation + rot @ statics[entity]
            expected = np.stack([mujoco_geoms(model, q[k], [shape.geom])[0][0] for k in poses])
            assert_allclose(world, expected, rtol=0, atol=FLOAT32_ATOL, err_msg=entity)
    # The ghost is the arm at theta_d, not at theta: where the two differ, so do the drawings.
    far = np.max(np.abs(run.theta - run.theta_d)[poses], axis=1) > 0.05
    assert far.any()
    last = geo.body_names[-1]
    arm, ghost = (rec.poses[f"{w}/{last}"].translation[far] for w in ("arm", "reference"))
    assert np.all(np.linalg.norm(arm - ghost, axis=1) > 1e-3)


def test_the_ghost_is_translucent_and_around_the_arm(tmp_path):
    model = mujoco.MjModel.from_xml_path(str(SEVEN_LINK))
    out = recording.write_rrd(tmp_path / "r.rrd", [as_trace(pd_run(model, 0.1), SEVEN_LINK, "s")])
    reader = RrdReader(out)
    (store,) = reader.recordings()
    radii: dict[str, dict[str, float]] = {"arm": {}, "reference": {}}
    alpha: dict[str, list[int]] = {"arm": [], "reference": []}
    for chunk in reader.stream(store=store):
        for which in radii:
            prefix = f"/world/base/{which}/"
            if chunk.is_static and chunk.entity_path.startswith(prefix):
                batch = chunk.to_record_batch()
                geom = chunk.entity_path.rsplit("/", 1)[1]
                radii[which][geom] = batch.column("Capsules3D:radii").to_pylist()[0][0]
                alpha[which].append(batch.column("Capsules3D:colors").to_pylist()[0][0] % 256)
    assert sorted(radii["arm"]) == sorted(radii["reference"]) == [f"link{i}_capsule" for i in
                                                                   range(1, 8)]  # fmt: skip
    for geom, r in radii["arm"].items():
        assert_allclose(radii["reference"][geom], recording.GHOST_SCALE * r, rtol=1e-6)
    assert set(alpha["arm"]) == {255} and max(alpha["reference"]) < 255


RANDOM_ARMS = [("random_arms", seed, None, None) for seed in range(4)] + [
    ("arms", 1, 3, "planar"), ("arms", 2, 7, "chain3d"), ("arms", 3, 5, "tree"),
    ("arms", 4, 1, None),
]  # fmt: skip


def write_random_arm(folder, source: str, seed: int, n: int | None, layout: str | None):
    """An arm nobody tuned for, from tests/random_arms.py (random hinge trees in 3D, random
    gravity) or tests/arms.py (planar, 3D chains and trees, welded tools)."""
    path = folder / f"{source}_{seed}.xml"
    if source == "arms":
        return random_arm(seed, n=n, layout=layout).write(folder, path.name)
    path.write_text(random_arm_xml(seed))
    return path


@pytest.mark.parametrize(("source", "seed", "n", "layout"), RANDOM_ARMS)
def test_random_arm_is_drawn_where_mujoco_puts_it(tmp_path, source, seed, n, layout):
    """Arms nobody tuned for: random names, trees, axes, gravity, gears and link counts."""
    xml = write_random_arm(tmp_path, source, seed, n, layout)
    model = mujoco.MjModel.from_xml_path(str(xml))
    geo = recording.arm_geometry(xml)
    n_joints = geo.n_joints
    assert n_joints == model.njnt and 1 <= n_joints <= 7
    if source == "arms":
        assert geo.joints == random_arm(seed, n=n, layout=layout).joints
        assert geo.planar == (layout == "planar" or n == 1)
    rng = np.random.default_rng(seed)
    t = np.arange(60) * 0.005
    theta = np.cumsum(rng.normal(0, 0.2, (60, n_joints)), axis=0)
    run = pd_run(model, 0.0)  # only for its joint names and limits
    run = dataclasses.replace(run, t=t, theta=theta, omega=0 * theta, theta_d=theta[::-1].copy(),
                              v=0 * theta, u=0 * theta)  # fmt: skip
    out = recording.write_rrd(tmp_path / "r.rrd", [as_trace(run, xml, "random")])
    (rec,) = recording.read_rrd(out).values()
    assert rec.joints == geo.joints
    names = [s.geom for s in geo.moving]
    body_of = dict(zip(geo.bodies, geo.body_names, strict=True))
    for which, q in (("arm", theta), ("reference", theta[::-1])):
        ticks = rec.poses[f"{which}/{geo.body_names[0]}"].ticks
        trans, quat = geo.motions(q[ticks])
        centres, _ = geo.geom_poses(geo.moving, trans, quat)
        for k, tick in enumerate(ticks):
            assert_allclose(centres[k], mujoco_geoms(model, q[tick], names)[0], atol=1e-12)
        for g, shape in enumerate(geo.moving):
            logged = rec.poses[f"{which}/{body_of[shape.body]}"]
            world = (
                geo.pivot
                + logged.translation
                + np.einsum("kij,j->ki", bodies.quat_matrix(logged.quaternion), shape.pos)
            )
            assert_allclose(world, centres[:, g], atol=FLOAT32_ATOL)


@pytest.mark.parametrize("seed", range(8))
def test_the_reach_holds_every_point_at_any_angle(tmp_path, seed):
    """`reach` bounds the distance from the pivot (normal to the axis for a planar arm) of
    every drawn point at random angles: the circle or sphere the view frames holds the arm."""
    xml = tmp_path / "a.xml"
    xml.write_text(random_arm_xml(seed))
    geo = recording.arm_geometry(xml)
    q = np.random.default_rng(seed).uniform(-np.pi, np.pi, (200, geo.n_joints))
    trans, quat = geo.motions(q)
    centres, frames = geo.geom_poses(geo.moving, trans, quat)
    for g, s in enumerate(geo.moving):
        # The capsule's two end points, plus its radius.
        for k in range(len(q)):
            half = s.size[1] * frames[k, g][:, 2]
            for end in (centres[k, g] - half, centres[k, g] + half):
                r = np.linalg.norm(geo.project @ (end - geo.pivot)) + s.size[0]
                assert r <= geo.reach + 1e-9


def test_planar_and_3d_arms_reach_and_view():
    two, seven = recording.arm_geometry(TWO_LINK), recording.arm_geometry(SEVEN_LINK)
    assert two.planar and not seven.planar
    # The two-link arm reaches 0.5 + 0.4 m and the forearm's radius; its view looks along
    # the hinge axis, as the single hinge's does.
    assert_allclose(two.reach, 0.9 + 0.025, atol=1e-12)
    e = recording.eye(two)
    assert_allclose((e.position - two.pivot) / np.linalg.norm(e.position - two.pivot), two.axis)
    # The seven-link arm: the links' lengths from joint 1 up, and the flange's radius.
    assert_allclose(seven.reach, 0.2025 + 0.2045 + 0.2155 + 0.1845 + 0.2155 + 0.081 + 0.045
                    + 0.04, atol=1e-12)  # fmt: skip
    e = recording.eye(seven)
    offset = e.position - e.look_target
    distance = np.linalg.norm(offset)
    assert_allclose(e.look_target, seven.pivot)
    # The reach's sphere fits a 45 degree cone around the line of sight, seen from above.
    assert seven.reach / distance <= np.tan(np.radians(22.5))
    assert offset[2] > 0 and abs(offset @ e.eye_up) < distance


def test_a_comparison_of_two_link_runs(tmp_path):
    model = mujoco.MjModel.from_xml_path(str(TWO_LINK))
    a, b = pd_run(model, 0.3, seed=1), pd_run(model, 0.3, seed=1, kp=20.0)
    runs = {"nominal": {"pd": as_trace(a, TWO_LINK, "two_link"),
                        "soft": as_trace(b, TWO_LINK, "two_link", controller="soft")}}  # fmt: skip
    out = recording.write_comparison(tmp_path / "c.rrd", runs)
    (rec,) = recording.read_rrd(out).values()
    assert rec.joints == ("shoulder", "elbow")
    assert_array_equal(rec.scalars["position/pd"], a.theta)
    assert_array_equal(rec.scalars["position/soft"], b.theta)
    assert_array_equal(rec.scalars["torque/soft"], b.u)
    assert_array_equal(rec.scalars["position/theta_d"], a.theta_d)
    geo = recording.arm_geometry(TWO_LINK)
    for name, run in (("pd", a), ("soft", b)):
        logged = rec.poses[f"arms/{name}/forearm"]
        trans, _ = geo.motions(run.theta[logged.ticks])
        assert_allclose(logged.translation, trans[:, 1], atol=FLOAT32_ATOL)


def test_columns_that_are_not_one_per_hinge_are_refused(tmp_path):
    model = mujoco.MjModel.from_xml_path(str(TWO_LINK))
    run = pd_run(model, 0.1)
    three = as_trace(run, TWO_LINK, "x", theta=np.zeros((len(run.t), 3)))
    with pytest.raises(ModelError, match=r"3 columns, the model has 2 hinges \(shoulder, elbow\)"):
        recording.write_rrd(tmp_path / "r.rrd", [three])
    bad_u = as_trace(run, TWO_LINK, "x", u=np.zeros((len(run.t), 3)))
    with pytest.raises(OptionError, match="pd's u has 3 columns, not 2 joints"):
        recording.write_rrd(tmp_path / "r.rrd", [bad_u])
    assert not (tmp_path / "r.rrd").exists()


def test_a_slide_joint_is_refused_by_name(tmp_path):
    xml = tmp_path / "slide.xml"
    xml.write_text(
        '<mujoco><worldbody><body><joint name="rail" type="slide"/><geom size="0.1"/>'
        "</body></worldbody></mujoco>"
    )
    with pytest.raises(ModelError, match="joint 'rail' is a slide joint; the drawing poses hinges"):
        recording.arm_geometry(xml)


MESH_ARM = """
<mujoco>
  <asset>
    <mesh name="wedge" vertex="0 0 0  0.3 0 0  0 0.1 0  0 0 0.1  0.3 0.1 0.1"/>
  </asset>
  <worldbody>
    <body name="base" pos="0.1 0.2 1.0">
      <body name="upper" euler="0 0 0.5">
        <joint name="j1" axis="0 1 0"/>
        <geom name="wedge_geom" type="mesh" mesh="wedge" rgba="0.2 0.7 0.3 1"/>
        <body name="lower" pos="0.3 0 0">
          <joint name="j2" axis="1 0 0"/>
          <geom name="ball" type="ellipsoid" size="0.05 0.03 0.02" pos="0.1 0 0"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def test_a_mesh_is_drawn_from_its_vertices(tmp_path):
    """A mesh geom: its vertices, as written in the MJCF, where the body puts them."""
    xml = tmp_path / "mesh.xml"
    xml.write_text(MESH_ARM)
    geo = recording.arm_geometry(xml)
    (mesh,) = [s for s in geo.moving if s.kind == "mesh"]
    q = np.array([[0.0, 0.0], [0.7, -0.4]])
    trans, quat = geo.motions(q)
    model = mujoco.MjModel.from_xml_path(str(xml))
    written = np.array([[0, 0, 0], [0.3, 0, 0], [0, 0.1, 0], [0, 0, 0.1], [0.3, 0.1, 0.1]])
    run = PdRun(joints=("j1", "j2"), umax=np.ones(2), t=np.array([0.0, 0.01]), theta=q,
                omega=0 * q, theta_d=q, v=0 * q, u=0 * q)  # fmt: skip
    out = recording.write_rrd(tmp_path / "m.rrd", [as_trace(run, xml, "mesh")])
    reader = RrdReader(out)
    (store,) = reader.recordings()
    logged = None
    for chunk in reader.stream(store=store):
        if chunk.is_static and chunk.entity_path == "/world/base/arm/upper/wedge_geom":
            batch = chunk.to_record_batch()
            logged = np.asarray(batch.column("Mesh3D:vertex_positions").to_pylist()[0])
    assert logged is not None
    for k in range(len(q)):
        data = mujoco.MjData(model)
        data.qpos[:] = q[k]
        mujoco.mj_kinematics(model, data)
        body = model.body("upper").id
        expected = data.xpos[body] + written @ data.xmat[body].reshape(3, 3).T
        rot = bodies.quat_matrix(quat[k, geo.bodies.index(body)])
        drawn = (
            geo.pivot
            + trans[k, geo.bodies.index(body)]
            + (mesh.pos + mesh.vertices @ mesh.frame.T) @ rot.T
        )
        # The same points (MuJoCo may reorder a mesh's vertices, and keeps them as float32).
        d = np.linalg.norm(drawn[:, None] - expected[None], axis=2)
        assert d.min(axis=0).max() < 1e-7 and d.min(axis=1).max() < 1e-7
        if k == 0:
            d0 = np.linalg.norm(geo.pivot + logged[:, None] - expected[None], axis=2)
            assert d0.min(axis=0).max() < FLOAT32_ATOL
    # The reach: the mesh's far corner is 0.33 m from the first hinge, the ellipsoid's tip
    # 0.3 + 0.1 + 0.05 m (its largest half-size: an upper bound for an ellipsoid).
    assert_allclose(geo.reach, 0.45, atol=1e-7)


def as_columns(trace):
    """The same single-hinge trace with the contract's (T, 1) channels and umax (1,)."""
    channels = {k: np.asarray(v).reshape(-1, 1) for k, v in trace.channels().items() if k != "t"}
    fields = {f.name: getattr(trace, f.name) for f in dataclasses.fields(trace)}
    fields.update(channels, umax=np.array([trace.umax]))
    return pictures.NJointTrace(**fields)


def test_a_single_hinge_of_t_by_1_channels_records_as_today(tmp_path):
    """Today's (T,) trace and the n-joint contract's (T, 1) one give the same recording."""
    from test_recording import synthetic

    flat = synthetic(300, "pd", seed=4)
    (a,) = recording.read_rrd(recording.write_rrd(tmp_path / "a.rrd", [flat])).values()
    (b,) = recording.read_rrd(recording.write_rrd(tmp_path / "b.rrd", [as_columns(flat)])).values()
    assert a.scalars.keys() == b.scalars.keys()
    for key in a.scalars:
        assert_array_equal(a.scalars[key], b.scalars[key], key)
        assert_array_equal(a.times[key], b.times[key], key)
    assert a.poses.keys() == b.poses.keys()
    for key in a.poses:
        assert_array_equal(a.poses[key].quaternion, b.poses[key].quaternion, key)
    assert_array_equal(a.arm_theta, b.arm_theta)
    assert a.info == b.info
