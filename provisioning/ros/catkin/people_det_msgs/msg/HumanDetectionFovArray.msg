# ROS message PersonPoseFovArray.msg
std_msgs/Header header

people_det_msgs/HumanDetectionFov[] people
