# Rigid-body tier: the paper rover dropped from 5 cm onto hard ground (restitution 0.3, Coulomb mu 0.6), then driving at 1 rad/s onto a 20 deg ramp.
name: rigid_hard_ground
description: 'Rigid-body tier: the paper rover dropped from 5 cm onto hard ground (restitution 0.3, Coulomb mu 0.6),
  then driving at 1 rad/s onto a 20 deg ramp.'
simulation:
  end_time_s: 10.0
  communication_step_s: 0.001
  master_substeps: 1
  record_every_steps: 10
gravity: earth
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
rover:
  chassis_mass_kg: 46.0
  chassis_size_m:
  - 0.6
  - 0.3
  - 0.1
  start_x_m: 0.5
  planar: true
  wheel_defaults:
    radius_m: 0.125
    width_m: 0.125
    mass_kg: 2.0
    grouser_count: 12
    grouser_height_m: 0.01
    drive:
      mode: velocity
      angular_velocity_rad_per_s: 1.0
      torque_limit_Nm: 30.0
    contact:
      type: rigid
      restitution: 0.3
      friction_coefficient: 0.6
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
  clearance_m: 0.05
output:
  dir: results/rigid_hard_ground
