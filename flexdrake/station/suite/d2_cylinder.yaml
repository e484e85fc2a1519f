# (d) Contour following on a surface the controller does not know, 2 of 2: a cylinder.
description: >
  Contour following over a curved surface: a cylinder of 0.4 m radius, its axis along world x (the link's axis)
  under the tip; the 20 cm slide along +y goes over its top, the normal turning by ±14°.
task: slide
thresholds:
  force_rms_error_N: {max: 0.6}
  force_max_error_N: {max: 2.5}
  estimate_vs_true_rms_N: {max: 0.4}
  contact_losses: {max: 0}
  tangential_rms_error_mm: {max: 5.0}
scenario:
  name: d2_cylinder
  table:
    enabled: true
    shape: cylinder
    cylinder_radius: 0.4
    X_WT: {translation: [-1.8, -0.033, 0.4115]}
  contour: {enabled: true}
  extra: {slide_distance: 0.20, slide_speed: 0.04}
