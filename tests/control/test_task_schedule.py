"""TaskSchedule / TaskScheduleSource: profiles, velocities, force ramps, validation; the source's C++ trajectory
against `TaskSchedule.evaluate` and `orientation`."""

import dataclasses as dc

import numpy as np
import pytest

from flexdrake.control.task_schedule import TASK_VECTOR_LAYOUT, TaskPhase, TaskSchedule, TaskScheduleSource


def _schedule() -> TaskSchedule:
    return TaskSchedule(
        start_position=[0.0, 0.0, 1.0],
        phases=[
            TaskPhase(name="move", duration=2.0, position=[0.2, 0.0, 1.0]),
            TaskPhase(name="press", duration=1.0, wrench_T=[0, 0, 0, 0, 0, -10.0], force_ramp=0.5,
                      force_axes=[False] * 5 + [True]),
            TaskPhase(name="slide", duration=4.0, position=[0.2, 0.4, 1.0], wrench_T=[0, 0, 0, 0, 0, -10.0],
                      force_axes=[False] * 5 + [True], profile="linear"),
        ],
    )  # fmt: skip


def test_positions_velocities_and_ramps():
    s = _schedule()
    p = s.evaluate(0.0)[0]
    np.testing.assert_allclose(p, [0, 0, 1.0])
    np.testing.assert_allclose(s.evaluate(2.0)[0], [0.2, 0, 1.0], atol=1e-12)  # end of the min-jerk move
    # Minimum jerk: half way at mid-time, peak speed 1.875 × the average.
    p_mid, v_mid, _, _ = s.evaluate(1.0)
    np.testing.assert_allclose(p_mid, [0.1, 0, 1.0], atol=1e-12)
    assert v_mid[0] == pytest.approx(1.875 * 0.2 / 2.0)
    # Velocity is the derivative of position (central differences, h = 1e-6 s: error O(h²)).
    for t in (0.3, 1.7, 3.5, 6.2):
        h = 1e-6
        fd = (s.evaluate(t + h)[0] - s.evaluate(t - h)[0]) / (2 * h)
        np.testing.assert_allclose(s.evaluate(t)[1], fd, atol=1e-7)
    # Press: the wrench ramps linearly over 0.5 s, the z axis is force-controlled.
    np.testing.assert_allclose(s.evaluate(2.25)[2], [0, 0, 0, 0, 0, -5.0])
    np.testing.assert_array_equal(s.evaluate(2.25)[3], [0, 0, 0, 0, 0, 1])
    # Linear slide: constant 0.1 m/s along y, from its very first instant (a controller sampling at the phase's
    # start gets the feed-forward too).
    np.testing.assert_allclose(s.evaluate(4.0)[1], [0, 0.1, 0])
    np.testing.assert_allclose(s.evaluate(3.0)[1], [0, 0.1, 0])
    # The commanded wrench is continuous across every phase boundary.
    for t_boundary in (2.0, 3.0):
        np.testing.assert_allclose(s.evaluate(t_boundary - 1e-9)[2], s.evaluate(t_boundary)[2], atol=1e-7)
    np.testing.assert_allclose(s.evaluate(5.0)[0], [0.2, 0.2, 1.0], atol=1e-12)
    # After the end: the last target, at rest.
    p, v, w, _ = s.evaluate(100.0)
    np.testing.assert_allclose(p, [0.2, 0.4, 1.0])
    np.testing.assert_allclose(v, 0.0)
    np.testing.assert_allclose(w, [0, 0, 0, 0, 0, -10.0])
    assert s.duration == 7.0 and s.phase_at(2.5) == 1 and s.phase_start(2) == 3.0
    assert s.phase_index("slide") == 2


PORTS = ("X_WT_desired", "V_WT_desired", "F_desired_T", "force_selection", "phase", "X_WT_desired_vector")
"""Every schedule's output ports, in order (a schedule that never turns T adds `task_vector`)."""


def test_source_ports():
    src = TaskScheduleSource(_schedule())
    context = src.CreateDefaultContext()
    context.SetTime(4.0)
    names = [src.get_output_port(i).get_name() for i in range(src.num_output_ports())]
    assert names == [*PORTS, "task_vector"]  # task_vector: this schedule never turns T
    np.testing.assert_allclose(src.GetOutputPort("X_WT_desired").Eval(context).translation(), [0.2, 0.1, 1.0])
    np.testing.assert_allclose(src.GetOutputPort("V_WT_desired").Eval(context), [0, 0, 0, 0, 0.1, 0])
    assert src.GetOutputPort("phase").Eval(context)[0] == 2


