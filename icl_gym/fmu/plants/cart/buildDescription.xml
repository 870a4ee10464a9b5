<?xml version="1.0" encoding="UTF-8"?>
<fmiBuildDescription fmiVersion="3.0">
  <BuildConfiguration modelIdentifier="icl_cart">
    <SourceFileSet language="C99">
      <SourceFile name="model.c"/>
      <SourceFile name="plant_core.c"/>
      <SourceFile name="fmi3_cs.c"/>
      <SourceFile name="fmi3_stubs.c"/>
    </SourceFileSet>
  </BuildConfiguration>
</fmiBuildDescription>
