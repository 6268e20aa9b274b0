<?xml version="1.0"?>
<!-- Vendored for pepper-kit's message code generator: Extrinsics.msg of IntelRealSense/realsense-ros,
     branch ros1-legacy (realsense2_camera/msg/Extrinsics.msg). Its ROS MD5 is
     3627b43073f4cd5dd6dc179a49eda2ad, checked by a test. -->
<package format="2">
  <name>realsense2_camera</name>
  <version>0.0.0</version>
  <description>realsense2_camera messages used by pepper-kit (vendored subset)</description>
  <maintainer email="nobody@example.invalid">pepper-kit</maintainer>
  <license>Apache-2.0</license>
</package>
