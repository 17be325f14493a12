# Bekker tier on a bumpy height map read from a file (examples/data/bumps.npy, made by examples/data/make_bumps.py).
name: bekker_height_map
description: Bekker tier on a bumpy height map read from a file (examples/data/bumps.npy, made by examples/data/make_bumps.py).
simulation:
  end_time_s: 20.0
  communication_step_s: 0.001
  master_substeps: 1
  record_every_steps: 10
gravity: moon
terrain:
  type: height_map
  file: data/bumps.npy
  spacing_m: 0.02
  origin_m:
  - 0.0
  - -0.2
  soil:
    preset: paper_table1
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
      type: bekker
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
  dir: results/bekker_height_map
