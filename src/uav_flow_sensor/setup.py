from setuptools import setup

package_name = "uav_flow_sensor"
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
    description="The UAV: survey flight, radar surface-velocity samples, camera floater detections and the water map.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "uav_flow_sensor = uav_flow_sensor.node:main",
        ],
    },
)
