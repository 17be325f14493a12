# The single-point Bekker contact as an FMI 3.0 co-simulation FMU (fmus/bekker_contact, built by
# `cosim build-fmus`) on both wheels of the paper rover: the default scenario with the contact model
# behind FMI. The soil comes from the terrain through FMU inputs (inputs.soil); unit_weight is the
# soil's density times lunar gravity, as the native slave computes it.
name: bekker_fmu3
simulation:
  end_time_s: 30.0
  communication_step_s: 0.001
  record_every_steps: 10
gravity: moon
terrain:
  type: ramp
  x_range_m:
  - 0.0
  - 4.0
  y_range_m:
  - -0.2
  - 0.2
  spacing_m: 0.01
  ramp_start_x_m: 1.78
  ramp_angle_deg: 20.0
  soil:
    preset: paper_table1
rover:
  chassis_mass_kg: 46.0
  start_x_m: 0.5
  planar: true
  wheel_defaults:
    contact:
      type: fmu
      path: ../../fmus/build/bekker_contact.fmu
      inputs:
        position:
        - frame_a.r_0[1]
        - frame_a.r_0[2]
        - frame_a.r_0[3]
        rotation:
          form: world_to_body
          variables:
          - frame_a.R.T[1,1]
          - frame_a.R.T[1,2]
          - frame_a.R.T[1,3]
          - frame_a.R.T[2,1]
          - frame_a.R.T[2,2]
          - frame_a.R.T[2,3]
          - frame_a.R.T[3,1]
          - frame_a.R.T[3,2]
          - frame_a.R.T[3,3]
        velocity:
        - v_0[1]
        - v_0[2]
        - v_0[3]
        angular_velocity:
          frame: wheel
          variables:
          - frame_a.R.w[1]
          - frame_a.R.w[2]
          - frame_a.R.w[3]
        terrain_point:
        - terrain.point[1]
        - terrain.point[2]
        - terrain.point[3]
        terrain_normal:
        - terrain.normal[1]
        - terrain.normal[2]
        - terrain.normal[3]
        soil:
          k_c_N_per_m_n1: soil.k_c
          k_phi_N_per_m_n2: soil.k_phi
          n: soil.n
          cohesion_Pa: soil.c
          friction_angle_deg: soil.phi
          shear_modulus_K_m: soil.K
      outputs:
        force:
          frame: wheel
          sign: cut
          variables:
          - frame_a.f[1]
          - frame_a.f[2]
          - frame_a.f[3]
        torque:
          frame: wheel
          sign: cut
          variables:
          - frame_a.t[1]
          - frame_a.t[2]
          - frame_a.t[3]
      parameters:
        radius: 0.125
        width: 0.125
        damping: 200.0
        eps: 0.02
        grouser_count: 12.0
        grouser_height: 0.01
        unit_weight: 2430.0
        b_is_patch: 1.0
      diagnostics:
        sinkage_m: sinkage
        slip: slip
        wheel_load_N: wheel_load
        contact_area_m2: contact_area
        drawbar_pull_N: drawbar_pull
        grouser_thrust_N: grouser_thrust
        entry_angle_rad: entry_angle
  wheels:
  - id: front
    mount_position_m:
    - 0.25
    - 0.0
    - -0.1
  - id: rear
    mount_position_m:
    - -0.25
    - 0.0
    - -0.1
output:
  dir: results/bekker_fmu3
