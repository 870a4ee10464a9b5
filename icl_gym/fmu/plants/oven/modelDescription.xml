<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="icl_oven" guid="{6f1d2c0e-icl-gym-oven-fmi2-0001}"
  description="icl-gym curing oven: heater element and product temperatures, heater command in [0, 1]"
  generationTool="icl-gym (hand-written source FMU)" variableNamingConvention="flat" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="icl_oven" canHandleVariableCommunicationStepSize="true"
    canGetAndSetFMUstate="true" canSerializeFMUstate="true">
    <SourceFiles>
      <File name="model.c"/>
      <File name="plant_core.c"/>
      <File name="fmi2_cs.c"/>
      <File name="fmi2_stubs.c"/>
    </SourceFiles>
  </CoSimulation>
  <LogCategories>
    <Category name="logStatusError"/>
  </LogCategories>
  <DefaultExperiment startTime="0" stopTime="1000" stepSize="10"/>
  <ModelVariables>
    <ScalarVariable name="T_heater" valueReference="0" causality="output" variability="continuous" initial="exact" description="heater element temperature (degC)"><Real start="20"/></ScalarVariable>
    <ScalarVariable name="T_product" valueReference="1" causality="output" variability="continuous" initial="exact" description="product temperature (degC)"><Real start="20"/></ScalarVariable>
    <ScalarVariable name="u" valueReference="2" causality="input" variability="continuous" description="heater command, saturated to [0, 1]"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="P_max" valueReference="3" causality="parameter" variability="tunable" description="heater power at u = 1 (W)"><Real start="2000"/></ScalarVariable>
    <ScalarVariable name="C_heater" valueReference="4" causality="parameter" variability="tunable" description="heater heat capacity (J/K)"><Real start="2000"/></ScalarVariable>
    <ScalarVariable name="C_product" valueReference="5" causality="parameter" variability="tunable" description="product heat capacity (J/K)"><Real start="10000"/></ScalarVariable>
    <ScalarVariable name="k_hp" valueReference="6" causality="parameter" variability="tunable" description="heater-product conductance (W/K)"><Real start="40"/></ScalarVariable>
    <ScalarVariable name="k_ha" valueReference="7" causality="parameter" variability="tunable" description="heater-room conductance (W/K)"><Real start="5"/></ScalarVariable>
    <ScalarVariable name="k_pa" valueReference="8" causality="parameter" variability="tunable" description="product-room conductance (W/K)"><Real start="10"/></ScalarVariable>
    <ScalarVariable name="T_ambient" valueReference="9" causality="parameter" variability="tunable" description="room temperature (degC)"><Real start="20"/></ScalarVariable>
    <ScalarVariable name="heater_power" valueReference="10" causality="output" variability="continuous" initial="calculated" description="P_max u (W)"><Real/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="1"/>
      <Unknown index="2"/>
      <Unknown index="11" dependencies="3"/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="11" dependencies="3 4"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
