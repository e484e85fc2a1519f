# The paper's test link: a 1.4 m aluminium tube with four strain-gauge stations
# (Gu & Piedboeuf, "A flexible-link as an endpoint position and force detection unit").
length: 1.4                       # m
outer_diameter: 0.0254            # m
inner_diameter: 0.02261           # m, 0 for a solid rod
youngs_modulus: 70.0e9            # Pa
shear_modulus: 26.3e9             # Pa
density: 2700.0                   # kg/m^3
gauge_positions: [0.15, 0.5, 0.85, 1.2]   # m of arc length from the base, one entry per station
curvature_order: 2                # n_k for x, y, z alike, or a list [n_x, n_y, n_z]
gauge_radius: null                # active radius c in m (scalar or [c_alpha, c_y, c_z]); null = outer_diameter/2
