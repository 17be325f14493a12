# A full four-wheeled rover (two tracks, not held planar): 100 kg in total, Bekker tier on all wheels,
# Table 1 soil, lunar gravity, flat then a 20 deg slope. N wheels and their mounts come from YAML.
name: four_wheel_rover
simulation:
  end_time_s: 20.0
  communication_step_s: 0.001
  record_every_steps: 10
gravity: moon
terrain:
  type: ramp
  x_range_m: [0.0, 4.0]
  y_range_m: [-0.5, 0.5]
  spacing_m: 0.01
  ramp_start_x_m: 1.78
  ramp_angle_deg: 20.0
  soil:
    preset: paper_table1
rover:
  chassis_mass_kg: 92.0            # + 4 x 2 kg wheels = 100 kg
  chassis_size_m: [0.6, 0.5, 0.1]
  start_x_m: 0.5
  wheel_defaults:
    contact:
      type: bekker
  wheels:
    - {id: front_left, mount_position_m: [0.25, 0.3, -0.1]}
    - {id: front_right, mount_position_m: [0.25, -0.3, -0.1]}
    - {id: rear_left, mount_position_m: [-0.25, 0.3, -0.1]}
    - {id: rear_right, mount_position_m: [-0.25, -0.3, -0.1]}
output:
  dir: results/four_wheel_rover
