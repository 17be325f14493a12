<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="penalty_arrays" instantiationToken="{6d1f0b7a-3c2e-4f8a-9b51-0e7c4a2d9f13}"
  description="Penalty wheel-ground contact of rover-cosim with its vectors and its 3x3 matrix as FMI 3.0 arrays; Modelica MultiBody frame_a interface"
  generationTool="rover-cosim (hand-written C)" variableNamingConvention="structured">
  <CoSimulation modelIdentifier="penalty_arrays" canHandleVariableCommunicationStepSize="true"/>
  <UnitDefinitions>
    <Unit name="1"/>
    <Unit name="N"/>
    <Unit name="N.m"/>
    <Unit name="N.s/m"/>
    <Unit name="N/m"/>
    <Unit name="kg"/>
    <Unit name="m"/>
    <Unit name="m/s"/>
    <Unit name="rad/s"/>
    <Unit name="s"/>
  </UnitDefinitions>
  <ModelVariables>
    <Float64 name="frame_a.r_0" valueReference="0" causality="input" variability="continuous" unit="m" start="0 0 0.125" description="position of frame_a (wheel centre), world"><Dimension start="3"/></Float64>
    <Float64 name="frame_a.R.T" valueReference="1" causality="input" variability="continuous" unit="1" start="1 0 0 0 1 0 0 0 1" description="transformation matrix world -&gt; frame_a (row-major)"><Dimension start="3"/><Dimension start="3"/></Float64>
    <Float64 name="v_0" valueReference="2" causality="input" variability="continuous" unit="m/s" start="0 0 0" description="velocity of frame_a's origin, world"><Dimension start="3"/></Float64>
    <Float64 name="frame_a.R.w" valueReference="3" causality="input" variability="continuous" unit="rad/s" start="0 0 0" description="angular velocity of frame_a, resolved in frame_a"><Dimension start="3"/></Float64>
    <Float64 name="terrain.point" valueReference="4" causality="input" variability="continuous" unit="m" start="0 0 0" description="a point of the contact plane, world"><Dimension start="3"/></Float64>
    <Float64 name="terrain.normal" valueReference="5" causality="input" variability="continuous" unit="1" start="0 0 1" description="upward unit normal of the contact plane, world"><Dimension start="3"/></Float64>
    <Float64 name="radius" valueReference="6" causality="parameter" variability="fixed" unit="m" start="0.125" description="wheel radius"/>
    <Float64 name="stiffness" valueReference="7" causality="parameter" variability="fixed" unit="N/m" start="200000.0" description="contact stiffness"/>
    <Float64 name="damping" valueReference="8" causality="parameter" variability="fixed" unit="N.s/m" start="500.0" description="contact damping"/>
    <Float64 name="mu" valueReference="9" causality="parameter" variability="fixed" unit="1" start="0.6" description="Coulomb friction coefficient"/>
    <Float64 name="v_reg" valueReference="10" causality="parameter" variability="fixed" unit="m/s" start="0.02" description="friction regularisation speed"/>
    <Float64 name="prediction_steps" valueReference="11" causality="parameter" variability="fixed" unit="1" start="1.0" description="spring evaluated this many steps ahead (lag of a held force)"/>
    <Float64 name="rim_mass" valueReference="12" causality="parameter" variability="fixed" unit="kg" start="0.6666666666666666" description="smallest tangential mass of the rim (stable implicit friction)"/>
    <Float64 name="eps" valueReference="13" causality="parameter" variability="fixed" unit="m/s" start="0.001" description="slip speed below which the wheel counts as at rest"/>
    <Float64 name="frame_a.f" valueReference="14" causality="output" variability="continuous" unit="N" description="cut force resolved in frame_a (minus the force on the wheel)"><Dimension start="3"/></Float64>
    <Float64 name="frame_a.t" valueReference="15" causality="output" variability="continuous" unit="N.m" description="cut torque resolved in frame_a (minus the torque on the wheel)"><Dimension start="3"/></Float64>
    <Float64 name="sinkage" valueReference="16" causality="output" variability="continuous" unit="m" description="penetration of the rim below the contact plane"/>
    <Float64 name="wheel_load" valueReference="17" causality="output" variability="continuous" unit="N" description="normal contact force"/>
    <Float64 name="slip" valueReference="18" causality="output" variability="continuous" unit="1" description="longitudinal slip"/>
    <Float64 name="friction_force" valueReference="19" causality="output" variability="continuous" unit="N" description="friction force magnitude"/>
    <Float64 name="time" valueReference="20" causality="independent" variability="continuous" unit="s" description="simulation time"/>
    <Boolean name="in_contact" valueReference="21" causality="output" variability="discrete" description="the rim touches the contact plane (wheel load &gt; 0)"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="14"/>
    <Output valueReference="15"/>
    <Output valueReference="16"/>
    <Output valueReference="17"/>
    <Output valueReference="18"/>
    <Output valueReference="19"/>
    <Output valueReference="21"/>
  </ModelStructure>
</fmiModelDescription>