@pytest.mark.parametrize(
    "phase, message",
    [
        (TaskPhase(duration=0.0), "duration=0.0"),
        (TaskPhase(position=[1.0, 2.0]), "position="),
        (TaskPhase(profile="cubic"), "profile='cubic'"),
        (TaskPhase(force_ramp=-1.0), "force_ramp=-1.0"),
        (TaskPhase(duration=1.0, force_ramp=2.0), r"force_ramp=2.0; expected 0 <= force_ramp <= duration=1.0"),
    ],
)
def test_validation_names_the_phase_and_value(phase, message):
    with pytest.raises(ValueError, match=message):
        TaskScheduleSource(TaskSchedule(phases=[phase]))


def test_empty_schedule_is_rejected():
    with pytest.raises(ValueError, match="phases is empty"):
        TaskScheduleSource(TaskSchedule())


def test_orientation_turns_about_one_axis_with_the_profile():
    """A phase's rpy_WT turns T from the previous orientation about a fixed axis, timed like the position; the
    angular velocity is the derivative of the orientation (independent check: finite differences of R)."""
    from pydrake.math import RollPitchYaw

    yaw = np.radians(20.0)
    s = TaskSchedule(
        start_position=[0.0, 0.0, 1.0],
        rpy_WT=[0.0, 0.0, 0.0],
        phases=[
            TaskPhase(name="hold", duration=1.0),
            TaskPhase(name="pivot", duration=2.0, rpy_WT=[0.0, 0.0, yaw]),
            TaskPhase(name="after", duration=1.0),
        ],
    )
    R0, w0 = s.orientation(0.5)
    np.testing.assert_allclose(R0.matrix(), np.eye(3), atol=1e-15)
    np.testing.assert_allclose(w0, 0.0)
    R_mid, w_mid = s.orientation(2.0)  # half way through the min-jerk turn: half the angle, 1.875 × mean rate
    np.testing.assert_allclose(RollPitchYaw(R_mid).vector(), [0, 0, yaw / 2], atol=1e-12)
    np.testing.assert_allclose(w_mid, [0, 0, 1.875 * yaw / 2.0], atol=1e-12)
    R_end, w_end = s.orientation(3.5)
    np.testing.assert_allclose(RollPitchYaw(R_end).vector(), [0, 0, yaw], atol=1e-12)
    np.testing.assert_allclose(w_end, 0.0)
    # ω from finite differences: [ω]× = Ṙ Rᵀ (central differences, h = 1e-6 s: error O(h²)).
    h = 1e-6
    for t in (1.3, 2.0, 2.7):
        dR = (s.orientation(t + h)[0].matrix() - s.orientation(t - h)[0].matrix()) / (2 * h)
        W = dR @ s.orientation(t)[0].matrix().T
        np.testing.assert_allclose([W[2, 1], W[0, 2], W[1, 0]], s.orientation(t)[1], atol=1e-7)
    source = TaskScheduleSource(s)
    context = source.CreateDefaultContext()
    context.SetTime(2.0)
    X = source.GetOutputPort("X_WT_desired").Eval(context)
    np.testing.assert_allclose(X.rotation().matrix(), R_mid.matrix(), atol=1e-15)
    np.testing.assert_allclose(source.GetOutputPort("V_WT_desired").Eval(context)[:3], w_mid, atol=1e-15)


def test_orientation_is_validated():
    bad = TaskSchedule(phases=[TaskPhase(name="pivot", rpy_WT=[0.0, 0.1])])
    with pytest.raises(ValueError, match=r"phases\[0\] \('pivot'\): rpy_WT=\[0.0, 0.1\]; expected 3 finite"):
        bad.validate()


