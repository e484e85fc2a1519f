"""Cost of the separate IMU chain (issue 12's `inertia: imu` with the separate systems) inside a running
simulation, before and after its move to Drake's C++ primitives.

The station's fused sensing no longer uses this chain: `FlexibleLinkSensor` computes the IMU's readings, noise and
filters in its own update (`imu_from_kinematics`, `core.imu_readout`), and `bench_dynamic_wrench.py` measures that
compensation's cost against the target. This benchmark stays for the chain that the separate systems and users'
own diagrams wire (`station.simulated_sensing._add_clamp_motion`).

The diagram: the UR5e carrying the paper link (the default segment count) on the sims' plant (1 ms "lagged" steps,
unsampled output ports), driven by Drake's C++ InverseDynamicsController through a joint move (as
`bench_dynamic_wrench.py`'s cost rows). Variants, each timed in this process:

- `plant`: nothing else;
- `sensors`: + Drake's `Accelerometer` and `Gyroscope` at {C0}, each read by a C++ `ZeroOrderHold` at the gauges'
  period (the ideal IMU: what any IMU chain pays before its own systems);
- `before`: + the previous chain: `ImuNoise` as a Python LeafSystem (bias + white noise computed on demand per
  output), the gyro pre-filter (C++ `LinearSystem`) and `ClampMotionFromImu` as a Python LeafSystem (one periodic
  update per sample); both reproduced below as they were;
- `after`: + today's chain, as `station.simulated_sensing._add_clamp_motion` wires it: `sim.imu.ImuNoise` and
  `systems.clamp_motion.ClampMotionFromImu`, Diagrams of C++ primitives, and the same pre-filter;
- `noise_before` / `noise_after`, `motion_before` / `motion_after`: `sensors` + one part alone (the noise, read by
  two C++ holds; the clamp motion on the ideal readings, read by one), to split the chain's cost;
- `noise_random_source`: the noise as Drake's `RandomSource` → `Multiplexer` → `AffineSystem` → `Demultiplexer`,
  the alternative not taken (its default context is seeded by a per-process construction counter, not by the
  scenario's seed: `sim.imu`'s docstring), for its cost.

The chains' output `clamp_motion` is read by a C++ `ZeroOrderHold` at the gauges' period (the consumer's one read
per sample) and `gravity_C0` is a constant. The station's MEMS IMU (`ImuNoiseConfig.mems()`), 500 Hz (the main
job's gauges). Interleaved, `--repeats` times; each run timed in 0.1 s slices, best per slice over the repeats.
Reported: ms of wall time per simulated second, the chains' increments over `plant` and over `sensors`, and those as a
fraction of the plant step (issue 12's target for the whole compensation: ≤ 5 % of the plant step).

    ./run python -m benchmarks.bench_imu_chain [--repeats 5] [--duration 1.0]

Writes benchmarks/results/imu_chain.json.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
from pydrake.common import RandomDistribution
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, Context, DiagramBuilder, DiscreteValues, LeafSystem
from pydrake.systems.primitives import (
    AffineSystem,
    ConstantVectorSource,
    Demultiplexer,
    LinearSystem,
    Multiplexer,
    RandomSource,
    ZeroOrderHold,
)

from benchmarks._common import moving_ur5e_with_link, print_table, write_json
from flexdrake.core.params import FlexibleLinkParams
from flexdrake.sim.imu import ImuNoise, ImuNoiseConfig
from flexdrake.sim.models import UR5E_HOME_Q
from flexdrake.station.simulated_sensing import GYRO_PREFILTER_TIME_CONSTANT, AddIdealImu
from flexdrake.systems.clamp_motion import ClampMotionFromImu

PERIOD = 2e-3  # s, the main job's gauges
SLICE = 0.1  # s
VARIANTS = (
    "plant",
    "sensors",
    "noise_before",
    "noise_after",
    "noise_random_source",
    "motion_before",
    "motion_after",
    "before",
    "after",
)
TARGET = 0.05  # of the plant step


class _PythonImuNoise(LeafSystem):
    """The previous `ImuNoise`: bias + white noise added on demand in Python (the noise of sample k a pure function
    of (seed, k), drawn in blocks of 1024)."""

    def __init__(self, config: ImuNoiseConfig, sample_period: float) -> None:
        super().__init__()
        reference = ImuNoise(config, sample_period=sample_period)  # the same σ and bias
        self._sigma, self._bias, self._period, self._seed = reference.noise_stddev, reference.bias, sample_period, 0
        self._block_index, self._block = None, np.zeros((0, 6))
        inputs = [
            self.DeclareVectorInputPort("specific_force_true", 3),
            self.DeclareVectorInputPort("angular_velocity_true", 3),
        ]
        for i, name in enumerate(("specific_force", "angular_velocity")):
            self.DeclareVectorOutputPort(
                name,
                3,
                lambda context, output, i=i: self._calc(context, output, i, inputs[i]),
                prerequisites_of_calc={self.time_ticket(), inputs[i].ticket()},
            )

    def _calc(self, context: Context, output: BasicVector, i: int, port) -> None:
        sl = slice(3 * i, 3 * i + 3)
        k = max(0, math.floor(context.get_time() / self._period + 1e-9))
        block, row = divmod(k, 1024)
        if block != self._block_index:
            self._block = np.random.default_rng([self._seed, 0x1A0, block]).standard_normal((1024, 6))
            self._block_index = block
        output.SetFromVector(port.Eval(context) + self._bias[sl] + self._sigma[sl] * self._block[row][sl])


class _PythonClampMotionFromImu(LeafSystem):
    """The previous `ClampMotionFromImu`: one Python periodic update per sample, the output held in state."""

    def __init__(self, sample_period: float, filter_time_constant: float = 0.005) -> None:
        super().__init__()
        self._period = sample_period
        self._gain = 1.0 - math.exp(-sample_period / filter_time_constant)
        self._m = self.DeclareVectorInputPort("specific_force", 3)
        self._w = self.DeclareVectorInputPort("angular_velocity", 3)
        self._g = self.DeclareVectorInputPort("gravity_C0", 3)
        self._filter = self.DeclareDiscreteState(7)
        self._motion = self.DeclareDiscreteState(9)
        self.DeclareStateOutputPort("clamp_motion", self._motion)
        self.DeclarePeriodicDiscreteUpdateEvent(sample_period, 0.0, self._update)
        self.DeclareInitializationDiscreteUpdateEvent(self._update)

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        omega = self._w.Eval(context)
        state = discrete_state.get_mutable_value(self._filter)
        if state[6] > 0.5:
            state[3:6] += self._gain * ((omega - state[:3]) / self._period - state[3:6])
        state[6], state[:3] = 1.0, omega
        motion = discrete_state.get_mutable_value(self._motion)
        motion[:3] = self._m.Eval(context) + self._g.Eval(context)
        motion[3:6] = omega
        motion[6:] = state[3:6]


def build(variant: str, duration: float):
    """(diagram, context) of one variant."""
    builder = DiagramBuilder()
    link = FlexibleLinkParams.paper_link()
    plant, arm, model, _control_plant, _flange = moving_ur5e_with_link(builder, link, duration)
    if variant != "plant":
        m, omega = AddIdealImu(builder, plant, model, "link")
        if variant == "sensors":
            for port in (m, omega):
                hold = builder.AddSystem(ZeroOrderHold(PERIOD, 3))
                builder.Connect(port, hold.get_input_port())
        elif variant.startswith("noise_"):  # the noise alone, its outputs read at the gauges' period
            imu = ImuNoiseConfig.mems()
            python = variant == "noise_before"
            noise = builder.AddSystem(_PythonImuNoise(imu, PERIOD) if python else ImuNoise(imu, sample_period=PERIOD))
            builder.Connect(m, noise.GetInputPort("specific_force_true"))
            builder.Connect(omega, noise.GetInputPort("angular_velocity_true"))
            for name in ("specific_force", "angular_velocity"):
                hold = builder.AddSystem(ZeroOrderHold(PERIOD, 3))
                builder.Connect(noise.GetOutputPort(name), hold.get_input_port())
        elif variant == "noise_random_source":  # the alternative not taken: Drake's RandomSource (module docstring)
            source = builder.AddSystem(RandomSource(RandomDistribution.kGaussian, 6, PERIOD))
            inputs = builder.AddSystem(Multiplexer([3, 3, 6]))
            builder.Connect(m, inputs.get_input_port(0))
            builder.Connect(omega, inputs.get_input_port(1))
            builder.Connect(source.get_output_port(), inputs.get_input_port(2))
            reference = ImuNoise(ImuNoiseConfig.mems(), sample_period=PERIOD)
            D = np.hstack([np.eye(6), np.diag(reference.noise_stddev)])
            readings = builder.AddSystem(
                AffineSystem(np.zeros((0, 0)), np.zeros((0, 12)), np.zeros(0), np.zeros((6, 0)), D, reference.bias)
            )
            builder.Connect(inputs.get_output_port(), readings.get_input_port())
            outputs = builder.AddSystem(Demultiplexer([3, 3]))
            builder.Connect(readings.get_output_port(), outputs.get_input_port())
            for k in range(2):
                hold = builder.AddSystem(ZeroOrderHold(PERIOD, 3))
                builder.Connect(outputs.get_output_port(k), hold.get_input_port())
        elif variant.startswith("motion_"):  # the clamp motion alone, on the ideal readings
            python = variant == "motion_before"
            motion = builder.AddSystem(
                _PythonClampMotionFromImu(PERIOD) if python else ClampMotionFromImu(sample_period=PERIOD)
            )
            builder.Connect(m, motion.GetInputPort("specific_force"))
            builder.Connect(omega, motion.GetInputPort("angular_velocity"))
            gravity = builder.AddSystem(ConstantVectorSource(np.array([0.0, 0.0, -9.81])))
            builder.Connect(gravity.get_output_port(), motion.GetInputPort("gravity_C0"))
            hold = builder.AddSystem(ZeroOrderHold(PERIOD, 9))
            builder.Connect(motion.GetOutputPort("clamp_motion"), hold.get_input_port())
        else:
            imu = ImuNoiseConfig.mems()
            python = variant == "before"
            noise = builder.AddSystem(_PythonImuNoise(imu, PERIOD) if python else ImuNoise(imu, sample_period=PERIOD))
            builder.Connect(m, noise.GetInputPort("specific_force_true"))
            builder.Connect(omega, noise.GetInputPort("angular_velocity_true"))
            a = math.exp(-PERIOD / GYRO_PREFILTER_TIME_CONSTANT)
            eye = np.eye(3)
            prefilter = builder.AddSystem(LinearSystem(a * eye, (1 - a) * eye, a * eye, (1 - a) * eye, PERIOD))
            builder.Connect(noise.GetOutputPort("angular_velocity"), prefilter.get_input_port())
            motion = builder.AddSystem(
                _PythonClampMotionFromImu(PERIOD) if python else ClampMotionFromImu(sample_period=PERIOD)
            )
            builder.Connect(noise.GetOutputPort("specific_force"), motion.GetInputPort("specific_force"))
            builder.Connect(prefilter.get_output_port(), motion.GetInputPort("angular_velocity"))
            gravity = builder.AddSystem(ConstantVectorSource(np.array([0.0, 0.0, -9.81])))
            builder.Connect(gravity.get_output_port(), motion.GetInputPort("gravity_C0"))
            hold = builder.AddSystem(ZeroOrderHold(PERIOD, 9))
            builder.Connect(motion.GetOutputPort("clamp_motion"), hold.get_input_port())
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant.SetPositions(plant.GetMyMutableContextFromRoot(context), arm, UR5E_HOME_Q)
    return diagram, context


def slices(built, duration: float) -> np.ndarray:
    diagram, context = built
    simulator = Simulator(diagram, context.Clone())
    simulator.Initialize()
    times = []
    for k in range(1, math.ceil(duration / SLICE - 1e-9) + 1):
        start = time.perf_counter()
        simulator.AdvanceTo(min(k * SLICE, duration))
        times.append(time.perf_counter() - start)
    return np.array(times)


def measure(repeats: int, duration: float) -> dict:
    built = {v: build(v, duration) for v in VARIANTS}
    best: dict[str, np.ndarray | None] = dict.fromkeys(VARIANTS)
    for _ in range(repeats):  # interleaved
        for v in VARIANTS:
            t = slices(built[v], duration)
            best[v] = t if best[v] is None else np.minimum(best[v], t)
    ms = {v: 1e3 * float(best[v].sum()) / duration for v in VARIANTS}  # ms per simulated second
    out = {f"{v}_ms_per_simulated_s": ms[v] for v in VARIANTS}
    plant = ms["plant"]
    for v in ("before", "after"):
        out[f"{v}_chain_ms_per_simulated_s"] = ms[v] - plant
        out[f"{v}_chain_fraction_of_plant"] = (ms[v] - plant) / plant
        out[f"{v}_own_systems_ms_per_simulated_s"] = ms[v] - ms["sensors"]
        out[f"{v}_own_systems_fraction_of_plant"] = (ms[v] - ms["sensors"]) / plant
        out[f"{v}_us_per_sample"] = 1e3 * (ms[v] - plant) * PERIOD
    out["sensors_fraction_of_plant"] = (ms["sensors"] - plant) / plant
    for part in ("noise", "motion"):  # each part alone, over the sensors (the readers of its outputs included)
        for v in ("before", "after"):
            out[f"{part}_{v}_ms_per_simulated_s"] = ms[f"{part}_{v}"] - ms["sensors"]
    out["noise_random_source_ms_per_simulated_s"] = ms["noise_random_source"] - ms["sensors"]
    out["after_over_before_chain"] = (ms["after"] - plant) / (ms["before"] - plant)
    out["after_chain_le_5pct_of_plant"] = bool(out["after_chain_fraction_of_plant"] <= TARGET)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=5, help="interleaved runs per variant; the best slice counts")
    parser.add_argument("--duration", type=float, default=1.0, help="simulated seconds per run")
    args = parser.parse_args()
    r = measure(args.repeats, args.duration)
    print_table(
        f"IMU chain cost, 500 Hz, the station's MEMS IMU ({args.repeats} interleaved repeats of {args.duration} s)",
        ["variant", "ms / simulated s", "chain (− plant)", "% of plant", "own systems (− sensors)", "% of plant"],
        [["plant", f"{r['plant_ms_per_simulated_s']:.1f}", "", "", "", ""],
         ["sensors (Drake accelerometer + gyroscope)", f"{r['sensors_ms_per_simulated_s']:.1f}",
          f"{r['sensors_ms_per_simulated_s'] - r['plant_ms_per_simulated_s']:.1f}",
          f"{100 * r['sensors_fraction_of_plant']:.1f}", "", ""]]
        + [[f"{v} ({'Python noise + clamp motion' if v == 'before' else 'C++ Diagrams'})",
            f"{r[f'{v}_ms_per_simulated_s']:.1f}", f"{r[f'{v}_chain_ms_per_simulated_s']:.1f}",
            f"{100 * r[f'{v}_chain_fraction_of_plant']:.1f}", f"{r[f'{v}_own_systems_ms_per_simulated_s']:.1f}",
            f"{100 * r[f'{v}_own_systems_fraction_of_plant']:.1f}"] for v in ("before", "after")],
    )  # fmt: skip
    print_table(
        "each part alone (ms / simulated s over `sensors`, its readers included)",
        ["part", "before (Python)", "after (C++)", "after / before"],
        [[part, f"{r[f'{part}_before_ms_per_simulated_s']:.1f}", f"{r[f'{part}_after_ms_per_simulated_s']:.1f}",
          f"{r[f'{part}_after_ms_per_simulated_s'] / r[f'{part}_before_ms_per_simulated_s']:.2f}"]
         for part in ("noise", "motion")]
        + [["noise by Drake's RandomSource (not taken: unseeded default contexts)", "",
            f"{r['noise_random_source_ms_per_simulated_s']:.1f}",
            f"{r['noise_random_source_ms_per_simulated_s'] / r['noise_before_ms_per_simulated_s']:.2f}"]],
    )  # fmt: skip
    print(
        f"\nafter / before (chain): {r['after_over_before_chain']:.2f}; per 2 ms sample: before "
        f"{r['before_us_per_sample']:.0f} µs, after {r['after_us_per_sample']:.0f} µs; target (whole compensation "
        f"≤ 5 % of the plant step): the IMU chain alone is {100 * r['after_chain_fraction_of_plant']:.1f} % -> "
        f"{'pass' if r['after_chain_le_5pct_of_plant'] else 'FAIL'} (the separate chain; the station's fused sensor "
        "reads its IMU in its own update: benchmarks/bench_dynamic_wrench.py)"
    )
    write_json("imu_chain", {"period_s": PERIOD, "repeats": args.repeats, "duration_s": args.duration, **r})


if __name__ == "__main__":
    main()
