"""The signals the loop feeds in: references against finite differences, disturbances, noise."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from arm_control.signals import disturbance, reference
from arm_control.signals.disturbance import DisturbanceSpec
from arm_control.signals.reference import REFERENCE_KINDS, ReferenceSpec
from arm_control.signals.sensor import Sensor, SensorSpec, noise_table

SPECS = {
    "sine": ReferenceSpec(kind="sine", amplitude=0.8, omega=1.7, offset=0.1),
    "multisine": ReferenceSpec(kind="multisine", amplitude=1.2, omega=0.9),
    "step": ReferenceSpec(kind="step", amplitude=0.5, start=0.7, rise_time=0.6, offset=-0.2),
}


def test_every_kind_is_covered():
    assert set(SPECS) == set(REFERENCE_KINDS)


@pytest.mark.parametrize("kind", REFERENCE_KINDS)
def test_derivatives_match_central_differences(kind):
    spec = SPECS[kind]
    t = np.linspace(0.0, 6.0, 1201)
    h = 1e-5
    x, xd, xdd = reference.evaluate(spec, t)
    xp, xdp, _ = reference.evaluate(spec, t + h)
    xm, xdm, _ = reference.evaluate(spec, t - h)
    # Central differences are exact to O(h^2) where the signal is smooth. The step's
    # quintic is C2: its third derivative jumps where the rise starts and ends, so the
    # points within 2h of those two instants are left out of the second-derivative check.
    assert_allclose(xd, (xp - xm) / (2 * h), rtol=0, atol=1e-7)
    smooth = np.ones_like(t, dtype=bool)
    if kind == "step":
        for edge in (spec.start, spec.start + spec.rise_time):
            smooth &= np.abs(t - edge) > 2 * h
    assert_allclose(xdd[smooth], ((xdp - xdm) / (2 * h))[smooth], rtol=0, atol=1e-6)


def test_the_step_rises_smoothly_from_its_start():
    spec = SPECS["step"]
    x, xd, xdd = reference.evaluate(spec, np.array([0.0, 0.7, 1.0, 1.3, 5.0]))
    assert_allclose(x, [-0.2, -0.2, -0.2 + 0.25, 0.3, 0.3], atol=1e-12)
    assert xd[0] == xd[1] == xd[-1] == 0.0 and xdd[0] == xdd[-1] == 0.0


def test_bad_references_and_disturbances_are_refused():
    with pytest.raises(ValueError, match="kind"):
        ReferenceSpec(kind="ramp")
    with pytest.raises(ValueError, match="omega"):
        ReferenceSpec(omega=0.0)
    with pytest.raises(ValueError, match="kind"):
        DisturbanceSpec(kind="gust")


def test_disturbances():
    t = np.array([0.0, 0.5, 1.0, 2.0])
    assert_array_equal(disturbance.torque(DisturbanceSpec(), t), 0.0)
    step = DisturbanceSpec(kind="step", amplitude=2.0, start=1.0)
    assert_array_equal(disturbance.torque(step, t), [0, 0, 2, 2])
    sine = DisturbanceSpec(kind="sine", amplitude=1.5, omega=3.0)
    assert_allclose(disturbance.torque(sine, t), 1.5 * np.sin(3.0 * t))


def test_noise_is_each_arms_own_stream():
    spec = SensorSpec(velocity_noise=0.02)
    both = noise_table(spec, 50, [7, 8])
    alone = noise_table(spec, 50, [8])
    assert both is not None and alone is not None
    assert_array_equal(both[:, 1], alone[:, 0])
    assert noise_table(SensorSpec(), 50, [7]) is None
    with pytest.raises(ValueError, match="velocity_noise"):
        SensorSpec(velocity_noise=-1.0)


def test_the_sensor_differences_the_measured_velocity():
    noise = np.array([[0.1], [-0.2], [0.05]])  # (ticks, B) of one arm
    s = Sensor(noise, dt=0.01)
    om0, acc0 = s.measure(0, np.array([1.0]), np.array([99.0]))
    om1, acc1 = s.measure(1, np.array([1.5]), np.array([99.0]))
    om2, acc2 = s.measure(2, np.array([1.5]), np.array([99.0]))
    assert (om0[0], acc0[0]) == (1.1, 0.0)  # no previous measurement: no acceleration yet
    assert om1[0] == 1.3 and acc1[0] == pytest.approx((1.3 - 1.1) / 0.01)
    assert om2[0] == 1.55 and acc2[0] == pytest.approx((1.55 - 1.3) / 0.01)
    clean = Sensor(None, dt=0.01)
    assert clean.measure(3, 2.0, 4.0) == (2.0, 4.0)  # the simulator's own, untouched
