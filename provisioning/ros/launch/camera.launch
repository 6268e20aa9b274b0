<!-- Installed by `pepper-kit provision` as /etc/pepper-kit/ros/camera.launch: the D435i as
     pepper-kit's runtime expects it (realsense-ros ros1-legacy 2.3.2, rs_camera.launch).
     Colour and depth 1280x720 at 30 fps, frames synchronised, IR and IMU streams off (USB
     bandwidth). Always published: /camera/color/image_raw + camera_info,
     /camera/depth/image_rect_raw + camera_info and the latched /camera/extrinsics/depth_to_color
     (the runtime's unaligned path). With align_depth (the default) also
     /camera/aligned_depth_to_color/image_raw + camera_info. Set PEPPER_KIT_ALIGN_DEPTH=false in
     /etc/pepper-kit/camera.conf (optional, never written by provision) to save the Jetson the
     alignment, which costs most of the frame rate in the ROS1 wrapper. -->
<launch>
  <arg name="align_depth" default="$(optenv PEPPER_KIT_ALIGN_DEPTH true)"/>
  <include file="$(find realsense2_camera)/launch/rs_camera.launch">
    <arg name="camera"                  value="camera"/>
    <arg name="color_width"             value="1280"/>
    <arg name="color_height"            value="720"/>
    <arg name="color_fps"               value="30"/>
    <arg name="depth_width"             value="1280"/>
    <arg name="depth_height"            value="720"/>
    <arg name="depth_fps"               value="30"/>
    <arg name="enable_color"            value="true"/>
    <arg name="enable_depth"            value="true"/>
    <arg name="enable_infra"            value="false"/>
    <arg name="enable_infra1"           value="false"/>
    <arg name="enable_infra2"           value="false"/>
    <arg name="enable_gyro"             value="false"/>
    <arg name="enable_accel"            value="false"/>
    <arg name="enable_sync"             value="true"/>
    <arg name="align_depth"             value="$(arg align_depth)"/>
    <arg name="publish_tf"              value="true"/>
    <!-- A camera left in a bad state by a crash or a brown-out is reset at start. -->
    <arg name="initial_reset"           value="true"/>
    <!-- Unplugged at boot: wait for it; unplugged while running: reconnect. -->
    <arg name="wait_for_device_timeout" value="-1.0"/>
    <arg name="reconnect_timeout"       value="6.0"/>
    <!-- The nodelets are not required nodes: roslaunch would outlive a crashed driver, so it
         respawns them (a crashed roslaunch is restarted by systemd). -->
    <arg name="respawn"                 value="true"/>
  </include>
</launch>
