# (a) The main job: a slow slide under a 10 N press on a level table.
description: >
  The main job: approach, press 10 N on a level table, slide 30 cm along +y at 5 cm/s, let go. The easy case:
  the force, its estimate and the tip's path must all be right.
task: slide
thresholds:
  force_rms_error_N: {max: 0.5}
  force_max_error_N: {max: 2.0}
  estimate_vs_true_rms_N: {max: 0.3}
  tangential_rms_error_mm: {max: 3.0}
  contact_losses: {max: 0}
  precontact_phantom_max_N: {max: 0.5}
scenario:
  name: a_slide
