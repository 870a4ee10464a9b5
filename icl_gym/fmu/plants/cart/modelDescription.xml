<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="icl_cart" instantiationToken="{b2a7e9d4-icl-gym-cart-fmi3-0001}"
  description="icl-gym cart on a rail: position, velocity, motor command in [-1, 1], viscous friction"
  generationTool="icl-gym (hand-written source FMU)" variableNamingConvention="flat">
  <CoSimulation modelIdentifier="icl_cart" canHandleVariableCommunicationStepSize="true"
    canGetAndSetFMUState="true" canSerializeFMUState="true" hasEventMode="false"
    providesIntermediateUpdate="false" canReturnEarlyAfterIntermediateUpdate="false"/>
  <LogCategories>
    <Category name="logStatusError"/>
  </LogCategories>
  <DefaultExperiment startTime="0" stopTime="15" stepSize="0.1"/>
  <ModelVariables>
    <Float64 name="x" valueReference="0" causality="output" variability="continuous" initial="exact" start="0" description="position (m)"/>
    <Float64 name="v" valueReference="1" causality="output" variability="continuous" initial="exact" start="0" description="velocity (m/s)"/>
    <Float64 name="u" valueReference="2" causality="input" variability="continuous" start="0" description="motor command, saturated to [-1, 1]"/>
    <Float64 name="mass" valueReference="3" causality="parameter" variability="tunable" start="1" description="cart mass (kg)"/>
    <Float64 name="F_max" valueReference="4" causality="parameter" variability="tunable" start="2" description="motor force at |u| = 1 (N)"/>
    <Float64 name="friction" valueReference="5" causality="parameter" variability="tunable" start="0.5" description="viscous friction (N s/m)"/>
    <Float64 name="speed" valueReference="6" causality="output" variability="continuous" initial="calculated" description="|v| (m/s)"/>
    <Float64 name="time" valueReference="7" causality="independent" variability="continuous" description="simulation time (s)"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="0"/>
    <Output valueReference="1"/>
    <Output valueReference="6" dependencies="1"/>
    <InitialUnknown valueReference="6" dependencies="1"/>
  </ModelStructure>
</fmiModelDescription>
