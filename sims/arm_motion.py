"""The arm moves through a multi-joint trajectory with the flexible link swinging; the endpoint pose is tracked.

All six joints follow a smooth rest-to-rest trajectory through four waypoints (`joint_space.rest_to_rest_trajectory`,
C², peak joint speeds 0.4–3 rad/s, within the UR5e's limits) under a joint-space controller (`joint_space.py`);
then the arm stops and the link's swing decays. Compared with the true endpoint pose (`truth.X_WCn`):

- "flexdrake": gauges + joint kinematics (`flexdrake.X_WCn`). The pose uses the full measured strains, so the
  link's bending by its own inertial loads while moving is seen too;
- "baseline": rigid-link kinematics, the link assumed straight (`baseline.X_WCn`).

Writes `out/arm_motion/` (or the scenario's output folder): `recording.html`, `tracking.png`, `endpoint.png`,
`log.npz` (every plotted signal), `summary.json` (RMS/max position error in mm and orientation error in degrees of
both, and their phantom wrench: nothing touches the tip, so `phantom_force_rms_N`, `phantom_force_max_N` and
`phantom_moment_rms_Nm` of F_Cno_W are all error; over the whole run and while moving). flexdrake's estimate
removes the link's inertial loads with the clamp's motion from the simulated MEMS IMU (`estimator.inertia: imu`,
the default of this job; `inertia: none` in a scenario shows what they are without it).

    ./run python sims/arm_motion.py

`scenario.extra` keys (besides the controller gains of `joint_space.py`): `motion_start` (s, default 0.5),
`segment_time` (s per waypoint, default 1.5), `motion_scale` (scales the waypoint offsets, default 1.0),
`base_swing` (rad, default 0: if nonzero, the base joint alone swings by this angle, rest to rest, in one
`segment_time`, instead of the waypoints).
"""

from __future__ import annotations

import sys

from flexdrake.station import arm_motion_run as job
from flexdrake.station.hybrid_force_run import script_main


def main(argv: list[str] | None = None) -> int:
    return script_main(
        argv,
        description=__doc__.split("\n\n")[0],
        default_yaml=job.DEFAULT_SCENARIO,
        run=lambda scenario, args: job.run(
            scenario, quiet=args.quiet, record=not args.no_recording, live=args.meshcat, argv=args.argv
        ),
        report=job.report,
        extra_keys=job.EXTRA_KEYS,
    )


if __name__ == "__main__":
    sys.exit(main())
