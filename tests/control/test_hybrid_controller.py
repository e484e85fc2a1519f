"""HybridPositionForceController: the control law on fixed inputs against a hand computation, saturation,
anti-windup, the invalid-estimate hold, and its validation."""

import dataclasses as dc

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from flexdrake.control.hybrid_controller import HybridControllerGains, HybridPositionForceController
from flexdrake.control.task_schedule import TASK_VECTOR_LAYOUT, TASK_VECTOR_SIZE
from flexdrake.core.params import FlexibleLinkParams
from flexdrake.sim.models import AddUr5e
from tests.flat_kernels import checked

Q0 = np.array([0.0, -1.666, 1.757, -0.092, 1.570, 0.0])
X_FC0 = RigidTransform(RollPitchYaw(0.0, -np.pi / 2, 0.0), [0.0, 0.0, 0.02])
PORTS_IN = [
    "arm_state",
    "X_WCn",
    "F_Cno_W",
    "J_WCn",
    "valid",
    "X_WT_desired",
    "V_WT_desired",
    "F_desired_T",
    "force_selection",
    "X_WCn_vector",
    "F_Cno_W_vector",
    "J_WCn_vector",
    "X_WT_desired_vector",
    "task_vector",
]


@pytest.fixture(scope="module")
def plant(ur5e) -> MultibodyPlant:
    return ur5e  # the shared arm-only control plant (conftest)


def _kinematics(plant, q, L=1.4):
    """X_WCn of a straight link and the Jacobian of that point, from Drake (the independent truth)."""
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    flange = plant.GetFrameByName("flange")
    X_WF = plant.CalcRelativeTransform(context, plant.world_frame(), flange)
    X_WCn = X_WF @ X_FC0 @ RigidTransform([L, 0.0, 0.0])
    p_FCn = (X_FC0 @ RigidTransform([L, 0.0, 0.0])).translation()
    w = plant.world_frame()
    J = plant.CalcJacobianSpatialVelocity(context, JacobianWrtVariable.kV, flange, p_FCn, w, w)
    tau_g = -plant.CalcGravityGeneralizedForces(context)
    M = plant.CalcMassMatrix(context)
    return X_WCn, J, tau_g, M


def _controller(plant, **kwargs):
    gains = kwargs.pop("gains", HybridControllerGains(deflection_filter_hz=0.0))
    return HybridPositionForceController(
        plant, flange_frame=plant.GetFrameByName("flange"), X_FC0=X_FC0, gains=gains, **kwargs
    )


def _fix(controller, context, plant, *, q=Q0, v=None, X_WCn=None, F=None, valid=1.0, X_des=None, F_des=None, S=None):
    X, J, _, _ = _kinematics(plant, q)
    controller.GetInputPort("arm_state").FixValue(context, np.concatenate([q, np.zeros(6) if v is None else v]))
    controller.GetInputPort("X_WCn").FixValue(context, X if X_WCn is None else X_WCn)
    controller.GetInputPort("F_Cno_W").FixValue(context, F or SpatialForce.Zero())
    controller.GetInputPort("J_WCn").FixValue(context, J)
    controller.GetInputPort("valid").FixValue(context, [valid])
    controller.GetInputPort("X_WT_desired").FixValue(context, X if X_des is None else X_des)
    controller.GetInputPort("V_WT_desired").FixValue(context, np.zeros(6))
    controller.GetInputPort("F_desired_T").FixValue(context, np.zeros(6) if F_des is None else F_des)
    controller.GetInputPort("force_selection").FixValue(context, np.zeros(6) if S is None else S)


def _step(controller, context) -> np.ndarray:
    """One periodic update; returns the new actuation."""
    state = controller.EvalUniquePeriodicDiscreteUpdate(context)
    context.SetDiscreteState(state)
    return controller.GetOutputPort("actuation").Eval(context)


def test_ports(plant):
    c = _controller(plant)
    assert [c.get_input_port(i).get_name() for i in range(c.num_input_ports())] == PORTS_IN
    assert [c.get_output_port(i).get_name() for i in range(c.num_output_ports())] == ["actuation"]
    assert c.GetOutputPort("actuation").size() == 6


def test_motion_law_matches_hand_computation(plant):
    gains = HybridControllerGains(deflection_filter_hz=0.0)
    c = _controller(plant, gains=gains)
    context = c.CreateDefaultContext()
    X, J, tau_g, _ = _kinematics(plant, Q0)
    e = np.array([0.004, -0.01, 0.006])  # m, the desired endpoint is offset in world
    X_des = RigidTransform(X.rotation(), X.translation() + e)
    _fix(c, context, plant, X_des=X_des)
    tau = _step(c, context)
    # At rest (v = 0), with no rotation error: W = [0; kp e + ki e dt] in world, τ = τ_g + Jᵀ W.
    W = np.concatenate([np.zeros(3), gains.kp_translation * e + gains.ki_translation * e * 1e-3])
    np.testing.assert_allclose(tau, tau_g + J.T @ W, rtol=1e-9, atol=1e-9)


