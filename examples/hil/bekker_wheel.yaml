# The paper rover's front wheel (examples/paper_rover.yaml: Table 1 wheel, the paper's soil, lunar gravity)
# served as a DCP slave with the single-point Bekker tier:
#   cosim serve examples/hil/bekker_wheel.yaml
# writes examples/hil/bekker_wheel.dcpSlaveDescription.xml and prints the contact a rover wheel uses it with.
wheel:
  radius_m: 0.125
  width_m: 0.125
  mass_kg: 2.0
  grouser_count: 12
  grouser_height_m: 0.010
  supported_mass_kg: 25.0      # the single track's 50 kg over its two wheels, as the rover gives its wheels
gravity: moon
soil:
  preset: paper_table1
contact:
  type: bekker
dcp:
  name: front
  port: 55101
  op_mode: NRT
