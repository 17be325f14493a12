# A planar contact FMU (fmus/planar_penalty, FMI 2.0, built by `cosim build-fmus`) on the planar paper rover:
# the FMU knows the x-z plane only (inputs x, z, pitch and their rates; outputs Fx, Fz, My on the wheel), so
# the YAML says which contract elements it does not take (none) and which wrench elements it does not
# produce (zero). Its ground is flat at ground_z: use it on flat terrain.
name: planar_fmu
simulation:
  end_time_s: 5.0
  communication_step_s: 0.001
  record_every_steps: 10
gravity: moon
terrain:
  type: flat
  x_range_m: [0.0, 4.0]
  y_range_m: [-0.2, 0.2]
  spacing_m: 0.01
rover:
  chassis_mass_kg: 46.0
  start_x_m: 0.5
  planar: true
  wheel_defaults:
    contact:
      type: fmu
      path: ../../fmus/build/planar_penalty.fmu
      inputs:
        position: [x, none, z]                       # world, m; y is not an input of a planar model
        rotation: {form: pitch, variable: pitch}     # rad about the world y axis
        velocity: [vx, none, vz]
        angular_velocity: [none, pitch_rate, none]   # world frame: the rate about y
      outputs:
        force: {frame: world, sign: on_wheel, variables: [Fx, zero, Fz]}    # no force out of the plane
        torque: {frame: world, sign: on_wheel, variables: [zero, My, zero]} # no roll or yaw torque
      parameters:
        radius: 0.125
        stiffness: 200000.0
        damping: 500.0
        mu: 0.6
        v_reg: 0.02
        prediction_steps: 1.0
        rim_mass: 0.6666666666666666
        eps: 0.001
        ground_z: 0.0
      diagnostics:
        sinkage_m: sinkage
        wheel_load_N: wheel_load
        slip: slip
        friction_force_N: friction_force
  wheels:
    - id: front
      mount_position_m: [0.25, 0.0, -0.1]
    - id: rear
      mount_position_m: [-0.25, 0.0, -0.1]
output:
  dir: results/planar_fmu