def test_force_axis_presses_with_the_desired_force(plant):
    """Selecting world z as a force axis: with the measured force equal to the desired one, the commanded wrench is
    the feed-forward press F_desired (sign: F_Cno_W is on the link, the press is its negative)."""
    X, J, tau_g, _ = _kinematics(plant, Q0)
    T = RigidTransform(X.translation())  # world-aligned task frame at the endpoint
    F_des = np.array([0, 0, 0, 0, 0, -10.0])  # press 10 N down
    on_link = SpatialForce(np.zeros(3), [0.0, 0.0, 10.0])  # the table pushes the link up with 10 N
    c2 = _controller(plant, X_CnT=X.inverse() @ T)
    context = c2.CreateDefaultContext()
    _fix(c2, context, plant, F=on_link, X_des=T, F_des=F_des, S=[0, 0, 0, 0, 0, 1])
    tau = _step(c2, context)
    np.testing.assert_allclose(tau, tau_g + J.T @ F_des, rtol=1e-9, atol=1e-9)
    # A force error adds kf e + ki e dt on that axis only; motion errors on the force axis are ignored.
    g = c2.gains
    context = c2.CreateDefaultContext()
    X_des = RigidTransform(T.translation() + [0.0, 0.0, 0.05])
    _fix(c2, context, plant, F=SpatialForce.Zero(), X_des=X_des, F_des=F_des, S=[0, 0, 0, 0, 0, 1])
    tau = _step(c2, context)
    W = F_des * (1 + g.kf + g.ki_force * 1e-3)
    np.testing.assert_allclose(tau, tau_g + J.T @ W, rtol=1e-9, atol=1e-9)


def test_joint_damping_is_scaled_by_inertia(plant):
    gains = HybridControllerGains(deflection_filter_hz=0.0, kd_translation=0.0, kd_rotation=0.0)
    c = _controller(plant, gains=gains)
    context = c.CreateDefaultContext()
    v = np.array([0.1, -0.2, 0.05, 0.3, -0.1, 0.2])
    _fix(c, context, plant, v=v)
    tau = _step(c, context)
    _, _, tau_g, M = _kinematics(plant, Q0)
    np.testing.assert_allclose(tau, tau_g - gains.joint_damping_rate * M.diagonal() * v, rtol=1e-9, atol=1e-9)


def test_joint_damping_acts_on_the_deviation_from_the_desired_motion(plant):
    """At a constant commanded velocity V_WT_desired the damping torque is −c M_jj (v − v_ref), v_ref the damped
    least-squares joint velocity of that motion (computed here with numpy from Drake's Jacobian): it vanishes when
    the arm moves at v_ref, and v_ref does make T move at V_WT_desired (to the damping's λ² = 1e-4 over the
    Jacobian's squared singular values)."""
    gains = HybridControllerGains(
        deflection_filter_hz=0.0, kp_translation=0.0, kp_rotation=0.0, ki_translation=0.0, ki_rotation=0.0,
        kd_translation=0.0, kd_rotation=0.0,
    )  # fmt: skip
    c = _controller(plant, gains=gains)
    _, J, tau_g, M = _kinematics(plant, Q0)
    V_des = np.array([0.0, 0.02, -0.01, 0.05, 0.01, 0.0])  # [ω; v] of T (= Cn here) in world: sliding 5 cm/s
    v_ref = J.T @ np.linalg.solve(J @ J.T + 1e-4 * np.eye(6), V_des)
    np.testing.assert_allclose(J @ v_ref, V_des, rtol=0, atol=1e-4 / np.linalg.svd(J, compute_uv=False)[-1] ** 2)

    def torque(v):
        context = c.CreateDefaultContext()
        _fix(c, context, plant, v=v)
        c.GetInputPort("V_WT_desired").FixValue(context, V_des)
        return _step(c, context)

    np.testing.assert_allclose(torque(v_ref), tau_g, rtol=0, atol=1e-9)  # moving as commanded: no damping torque
    v = v_ref + np.array([0.1, -0.2, 0.05, 0.3, -0.1, 0.2])
    np.testing.assert_allclose(
        torque(v), tau_g - gains.joint_damping_rate * M.diagonal() * (v - v_ref), rtol=1e-9, atol=1e-9
    )


