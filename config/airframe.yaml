# Nominal airframe model (paper Table 1), shared by every pifdi node (ROS 2 params file).
# The simulator builds its *truth* plant from these values plus the `truth.*` overrides in
# config/sim.yaml; the estimators use them as they are (the nominal model).
/**:
  ros__parameters:
    airframe:
      geometry: hexa_x              # motor layout preset from config/geometries.yaml (hexa_x | paper_eq5 | quad_x | octo_x)
      mass_kg: 2.0                  # vehicle mass m [kg]
      arm_length_m: 0.25            # arm length L, centre to rotor [m]
      inertia_kg_m2: [0.02, 0.02, 0.04]   # nominal principal inertia J_n = diag(Jx, Jy, Jz) [kg m^2]
      k_thrust_n_s2: 1.0e-5         # rotor thrust coefficient, f = k_thrust * w^2 [N s^2]
      k_drag_n_m_s2: 1.0e-6         # rotor drag-torque coefficient, q = k_drag * w^2 [N m s^2]; yaw lever k_drag/k_thrust [m]
      c_drag_n_s_m: 0.5             # isotropic linear translational drag, F = c_drag * (v_wind - v) [N s/m] (eq. 1)
      c_moment_n_s: [0.1, 0.1, 0.05]   # wind-moment coefficients C_moment x, y, z [N m per m/s = N s] (eq. 2)
      wind_moment_law: paper_eq2    # wind-moment law assumed by the estimators: paper_eq2 (as written) | flapping
      rotor_time_constant_s: 0.02   # first-order rotor (thrust) lag time constant [s]
      thrust_to_weight: 2.0         # total max thrust / weight; per-motor max = t2w * m * g / N [-]
      min_thrust_n: 0.0             # per-motor minimum thrust [N]
      gravity_m_s2: 9.81            # gravitational acceleration [m/s^2]
