"""The flexible-arm station: its exported ports, its initial pose, and a user's own controller driving it."""

import dataclasses as dc

import numpy as np
import pytest
from pydrake.common.value import Value
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import LogVectorOutput, ZeroOrderHold

from flexdrake.station import hybrid_force_run
from flexdrake.station.flexible_arm_station import MakeControlPlant, MakeFlexibleArmStation, probe_contact_truth
from flexdrake.station.scenario import load_scenario

EXPECTED_PORTS = {
    "ur5e.state",
    "flexdrake.X_WCn",
    "flexdrake.F_Cno_W",
    "flexdrake.J_WCn",
    "flexdrake.valid",
    "flexdrake.X_WC0",
    "flexdrake.X_C0Cn",
    "flexdrake.F_Cno_Cn",
    "flexdrake.F_Cno_C0",
    "flexdrake.shape_C0",
    "flexdrake.gravity_C0",
    "flexdrake.F_Cno_C0_std",
    "flexdrake.residual_ratio",
    "flexdrake.X_WCn_vector",
    "flexdrake.F_Cno_W_vector",
    "flexdrake.J_WCn_vector",
    "flexdrake.X_WC0_vector",
    "flexdrake.X_C0Cn_vector",
    "flexdrake.F_Cno_Cn_vector",
    "flexdrake.F_Cno_C0_vector",
    "flexdrake.clamp_motion_used",
    "flexdrake.held_by_contact",
    "baseline.X_WCn",
    "baseline.F_Cno_W",
    "baseline.J_WCn",
    "baseline.valid",
    "gauges.strains",
    "gauges.strains_true",
    "truth.X_WCn",
    "truth.X_WCn_vector",
    "truth.X_WCn_at_gauges_vector",
    "truth.contact_force_W",
    "truth.in_contact",
    "plant.link_generalized_contact_forces",
    "plant.state",
    "plant.contact_results",
    "plant.body_poses",
    "plant.reaction_forces",
}


@pytest.fixture(scope="module")
def scenario():
    return load_scenario(data=hybrid_force_run.DEFAULT_SCENARIO)


def test_exported_ports_and_initial_pose(scenario):
    station = MakeFlexibleArmStation(scenario)
    outputs = {station.get_output_port(i).get_name() for i in range(station.num_output_ports())}
    inputs = {station.get_input_port(i).get_name() for i in range(station.num_input_ports())}
    assert outputs == EXPECTED_PORTS
    assert inputs == {"ur5e.actuation"}
    context = station.CreateDefaultContext()
    # The initial joint positions put the flange where the scenario asks (IK to 1e-10).
    plant = MakeControlPlant(scenario)
    pc = plant.CreateDefaultContext()
    plant.SetPositions(pc, station.GetOutputPort("ur5e.state").Eval(context)[:6])
    X_WF = plant.CalcRelativeTransform(pc, plant.world_frame(), plant.GetFrameByName("flange"))
    X_want = scenario.arm.initial_flange_pose.GetDeterministicValue()
    np.testing.assert_allclose(X_WF.translation(), X_want.translation(), atol=1e-9)
    np.testing.assert_allclose(X_WF.rotation().matrix(), X_want.rotation().matrix(), atol=1e-9)
    # The link's endpoint lies L + 2 cm (adapter) beyond the flange along the flange's z axis, straight at t = 0.
    X_WCn = station.GetOutputPort("truth.X_WCn").Eval(context)
    np.testing.assert_allclose(X_WCn.translation(), X_WF @ np.array([0, 0, 1.42]), atol=1e-12)