def test_null_space_damping_is_the_projected_joint_damping(plant):
    """τ(d) − τ(0) = −N (d v) with N = I − Jᵀ (J Jᵀ + 10⁻⁶ I)⁻¹ J formed explicitly by numpy from Drake's Jacobian
    (T = Cn here): the compiled step applies N without forming it."""
    v = np.array([0.1, -0.2, 0.05, 0.3, -0.1, 0.2])

    def torque(d):
        c = _controller(plant, gains=HybridControllerGains(deflection_filter_hz=0.0, null_space_damping=d))
        context = c.CreateDefaultContext()
        _fix(c, context, plant, v=v)
        return _step(c, context)

    _, J, _, _ = _kinematics(plant, Q0)
    N = np.eye(6) - J.T @ np.linalg.solve(J @ J.T + 1e-6 * np.eye(6), J)
    expected = -N @ (20.0 * v)
    assert np.linalg.norm(expected) > 1e-4  # N·m: a 6-DoF arm's null space is the damping's 10⁻⁶, small, not zero
    # The difference of two torques of ~32 N·m: round-off ~100 operations × ε × 32 N·m ≈ 7e-13 N·m (2e-13 measured),
    # 10⁸ below the null-space term; numpy's N itself is accurate to ε·cond(J Jᵀ) ≈ 2e-13 relative.
    np.testing.assert_allclose(torque(20.0) - torque(0.0), expected, rtol=0, atol=1e-12)


def test_the_vector_inputs_equal_the_drake_typed_ones(plant):
    """X_WCn_vector ([p; R row-major]), F_Cno_W_vector ([torque; force]), J_WCn_vector (column-major) and
    X_WT_desired_vector, when connected, stand for the Drake-typed inputs, and task_vector for the schedule's four
    vector inputs: the same torque, bit for bit."""
    rng = np.random.default_rng(3)
    X, J, _, _ = _kinematics(plant, Q0)
    X = RigidTransform(RollPitchYaw(0.01, -0.02, 0.03), [0.002, -0.001, 0.003]) @ X  # a deflected estimate
    F = SpatialForce(rng.normal(size=3), rng.normal(size=3))
    X_des = RigidTransform(X.rotation(), X.translation() + [0.004, -0.01, 0.006])
    v = 0.05 * rng.standard_normal(6)
    torques = []
    for vectors in (False, True, "task"):
        c = _controller(plant)
        context = c.CreateDefaultContext()
        _fix(c, context, plant, v=v, X_WCn=X, F=F, X_des=X_des, S=[0, 0, 0, 0, 0, 1])
        c.GetInputPort("V_WT_desired").FixValue(context, [0.0, 0.0, 0.01, 0.02, 0.0, 0.0])
        if vectors:  # the Drake-typed twins hold values the controller must not read
            c.GetInputPort("X_WCn").FixValue(context, RigidTransform())
            c.GetInputPort("F_Cno_W").FixValue(context, SpatialForce.Zero())
            c.GetInputPort("J_WCn").FixValue(context, np.zeros((6, 6)))
            c.GetInputPort("X_WCn_vector").FixValue(
                context, np.concatenate([X.translation(), X.rotation().matrix().ravel()])
            )
            c.GetInputPort("F_Cno_W_vector").FixValue(context, F.get_coeffs())
            c.GetInputPort("J_WCn_vector").FixValue(context, J.ravel(order="F"))
            c.GetInputPort("X_WT_desired").FixValue(context, RigidTransform())
            c.GetInputPort("X_WT_desired_vector").FixValue(
                context, np.concatenate([X_des.translation(), X_des.rotation().matrix().ravel()])
            )
        if vectors == "task":  # the schedule's four vector ports as one: their own inputs hold other values
            task = np.zeros(TASK_VECTOR_SIZE)
            task[TASK_VECTOR_LAYOUT["V_WT_desired"]] = [0.0, 0.0, 0.01, 0.02, 0.0, 0.0]
            task[TASK_VECTOR_LAYOUT["F_desired_T"]] = 0.0
            task[TASK_VECTOR_LAYOUT["force_selection"]] = [0, 0, 0, 0, 0, 1]
            task[TASK_VECTOR_LAYOUT["X_WT_desired_vector"]] = np.concatenate(
                [X_des.translation(), X_des.rotation().matrix().ravel()]
            )
            c.GetInputPort("task_vector").FixValue(context, task)
            c.GetInputPort("V_WT_desired").FixValue(context, np.ones(6))
            c.GetInputPort("F_desired_T").FixValue(context, np.ones(6))
            c.GetInputPort("force_selection").FixValue(context, np.ones(6))
            c.GetInputPort("X_WT_desired_vector").FixValue(context, np.ones(12))
        torques.append(_step(c, context))
    np.testing.assert_array_equal(torques[1], torques[0])
    np.testing.assert_array_equal(torques[2], torques[0])


