<?xml version="1.0"?>
<!-- Vendored for pepper-kit's message code generator: the .msg files are copied byte for byte from
     Debian's ros-tf2-msgs package (/usr/share/tf2_msgs/msg), which has no package.xml. -->
<package format="2">
  <name>tf2_msgs</name>
  <version>0.0.0</version>
  <description>tf2_msgs messages used by pepper-kit (vendored subset)</description>
  <maintainer email="nobody@example.invalid">pepper-kit</maintainer>
  <license>BSD</license>
</package>
