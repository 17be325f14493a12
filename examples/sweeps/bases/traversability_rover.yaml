# The paper rover of examples/paper_rover.yaml (Table 1 wheels, 50 kg on the single track, lunar gravity,
# both wheels Bekker) with the slope starting right in front of it, so that it climbs from the start
# instead of crossing 1 m of flat first: the ramp's foot is 30 mm ahead of the front wheel's centre, and
# the upright wheel resting on the flat clears every slope up to 25 deg (a slope of angle a whose foot is
# nearer than R tan(a/2) would reach into it: 27.7 mm at 25 deg). The rear wheel reaches the foot after 0.53 m of travel. The base of
# examples/sweeps/traversability.yaml and soil_monte_carlo.yaml; on its own:
# cosim run examples/sweeps/bases/traversability_rover.yaml
name: traversability_rover
simulation:
  end_time_s: 15.0
  communication_step_s: 0.001
  master_substeps: 1
  record_every_steps: 50         # 20 rows per simulated second: the figures need no more
gravity: moon
terrain:
  type: ramp
  x_range_m: [0.0, 3.0]          # 15 s at the rim speed omega R = 0.125 m/s (no slip) ends at x < 2.8 m
  y_range_m: [-0.2, 0.2]
  spacing_m: 0.01
  ramp_start_x_m: 0.78           # the front wheel's centre starts at x = 0.75 m
  ramp_angle_deg: 20.0
  soil:
    preset: paper_table1
rover:
  chassis_mass_kg: 46.0
  chassis_size_m: [0.6, 0.3, 0.1]
  start_x_m: 0.5
  planar: true
  wheel_defaults:
    radius_m: 0.125
    width_m: 0.125
    mass_kg: 2.0
    grouser_count: 12
    grouser_height_m: 0.010
    drive:
      mode: velocity
      angular_velocity_rad_per_s: 1.0
      torque_limit_Nm: 30.0
    contact:
      type: bekker
  wheels:
    - id: front
      mount_position_m: [0.25, 0.0, -0.1]
    - id: rear
      mount_position_m: [-0.25, 0.0, -0.1]
output:
  dir: results/traversability_rover