def test_a_short_run_estimates_the_true_endpoint(scenario):
    station = MakeFlexibleArmStation(scenario)
    builder = DiagramBuilder()
    builder.AddSystem(station)
    plant = MakeControlPlant(scenario)

    class GravityHold(LeafSystem):
        """Holds the arm against gravity (arm-only model; the link sags a little under its own weight)."""

        def __init__(self):
            super().__init__()
            self._context = plant.CreateDefaultContext()
            self.DeclareVectorInputPort("state", 12)
            self.DeclareVectorOutputPort("tau", 6, self._calc)

        def _calc(self, context, out: BasicVector):
            x = self.get_input_port().Eval(context)
            plant.SetPositions(self._context, x[:6])
            out.SetFromVector(-plant.CalcGravityGeneralizedForces(self._context) - 20.0 * x[6:])

    hold = builder.AddSystem(GravityHold())
    builder.Connect(station.GetOutputPort("ur5e.state"), hold.get_input_port())
    builder.Connect(hold.get_output_port(), station.GetInputPort("ur5e.actuation"))
    # The estimate holds the gauge instant t_k's pose (the sensor reads the strains and q of the plant state before
    # the plant's step at t_k: docs/simulation.md section 3); the truth port is computed from the current state, one
    # or more plant steps later. Compare like with like: the truth sampled at the same instants (a C++ hold of the
    # same period and offset samples the same pre-step state at t_k).
    truth_at_gauges = builder.AddSystem(ZeroOrderHold(scenario.estimator.sample_period, Value(RigidTransform())))
    builder.Connect(station.GetOutputPort("truth.X_WCn"), truth_at_gauges.get_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(0.05)
    sc = station.GetMyContextFromRoot(simulator.get_context())
    true_now = station.GetOutputPort("truth.X_WCn").Eval(sc)
    true_at_t_k = truth_at_gauges.get_output_port().Eval(truth_at_gauges.GetMyContextFromRoot(simulator.get_context()))
    est = station.GetOutputPort("flexdrake.X_WCn").Eval(sc)
    rigid = station.GetOutputPort("baseline.X_WCn").Eval(sc)
    assert station.GetOutputPort("flexdrake.valid").Eval(sc)[0] == 1.0
    # The estimator's gravity input (selfweight="model"): the plant's gravity, a rotation away.
    assert np.linalg.norm(station.GetOutputPort("flexdrake.gravity_C0").Eval(sc)) == pytest.approx(9.81, rel=1e-12)
    # The link is sagging and ringing (~2 mm); the straight-link baseline (the current q) misses the sag.
    sag = np.linalg.norm(true_now.translation() - rigid.translation())
    assert sag > 1e-3
    # flexdrake follows it to the gauges' 1 µε noise level, σ ≈ 0.04 mm per transverse axis at the tip
    # (docs/math.md section 3), so the error's norm exceeds 0.2 mm with probability exp(−(0.2/0.04)²/2) ≈ 4e-6
    # (measured over this run's first 0.1 s: 0.06 mm RMS, at most 0.14 mm). Against the truth after the step (the
    # earlier comparison) the error was the tip's travel between the instants instead: 0.32 mm RMS.
    assert np.linalg.norm(true_at_t_k.translation() - est.translation()) < 0.2e-3


class CartesianImpedance(LeafSystem):
    """A user's own minimal controller: τ = g(q) + Jᵀ K (p_desired − p) − c diag(M) v, on the station's ports."""

    def __init__(self, plant, p_desired: np.ndarray, stiffness: float = 300.0):
        super().__init__()
        self._plant = plant
        self._context = plant.CreateDefaultContext()
        self._p_desired = p_desired
        self._k = stiffness
        self._state = self.DeclareVectorInputPort("state", 12)
        self._X = self.DeclareAbstractInputPort("X_WCn", __import__("pydrake").common.value.Value(RigidTransform()))
        self._J = self.DeclareAbstractInputPort(
            "J_WCn", __import__("pydrake").common.value.AbstractValue.Make(np.zeros((6, 6)))
        )
        self.DeclareVectorOutputPort("tau", 6, self._calc)

    def _calc(self, context, out: BasicVector):
        x = self._state.Eval(context)
        self._plant.SetPositions(self._context, x[:6])
        J = self._J.Eval(context)
        f = self._k * (self._p_desired - self._X.Eval(context).translation())
        M = self._plant.CalcMassMatrix(self._context)
        tau = -self._plant.CalcGravityGeneralizedForces(self._context) + J[3:].T @ f - 30.0 * M.diagonal() * x[6:]
        out.SetFromVector(tau)


def test_bring_your_own_controller_makes_contact(scenario):
    """The station's ports are the whole interface: a controller written here presses the probe on the table."""
    station = MakeFlexibleArmStation(scenario)
    builder = DiagramBuilder()
    builder.AddSystem(station)
    plant = MakeControlPlant(scenario)
    context = station.CreateDefaultContext()
    p0 = station.GetOutputPort("truth.X_WCn").Eval(context).translation()
    table_z = scenario.table.X_WT.GetDeterministicValue().translation()[2]
    target = np.array([p0[0], p0[1], table_z - 0.02])  # 2 cm below the table surface: it must press
    controller = builder.AddSystem(CartesianImpedance(plant, target))
    builder.Connect(station.GetOutputPort("ur5e.state"), controller.GetInputPort("state"))
    builder.Connect(station.GetOutputPort("flexdrake.X_WCn"), controller.GetInputPort("X_WCn"))
    builder.Connect(station.GetOutputPort("flexdrake.J_WCn"), controller.GetInputPort("J_WCn"))
    builder.Connect(controller.get_output_port(), station.GetInputPort("ur5e.actuation"))
    force_log = LogVectorOutput(station.GetOutputPort("truth.contact_force_W"), builder, publish_period=0.01)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(1.5)
    log = force_log.FindLog(simulator.get_context())
    normal = log.data()[2]
    # Contact is made and held: K·(gap + 2 cm) ≈ 300 N/m × 6 cm ≈ 18 N, less what the soft link takes up.
    assert normal[0] == 0.0  # not in contact at the start
    assert normal[-10:].min() > 1.0


def test_a_conflicting_gauge_seed_is_rejected(scenario):
    conflicting = dc.replace(scenario, gauges=dc.replace(scenario.gauges, seed=scenario.random_seed + 1))
    with pytest.raises(ValueError, match=r"gauges\.seed=8 differs from random_seed=7"):
        MakeFlexibleArmStation(conflicting)


def test_the_truth_at_the_gauge_instants_comes_with_flexdrakes_sensing(scenario):
    """`truth.X_WCn_at_gauges_vector` (what flexdrake's estimate is scored against) is built with flexdrake's
    sensing only, and after initialisation it is the truth of the initial state."""
    baseline = MakeFlexibleArmStation(scenario, estimates="baseline")
    assert not baseline.HasOutputPort("truth.X_WCn_at_gauges_vector")
    station = MakeFlexibleArmStation(scenario, estimates="flexdrake")
    context = station.CreateDefaultContext()
    station.ExecuteInitializationEvents(context)
    np.testing.assert_array_equal(
        station.GetOutputPort("truth.X_WCn_at_gauges_vector").Eval(context),
        station.GetOutputPort("truth.X_WCn_vector").Eval(context),
    )


@pytest.mark.parametrize("start", [0.0, 0.0013])  # on the gauges' 2 ms grid, and between two of its instants
def test_the_held_state_gives_the_sampled_truth_from_any_start(scenario, start):
    """A station built with `truth="ports"` holds the plant's state at the gauge instants (a C++ ZeroOrderHold)
    instead of sampling the truth pose in Python; `run_support.truth_from_logs` turns the logged hold into the
    sampled truth's rows, bit for bit, including the rows logged before the hold's first update (its zeros: at the
    initial instant only, from a start on the sample grid; up to the first sample instant from another), which
    hold the initial state's pose. The arm falls under gravity without torque, so every row differs."""
    from flexdrake.station.run_support import collect_logs, log_vector_ports, truth_from_logs, truth_log_ports

    logs = {}
    for truth in ("ports", "systems"):
        builder = DiagramBuilder()
        station = builder.AddSystem(MakeFlexibleArmStation(scenario, estimates="flexdrake", truth=truth))
        ports = truth_log_ports(builder, station, scenario, at_gauges=True, contact=False)
        loggers = log_vector_ports(builder, ports, 1e-3)
        diagram = builder.Build()
        simulator = Simulator(diagram)
        context = simulator.get_mutable_context()
        context.SetTime(start)
        station.GetInputPort("ur5e.actuation").FixValue(station.GetMyMutableContextFromRoot(context), np.zeros(6))
        simulator.Initialize()
        simulator.AdvanceTo(start + 0.012)
        logs[truth] = truth_from_logs(station, collect_logs(loggers, simulator.get_context()))
    held, sampled = logs["ports"]["X_WCn_true_at_gauges"], logs["systems"]["X_WCn_true_at_gauges"]
    np.testing.assert_array_equal(held, sampled)
    np.testing.assert_array_equal(logs["ports"]["X_WCn_true"], logs["systems"]["X_WCn_true"])
    t = logs["ports"]["t"]
    # Logged before the hold's first update: the initial instant's row (start 0); from 1.3 ms the logger's first
    # row, 2 ms, which precedes that instant's updates (the first sample and the plant's first step).
    before = t <= (0.0 if start == 0.0 else 0.002) + 1e-9
    assert before.sum() == 1 and t[0] == (0.0 if start == 0.0 else pytest.approx(0.002, abs=1e-12))
    np.testing.assert_array_equal(held[before], np.repeat(logs["ports"]["X_WCn_true"][:1], before.sum(), axis=0))
    assert np.all(np.abs(np.diff(logs["ports"]["X_WCn_true"][:, 2])) > 0)  # moving: the rows tell instants apart


def test_the_node_joint_is_a_scenario_key_with_the_same_rest(scenario):
    """`link.node_joint` reaches the station's link; ball and revolute nodes give the same sag of the link at rest
    under its own weight (the same statics: the equilibrium's tolerance, 1e-13 rad per node, ~1e-12 m at the tip;
    1e-10 m asserted),
    and the contact truth from logged ports works with either (the link's joints move the probe in six directions)."""
    import dataclasses as dc

    tips = []
    for node_joint in ("ball", "revolute"):
        variant = dc.replace(scenario, link=dc.replace(scenario.link, node_joint=node_joint))
        station = MakeFlexibleArmStation(variant)
        plant = station.GetSubsystemByName("plant")
        link_joints = plant.GetJointIndices(plant.GetModelInstanceByName("flexible_link"))
        joint_types = {plant.get_joint(j).type_name() for j in link_joints}
        assert ("ball_rpy" in joint_types) == (node_joint == "ball")
        assert probe_contact_truth(station) is not None
        tips.append(hybrid_force_run.rest_state(variant)[1])
    np.testing.assert_allclose(tips[0], tips[1], rtol=0, atol=1e-10)
