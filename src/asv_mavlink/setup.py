from setuptools import setup

package_name = "asv_mavlink"
setup(
    name=package_name,
    version="0.1.0",
    packages=[package_name],
    data_files=[("share/ament_index/resource_index/packages", ["resource/" + package_name]),
                ("share/" + package_name, ["package.xml"])],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="ASV-UAV cleanup maintainers",
    maintainer_email="maintainers@asv-uav-cleanup.org",
    description="ROS 2 <-> MAVLink bridge for an ArduPilot Rover boat (the MAVROS role): cmd_vel to velocity setpoints, odometry and vehicle state from telemetry, arm/mode services.",
    license="Apache-2.0",
    entry_points={"console_scripts": ["mavlink_bridge = asv_mavlink.bridge_node:main"]},
)
