# The penalty contact as an FMI 2.0 co-simulation FMU (fmus/penalty_contact, built by `cosim build-fmus`)
# on both wheels of the paper rover, hard ground. The mapping is what an FMU exported from a Modelica
# tool with a MultiBody frame_a connector needs: pose in, cut force and torque resolved in frame_a out.
name: penalty_fmu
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
      path: ../../fmus/build/penalty_contact.fmu
      inputs:
        position: ["frame_a.r_0[1]", "frame_a.r_0[2]", "frame_a.r_0[3]"]
        rotation:
          form: world_to_body          # Modelica frame_a.R.T: world -> frame_a, row-major
          variables: ["frame_a.R.T[1,1]", "frame_a.R.T[1,2]", "frame_a.R.T[1,3]",
                      "frame_a.R.T[2,1]", "frame_a.R.T[2,2]", "frame_a.R.T[2,3]",
                      "frame_a.R.T[3,1]", "frame_a.R.T[3,2]", "frame_a.R.T[3,3]"]
        velocity: ["v_0[1]", "v_0[2]", "v_0[3]"]
        angular_velocity:
          frame: wheel                 # Modelica frame_a.R.w is resolved in frame_a
          variables: ["frame_a.R.w[1]", "frame_a.R.w[2]", "frame_a.R.w[3]"]
        terrain_point: ["terrain.point[1]", "terrain.point[2]", "terrain.point[3]"]
        terrain_normal: ["terrain.normal[1]", "terrain.normal[2]", "terrain.normal[3]"]
      outputs:
        force:
          frame: wheel                 # resolved in frame_a
          sign: cut                    # Modelica cut force: minus the force on the wheel
          variables: ["frame_a.f[1]", "frame_a.f[2]", "frame_a.f[3]"]
        torque:
          frame: wheel
          sign: cut
          variables: ["frame_a.t[1]", "frame_a.t[2]", "frame_a.t[3]"]
      parameters:
        radius: 0.125
        stiffness: 2.0e5
        damping: 500.0
        mu: 0.6
        v_reg: 0.02
        prediction_steps: 1.0
        rim_mass: 0.6666666666666666   # wheel mass / 3, as the native slave uses
        eps: 0.001
      diagnostics:
        sinkage_m: sinkage
        wheel_load_N: wheel_load
        slip: slip
        friction_force_N: friction_force
        in_contact: in_contact         # a Boolean output, recorded as 0/1
  wheels:
    - id: front
      mount_position_m: [0.25, 0.0, -0.1]
    - id: rear
      mount_position_m: [-0.25, 0.0, -0.1]
output:
  dir: results/penalty_fmu
