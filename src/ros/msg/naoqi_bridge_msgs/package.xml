<?xml version="1.0"?>
<!-- Vendored for pepper-kit's message code generator: JointAnglesWithSpeed.msg of
     ros-naoqi/naoqi_bridge_msgs (0.0.9, master at ec254a97361b95b8e92c1b790e29f87d2865bf02;
     msg/JointAnglesWithSpeed.msg last changed in 0fe1e6da67ad), byte for byte, with the
     repository's LICENSE (Apache-2.0). naoqi_driver subscribes to it on /joint_angles and calls
     ALMotion.setAngles (relative = 0) or changeAngles with it (src/subscribers/teleop.cpp). -->
<package format="2">
  <name>naoqi_bridge_msgs</name>
  <version>0.0.9</version>
  <description>naoqi_bridge_msgs messages used by pepper-kit (vendored subset)</description>
  <maintainer email="nobody@example.invalid">pepper-kit</maintainer>
  <license>Apache-2.0</license>
  <depend>std_msgs</depend>
</package>
