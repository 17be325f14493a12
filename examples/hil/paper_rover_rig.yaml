# The paper rover (examples/paper_rover.yaml) in real time with its front wheel on the emulated test rig
# (rig.yaml, served by `cosim serve` on 127.0.0.1:47011): in two terminals
#   cosim serve examples/hil/rig.yaml
#   cosim run examples/hil/paper_rover_rig.yaml --out results/hil
# If the rig goes away mid-run, the local Bekker tier takes the front wheel over (front.fallback_active: 1).
name: paper_rover_rig
description: >
  Paper rover (Table 1: wheel 250 mm x 125 mm, 12 grousers of 10 mm, wheel speed 1 rad/s) on the
  paper's soil (k_c 7075, k_phi 29850, n 0.83, phi 38 deg). The single track carries half of the
  100 kg four-wheeled rover: 46 kg chassis + 2 x 2 kg wheels = 50 kg. Lunar gravity: on Earth this
  soil cannot carry 25 kg per wheel (the wheel sinks beyond its radius; the paper calls the simulant
  almost impassable when loose).
simulation:
  end_time_s: 10.0
  communication_step_s: 0.001
  master_substeps: 1
  record_every_steps: 10
  realtime:
    enabled: true
    deadline_policy: hold_last_wrench   # a sample not in by half a step: the wheel keeps its last wrench
gravity: moon
terrain:
  type: ramp
  x_range_m: [0.0, 4.0]          # the paper's 4000 x 400 mm domain
  y_range_m: [-0.2, 0.2]
  spacing_m: 0.01
  ramp_start_x_m: 1.78           # the leading wheel reaches the slope after ~0.95 m of travel
  ramp_angle_deg: 20.0
  soil:
    preset: paper_table1
rover:
  chassis_mass_kg: 46.0
  chassis_size_m: [0.6, 0.3, 0.1]
  start_x_m: 0.5
  planar: true                   # single track: motion in the x-z plane (one side of a symmetric rover)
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
      contact:
        type: dcp
        description: rig.dcpSlaveDescription.xml   # written by the emulator beside rig.yaml
        op_mode: SRT
        timeout_s: 0.5
        on_failure: {fallback: bekker}
    - id: rear
      mount_position_m: [-0.25, 0.0, -0.1]
output:
  dir: results/hil
