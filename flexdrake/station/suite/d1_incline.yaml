# (d) Contour following on a surface the controller does not know, 1 of 2: an incline.
description: >
  The table is tilted by 10° about world x, so the 20 cm slide along +y climbs 3.5 cm; the schedule is drawn
  level and presses along world z. The reference controller's ContourFollower turns the press onto the surface
  normal it estimates from the force, and keeps 10 N along it.
task: slide
thresholds:
  force_rms_error_N: {max: 0.6}
  force_max_error_N: {max: 2.5}
  estimate_vs_true_rms_N: {max: 0.4}
  contact_losses: {max: 0}
  tangential_rms_error_mm: {max: 5.0}
scenario:
  name: d1_incline
  table:
    enabled: true
    X_WT: {translation: [-1.8, -0.133, 0.4115], rotation: !Rpy {deg: [10, 0, 0]}}
  contour: {enabled: true}
  extra: {slide_distance: 0.20, slide_speed: 0.04}
