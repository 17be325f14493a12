# A single-wheel test rig, emulated: the paper rover's front wheel (Table 1) on the paper's soil, played by the
# single-point Bekker tier behind a force-torque sensor with latency, jitter and noise. Serve it with
#   cosim serve examples/hil/rig.yaml
# It (re)writes rig.dcpSlaveDescription.xml beside this file (shipped, so that paper_rover_rig.yaml, which
# reads it, validates before the rig ever ran); paper_rover_rig.yaml drives it.
wheel:
  radius_m: 0.125
  width_m: 0.125
  mass_kg: 2.0
  grouser_count: 12
  grouser_height_m: 0.010
  supported_mass_kg: 25.0      # half of the 50 kg single track
gravity: moon
soil: {preset: paper_table1}
contact: {type: bekker}
dcp:
  name: front_wheel_rig
  port: 47011                  # fixed, so that the description and the rover file need no editing
  op_mode: SRT                 # a rig runs on its own clock (the sensor section needs it)
  uuid: db04da2f-adf7-467a-acc2-82b39ed31e87   # fixed: the shipped description stays valid in any checkout
sensor:
  latency_s: 0.005             # sensor to network: each sample leaves 5 ms after it was taken ...
  jitter_s: 0.001              # ... +- up to 1 ms (uniform half-width; the order is kept)
  force_noise_N: 2.0           # Gaussian std dev on each force component
  torque_noise_Nm: 0.05        # Gaussian std dev on each torque component
  seed: 1
  clock_drift_ppm: 50.0        # the rig's clock runs 50 ppm fast against the master's