def test_an_optional_input_given_a_value_after_an_update_is_read(plant):
    """The controller remembers per context which optional inputs have a value (`optional_inputs_present`, computed
    once); one that had none is asked again at every update, so a value fixed later is read, not ignored: the
    torque is then the one of a context that had it from the start, bit for bit, and differs from the first."""
    X, _, _, _ = _kinematics(plant, Q0)
    X_vector = RigidTransform(RollPitchYaw(0.02, 0.0, -0.01), [0.003, 0.0, -0.002]) @ X  # not the typed input's
    vector = np.concatenate([X_vector.translation(), X_vector.rotation().matrix().ravel()])
    c = _controller(plant)
    late = c.CreateDefaultContext()
    _fix(c, late, plant, X_WCn=X)
    before = c.EvalUniquePeriodicDiscreteUpdate(late).get_value(0).copy()  # the typed X_WCn: no vector yet
    c.GetInputPort("X_WCn_vector").FixValue(late, vector)
    after = c.EvalUniquePeriodicDiscreteUpdate(late).get_value(0)
    early = c.CreateDefaultContext()
    _fix(c, early, plant, X_WCn=X)
    c.GetInputPort("X_WCn_vector").FixValue(early, vector)
    np.testing.assert_array_equal(after, c.EvalUniquePeriodicDiscreteUpdate(early).get_value(0))
    assert np.max(np.abs(after - before)) > 1e-3  # N·m: the 3 mm / 1° offset is felt


def test_saturation_and_anti_windup(plant):
    c = _controller(plant)
    context = c.CreateDefaultContext()
    X, _, _, _ = _kinematics(plant, Q0)
    far = RigidTransform(X.rotation(), X.translation() + [0.0, 0.5, 0.0])
    _fix(c, context, plant, X_des=far)
    limits = np.array([150, 150, 150, 28, 28, 28.0])
    tau = _step(c, context)
    assert np.all(np.abs(tau) <= limits + 1e-12) and np.any(np.isclose(np.abs(tau), limits))
    integral_after_first = c.state_group(context, "motion_integral")
    for _ in range(5):
        _step(c, context)
    # Saturated: the integrator does not grow any further.
    np.testing.assert_array_equal(c.state_group(context, "motion_integral"), integral_after_first)


def test_invalid_estimates_hold_the_joints_and_freeze_the_integrator(plant):
    gains = HybridControllerGains(deflection_filter_hz=0.0)
    c = _controller(plant, gains=gains)
    context = c.CreateDefaultContext()
    X, _, _, _ = _kinematics(plant, Q0)
    X_des = RigidTransform(X.rotation(), X.translation() + [0.0, 0.002, 0.0])
    _fix(c, context, plant, X_des=X_des)
    _step(c, context)

    def integrals():
        return np.concatenate([c.state_group(context, "motion_integral"), c.state_group(context, "force_integral")])

    integral = integrals()
    assert np.any(integral != 0)
    # The estimates go bad (NaN pose) with valid = 0: joint-space hold at the q of that moment.
    nan_pose = RigidTransform(X.rotation(), [np.nan] * 3)
    _fix(c, context, plant, valid=0.0, X_WCn=nan_pose, X_des=X_des)
    tau_hold = _step(c, context)
    _, _, tau_g, _ = _kinematics(plant, Q0)
    np.testing.assert_allclose(tau_hold, tau_g, atol=1e-9)
    q1 = Q0 + 0.01
    v1 = np.full(6, 0.1)
    _fix(c, context, plant, q=q1, v=v1, valid=0.0, X_WCn=nan_pose, X_des=X_des)
    tau = _step(c, context)
    _, _, tau_g1, _ = _kinematics(plant, q1)
    np.testing.assert_allclose(tau, tau_g1 + gains.hold_kp * (Q0 - q1) - gains.hold_kd * v1, rtol=1e-9, atol=1e-9)
    assert np.all(np.isfinite(tau))
    np.testing.assert_array_equal(integrals(), integral)


