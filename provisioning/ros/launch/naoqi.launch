<!-- Installed by `pepper-kit provision` as /etc/pepper-kit/ros/naoqi.launch: naoqi_driver
     (ros-naoqi/naoqi_driver, naoqi_driver.launch) towards Pepper. The robot's address, port and
     the Jetson's interface come from /etc/pepper-kit/naoqi.conf (NAOQI_IP, NAOQI_PORT 9503 on
     NAOqi 2.9, 9559 before; NETWORK_INTERFACE); roscore_ip is ROS_IP from
     /etc/pepper-kit/ros.env. User and password are set only on NAOqi 2.9, by pepper-kit-ros
     from the systemd credential; otherwise the driver's "no_password" means a plain tcp://
     session. The driver's own topic prefix is kept (it differs between driver versions): the
     runtime finds it on the master. -->
<launch>
  <include file="$(find naoqi_driver)/launch/naoqi_driver.launch">
    <arg name="nao_ip"            value="$(env NAOQI_IP)"/>
    <arg name="nao_port"          value="$(env NAOQI_PORT)"/>
    <arg name="network_interface" value="$(env NETWORK_INTERFACE)"/>
    <arg name="roscore_ip"        value="$(env ROS_IP)"/>
    <arg name="user"              value="$(optenv NAOQI_USER nao)"/>
    <arg name="password"          value="$(optenv NAOQI_PASSWORD no_password)"/>
  </include>
</launch>
