# The paper's reference setup: SCM on both wheels of the paper rover; the front wheel's rut and piled soil are shared with the rear wheel (multipass). Same rover, soil and terrain as paper_rover.yaml.
name: paper_rover_scm_scm
description: 'The paper''s reference setup: SCM on both wheels of the paper rover; the front wheel''s rut and piled
  soil are shared with the rear wheel (multipass). Same rover, soil and terrain as paper_rover.yaml.'
simulation:
  end_time_s: 30.0
  communication_step_s: 0.001
  master_substeps: 1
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
    contact:
      type: scm
  - id: rear
    mount_position_m:
    - -0.25
    - 0.0
    - -0.1
    contact:
      type: scm
output:
  dir: results/paper_rover_scm_scm
  terrain_snapshot_every_s: 5.0