def test_a_hold_in_contact_keeps_pressing_then_resumes(plant):
    """valid = 0 while pressing: the joints are held and the force axis keeps its command through the Jacobian of
    T at its last valid place (joint kinematics only); valid = 1 again: the task-space law resumes."""
    X_CnT = RigidTransform(RollPitchYaw(0.2, -0.1, 0.3), [0.01, -0.02, 0.03])  # T offset and turned from Cn
    c = _controller(plant, X_CnT=X_CnT)
    X, _, _, _ = _kinematics(plant, Q0)
    X_WT = X @ X_CnT
    S = np.array([0, 0, 0, 0, 0, 1.0])  # force along T_desired's z
    press = np.array([0, 0, 0, 0, 0, -2.0])  # N: small enough that no joint saturates (checked below)

    def hold_torque(F_des: np.ndarray) -> np.ndarray:
        context = c.CreateDefaultContext()
        _fix(c, context, plant, X_des=X_WT, F_des=press, S=S)
        _step(c, context)  # one valid, pressing update
        _fix(
            c, context, plant, valid=0.0, X_WCn=RigidTransform(X.rotation(), [np.nan] * 3), X_des=X_WT, F_des=F_des, S=S
        )
        return _step(c, context), context

    tau_a, _ = hold_torque(press)
    tau_b, context = hold_torque(2 * press)
    # Linear in F_desired, everything else equal: the difference is J_WTᵀ applied to the extra press, with Drake's
    # Jacobian of the point T (independent truth; T_desired = T here, so no frame change of the axis).
    context_q = plant.CreateDefaultContext()
    plant.SetPositions(context_q, Q0)
    flange, w = plant.GetFrameByName("flange"), plant.world_frame()
    p_FT = plant.CalcRelativeTransform(context_q, flange, w) @ X_WT.translation()
    J_WT = plant.CalcJacobianSpatialVelocity(context_q, JacobianWrtVariable.kV, flange, p_FT, w, w)
    R_WTd = X_WT.rotation().matrix()
    extra_W = np.concatenate([np.zeros(3), R_WTd @ press[3:]])  # the wrench on the table, world components
    assert np.all(np.abs(tau_b) < 0.9 * c._effort)  # linear regime: no clipping
    np.testing.assert_allclose(tau_b - tau_a, J_WT.T @ extra_W, rtol=1e-9, atol=1e-9)
    assert np.linalg.norm(J_WT.T @ extra_W) > 0.5  # N·m: a real press, not a vanishing difference
    # Back to valid: the hold clears and the task-space law runs again (torque no longer the hold's).
    _fix(c, context, plant, X_des=X_WT, F_des=press, S=S)
    tau_resumed = _step(c, context)
    assert c.state_group(context, "hold_active")[0] == 0.0  # hold_active cleared
    assert np.all(np.isfinite(tau_resumed)) and np.linalg.norm(tau_resumed - tau_a) > 1e-6


def test_deflection_filter_low_passes_the_endpoint_offset(plant):
    link = FlexibleLinkParams.paper_link()
    gains = HybridControllerGains(deflection_filter_hz=2.0)
    c = HybridPositionForceController(
        plant, flange_frame=plant.GetFrameByName("flange"), X_FC0=X_FC0, link=link, gains=gains
    )
    context = c.CreateDefaultContext()
    X, _, _, _ = _kinematics(plant, Q0, link.length)
    _fix(c, context, plant)
    _step(c, context)  # initialises the filter on the straight link
    bent = RigidTransform(X.rotation(), X.translation() + [0.0, 0.0, -0.01])
    _fix(c, context, plant, X_WCn=bent, X_des=X)
    _step(c, context)
    deflection = c.state_group(context, "deflection")
    alpha = 1 - np.exp(-2 * np.pi * 2.0 * 1e-3)
    np.testing.assert_allclose(deflection[3:], [0.0, 0.0, -0.01 * alpha], atol=1e-12)


def test_deflection_filter_starts_at_the_first_periodic_update(plant):
    """At initialisation the sensing inputs may still read their pre-initialisation zeros (a straight, unloaded
    link): the filter must start from the first periodic update's measurement, not from them."""
    link = FlexibleLinkParams.paper_link()
    gains = HybridControllerGains(deflection_filter_hz=2.0)
    c = HybridPositionForceController(
        plant, flange_frame=plant.GetFrameByName("flange"), X_FC0=X_FC0, link=link, gains=gains
    )
    X, _, _, _ = _kinematics(plant, Q0, link.length)
    bent = RigidTransform(X.rotation(), X.translation() + [0.0, 0.0, -0.01])
    builder = DiagramBuilder()
    builder.AddSystem(c)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = c.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    _fix(c, context, plant, X_des=X)  # at initialisation: the straight link (inputs not sampled yet)
    simulator.Initialize()
    # Initialisation computed a torque but did not start the filter.
    assert c.state_group(context, "filter_initialised")[0] == 0.0
    assert np.any(c.state_group(context, "tau") != 0.0)
    _fix(c, context, plant, X_WCn=bent, X_des=X)  # from the first sample on: bent by 10 mm
    simulator.AdvanceTo(1.5e-3)  # the periodic updates at t = 0 and 1 ms (control period 1 ms)
    deflection = c.state_group(context, "deflection")
    # Started at the measured 10 mm and held there (a filter at rest on its input). Started from the straight
    # link at initialisation it would be at −0.01·(1 − (1 − α)²) ≈ −0.5 mm after two updates.
    np.testing.assert_allclose(deflection[3:], [0.0, 0.0, -0.01], atol=1e-12)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"force_selection": [1, 0]}, "force_selection"),
        ({"control_period": 0.0}, "control_period=0.0"),
        ({"gains": HybridControllerGains(kp_translation=-1.0)}, "kp_translation=-1.0"),
    ],
)
def test_bad_arguments_are_named(plant, kwargs, message):
    with pytest.raises(ValueError, match=message):
        HybridPositionForceController(plant, flange_frame=plant.GetFrameByName("flange"), X_FC0=X_FC0, **kwargs)


