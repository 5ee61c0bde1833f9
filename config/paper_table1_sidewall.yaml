# The side-wall of Pinnington (2006), Table 1 (Section 2, Figs. 2-11).
#
# Geometric reading (see docs/parameters.md): Table 1 prints a_s = 0.3 m with
# "side-wall angle" pi/6, which would make l_s = 2 phi_s a_s = 0.31 m; Eq. (1),
# Section 3.3 ("this 100 mm side-wall") and Table 2 point to l_s = 0.1 m. We
# read phi_s = pi/6 as the half angle of Eq. (1) and l_s = 0.1 m, so
# a_s = l_s/(2 phi_s) = 0.0955 m; the 0.3 m is the belt radius. The contact
# angle is not in Table 1: we take the symmetric side-wall of Eq. (1),
# phi_1 = phi_2 = pi/2 - phi_s = pi/3.
# Evidence (docs/sidewall.md, "Table 1 reading"): with this reading the model
# gives the ring frequency 406 Hz (paper: 400 Hz), the first vertical dip at
# 242 Hz (220 Hz), the first sharp peak at 436 Hz (~400 Hz), a static vertical
# stiffness 1.69e6 N/m^2 (about 1.5e6) and a vertical/horizontal ratio 2.3 at
# 1-3 kHz (2-3); a_s = 0.3 m (l_s = 0.31 m) puts the ring frequency at 115 Hz.
# Table 1's rotational inertia "mu_s x mu_s^2/12" is read as mu_s t_s^2/12
# (Section 2.1), which the model derives from the thickness.
# Belt, contact and cavity are not part of Table 1: they keep the defaults
# (the measured tyre of Tables 2 and 3).
tyre_wave_node:
  ros__parameters:
    tyre_name: "Pinnington (2006) Table 1 side-wall"
    pressure_pa: 2.0e5                    # P
    sidewall:
      thickness_m: 0.007                  # t_s
      length_m: 0.1                       # l_s (reading above)
      half_angle_rad: 0.5235987755982988  # phi_s = pi/6
      contact_angle_rad: 1.0471975511965976   # phi_1 = pi/2 - phi_s (symmetric)
      shear_modulus_pa: 3.0e6             # G_s
      axial_stiffness_n_per_m: 4.7e5      # A_s
      mass_per_area_kg_per_m2: 7.7        # mu_s
      loss_factor_shear: 0.15             # eta_1 (rotational and shear)
      loss_factor_bending: 0.15           # eta_1
      loss_factor_axial: 0.1              # eta_2 (axial and tension)
      loss_factor_tension: 0.1            # eta_2
      belt_end_condition: "free"
      hub_end_condition: "clamped"
