"""ContourFollower: the task frame turned onto the surface normal estimated from the force, the path drawn onto it."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.math import SpatialForce
from pydrake.systems.analysis import Simulator

from flexdrake.control.contour_follower import ContourFollower, ContourFollowingConfig

PERIOD = 2e-3


def _follower_context(
    force_W, *, selection_z=1.0, valid=1.0, v_des=(0.0, 0.05, 0.0), v_tip=None, p_tip=(0.0, 0.1, 0.0176)
):
    theta = np.radians(10.0)
    v_tip = 0.05 * np.array([0.0, np.cos(theta), np.sin(theta)]) if v_tip is None else np.asarray(v_tip)
    follower = ContourFollower(ContourFollowingConfig(enabled=True), period=PERIOD, num_velocities=6)
    context = follower.CreateDefaultContext()
    # The endpoint moves at v_tip: J = [0; I₃ 0] maps joint velocities (the first three) to it.
    J = np.zeros((6, 6))
    J[3:, :3] = np.eye(3)
    follower.GetInputPort("J_WCn").FixValue(context, J)
    follower.GetInputPort("arm_state").FixValue(context, np.concatenate([np.zeros(6), v_tip, np.zeros(3)]))
    follower.GetInputPort("X_WT_desired").FixValue(context, RigidTransform([0.0, 0.1, 0.0]))
    follower.GetInputPort("V_WT_desired").FixValue(context, np.concatenate([np.zeros(3), v_des]))
    follower.GetInputPort("F_desired_T").FixValue(context, [0, 0, 0, 0, 0, -10.0])
    follower.GetInputPort("force_selection").FixValue(context, [0, 0, 0, 0, 0, selection_z])
    follower.GetInputPort("F_Cno_W").FixValue(context, SpatialForce(np.zeros(3), np.asarray(force_W, dtype=float)))
    follower.GetInputPort("X_WCn").FixValue(context, RigidTransform(np.asarray(p_tip, dtype=float)))
    follower.GetInputPort("valid").FixValue(context, [valid])
    return follower, context


def _advance(follower, context, steps: int):
    """The context after `steps` periods (the simulator's own: it is handed the fixed inputs with the context)."""
    simulator = Simulator(follower, context)
    simulator.AdvanceTo(steps * PERIOD)
    return simulator.get_context()


def test_follows_an_incline_and_ignores_the_friction():
    """A 10° incline about x: the true normal n = (0, −sin θ, cos θ). The force on the link is 10 N along n plus
    2 N of friction against the tip's motion (up the slope, along t = (0, cos θ, sin θ), while the schedule's
    desired velocity is level: the tip's own velocity, J v, tells the tangent); after many filter
    time constants T's z is n (to 1e-8: the low-pass has converged, 12 s = 24 τ, e^-24 ≈ 4e-11), the path is drawn
    onto the tangent plane through the tip, and the desired velocity lies in it."""
    theta = np.radians(10.0)
    n = np.array([0.0, -np.sin(theta), np.cos(theta)])
    t = np.array([0.0, np.cos(theta), np.sin(theta)])
    follower, context = _follower_context(10.0 * n - 2.0 * t)
    context = _advance(follower, context, 6000)
    X = follower.GetOutputPort("X_WT_desired").Eval(context)
    np.testing.assert_allclose(X.rotation().col(2), n, atol=1e-8)
    np.testing.assert_allclose(follower.GetOutputPort("n_W").Eval(context), n, atol=1e-8)
    p_tip = np.array([0.0, 0.1, 0.0176])
    assert (X.translation() - p_tip) @ n == pytest.approx(0.0, abs=1e-12)  # on the tangent plane through the tip
    np.testing.assert_allclose(X.translation()[:2], [0.0, 0.1])  # moved along the schedule's z only
    v = follower.GetOutputPort("V_WT_desired").Eval(context)[3:]
    assert v @ follower.GetOutputPort("n_W").Eval(context) == pytest.approx(0.0, abs=1e-15)  # in its tangent plane
    # The press command and selection pass through: they act along the new z.
    np.testing.assert_array_equal(follower.GetOutputPort("F_desired_T").Eval(context), [0, 0, 0, 0, 0, -10.0])


@pytest.mark.parametrize(("force", "selection", "valid", "v_tip"), [
    ((0, 0, 1.0), 1.0, 1.0, None), ((0, -3, 10), 0.0, 1.0, None), ((0, -3, 10), 1.0, 0.0, None),
    ((0, -3, 10), 1.0, 1.0, (0.0, 0.0, 0.0)),  # at rest: held
])  # fmt: skip
def test_passes_the_schedule_through_when_not_pressing(force, selection, valid, v_tip):
    """A light press (1 N < min_normal_force), a motion-controlled z axis, or an invalid estimate: the schedule's
    frame, unchanged."""
    follower, context = _follower_context(force, selection_z=selection, valid=valid, v_tip=v_tip)
    context = _advance(follower, context, 200)
    X = follower.GetOutputPort("X_WT_desired").Eval(context)
    assert X.IsExactlyEqualTo(RigidTransform([0.0, 0.1, 0.0]))


def test_the_turn_is_limited():
    """A force 80° from the schedule's axis turns T by max_tilt (0.7 rad) only."""
    a = np.radians(80)
    follower, context = _follower_context([0.0, -10.0 * np.sin(a), 10.0 * np.cos(a)],
                                          v_tip=0.05 * np.array([0.0, np.cos(a), np.sin(a)]))  # fmt: skip
    context = _advance(follower, context, 6000)
    z = follower.GetOutputPort("X_WT_desired").Eval(context).rotation().col(2)
    assert np.arccos(z[2]) == pytest.approx(0.7, abs=1e-6)
    assert RollPitchYaw(follower.GetOutputPort("X_WT_desired").Eval(context).rotation()).vector()[0] > 0


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"filter_time_constant": 0.0}, r"filter_time_constant=0.0; expected a finite positive number"),
        ({"max_tilt": 2.0}, r"max_tilt=2.0; expected below π/2 rad"),
        ({"min_normal_force": float("nan")}, r"min_normal_force=nan; expected a finite positive number"),
    ],
)
def test_bad_settings_are_rejected(kwargs, message):
    with pytest.raises(ValueError, match=message):
        ContourFollower(ContourFollowingConfig(**kwargs), period=PERIOD, num_velocities=6)