def test_unfinalised_plant_is_rejected():
    plant = MultibodyPlant(0.0)
    AddUr5e(plant)
    with pytest.raises(ValueError, match="finalised"):
        HybridPositionForceController(plant, flange_frame=plant.GetFrameByName("flange"), X_FC0=X_FC0)


def test_flange_frame_must_be_a_frame_of_the_control_plant(plant):
    other = MultibodyPlant(0.0)
    AddUr5e(other)
    other.Finalize()
    with pytest.raises(ValueError, match=r"flange_frame 'ur5e::flange' belongs to another plant; expected a frame of "):
        HybridPositionForceController(plant, flange_frame=other.GetFrameByName("flange"), X_FC0=X_FC0)
    with pytest.raises(ValueError, match=r"flange_frame='flange'; expected a Frame of control_plant"):
        HybridPositionForceController(plant, flange_frame="flange", X_FC0=X_FC0)


def test_state_groups_are_named_and_actuation_is_the_torque_group(plant):
    c = _controller(plant)
    context = c.CreateDefaultContext()
    sizes = {"tau": 6, "motion_integral": 6, "force_integral": 6, "q_hold": 6, "hold_active": 1}
    sizes |= {"last_selection": 6, "p_FT": 3, "deflection": 6, "filter_initialised": 1}
    # Two Drake state groups: `tau` (served by C++ as `actuation`) and the others in one vector (one state access
    # per update); `state_group` names each.
    assert c.STATE_GROUPS == tuple(sizes) and context.num_discrete_state_groups() == 2
    assert context.get_discrete_state(1).size() == sum(sizes.values()) - 6
    assert {name: c.state_group(context, name).size for name in c.STATE_GROUPS} == sizes
    X, _, _, _ = _kinematics(plant, Q0)
    _fix(c, context, plant, X_des=RigidTransform(X.rotation(), X.translation() + [0.0, 0.0, 0.003]))
    tau = _step(c, context)
    assert np.any(tau != 0.0)
    np.testing.assert_array_equal(tau, c.state_group(context, "tau"))
    with pytest.raises(ValueError, match="state group 'torque'"):
        c.state_group(context, "torque")


def test_gains_are_yaml_loadable():
    from pydrake.common.yaml import yaml_load_typed

    gains = yaml_load_typed(schema=HybridControllerGains, data="kf: 0.25\njoint_damping_rate: 10.0\n")
    assert gains == dc.replace(HybridControllerGains(), kf=0.25, joint_damping_rate=10.0)


def test_in_a_diagram_without_jacobian_input(plant):
    """J_WCn may be left unconnected: the controller then computes the flange-point Jacobian itself."""
    builder = DiagramBuilder()
    c = builder.AddSystem(_controller(plant))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    cc = c.GetMyContextFromRoot(context)
    X, J, tau_g, _ = _kinematics(plant, Q0)
    e = np.array([0.0, 0.0, 0.003])
    _fix(c, cc, plant, X_des=RigidTransform(X.rotation(), X.translation() + e))
    with_J = _step(c, cc)
    np.testing.assert_allclose(
        with_J, tau_g + J.T @ np.concatenate([np.zeros(3), 800.0 * e * (1 + 1.5e-3 / 0.8)]), rtol=1e-9, atol=1e-9
    )
    # A context where J_WCn (and the optional V_WT_desired) are simply not given.
    c3 = _controller(plant)
    cc3 = c3.CreateDefaultContext()
    X_des = RigidTransform(X.rotation(), X.translation() + e)
    c3.GetInputPort("arm_state").FixValue(cc3, np.concatenate([Q0, np.zeros(6)]))
    c3.GetInputPort("X_WCn").FixValue(cc3, X)
    c3.GetInputPort("F_Cno_W").FixValue(cc3, SpatialForce.Zero())
    c3.GetInputPort("valid").FixValue(cc3, [1.0])
    c3.GetInputPort("X_WT_desired").FixValue(cc3, X_des)
    c3.GetInputPort("F_desired_T").FixValue(cc3, np.zeros(6))
    c3.GetInputPort("force_selection").FixValue(cc3, np.zeros(6))
    np.testing.assert_allclose(_step(c3, cc3), with_J, rtol=1e-9, atol=1e-9)


