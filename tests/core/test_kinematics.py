import math

import numpy as np
import pytest

from world.kinematics import COMPLIANT_WEIGHT, clip_speed, curve_step, isotonic, point_step, unicycle_step


def test_curve_step_exact_and_clipped():
    c = curve_step(np.array([1.0, 5.0]), np.array([2.0, -9.0]), 0.5, 3.0, 10.0)
    assert np.allclose(c, [2.0, 3.5])
    assert np.allclose(curve_step(np.array([0.2, 9.9]), np.array([-3.0, 3.0]), 1.0, 3.0, 10.0), [0.0, 10.0])


def test_curve_step_keeps_order_by_meeting_in_the_middle():
    c = curve_step(np.array([4.0, 5.0]), np.array([3.0, -3.0]), 0.5, 3.0, 10.0)
    assert np.allclose(c, [4.5, 4.5])
    assert isotonic(np.array([3.0, 1.0, 2.0]), np.ones(3)).tolist() == [2.0, 2.0, 2.0]


def test_compliant_robot_yields():
    # robot 1 (compliant closer) pushes right, robot 2 goes left: robot 2 keeps its full speed.
    c = curve_step(np.array([5.0, 5.0]), np.array([3.0, -3.0]), 0.1, 3.0, 10.0,
                   compliant=np.array([True, False]))
    w = COMPLIANT_WEIGHT
    expect = ((5.3 * w) + 4.7) / (1 + w)
    assert np.allclose(c, [expect, expect])


def test_failed_robot_is_frozen():
    c = curve_step(np.array([1.0, 5.0]), np.array([3.0, 3.0]), 1.0, 3.0, 10.0, frozen=np.array([False, True]))
    assert np.allclose(c, [4.0, 5.0])


def test_unicycle_exact():
    assert unicycle_step((0.0, 0.0, 0.0), (1.0, 0.0), 2.0, 5.0, 1.0) == (2.0, 0.0, 0.0)
    x, y, th = unicycle_step((0.0, 0.0, 0.0), (1.0, math.pi / 2), 1.0, 5.0, 5.0)
    r = 2 / math.pi
    assert (x, y, th) == pytest.approx((r, r, math.pi / 2))
    # limits
    assert unicycle_step((0.0, 0.0, 0.0), (10.0, 0.0), 1.0, 2.0, 1.0)[0] == 2.0


def test_point_intruder_speed_bound():
    assert np.allclose(point_step(np.zeros(2), np.array([3.0, 4.0]), 1.0, 2.5), [1.5, 2.0])
    assert np.allclose(clip_speed(np.array([np.nan, 1.0]), 1.0), [0.0, 0.0])


