# The measured tyre of Pinnington (2006), Section 5: side-wall from Table 2,
# belt from Table 3 (reconstructed: the transcribed Table 3 is garbled, see
# docs/parameters.md), contact length of Fig. 21.
# A ROS 2 parameter file: use it with
#   tyre_wave_node --ros-args --params-file config/default_tyre.yaml
# or with the library and CLI (tyre-wave stiffness --config config/default_tyre.yaml ...).
# SI units throughout; the unit is the last part of each name.
tyre_wave_node:
  ros__parameters:
    tyre_name: "Pinnington (2006) measured tyre, Tables 2 and 3"
    pressure_pa: 2.0e5                    # P, gauge (2 bar)
    sidewall:
      thickness_m: 0.0085                 # t_s
      length_m: 0.1                       # l_s
      half_angle_rad: 0.68                # phi_s ("side-wall angle")
      contact_angle_rad: 0.36             # phi_1 ("contact angle")
      shear_modulus_pa: 2.5e6             # G_s; S_s = G_s t_s, B_s = G_s t_s^3/4
      axial_stiffness_n_per_m: 4.5e6      # A_s
      mass_per_area_kg_per_m2: 9.35       # mu_s; I_s = mu_s t_s^2/12
      loss_factor_shear: 0.1              # eta_z (transverse, bending, shear)
      loss_factor_bending: 0.1            # eta_z
      loss_factor_axial: 0.2              # eta_sz ("in-plane shear loss factor")
      loss_factor_tension: 0.04           # eta_tz
      belt_end_condition: "free"          # zero moment at the belt (Section 2)
      belt_end_rotational_stiffness_n_per_rad: 0.0
      hub_end_condition: "clamped"        # clamped at the hub (Section 2)
      hub_end_rotational_stiffness_n_per_rad: 0.0
      width_fluctuation_relative_std: 0.003   # Section 3.3: 0.3 %
      width_fluctuation_samples: 9            # Section 3.3: nine transfer functions
    belt:
      radius_m: 0.3                       # a
      thickness_m: 0.016                  # t
      width_m: 0.18                       # b
      mass_per_area_kg_per_m2: 20.0       # mu; I_c = I_z = mu t^2/3
      shear_modulus_circumferential_pa: 3.0e7   # G_c; S_c = G_c t
      shear_modulus_transverse_pa: 2.0e7        # G_z; S_z = G_z t
      bending_stiffness_circumferential_n_m: 90.0   # B_c
      bending_stiffness_transverse_n_m: 90.0        # B_z
      axial_stiffness_circumferential_n_per_m: 1.8e6  # A_c (A_z infinite)
      loss_factor_bending_shear: 0.1      # eta_c, eta_z
      loss_factor_axial: 0.2              # axial loss factor
      loss_factor_tension: 0.04           # eta_tc, eta_tz
      tension_model: "radial_balance"     # N_c: Part 1 Eq. A.4 reconstructed, docs/belt.md
      tension_n_per_m: 0.0                # used only with tension_model "explicit"
    contact:
      length_m: 0.1                       # l_ct (Fig. 21)
      edge_condition: "clamped"
    cavity:
      hub_radius_m: 0.18                  # a_h
      acoustic_radius_m: 0.0              # a_a; 0 = mean of hub and belt radius
      pressure_reference: "absolute"      # gamma P with absolute pressure
      ambient_pressure_pa: 101325.0
      air_temperature_k: 293.15
      adiabatic_index: 1.4
      loss_factor: 0.04                   # eta_a
    coupling:
      belt_sidewall_stiffness: "belt_wavenumber_averaged"
      hub_sidewall_stiffness: "belt_wavenumber_averaged"
      include_circumferential_term: false