def test_position_controlled_motion_passes_unchanged_after_a_contact():
    """After pressing on the incline (n̂ turned 10°), the lift (T's z position-controlled) gets the schedule's own
    position and velocity: the turned frame would otherwise hold the probe on the surface."""
    theta = np.radians(10.0)
    n = np.array([0.0, -np.sin(theta), np.cos(theta)])
    follower, context = _follower_context(10.0 * n)
    context = _advance(follower, context, 6000)
    follower.GetInputPort("force_selection").FixValue(context, np.zeros(6))
    lift = RigidTransform([0.0, 0.1, 0.05])  # 5 cm up
    follower.GetInputPort("X_WT_desired").FixValue(context, lift)
    follower.GetInputPort("V_WT_desired").FixValue(context, [0, 0, 0, 0, 0, 0.05])
    X = follower.GetOutputPort("X_WT_desired").Eval(context)
    np.testing.assert_array_equal(X.translation(), lift.translation())
    np.testing.assert_array_equal(follower.GetOutputPort("V_WT_desired").Eval(context), [0, 0, 0, 0, 0, 0.05])
    np.testing.assert_allclose(X.rotation().col(2), n, atol=1e-8)  # the orientation relaxes back, no jump


def test_the_normal_is_held_while_the_estimate_is_invalid():
    theta = np.radians(10.0)
    n = np.array([0.0, -np.sin(theta), np.cos(theta)])
    follower, context = _follower_context(10.0 * n)
    simulator = Simulator(follower, context)
    simulator.AdvanceTo(12.0)  # converged (24 τ)
    follower.GetInputPort("valid").FixValue(simulator.get_mutable_context(), [0.0])
    simulator.AdvanceTo(14.0)  # 4 τ more: relaxing towards z would have taken 98 % of the way
    np.testing.assert_allclose(follower.GetOutputPort("n_W").Eval(simulator.get_context()), n, atol=1e-8)
