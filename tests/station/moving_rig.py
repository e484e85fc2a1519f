"""A moving-arm rig for the fused sensor's tests: the UR5e carrying the paper link through a fast joint move; and
the default scenario's arm and link with the station's sensing, for tests of its wiring."""

import numpy as np
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant
from pydrake.systems.analysis import Simulator
from pydrake.systems.controllers import InverseDynamicsController
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Demultiplexer, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from flexdrake.core.estimator_config import EstimatorConfig
from flexdrake.core.params import FlexibleLinkParams
from flexdrake.sim.imu import ImuNoiseConfig
from flexdrake.sim.models import UR5E_HOME_Q, AddUr5e
from flexdrake.sim.simulated_link import AddFlexibleLink
from flexdrake.sim.strain_gauges import GaugeNoiseConfig, StrainGaugeArray
from flexdrake.station.scenario import Scenario
from flexdrake.station.simulated_sensing import AddSimulatedFlexibleLinkSensing, SimulatedFlexibleLinkSensing
from tests.sampling import sample_outputs

PERIOD = 0.002
"""s: the gauges' and the sensors' sample period."""


def moving_rig(noise: GaugeNoiseConfig | None = None, period: float = PERIOD):
    """The UR5e carrying the paper link through a fast joint move under Drake's C++ InverseDynamicsController, the
    gauges (1 µε white noise unless `noise`, sampled every `period` s), the arm's [q; v] split; returns what the
    tests wire their sensors to."""
    scenario = Scenario()
    link = FlexibleLinkParams.paper_link()
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(scenario.plant_config, builder)
    arm = AddUr5e(plant)
    flange = plant.GetFrameByName("flange", arm)
    X_FC0 = scenario.link.X_FC0.GetDeterministicValue()
    model = AddFlexibleLink(plant, link, flange_frame=flange, X_FC0=X_FC0)
    plant.Finalize()
    control_plant = MultibodyPlant(0.0)
    AddUr5e(control_plant)
    control_plant.Finalize()
    w = 12.0  # rad/s: the PID's triple pole
    controller = builder.AddSystem(
        InverseDynamicsController(control_plant, np.full(6, 3 * w**2), np.full(6, w**3), np.full(6, 3 * w), False)
    )
    q_end = UR5E_HOME_Q + np.array([0.8, -0.3, 0.4, 0.2, 0.5, 0.6])  # ~10 rad/s² peaks over 0.5 s
    move = PiecewisePolynomial.CubicShapePreserving([0.0, 0.5], np.column_stack([UR5E_HOME_Q, q_end]), True)
    reference = builder.AddSystem(TrajectorySource(move, output_derivative_order=1))
    builder.Connect(plant.get_state_output_port(arm), controller.get_input_port_estimated_state())
    builder.Connect(reference.get_output_port(), controller.get_input_port_desired_state())
    builder.Connect(controller.get_output_port_control(), plant.get_actuation_input_port(arm))
    noise = GaugeNoiseConfig(white_noise_stddev=1e-6) if noise is None else noise
    gauges = StrainGaugeArray.AddToBuilder(
        builder=builder, plant=plant, link_model=model, noise=noise, sample_period=period
    )
    split = builder.AddSystem(Demultiplexer([6, 6]))
    builder.Connect(plant.get_state_output_port(arm), split.get_input_port())
    return builder, plant, arm, model, link, control_plant, X_FC0, gauges, split


def run_rig(builder, plant, arm, sensors, duration=0.3, ports=None, period=PERIOD):
    """Simulates with a sampler on each sensor (mid-period of `period`, of `ports` {name: size}; by default the
    motion used, the wrench and `valid`); returns {name: {port: (samples, size) array}}."""
    ports = {"clamp_motion_used": 9, "F_Cno_W_vector": 6, "valid": 1} if ports is None else ports
    samplers = sample_outputs(builder, sensors, ports, period)
    simulator = Simulator(builder.Build())
    plant.SetPositions(plant.GetMyMutableContextFromRoot(simulator.get_mutable_context()), arm, UR5E_HOME_Q)
    simulator.AdvanceTo(duration)
    return {name: {k: np.array(v) for k, v in sampler.samples.items()} for name, sampler in samplers.items()}


def station_sensing(
    builder: DiagramBuilder,
    *,
    sample_period: float,
    inertia: str,
    fused: bool = True,
    imu: ImuNoiseConfig | None = None,
) -> SimulatedFlexibleLinkSensing:
    """The default scenario's plant (UR5e + its link) in `builder` with the station's sensing
    (`AddSimulatedFlexibleLinkSensing`: no baselines, `imu` or the MEMS IMU, `EstimatorConfig(sample_period,
    inertia)`)."""
    scenario = Scenario()
    plant, _ = AddMultibodyPlant(scenario.plant_config, builder)
    arm = AddUr5e(plant)
    model = AddFlexibleLink(plant, scenario.link.load_params(), flange_frame=plant.GetFrameByName("flange", arm),
                            X_FC0=scenario.link.X_FC0.GetDeterministicValue())  # fmt: skip
    plant.Finalize()
    control_plant = MultibodyPlant(0.0)
    AddUr5e(control_plant)
    control_plant.Finalize()
    return AddSimulatedFlexibleLinkSensing(
        builder=builder, plant=plant, control_plant=control_plant, link_model=model,
        flange_frame=plant.GetFrameByName("flange", arm), add_baselines=False, fused=fused,
        estimator=EstimatorConfig(sample_period=sample_period, inertia=inertia),
        imu=ImuNoiseConfig.mems() if imu is None else imu,
    )  # fmt: skip
