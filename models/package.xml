<?xml version="1.0"?>
<package format="2">
  <name>drake_leap</name>
  <version>0.1.0</version>
  <description>Planar LEAP hand index finger and frozen thumb for sensorless stiffness perception.</description>
  <maintainer email="drake-leap@example.com">drake_leap</maintainer>
  <license>BSD-3-Clause</license>
</package>
