<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="bekker_contact" instantiationToken="{2f4b6c1e-9a7d-4e55-b1c3-5d8e0a7f3b02}"
  description="Single-point Bekker-Wong wheel contact of rover-cosim; Modelica MultiBody frame_a interface; soil from the orchestrator"
  generationTool="rover-cosim (hand-written C)" variableNamingConvention="structured">
  <CoSimulation modelIdentifier="bekker_contact" canHandleVariableCommunicationStepSize="true"/>
  <UnitDefinitions>
    <Unit name="1"/>
    <Unit name="N"/>
    <Unit name="N.m"/>
    <Unit name="N.s/m"/>
    <Unit name="N/m2"/>
    <Unit name="N/m3"/>
    <Unit name="Pa"/>
    <Unit name="deg"/>
    <Unit name="m"/>
    <Unit name="m/s"/>
    <Unit name="m2"/>
    <Unit name="rad"/>
    <Unit name="rad/s"/>
    <Unit name="s"/>
  </UnitDefinitions>
  <ModelVariables>
    <Float64 name="frame_a.r_0[1]" valueReference="0" causality="input" variability="continuous" unit="m" start="0.0" description="position of frame_a (wheel centre), world"/>
    <Float64 name="frame_a.r_0[2]" valueReference="1" causality="input" variability="continuous" unit="m" start="0.0" description="position of frame_a (wheel centre), world"/>
    <Float64 name="frame_a.r_0[3]" valueReference="2" causality="input" variability="continuous" unit="m" start="0.125" description="position of frame_a (wheel centre), world"/>
    <Float64 name="frame_a.R.T[1,1]" valueReference="3" causality="input" variability="continuous" unit="1" start="1.0" description="transformation matrix world -> frame_a"/>
    <Float64 name="frame_a.R.T[1,2]" valueReference="4" causality="input" variability="continuous" unit="1" start="0.0" description="transformation matrix world -> frame_a"/>
    <Float64 name="frame_a.R.T[1,3]" valueReference="5" causality="input" variability="continuous" unit="1" start="0.0" description="transformation matrix world -> frame_a"/>
    <Float64 name="frame_a.R.T[2,1]" valueReference="6" causality="input" variability="continuous" unit="1" start="0.0" description="transformation matrix world -> frame_a"/>
    <Float64 name="frame_a.R.T[2,2]" valueReference="7" causality="input" variability="continuous" unit="1" start="1.0" description="transformation matrix world -> frame_a"/>
    <Float64 name="frame_a.R.T[2,3]" valueReference="8" causality="input" variability="continuous" unit="1" start="0.0" description="transformation matrix world -> frame_a"/>
    <Float64 name="frame_a.R.T[3,1]" valueReference="9" causality="input" variability="continuous" unit="1" start="0.0" description="transformation matrix world -> frame_a"/>
    <Float64 name="frame_a.R.T[3,2]" valueReference="10" causality="input" variability="continuous" unit="1" start="0.0" description="transformation matrix world -> frame_a"/>
    <Float64 name="frame_a.R.T[3,3]" valueReference="11" causality="input" variability="continuous" unit="1" start="1.0" description="transformation matrix world -> frame_a"/>
    <Float64 name="v_0[1]" valueReference="12" causality="input" variability="continuous" unit="m/s" start="0.0" description="velocity of frame_a's origin, world"/>
    <Float64 name="v_0[2]" valueReference="13" causality="input" variability="continuous" unit="m/s" start="0.0" description="velocity of frame_a's origin, world"/>
    <Float64 name="v_0[3]" valueReference="14" causality="input" variability="continuous" unit="m/s" start="0.0" description="velocity of frame_a's origin, world"/>
    <Float64 name="frame_a.R.w[1]" valueReference="15" causality="input" variability="continuous" unit="rad/s" start="0.0" description="angular velocity of frame_a, resolved in frame_a"/>
    <Float64 name="frame_a.R.w[2]" valueReference="16" causality="input" variability="continuous" unit="rad/s" start="0.0" description="angular velocity of frame_a, resolved in frame_a"/>
    <Float64 name="frame_a.R.w[3]" valueReference="17" causality="input" variability="continuous" unit="rad/s" start="0.0" description="angular velocity of frame_a, resolved in frame_a"/>
    <Float64 name="terrain.point[1]" valueReference="18" causality="input" variability="continuous" unit="m" start="0.0" description="a point of the contact plane, world"/>
    <Float64 name="terrain.point[2]" valueReference="19" causality="input" variability="continuous" unit="m" start="0.0" description="a point of the contact plane, world"/>
    <Float64 name="terrain.point[3]" valueReference="20" causality="input" variability="continuous" unit="m" start="0.0" description="a point of the contact plane, world"/>
    <Float64 name="terrain.normal[1]" valueReference="21" causality="input" variability="continuous" unit="1" start="0.0" description="upward unit normal of the contact plane, world"/>
    <Float64 name="terrain.normal[2]" valueReference="22" causality="input" variability="continuous" unit="1" start="0.0" description="upward unit normal of the contact plane, world"/>
    <Float64 name="terrain.normal[3]" valueReference="23" causality="input" variability="continuous" unit="1" start="1.0" description="upward unit normal of the contact plane, world"/>
    <Float64 name="soil.k_c" valueReference="24" causality="input" variability="continuous" unit="N/m2" start="7075.0" description="Bekker cohesive modulus k_c (N/m^(n+1); the unit name is nominal)"/>
    <Float64 name="soil.k_phi" valueReference="25" causality="input" variability="continuous" unit="N/m3" start="29850.0" description="Bekker frictional modulus k_phi (N/m^(n+2); nominal)"/>
    <Float64 name="soil.n" valueReference="26" causality="input" variability="continuous" unit="1" start="0.83" description="Bekker sinkage exponent"/>
    <Float64 name="soil.c" valueReference="27" causality="input" variability="continuous" unit="Pa" start="170.0" description="cohesion"/>
    <Float64 name="soil.phi" valueReference="28" causality="input" variability="continuous" unit="deg" start="38.0" description="angle of internal friction"/>
    <Float64 name="soil.K" valueReference="29" causality="input" variability="continuous" unit="m" start="0.0178" description="Janosi-Hanamoto shear modulus"/>
    <Float64 name="radius" valueReference="30" causality="parameter" variability="fixed" unit="m" start="0.125" description="wheel radius"/>
    <Float64 name="width" valueReference="31" causality="parameter" variability="fixed" unit="m" start="0.125" description="wheel width"/>
    <Float64 name="theta_m_a0" valueReference="32" causality="parameter" variability="fixed" unit="1" start="0.0" description="Wong-Reece a0"/>
    <Float64 name="theta_m_a1" valueReference="33" causality="parameter" variability="fixed" unit="1" start="0.0" description="Wong-Reece a1"/>
    <Float64 name="rebound_ratio" valueReference="34" causality="parameter" variability="fixed" unit="1" start="0.0" description="rear contact angle / entry angle"/>
    <Float64 name="damping" valueReference="35" causality="parameter" variability="fixed" unit="N.s/m" start="200.0" description="sinkage-rate damping"/>
    <Float64 name="eps" valueReference="36" causality="parameter" variability="fixed" unit="m/s" start="0.02" description="slip speed below which shear and compaction are ramped in"/>
    <Float64 name="grouser_count" valueReference="37" causality="parameter" variability="fixed" unit="1" start="12.0" description="number of grousers"/>
    <Float64 name="grouser_height" valueReference="38" causality="parameter" variability="fixed" unit="m" start="0.01" description="grouser height"/>
    <Float64 name="unit_weight" valueReference="39" causality="parameter" variability="fixed" unit="N/m3" start="2430.0" description="soil unit weight (density * gravity)"/>
    <Float64 name="b_is_patch" valueReference="40" causality="parameter" variability="fixed" unit="1" start="1.0" description="1: Bekker b = smaller patch dimension, 0: b = wheel width"/>
    <Float64 name="quadrature_points" valueReference="41" causality="parameter" variability="fixed" unit="1" start="24.0" description="midpoint-rule points per arc region"/>
    <Float64 name="frame_a.f[1]" valueReference="42" causality="output" variability="continuous" unit="N" description="cut force resolved in frame_a (minus the force on the wheel)"/>
    <Float64 name="frame_a.f[2]" valueReference="43" causality="output" variability="continuous" unit="N" description="cut force resolved in frame_a (minus the force on the wheel)"/>
    <Float64 name="frame_a.f[3]" valueReference="44" causality="output" variability="continuous" unit="N" description="cut force resolved in frame_a (minus the force on the wheel)"/>
    <Float64 name="frame_a.t[1]" valueReference="45" causality="output" variability="continuous" unit="N.m" description="cut torque resolved in frame_a (minus the torque on the wheel)"/>
    <Float64 name="frame_a.t[2]" valueReference="46" causality="output" variability="continuous" unit="N.m" description="cut torque resolved in frame_a (minus the torque on the wheel)"/>
    <Float64 name="frame_a.t[3]" valueReference="47" causality="output" variability="continuous" unit="N.m" description="cut torque resolved in frame_a (minus the torque on the wheel)"/>
    <Float64 name="sinkage" valueReference="48" causality="output" variability="continuous" unit="m" description="rim sinkage below the contact plane"/>
    <Float64 name="slip" valueReference="49" causality="output" variability="continuous" unit="1" description="longitudinal slip"/>
    <Float64 name="wheel_load" valueReference="50" causality="output" variability="continuous" unit="N" description="contact-normal load"/>
    <Float64 name="contact_area" valueReference="51" causality="output" variability="continuous" unit="m2" description="contact patch area"/>
    <Float64 name="drawbar_pull" valueReference="52" causality="output" variability="continuous" unit="N" description="drawbar pull incl. grouser thrust"/>
    <Float64 name="grouser_thrust" valueReference="53" causality="output" variability="continuous" unit="N" description="grouser thrust"/>
    <Float64 name="entry_angle" valueReference="54" causality="output" variability="continuous" unit="rad" description="contact entry angle"/>
    <Float64 name="time" valueReference="55" causality="independent" variability="continuous" unit="s" description="simulation time"/>
    <Boolean name="in_contact" valueReference="56" causality="output" variability="discrete" description="the rim touches the contact plane (wheel load > 0)"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="42"/>
    <Output valueReference="43"/>
    <Output valueReference="44"/>
    <Output valueReference="45"/>
    <Output valueReference="46"/>
    <Output valueReference="47"/>
    <Output valueReference="48"/>
    <Output valueReference="49"/>
    <Output valueReference="50"/>
    <Output valueReference="51"/>
    <Output valueReference="52"/>
    <Output valueReference="53"/>
    <Output valueReference="54"/>
    <Output valueReference="56"/>
  </ModelStructure>
</fmiModelDescription>
