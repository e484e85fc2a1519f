# (f) A compliant surface.
description: >
  The main slide on a soft surface (point-contact stiffness 2e4 N/m, in series with the probe's: about 18 kN/m:
  0.55 mm of indentation at 10 N, against 0.06 mm on the table): a different contact dynamics for the force loop.
task: slide
thresholds:
  force_rms_error_N: {max: 0.5}
  force_max_error_N: {max: 2.0}
  estimate_vs_true_rms_N: {max: 0.3}
  contact_losses: {max: 0}
  tangential_rms_error_mm: {max: 3.0}
scenario:
  name: f_compliant
  table:
    enabled: true
    X_WT: {translation: [-1.8, 0.0, 0.4115]}
    stiffness: 2.0e+4
    dissipation: 5.0
    friction: 0.5
  extra: {slide_distance: 0.20}
