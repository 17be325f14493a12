# SCM tier (Soil Contact Model) on both wheels of the paper rover: multi-point Bekker pressure and Janosi
# shear per terrain node, the terrain pushed down into a rut with bulldozing and erosion; the rear wheel
# drives in the front wheel's rut (multipass). Lunar gravity, Table 1 soil, flat. About 11 CPU seconds here.
name: scm_lunar_flat
description: 'SCM tier: the paper rover on flat Table 1 soil under lunar gravity; the front wheel''s rut is shared
  with the rear wheel (multipass). terrain_final.png shows the rut, piles and a cross-section.'
simulation:
  end_time_s: 6.0
  communication_step_s: 0.001
  master_substeps: 1
  record_every_steps: 10
gravity: moon
terrain:
  type: flat
  x_range_m:
  - 0.0
  - 2.0
  y_range_m:
  - -0.2
  - 0.2
  spacing_m: 0.01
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
      type: scm
      # the defaults, written out (README, tier `scm`)
      bulldozing: true
      bulldozing_flow_fraction: 0.5
      erosion: true
      normal_direction: wheel_normal
      shear_history: kept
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
  dir: results/scm_lunar_flat
  terrain_snapshot_every_s: 2.0
