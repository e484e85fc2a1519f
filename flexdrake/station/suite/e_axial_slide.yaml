# (e) Sliding along the link's own axis, where the axial force is poorly observed.
description: >
  The slide runs 15 cm along world +x, the link's axis (the tip moves towards the arm): friction then pulls along
  the link, a force the gauges see only through the link's bend. The normal force is still controlled and
  estimated; the friction (axial) component of the estimate is not usable, and a controller must not rely on it.
task: slide
thresholds:
  force_rms_error_N: {max: 0.5}
  force_max_error_N: {max: 2.0}
  estimate_vs_true_rms_N: {max: 0.3}
  contact_losses: {max: 0}
  tangential_rms_error_mm: {max: 3.0}
limits:
  estimate_vs_true_vector_rms_N: >
    the axial (friction) component: a force along a nearly straight link changes its curvature only through
    the sag, σ of several newtons at 1 µε (the estimator's F_Cno_C0_std says so); no controller on this sensing can
    regulate the friction force along the link
scenario:
  name: e_axial_slide
  extra: {slide_distance: 0.15, slide_speed: 0.05, slide_heading_deg: -90.0}
