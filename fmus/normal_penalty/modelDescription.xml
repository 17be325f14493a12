<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="normal_penalty" guid="{9a4c6e21-7f3b-4d58-b2e0-1c8d5f9a3b76}"
  description="Frictionless penalty wheel-ground contact of rover-cosim: a normal spring-damper; inputs position, velocity and the contact plane (no rotation, no angular velocity); output the force on the wheel (world), no torque"
  generationTool="rover-cosim (hand-written C)" variableNamingConvention="structured" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="normal_penalty" canHandleVariableCommunicationStepSize="true" canNotUseMemoryManagementFunctions="true"/>
  <UnitDefinitions>
    <Unit name="1"/>
    <Unit name="N"/>
    <Unit name="N.s/m"/>
    <Unit name="N/m"/>
    <Unit name="m"/>
    <Unit name="m/s"/>
  </UnitDefinitions>
  <ModelVariables>
    <ScalarVariable name="r[1]" valueReference="0" causality="input" variability="continuous" description="wheel centre, world"><Real unit="m" start="0"/></ScalarVariable>
    <ScalarVariable name="r[2]" valueReference="1" causality="input" variability="continuous" description="wheel centre, world"><Real unit="m" start="0"/></ScalarVariable>
    <ScalarVariable name="r[3]" valueReference="2" causality="input" variability="continuous" description="wheel centre, world"><Real unit="m" start="0.125"/></ScalarVariable>
    <ScalarVariable name="v[1]" valueReference="3" causality="input" variability="continuous" description="wheel centre velocity, world"><Real unit="m/s" start="0"/></ScalarVariable>
    <ScalarVariable name="v[2]" valueReference="4" causality="input" variability="continuous" description="wheel centre velocity, world"><Real unit="m/s" start="0"/></ScalarVariable>
    <ScalarVariable name="v[3]" valueReference="5" causality="input" variability="continuous" description="wheel centre velocity, world"><Real unit="m/s" start="0"/></ScalarVariable>
    <ScalarVariable name="plane.point[1]" valueReference="6" causality="input" variability="continuous" description="a point of the contact plane, world"><Real unit="m" start="0"/></ScalarVariable>
    <ScalarVariable name="plane.point[2]" valueReference="7" causality="input" variability="continuous" description="a point of the contact plane, world"><Real unit="m" start="0"/></ScalarVariable>
    <ScalarVariable name="plane.point[3]" valueReference="8" causality="input" variability="continuous" description="a point of the contact plane, world"><Real unit="m" start="0"/></ScalarVariable>
    <ScalarVariable name="plane.normal[1]" valueReference="9" causality="input" variability="continuous" description="upward unit normal of the contact plane, world"><Real unit="1" start="0"/></ScalarVariable>
    <ScalarVariable name="plane.normal[2]" valueReference="10" causality="input" variability="continuous" description="upward unit normal of the contact plane, world"><Real unit="1" start="0"/></ScalarVariable>
    <ScalarVariable name="plane.normal[3]" valueReference="11" causality="input" variability="continuous" description="upward unit normal of the contact plane, world"><Real unit="1" start="1"/></ScalarVariable>
    <ScalarVariable name="radius" valueReference="12" causality="parameter" variability="fixed" description="wheel radius"><Real unit="m" start="0.125"/></ScalarVariable>
    <ScalarVariable name="stiffness" valueReference="13" causality="parameter" variability="fixed" description="contact stiffness"><Real unit="N/m" start="200000.0"/></ScalarVariable>
    <ScalarVariable name="damping" valueReference="14" causality="parameter" variability="fixed" description="contact damping"><Real unit="N.s/m" start="500.0"/></ScalarVariable>
    <ScalarVariable name="prediction_steps" valueReference="15" causality="parameter" variability="fixed" description="spring evaluated this many steps ahead (lag of a held force)"><Real unit="1" start="1.0"/></ScalarVariable>
    <ScalarVariable name="F[1]" valueReference="16" causality="output" variability="continuous" description="contact force on the wheel, world"><Real unit="N"/></ScalarVariable>
    <ScalarVariable name="F[2]" valueReference="17" causality="output" variability="continuous" description="contact force on the wheel, world"><Real unit="N"/></ScalarVariable>
    <ScalarVariable name="F[3]" valueReference="18" causality="output" variability="continuous" description="contact force on the wheel, world"><Real unit="N"/></ScalarVariable>
    <ScalarVariable name="sinkage" valueReference="19" causality="output" variability="continuous" description="penetration of the rim below the contact plane"><Real unit="m"/></ScalarVariable>
    <ScalarVariable name="wheel_load" valueReference="20" causality="output" variability="continuous" description="normal contact force"><Real unit="N"/></ScalarVariable>
    <ScalarVariable name="in_contact" valueReference="0" causality="output" variability="discrete" description="the rim touches the contact plane (wheel load &gt; 0)"><Boolean/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="17"/>
      <Unknown index="18"/>
      <Unknown index="19"/>
      <Unknown index="20"/>
      <Unknown index="21"/>
      <Unknown index="22"/>
    </Outputs>
  </ModelStructure>
</fmiModelDescription>
