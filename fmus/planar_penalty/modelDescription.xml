<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="planar_penalty" guid="{3b7e2c94-51d8-4a6f-8e0b-9c2f7d4a1e65}"
  description="Planar penalty wheel-ground contact of rover-cosim (x-z plane, flat ground): inputs x, z, pitch and their rates; outputs Fx, Fz, My on the wheel"
  generationTool="rover-cosim (hand-written C)" variableNamingConvention="structured" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="planar_penalty" canHandleVariableCommunicationStepSize="true" canNotUseMemoryManagementFunctions="true"/>
  <UnitDefinitions>
    <Unit name="1"/>
    <Unit name="N"/>
    <Unit name="N.m"/>
    <Unit name="N.s/m"/>
    <Unit name="N/m"/>
    <Unit name="kg"/>
    <Unit name="m"/>
    <Unit name="m/s"/>
    <Unit name="rad"/>
    <Unit name="rad/s"/>
  </UnitDefinitions>
  <ModelVariables>
    <ScalarVariable name="x" valueReference="0" causality="input" variability="continuous" description="wheel centre, horizontal"><Real unit="m" start="0"/></ScalarVariable>
    <ScalarVariable name="z" valueReference="1" causality="input" variability="continuous" description="wheel centre, height"><Real unit="m" start="0.125"/></ScalarVariable>
    <ScalarVariable name="pitch" valueReference="2" causality="input" variability="continuous" description="wheel rotation angle about the axle (y)"><Real unit="rad" start="0"/></ScalarVariable>
    <ScalarVariable name="vx" valueReference="3" causality="input" variability="continuous" description="wheel centre velocity, horizontal"><Real unit="m/s" start="0"/></ScalarVariable>
    <ScalarVariable name="vz" valueReference="4" causality="input" variability="continuous" description="wheel centre velocity, vertical"><Real unit="m/s" start="0"/></ScalarVariable>
    <ScalarVariable name="pitch_rate" valueReference="5" causality="input" variability="continuous" description="wheel angular velocity about the axle (y)"><Real unit="rad/s" start="0"/></ScalarVariable>
    <ScalarVariable name="radius" valueReference="6" causality="parameter" variability="fixed" description="wheel radius"><Real unit="m" start="0.125"/></ScalarVariable>
    <ScalarVariable name="stiffness" valueReference="7" causality="parameter" variability="fixed" description="contact stiffness"><Real unit="N/m" start="200000.0"/></ScalarVariable>
    <ScalarVariable name="damping" valueReference="8" causality="parameter" variability="fixed" description="contact damping"><Real unit="N.s/m" start="500.0"/></ScalarVariable>
    <ScalarVariable name="mu" valueReference="9" causality="parameter" variability="fixed" description="Coulomb friction coefficient"><Real unit="1" start="0.6"/></ScalarVariable>
    <ScalarVariable name="v_reg" valueReference="10" causality="parameter" variability="fixed" description="friction regularisation speed"><Real unit="m/s" start="0.02"/></ScalarVariable>
    <ScalarVariable name="prediction_steps" valueReference="11" causality="parameter" variability="fixed" description="spring evaluated this many steps ahead (lag of a held force)"><Real unit="1" start="1.0"/></ScalarVariable>
    <ScalarVariable name="rim_mass" valueReference="12" causality="parameter" variability="fixed" description="smallest tangential mass of the rim (stable implicit friction)"><Real unit="kg" start="0.6666666666666666"/></ScalarVariable>
    <ScalarVariable name="eps" valueReference="13" causality="parameter" variability="fixed" description="slip speed below which the wheel counts as at rest"><Real unit="m/s" start="0.001"/></ScalarVariable>
    <ScalarVariable name="ground_z" valueReference="14" causality="parameter" variability="fixed" description="height of the flat ground"><Real unit="m" start="0.0"/></ScalarVariable>
    <ScalarVariable name="Fx" valueReference="15" causality="output" variability="continuous" description="contact force on the wheel, horizontal"><Real unit="N"/></ScalarVariable>
    <ScalarVariable name="Fz" valueReference="16" causality="output" variability="continuous" description="contact force on the wheel, vertical"><Real unit="N"/></ScalarVariable>
    <ScalarVariable name="My" valueReference="17" causality="output" variability="continuous" description="contact torque on the wheel about its centre, about y"><Real unit="N.m"/></ScalarVariable>
    <ScalarVariable name="sinkage" valueReference="18" causality="output" variability="continuous" description="penetration of the rim below the ground"><Real unit="m"/></ScalarVariable>
    <ScalarVariable name="wheel_load" valueReference="19" causality="output" variability="continuous" description="normal contact force"><Real unit="N"/></ScalarVariable>
    <ScalarVariable name="slip" valueReference="20" causality="output" variability="continuous" description="longitudinal slip"><Real unit="1"/></ScalarVariable>
    <ScalarVariable name="friction_force" valueReference="21" causality="output" variability="continuous" description="friction force magnitude"><Real unit="N"/></ScalarVariable>
    <ScalarVariable name="in_contact" valueReference="0" causality="output" variability="discrete" description="the rim touches the ground (wheel load &gt; 0)"><Boolean/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="16"/>
      <Unknown index="17"/>
      <Unknown index="18"/>
      <Unknown index="19"/>
      <Unknown index="20"/>
      <Unknown index="21"/>
      <Unknown index="22"/>
      <Unknown index="23"/>
    </Outputs>
  </ModelStructure>
</fmiModelDescription>
