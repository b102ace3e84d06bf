<?xml version="1.0"?>
<!-- Models of hsmm_drake: referenced as package://hsmm_drake/<path below this folder>. -->
<package format="2">
  <name>hsmm_drake</name>
  <version>0.1.0</version>
  <description>
    Robot and scene models for hsmm_drake: a 7-DOF Barrett WAM written from published
    kinematic and inertial data, a pusher tool, a table and the scene directives that place
    the arm on the table.
  </description>
  <maintainer email="hsmm_drake@example.invalid">hsmm_drake authors</maintainer>
  <license>BSD-3-Clause</license>
</package>
