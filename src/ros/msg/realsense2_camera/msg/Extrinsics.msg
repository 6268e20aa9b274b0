std_msgs/Header header
float64[9] rotation    # column-major 3x3 rotation matrix
float64[3] translation # three-element translation vector, in meters
