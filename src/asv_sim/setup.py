from setuptools import setup

package_name = "asv_sim"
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
    description="Simulated ASV: 3-DOF vessel and world truth, MAVLink 2 autopilot (ArduPilot Rover boat style).",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "sim_node = asv_sim.sim_node:main",
        ],
    },
)