def test_general_geometry_matches_an_independent_computation(plant):
    """T offset and turned from Cn, T_desired turned and displaced from T, a mixed selection, a wrench with a
    moment, desired and actual velocities: the torque equals the Raibert–Craig law computed here from Drake's
    Jacobian of the point T, scipy's rotation vector and the wrench shifted by hand (to round-off)."""
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(1)
    q = np.array([0.0, -1.666, 1.757, -0.092, 1.570, 0.0]) + 0.1 * rng.standard_normal(6)
    v = 0.05 * rng.standard_normal(6)
    context_q = plant.CreateDefaultContext()
    plant.SetPositions(context_q, q)
    flange, w = plant.GetFrameByName("flange"), plant.world_frame()
    X_WF = plant.CalcRelativeTransform(context_q, w, flange)
    X_WCn = X_WF @ X_FC0 @ RigidTransform([1.4, 0, 0])
    X_CnT = RigidTransform(RollPitchYaw(0.3, -0.2, 0.5), [0.05, -0.03, 0.08])
    X_WT = X_WCn @ X_CnT
    X_WTd = RigidTransform(
        RotationMatrix(RollPitchYaw(0.02, 0.01, -0.03)) @ X_WT.rotation(), X_WT.translation() + [0.003, -0.002, 0.004]
    )
    p_FCn = (X_FC0 @ RigidTransform([1.4, 0, 0])).translation()
    J_Cn = plant.CalcJacobianSpatialVelocity(context_q, JacobianWrtVariable.kV, flange, p_FCn, w, w)
    J_T = plant.CalcJacobianSpatialVelocity(
        context_q, JacobianWrtVariable.kV, flange, X_WF.inverse() @ X_WT.translation(), w, w
    )
    S = np.array([0, 1, 0, 0, 1, 1.0])
    F = SpatialForce([0.3, -0.2, 0.1], [1.0, 2.0, 7.0])
    F_des = np.array([0.1, 0.2, -0.1, 0.5, -1.0, -10.0])
    V_des = np.array([0.01, 0, 0.02, 0.01, 0.03, 0])
    g = HybridControllerGains(deflection_filter_hz=0.0, joint_damping_rate=0.0)
    c = HybridPositionForceController(
        plant, flange_frame=plant.GetFrameByName("flange"), X_FC0=X_FC0, X_CnT=X_CnT, gains=g
    )
    context = c.CreateDefaultContext()
    c.GetInputPort("arm_state").FixValue(context, np.concatenate([q, v]))
    c.GetInputPort("X_WCn").FixValue(context, X_WCn)
    c.GetInputPort("F_Cno_W").FixValue(context, F)
    c.GetInputPort("J_WCn").FixValue(context, J_Cn)
    c.GetInputPort("valid").FixValue(context, [1.0])
    c.GetInputPort("X_WT_desired").FixValue(context, X_WTd)
    c.GetInputPort("V_WT_desired").FixValue(context, V_des)
    c.GetInputPort("F_desired_T").FixValue(context, F_des)
    c.GetInputPort("force_selection").FixValue(context, S)
    tau = c.state_group(c.EvalUniquePeriodicDiscreteUpdate(context), "tau")

    R = X_WTd.rotation().matrix()  # R_WTd: everything below in T_desired axes

    def in_Td(x: np.ndarray) -> np.ndarray:
        return np.concatenate([R.T @ x[:3], R.T @ x[3:]])

    e_rot_W = Rotation.from_matrix((X_WTd.rotation() @ X_WT.rotation().inverse()).matrix()).as_rotvec()
    e = in_Td(np.concatenate([e_rot_W, X_WTd.translation() - X_WT.translation()]))
    V_T, V_d = in_Td(J_T @ v), in_Td(V_des)
    f = F.translational()
    m_T = F.rotational() + np.cross(X_WCn.translation() - X_WT.translation(), f)  # the moment about T
    e_F = F_des - (-in_Td(np.concatenate([m_T, f])))  # pressed = minus the wrench on the link
    kp = np.r_[[g.kp_rotation] * 3, [g.kp_translation] * 3]
    ki = np.r_[[g.ki_rotation] * 3, [g.ki_translation] * 3]
    kd = np.r_[[g.kd_rotation] * 3, [g.kd_translation] * 3]
    df = np.r_[[g.force_damping_rotation] * 3, [g.force_damping_translation] * 3]
    dt = 1e-3  # the default control period: one integration step from zero
    W_m = kp * e + ki * e * dt + kd * (V_d - V_T)
    W_f = F_des + g.kf * e_F + g.ki_force * e_F * dt - df * V_T
    W_T = S * W_f + (1 - S) * W_m
    tau_expected = J_T.T @ np.concatenate([R @ W_T[:3], R @ W_T[3:]]) - plant.CalcGravityGeneralizedForces(context_q)
    assert np.all(np.abs(tau_expected) < 0.9 * c._effort)  # unsaturated, so the law itself is compared
    np.testing.assert_allclose(tau, tau_expected, rtol=1e-10, atol=1e-10)


