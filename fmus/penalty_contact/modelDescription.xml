<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="penalty_contact" guid="{8c4e810f-3df3-4a00-8b4b-7a1f3a3e1c01}"
  description="Penalty wheel-ground contact (spring-damper on the penetration, regularised Coulomb friction) of rover-cosim; Modelica MultiBody frame_a interface"
  generationTool="rover-cosim (hand-written C)" variableNamingConvention="structured" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="penalty_contact" canHandleVariableCommunicationStepSize="true" canNotUseMemoryManagementFunctions="true"/>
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
  </UnitDefinitions>
  <ModelVariables>
    <ScalarVariable name="frame_a.r_0[1]" valueReference="0" causality="input" variability="continuous" description="position of frame_a (wheel centre), world"><Real unit="m" start="0"/></ScalarVariable>
    <ScalarVariable name="frame_a.r_0[2]" valueReference="1" causality="input" variability="continuous" description="position of frame_a (wheel centre), world"><Real unit="m" start="0"/></ScalarVariable>
    <ScalarVariable name="frame_a.r_0[3]" valueReference="2" causality="input" variability="continuous" description="position of frame_a (wheel centre), world"><Real unit="m" start="0.125"/></ScalarVariable>
    <ScalarVariable name="frame_a.R.T[1,1]" valueReference="3" causality="input" variability="continuous" description="transformation matrix world -> frame_a"><Real unit="1" start="1"/></ScalarVariable>
    <ScalarVariable name="frame_a.R.T[1,2]" valueReference="4" causality="input" variability="continuous" description="transformation matrix world -> frame_a"><Real unit="1" start="0"/></ScalarVariable>
    <ScalarVariable name="frame_a.R.T[1,3]" valueReference="5" causality="input" variability="continuous" description="transformation matrix world -> frame_a"><Real unit="1" start="0"/></ScalarVariable>
    <ScalarVariable name="frame_a.R.T[2,1]" valueReference="6" causality="input" variability="continuous" description="transformation matrix world -> frame_a"><Real unit="1" start="0"/></ScalarVariable>
    <ScalarVariable name="frame_a.R.T[2,2]" valueReference="7" causality="input" variability="continuous" description="transformation matrix world -> frame_a"><Real unit="1" start="1"/></ScalarVariable>
    <ScalarVariable name="frame_a.R.T[2,3]" valueReference="8" causality="input" variability="continuous" description="transformation matrix world -> frame_a"><Real unit="1" start="0"/></ScalarVariable>
    <ScalarVariable name="frame_a.R.T[3,1]" valueReference="9" causality="input" variability="continuous" description="transformation matrix world -> frame_a"><Real unit="1" start="0"/></ScalarVariable>
    <ScalarVariable name="frame_a.R.T[3,2]" valueReference="10" causality="input" variability="continuous" description="transformation matrix world -> frame_a"><Real unit="1" start="0"/></ScalarVariable>
    <ScalarVariable name="frame_a.R.T[3,3]" valueReference="11" causality="input" variability="continuous" description="transformation matrix world -> frame_a"><Real unit="1" start="1"/></ScalarVariable>
    <ScalarVariable name="v_0[1]" valueReference="12" causality="input" variability="continuous" description="velocity of frame_a's origin, world"><Real unit="m/s" start="0"/></ScalarVariable>
    <ScalarVariable name="v_0[2]" valueReference="13" causality="input" variability="continuous" description="velocity of frame_a's origin, world"><Real unit="m/s" start="0"/></ScalarVariable>
    <ScalarVariable name="v_0[3]" valueReference="14" causality="input" variability="continuous" description="velocity of frame_a's origin, world"><Real unit="m/s" start="0"/></ScalarVariable>
    <ScalarVariable name="frame_a.R.w[1]" valueReference="15" causality="input" variability="continuous" description="angular velocity of frame_a, resolved in frame_a"><Real unit="rad/s" start="0"/></ScalarVariable>
    <ScalarVariable name="frame_a.R.w[2]" valueReference="16" causality="input" variability="continuous" description="angular velocity of frame_a, resolved in frame_a"><Real unit="rad/s" start="0"/></ScalarVariable>
    <ScalarVariable name="frame_a.R.w[3]" valueReference="17" causality="input" variability="continuous" description="angular velocity of frame_a, resolved in frame_a"><Real unit="rad/s" start="0"/></ScalarVariable>
    <ScalarVariable name="terrain.point[1]" valueReference="18" causality="input" variability="continuous" description="a point of the contact plane, world"><Real unit="m" start="0"/></ScalarVariable>
    <ScalarVariable name="terrain.point[2]" valueReference="19" causality="input" variability="continuous" description="a point of the contact plane, world"><Real unit="m" start="0"/></ScalarVariable>
    <ScalarVariable name="terrain.point[3]" valueReference="20" causality="input" variability="continuous" description="a point of the contact plane, world"><Real unit="m" start="0"/></ScalarVariable>
    <ScalarVariable name="terrain.normal[1]" valueReference="21" causality="input" variability="continuous" description="upward unit normal of the contact plane, world"><Real unit="1" start="0"/></ScalarVariable>
    <ScalarVariable name="terrain.normal[2]" valueReference="22" causality="input" variability="continuous" description="upward unit normal of the contact plane, world"><Real unit="1" start="0"/></ScalarVariable>
    <ScalarVariable name="terrain.normal[3]" valueReference="23" causality="input" variability="continuous" description="upward unit normal of the contact plane, world"><Real unit="1" start="1"/></ScalarVariable>
    <ScalarVariable name="radius" valueReference="24" causality="parameter" variability="fixed" description="wheel radius"><Real unit="m" start="0.125"/></ScalarVariable>
    <ScalarVariable name="stiffness" valueReference="25" causality="parameter" variability="fixed" description="contact stiffness"><Real unit="N/m" start="200000.0"/></ScalarVariable>
    <ScalarVariable name="damping" valueReference="26" causality="parameter" variability="fixed" description="contact damping"><Real unit="N.s/m" start="500.0"/></ScalarVariable>
    <ScalarVariable name="mu" valueReference="27" causality="parameter" variability="fixed" description="Coulomb friction coefficient"><Real unit="1" start="0.6"/></ScalarVariable>
    <ScalarVariable name="v_reg" valueReference="28" causality="parameter" variability="fixed" description="friction regularisation speed"><Real unit="m/s" start="0.02"/></ScalarVariable>
    <ScalarVariable name="prediction_steps" valueReference="29" causality="parameter" variability="fixed" description="spring evaluated this many steps ahead (lag of a held force)"><Real unit="1" start="1.0"/></ScalarVariable>
    <ScalarVariable name="rim_mass" valueReference="30" causality="parameter" variability="fixed" description="smallest tangential mass of the rim (stable implicit friction)"><Real unit="kg" start="0.6666666666666666"/></ScalarVariable>
    <ScalarVariable name="eps" valueReference="31" causality="parameter" variability="fixed" description="slip speed below which the wheel counts as at rest"><Real unit="m/s" start="0.001"/></ScalarVariable>
    <ScalarVariable name="frame_a.f[1]" valueReference="32" causality="output" variability="continuous" description="cut force resolved in frame_a (minus the force on the wheel)"><Real unit="N"/></ScalarVariable>
    <ScalarVariable name="frame_a.f[2]" valueReference="33" causality="output" variability="continuous" description="cut force resolved in frame_a (minus the force on the wheel)"><Real unit="N"/></ScalarVariable>
    <ScalarVariable name="frame_a.f[3]" valueReference="34" causality="output" variability="continuous" description="cut force resolved in frame_a (minus the force on the wheel)"><Real unit="N"/></ScalarVariable>
    <ScalarVariable name="frame_a.t[1]" valueReference="35" causality="output" variability="continuous" description="cut torque resolved in frame_a (minus the torque on the wheel)"><Real unit="N.m"/></ScalarVariable>
    <ScalarVariable name="frame_a.t[2]" valueReference="36" causality="output" variability="continuous" description="cut torque resolved in frame_a (minus the torque on the wheel)"><Real unit="N.m"/></ScalarVariable>
    <ScalarVariable name="frame_a.t[3]" valueReference="37" causality="output" variability="continuous" description="cut torque resolved in frame_a (minus the torque on the wheel)"><Real unit="N.m"/></ScalarVariable>
    <ScalarVariable name="sinkage" valueReference="38" causality="output" variability="continuous" description="penetration of the rim below the contact plane"><Real unit="m"/></ScalarVariable>
    <ScalarVariable name="wheel_load" valueReference="39" causality="output" variability="continuous" description="normal contact force"><Real unit="N"/></ScalarVariable>
    <ScalarVariable name="slip" valueReference="40" causality="output" variability="continuous" description="longitudinal slip"><Real unit="1"/></ScalarVariable>
    <ScalarVariable name="friction_force" valueReference="41" causality="output" variability="continuous" description="friction force magnitude"><Real unit="N"/></ScalarVariable>
    <ScalarVariable name="in_contact" valueReference="0" causality="output" variability="discrete" description="the rim touches the contact plane (wheel load > 0)"><Boolean/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="33"/>
      <Unknown index="34"/>
      <Unknown index="35"/>
      <Unknown index="36"/>
      <Unknown index="37"/>
      <Unknown index="38"/>
      <Unknown index="39"/>
      <Unknown index="40"/>
      <Unknown index="41"/>
      <Unknown index="42"/>
      <Unknown index="43"/>
    </Outputs>
  </ModelStructure>
</fmiModelDescription>
