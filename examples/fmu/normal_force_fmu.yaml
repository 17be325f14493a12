# A force-only contact FMU (fmus/normal_penalty, FMI 2.0, built by `cosim build-fmus`): a frictionless normal
# spring-damper that takes the wheel centre's position and velocity and the contact plane, but no rotation
# and no angular velocity (none), and reports the force on the wheel only: its torque is zero because the
# YAML says so. On the 20 degree ramp of the default scenario the wheels slide back: there is no friction.
name: normal_force_fmu
simulation:
  end_time_s: 3.0
  communication_step_s: 0.001
  record_every_steps: 10
gravity: moon
terrain:
  type: ramp
  x_range_m: [0.0, 4.0]
  y_range_m: [-0.2, 0.2]
  spacing_m: 0.01
  ramp_start_x_m: 1.78
  ramp_angle_deg: 20.0
rover:
  chassis_mass_kg: 46.0
  start_x_m: 1.9
  planar: true
  wheel_defaults:
    contact:
      type: fmu
      path: ../../fmus/build/normal_penalty.fmu
      inputs:
        position: ["r[1]", "r[2]", "r[3]"]
        rotation: none
        velocity: ["v[1]", "v[2]", "v[3]"]
        angular_velocity: none
        terrain_point: ["plane.point[1]", "plane.point[2]", "plane.point[3]"]
        terrain_normal: ["plane.normal[1]", "plane.normal[2]", "plane.normal[3]"]
      outputs:
        force: {frame: world, sign: on_wheel, variables: ["F[1]", "F[2]", "F[3]"]}   # the force on the wheel
        torque: zero
      parameters: {radius: 0.125, stiffness: 200000.0, damping: 500.0, prediction_steps: 1.0}
      diagnostics: {sinkage_m: sinkage, wheel_load_N: wheel_load}
  wheels:
    - id: front
      mount_position_m: [0.25, 0.0, -0.1]
    - id: rear
      mount_position_m: [-0.25, 0.0, -0.1]
output:
  dir: results/normal_force_fmu
