#!/bin/bash
# Generates the Python (rospy) classes of the message packages pepper-kit ships
# (provisioning/ros/catkin: people_det_msgs, hri_msgs) and of realsense2_camera/Extrinsics, with
# genpy, the generator catkin runs for rospy; for rostopic, rosbag and rospy nodes without a
# catkin workspace. Usage: make-python-msgs.sh OUT_DIR, then export PYTHONPATH=OUT_DIR:$PYTHONPATH.
# Finds genpy in Debian's ROS (/usr/lib/genpy) or a ROS Noetic install (/opt/ros/noetic).
set -euo pipefail
out="${1:?usage: make-python-msgs.sh OUT_DIR}"
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
gen=""
for g in /usr/lib/genpy/genmsg_py.py /opt/ros/noetic/lib/genpy/genmsg_py.py; do
    [ -f "$g" ] && gen="$g" && break
done
[ -n "$gen" ] || { echo "error: genpy's genmsg_py.py not found: apt-get install python3-genpy (or source ROS Noetic)" >&2; exit 2; }
# The standard messages: Debian's /usr/share/PKG/msg, or Noetic's /opt/ros/noetic/share/PKG/msg.
std() {
    for d in "/usr/share/$1/msg" "/opt/ros/noetic/share/$1/msg"; do
        [ -d "$d" ] && { echo "$d"; return; }
    done
    echo "error: the $1 message files are not installed (apt-get install ros-$(echo "$1" | tr _ -))" >&2
    exit 2
}
declare -A dirs=(
    [people_det_msgs]="$root/provisioning/ros/catkin/people_det_msgs/msg"
    [hri_msgs]="$root/provisioning/ros/catkin/hri_msgs/msg"
    [realsense2_camera]="$root/src/ros/msg/realsense2_camera/msg"
)
inc=(-Istd_msgs:"$(std std_msgs)" -Igeometry_msgs:"$(std geometry_msgs)" -Isensor_msgs:"$(std sensor_msgs)")
for p in "${!dirs[@]}"; do inc+=(-I"$p:${dirs[$p]}"); done
for p in "${!dirs[@]}"; do
    python3=/usr/bin/python3
    "$python3" "$gen" -p "$p" -o "$out/$p/msg" "${inc[@]}" "${dirs[$p]}"/*.msg >/dev/null
    "$python3" "$gen" --initpy -p "$p" -o "$out/$p/msg" >/dev/null
    : > "$out/$p/__init__.py"
done
echo "$out"
