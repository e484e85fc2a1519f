"""The estimator's settings as one record, shared by the core, the Drake systems, scenarios and the CLI.

Its defaults are flexdrake's one set of defaults, the safe ones: the self-weight modelled (it needs gravity in
{C0}: the systems take it from the arm's kinematics, the CLI from g_x, g_y, g_z columns; without it an estimate is
refused, not silently wrong), the axial force tamed by a prior and reported with its σ, large bends integrated
exactly, inconsistent readings caught. `LinkEstimator`'s keyword defaults are these.

A plain dataclass (no `from __future__ import annotations`: `pydrake.common.yaml.yaml_load_typed` reads the field
types at run time), so a scenario's `estimator:` section loads straight into it.
"""

import dataclasses as dc
import math

from flexdrake.core.checks import is_finite_real

__all__ = [
    "DYNAMICS_MODELS",
    "INERTIA_SOURCES",
    "MODAL_DAMPING_LAWS",
    "ORDERS",
    "SELFWEIGHT_MODES",
    "WRENCH_MODELS",
    "EstimatorConfig",
]

ORDERS = ("first", "second", "exact")
"""Pose orders: the first- and second-order series of docs/math.md section 2, or exact integration."""
SELFWEIGHT_MODES = ("none", "tare", "model")
INERTIA_SOURCES = ("none", "imu", "joints")
"""Where the clamp's motion comes from (`EstimatorConfig.inertia`)."""
DYNAMICS_MODELS = ("static", "modal")
"""How the wrench is read from the strains (`EstimatorConfig.dynamics`): as loads at rest, or through the modal
Kalman filter of docs/math.md section 3.9."""
WRENCH_MODELS = ("random_walk", "rate")
"""The modal filter's model of the endpoint wrench (`EstimatorConfig.wrench_model`)."""
MODAL_DAMPING_LAWS = ("proportional", "uniform")
"""How the modal filter damps modes above the first (`EstimatorConfig.modal_damping`)."""
_MAX_MODAL_MODES = 4
"""How the link's own weight is removed from the strains before the wrench (docs/math.md section 3)."""


