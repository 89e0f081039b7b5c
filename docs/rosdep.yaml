# rosdep keys of this project that the upstream rosdep database (rosdistro) does not define: Python
# libraries installed with pip. Add this file as a rosdep source once, then `rosdep install` works:
#   echo "yaml file://$PWD/docs/rosdep.yaml" | sudo tee /etc/ros/rosdep/sources.list.d/50-asv-uav.list
#   rosdep update && rosdep install --from-paths src bringup --ignore-src -y
# (tests/test_package_dependencies.py checks that every key of a package.xml resolves.)
python3-mcap-pip:
  debian:
    pip:
      packages: [mcap]
  ubuntu:
    pip:
      packages: [mcap]
python3-mcap-ros2-support-pip:
  debian:
    pip:
      packages: [mcap-ros2-support]
  ubuntu:
    pip:
      packages: [mcap-ros2-support]
python3-rerun-sdk-pip:
  debian:
    pip:
      packages: [rerun-sdk]
  ubuntu:
    pip:
      packages: [rerun-sdk]
python3-rosbags-pip:
  debian:
    pip:
      packages: [rosbags]
  ubuntu:
    pip:
      packages: [rosbags]