@settings(max_examples=200, deadline=None)
@given(
    axis=st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3).filter(lambda v: np.linalg.norm(v) > 1e-3),
    angle=st.one_of(st.floats(0.0, np.pi), st.sampled_from([0.0, 1e-12, 1e-7, np.pi - 1e-9, np.pi])),
)
def test_compiled_rotation_vector_is_drakes_angle_axis(axis, angle):
    """The control kernel's rotation vector (`_rotation_vector`, hand-written for the compiled step) against Drake's
    `RotationMatrix.ToAngleAxis` (the independent truth; what the controller called before), over every angle up to
    π (where the axis' sign is a choice: there the two rotations must agree instead). Round-off: 1e-12 rad."""
    from pydrake.common.eigen_geometry import AngleAxis

    from flexdrake.control.hybrid_controller import _rotation_vector

    u = np.asarray(axis) / np.linalg.norm(axis)
    R = RotationMatrix(AngleAxis(angle, u))
    got = np.empty(3)
    _rotation_vector(R.matrix(), got)
    reference = R.ToAngleAxis()
    expected = reference.angle() * reference.axis()
    if angle < np.pi - 1e-6:
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)
    else:
        back = RotationMatrix(AngleAxis(np.linalg.norm(got), got / np.linalg.norm(got)))
        np.testing.assert_allclose(back.matrix(), R.matrix(), rtol=0, atol=1e-12)
        assert np.linalg.norm(got) == pytest.approx(reference.angle(), abs=1e-9)


def test_compiled_gravity_and_damping_equal_drakes_from_python(plant, monkeypatch):
    """The controller's gravity forces and inertia-scaled joint damping from its compiled pose pass against the same
    controller taking them from Drake (as it does when a body moves off the chain), over steps that move the arm
    and hold, press and damp: the same torques."""
    import flexdrake.control.hybrid_controller as module

    compiled = _controller(plant)
    monkeypatch.setattr(module, "chain_inertia_from_plant", lambda *args: None)
    drakes = _controller(plant)
    assert compiled._compiled_inertia and not drakes._compiled_inertia
    rng = np.random.default_rng(3)
    contexts = [c.CreateDefaultContext() for c in (compiled, drakes)]
    for k in range(6):
        q, v = Q0 + rng.uniform(-0.3, 0.3, 6), rng.uniform(-0.5, 0.5, 6)
        X, _, _, _ = _kinematics(plant, q)
        X_des = RigidTransform(X.rotation(), X.translation() + rng.uniform(-0.01, 0.01, 3))
        S = np.array([0, 0, 0, 0, 0, k % 2], dtype=float)  # every other step presses along z
        taus = []
        for controller, context in zip((compiled, drakes), contexts, strict=True):
            _fix(controller, context, plant, q=q, v=v, X_des=X_des, S=S, F_des=np.array([0, 0, 0, 0, 0, 5.0]),
                 valid=0.0 if k == 4 else 1.0)  # fmt: skip
            taus.append(_step(controller, context))
        # gravity up to ~50 N·m and M_jj ~1 kg·m², summed in another order: round-off of those (measured 7e-15 N·m)
        np.testing.assert_allclose(taus[0], taus[1], rtol=0, atol=1e-11)
    assert np.abs(taus[0]).max() > 1.0  # torques that carry gravity


@pytest.mark.parametrize("compiled_inertia", [True, False], ids=["compiled_gravity", "drakes_gravity"])
def test_the_packed_step_equals_the_step_it_wraps(plant, monkeypatch, compiled_inertia):
    """`_control_step_flat` (the controller's constants from packed buffers) against `_control_step` given the same
    constants read back with numpy, over steps that move, press, hold and damp: the torque and the memory bitwise
    equal (the 21 hand-written slot indices; with Drake's gravity the inertia slots are empty)."""
    import flexdrake.control.hybrid_controller as module

    if not compiled_inertia:
        monkeypatch.setattr(module, "chain_inertia_from_plant", lambda *args: None)
    controller = _controller(plant, gains=HybridControllerGains(deflection_filter_hz=5.0, joint_damping_rate=2.0))
    assert controller._compiled_inertia is compiled_inertia
    calls: list = []
    flat = checked(module._control_step_flat, module._control_step, module._CONTROL_CONSTANTS, ("tau_out", "memory"),
                   calls)  # fmt: skip
    monkeypatch.setattr(module, "_control_step_flat", flat)
    rng = np.random.default_rng(5)
    context = controller.CreateDefaultContext()
    for k in range(8):
        q, v = Q0 + rng.uniform(-0.3, 0.3, 6), rng.uniform(-0.5, 0.5, 6)
        X, _, _, _ = _kinematics(plant, q)
        X_des = RigidTransform(X.rotation(), X.translation() + rng.uniform(-0.01, 0.01, 3))
        force = SpatialForce(rng.normal(0, 0.1, 3), rng.normal(0, 3.0, 3))
        _fix(controller, context, plant, q=q, v=v, X_des=X_des, F=force, S=np.array([0, 0, 0, 0, 0, k % 2]),
             F_des=np.array([0, 0, 0, 0, 0, -5.0]), valid=0.0 if k == 5 else 1.0)  # fmt: skip
        _step(controller, context)
    assert len(calls) == 8