@dc.dataclass
class EstimatorConfig:
    """How strains become a pose and a wrench."""

    order: str = "second"
    """Pose order: "first", "second" or "exact"."""
    selfweight: str = "model"
    """Self-weight handling: "none" (the strains are due to the endpoint load alone), "tare" (subtract unloaded
    strains) or "model" (subtract the weight's strains computed on the estimated shape for gravity in {C0})."""
    axial_force_prior: float | None = 5.0
    """σ (N) of a zero-mean prior on the poorly observable axial force F_x (docs/math.md section 6): it keeps the
    amplified noise of F_x (≈17 N per µε at 25 mm deflection, kN on a straight link) out of the estimate and out of
    the other components once re-expressed; F_x then reads near zero unless the link is bent enough to see it, and
    `F_Cno_C0_std` says how much it is known. None = the paper's plain least squares."""
    strain_noise: float = 1e-6
    """σ_ε (strain) of the gauges' white noise: the prior's weight, the scale of the wrench covariance and of the
    consistency test."""
    series_error_limit: float | None = 5e-5
    """Largest estimated truncation error (m) of the series pose; samples above it (large bends) are integrated
    exactly (docs/math.md section 2.6). None: never switch (a tip beyond the link's reach is then invalid)."""
    false_alarm_rate: float | None = 1e-4
    """The readings' consistency test (docs/math.md section 3.7): at most this fraction of clean samples flagged;
    flagged samples are re-fitted without the one station that explains them, or invalid. None: no test."""
    sample_period: float = 1e-3
    """The gauges' sample period (s), at which the Drake systems update (the numpy core ignores it)."""
    inertia: str = "none"
    """Where the clamp's motion for the body-force model (docs/math.md section 3.8) comes from, in the Drake systems:
    "none" (a link at rest: self-weight only), "imu" (an accelerometer and a gyroscope at the clamp) or "joints" (the
    arm's joint states through its kinematics, v̇ filtered); the core takes the motion as an argument."""
    inertia_contact_force: float | None = None
    """With a clamp motion, for contact tasks: a sample whose compensated estimate has a transverse force
    |(F_y, F_z)| in {C0} above this (N) is estimated again without the motion (self-weight only) and that is its
    estimate. A tip held by a contact does not move with the clamp as a rigid body, which the body-force model
    assumes: at an impact the clamp decelerates while the held tip does not, and the model reads the deceleration
    as a load (docs/math.md section 3.8). Measured on the suite's b_touchdown with `inertia: imu` (2.0 N: above the
    compensated phantom of a free link moving fast, 0.25 N RMS and 0.9 N max at 21 rad/s², below any contact a force
    controller holds): the estimate's error in the 0.5 s after contact 0.94 → 0.61 N RMS, from 20 ms after it 0.47
    → 0.15 N, while pressing 0.056 → 0.052 N. None (the default): always compensated, as a tip load that moves with
    the clamp needs (a payload, a tool): from the strains alone a held tip and a payload look the same."""
    dynamics: str = "static"
    """"static": the strains are read as loads at rest (with the body forces of `inertia`); "modal": a Kalman
    filter on the link's first bending modes, driven by gravity and the clamp's motion, with the endpoint wrench as
    a random-walk unknown input, corrects the static estimate for the link's own vibration (docs/math.md section
    3.9; `flexdrake.core.modal_observer`, the Drake system `flexdrake.systems.dynamic_link_estimator`)."""
    modal_modes: int = 2
    """"modal": bending modes per plane in the filter (1 to 4; clamped-free modes of the uniform link: 12.4, 77.4,
    217, 425 Hz for the paper's link)."""
    modal_damping_ratio: float = 0.03
    """"modal": damping ratio ζ₁ of the first bending mode (dimensionless)."""
    modal_damping: str = "proportional"
    """"modal": damping of the higher modes: "proportional" (stiffness-proportional, ζ_k = ζ₁ ω_k/ω₁, as the
    simulated link's joint damping) or "uniform" (ζ_k = ζ₁)."""
    force_random_walk: float = 30.0
    """"modal": how fast the filter lets the endpoint wrench change: the random-walk rate of the force (N/√s) with
    wrench_model "random_walk", of its rate (N/s/√s) with "rate"; moments take it × L. Larger follows steps
    faster and passes more gauge noise (docs/math.md section 3.9: 30 keeps the filter's noise at rest below the
    static estimate's; 100 follows a free tip's force ramp faster, at twice the noise)."""
    wrench_model: str = "rate"
    """"modal": the endpoint wrench's model in the filter: "random_walk" (`force_random_walk` in N/√s) or "rate"
    (a random walk of its rate, `force_random_walk` in N/s/√s: ramps are followed without lag)."""
    modal_acceleration_noise: float = 0.01
    """"modal": white acceleration noise (m/s² per √Hz) spread uniformly along the link, the filter's allowance for
    what its modal model misses (unmodelled loads, the clamp motion's errors)."""
    modal_contact_force: float | None = 3.0
    """"modal": the tip is taken as held by a contact while the static estimate's transverse force |(F_y, F_z)|
    exceeds this (N; released below half of it): after `modal_contact_delay` the output is the static estimate and
    the filter is held at rest on it, since the free-tip modes of the model do not exist on a tip pinned by a stiff
    surface (docs/math.md section 3.9). None: the tip is free whatever its load (a payload, an applied force)."""
    modal_contact_delay: float = 0.006
    """"modal": how long (s) after the contact gate opens the filter's estimate is still used (the first samples of
    an impact, which the static read-out sees as the wave's reversed response)."""

    def validate(self, where: str = "EstimatorConfig") -> None:
        """Raises ValueError naming `where`.key, the value and what was expected."""
        if self.order not in ORDERS:
            raise ValueError(f"{where}.order={self.order!r}; expected one of {list(ORDERS)}")
        if self.selfweight not in SELFWEIGHT_MODES:
            raise ValueError(f"{where}.selfweight={self.selfweight!r}; expected one of {list(SELFWEIGHT_MODES)}")
        if self.inertia not in INERTIA_SOURCES:
            raise ValueError(f"{where}.inertia={self.inertia!r}; expected one of {list(INERTIA_SOURCES)}")
        if self.dynamics not in DYNAMICS_MODELS:
            raise ValueError(f"{where}.dynamics={self.dynamics!r}; expected one of {list(DYNAMICS_MODELS)}")
        if self.dynamics == "modal" and self.selfweight != "model":
            raise ValueError(
                f"{where}.dynamics='modal' needs selfweight='model' (the filter models gravity), not "
                f"{self.selfweight!r}"
            )
        if self.modal_damping not in MODAL_DAMPING_LAWS:
            raise ValueError(
                f"{where}.modal_damping={self.modal_damping!r}; expected one of {list(MODAL_DAMPING_LAWS)}"
            )
        if self.wrench_model not in WRENCH_MODELS:
            raise ValueError(f"{where}.wrench_model={self.wrench_model!r}; expected one of {list(WRENCH_MODELS)}")
        modes = self.modal_modes
        if isinstance(modes, bool) or not isinstance(modes, int) or not 1 <= modes <= _MAX_MODAL_MODES:
            raise ValueError(f"{where}.modal_modes={modes!r}; expected an integer from 1 to {_MAX_MODAL_MODES}")
        for key in ("modal_damping_ratio", "force_random_walk", "modal_acceleration_noise"):
            value = getattr(self, key)
            if not (is_finite_real(value) and value >= 0) or (key != "modal_acceleration_noise" and value == 0):
                expected = "a finite number >= 0" if key == "modal_acceleration_noise" else "a finite positive number"
                raise ValueError(f"{where}.{key}={value!r}; expected {expected}")
        for key in ("inertia_contact_force", "modal_contact_force"):
            value = getattr(self, key)
            if value is not None and not (is_finite_real(value) and value > 0 and math.isfinite(value)):
                raise ValueError(f"{where}.{key}={value!r}; expected null or a finite positive number (N)")
        gate = self.modal_contact_force
        if gate is not None and not (is_finite_real(gate) and gate > 0 and math.isfinite(gate)):
            raise ValueError(f"{where}.modal_contact_force={gate!r}; expected null or a finite positive number (N)")
        delay = self.modal_contact_delay
        if not (is_finite_real(delay) and delay >= 0 and math.isfinite(delay)):
            raise ValueError(f"{where}.modal_contact_delay={delay!r}; expected a finite number >= 0 (s)")
        if self.inertia != "none" and self.selfweight != "model":
            raise ValueError(
                f"{where}.inertia={self.inertia!r} needs selfweight='model' (the body-force model), not "
                f"{self.selfweight!r}"
            )
        for key, unit in (("axial_force_prior", "N"), ("series_error_limit", "m")):
            value = getattr(self, key)
            if value is not None and not (is_finite_real(value) and value > 0 and math.isfinite(value)):
                raise ValueError(f"{where}.{key}={value!r}; expected null or a finite positive number ({unit})")
        rate = self.false_alarm_rate
        if rate is not None and not (is_finite_real(rate) and 0 < rate < 1):
            raise ValueError(f"{where}.false_alarm_rate={rate!r}; expected null or a number in (0, 1)")
        for key in ("strain_noise", "sample_period"):
            value = getattr(self, key)
            if not (is_finite_real(value) and value > 0 and math.isfinite(value)):
                raise ValueError(f"{where}.{key}={value!r}; expected a finite positive number")