def _schedule_with_everything() -> TaskSchedule:
    """Min-jerk and linear phases, ramps shorter than, equal to and absent from their phase, turns, a held phase."""
    return TaskSchedule(
        start_position=[0.4, -0.1, 0.6],
        rpy_WT=[np.pi, 0.1, -0.3],
        phases=[
            TaskPhase(name="approach", duration=0.7, position=[0.45, 0.0, 0.5], rpy_WT=[np.pi, 0.0, 0.0]),
            TaskPhase(name="press", duration=0.5, wrench_T=[0, 0, 0.2, 0, 0, -10.0], force_ramp=0.3,
                      force_axes=[False] * 5 + [True]),
            TaskPhase(name="slide", duration=1.1, position=[0.45, 0.3, 0.5], wrench_T=[0.1, 0, 0, 1.0, 0, -12.0],
                      force_ramp=1.1, force_axes=[False] * 5 + [True], profile="linear"),
            TaskPhase(name="pivot", duration=0.9, rpy_WT=[np.pi, 0.0, 0.35], wrench_T=[0, 0, 0, 0, 0, -12.0],
                      force_axes=[True, False, False, False, False, True]),
            TaskPhase(name="lift", duration=0.4, position=[0.45, 0.3, 0.6], profile="linear"),
        ],
    )  # fmt: skip


def _without_turns(schedule: TaskSchedule) -> TaskSchedule:
    """The same schedule with T's orientation kept from the start (no phase's rpy_WT)."""
    return dc.replace(schedule, phases=[dc.replace(phase, rpy_WT=None) for phase in schedule.phases])


@pytest.mark.parametrize("turning", [True, False], ids=["turns", "no_turn"])
def test_source_equals_the_schedule_at_every_instant(turning):
    """At the control instants k·2 ms (the controller's reads), between them (a logger's or any reader's time:
    nothing is held), at the phase starts and past the end, every port equals `TaskSchedule.evaluate` /
    `orientation` / `phase_at` to 1e-12 (the same polynomials, evaluated from coefficients in each segment's local
    time in C++: round-off). Not compared: the last phase's end instant itself, where `evaluate`'s τ = (t − t0)/d
    rounds to 1 − 1e-15 and keeps the last phase's velocity for that one instant, while the source is at rest.
    Without turns the pose vector is the trajectory's rows (C++), with turns `_TaskPose`'s (Python): both paths."""
    schedule = _schedule_with_everything() if turning else _without_turns(_schedule_with_everything())
    source = TaskScheduleSource(schedule)
    assert source.turns is turning
    assert source.HasOutputPort("task_vector") is not turning  # its pose rows are the pose only without a turn
    context = source.CreateDefaultContext()
    ports = {name: source.GetOutputPort(name) for name in PORTS}
    rng = np.random.default_rng(3)
    times = np.concatenate([np.arange(0, round(schedule.duration / 2e-3) + 250) * 2e-3, rng.uniform(0, 4.5, 300)])
    times = np.concatenate([times, [schedule.phase_start(k) for k in range(5)], [schedule.duration + 1e-12]])
    for t in times:
        context.SetTime(t)
        p, v, wrench, axes = schedule.evaluate(t)
        R, w = schedule.orientation(t)
        X = ports["X_WT_desired"].Eval(context)
        np.testing.assert_allclose(X.translation(), p, rtol=0, atol=1e-12)
        np.testing.assert_allclose(X.rotation().matrix(), R.matrix(), rtol=0, atol=1e-12)
        np.testing.assert_allclose(ports["V_WT_desired"].Eval(context), np.concatenate([w, v]), rtol=0, atol=1e-12)
        np.testing.assert_allclose(ports["F_desired_T"].Eval(context), wrench, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(ports["force_selection"].Eval(context), axes)
        assert ports["phase"].Eval(context)[0] == schedule.phase_at(t)
        np.testing.assert_allclose(
            ports["X_WT_desired_vector"].Eval(context), np.concatenate([p, R.matrix().ravel()]), rtol=0, atol=1e-12
        )
        if not turning:  # the C++ rows and the RigidTransform built by `_TaskPose` are the same numbers
            np.testing.assert_array_equal(
                ports["X_WT_desired_vector"].Eval(context),
                np.concatenate([X.translation(), X.rotation().matrix().ravel()]),
            )
            task = source.GetOutputPort("task_vector").Eval(context)  # the same rows, the ports' numbers bit for bit
            for name, rows in TASK_VECTOR_LAYOUT.items():
                np.testing.assert_array_equal(task[rows], ports[name].Eval(context), err_msg=name)
    # The schedule really moves, turns (or keeps its orientation) and ramps (not a constant that would match).
    assert np.ptp([schedule.evaluate(t)[0][1] for t in times]) > 0.3
    turn_rates = [schedule.orientation(t)[1][2] for t in times]
    assert np.ptp(turn_rates) > 0.5 if turning else not np.any(turn_rates)
    assert np.ptp([schedule.evaluate(t)[2][5] for t in times]) > 10.0
