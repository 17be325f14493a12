# The penalty contact as an FMI 3.0 co-simulation FMU that keeps its vectors and its 3x3 matrix as arrays
# (fmus/penalty_arrays, built by `cosim build-fmus`): each array is mapped whole (`variable:`); an element
# would be addressed 1-based and row-major, as in Modelica and FMI (frame_a.r_0[3], frame_a.R.T[2,3]).
name: penalty_arrays_fmu3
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
      path: ../../fmus/build/penalty_arrays.fmu
      inputs:
        position: {variable: frame_a.r_0}                              # Float64[3], world, m
        rotation: {variable: frame_a.R.T, form: world_to_body}         # Float64[3,3]: Modelica frame_a.R.T
        velocity: {variable: v_0}
        angular_velocity: {variable: frame_a.R.w, frame: wheel}        # resolved in frame_a
        terrain_point: {variable: terrain.point}
        terrain_normal: {variable: terrain.normal}
      outputs:
        force: {variable: frame_a.f, frame: wheel, sign: cut}          # Modelica cut force at frame_a
        torque: {variable: frame_a.t, frame: wheel, sign: cut}
      parameters:
        radius: 0.125
        stiffness: 200000.0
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
        in_contact: in_contact
  wheels:
    - id: front
      mount_position_m: [0.25, 0.0, -0.1]
    - id: rear
      mount_position_m: [-0.25, 0.0, -0.1]
output:
  dir: results/penalty_arrays_fmu3
