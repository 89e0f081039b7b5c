from glob import glob

from setuptools import setup

package_name = "asv_bringup"
setup(
    name=package_name,
    version="0.1.0",
    packages=[package_name],
    data_files=[("share/ament_index/resource_index/packages", ["resource/" + package_name]),
                ("share/" + package_name, ["package.xml"]),
                ("share/" + package_name + "/launch", glob("launch/*.launch.py")),
                ("share/" + package_name + "/config", glob("config/*.yaml")),
                ("share/" + package_name + "/scenarios", glob("scenarios/*.yaml"))],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="ASV-UAV cleanup maintainers",
    maintainer_email="maintainers@asv-uav-cleanup.org",
    description="Bringup of the UAV-ASV cleaning system: launch file, parameter files, scenarios, "
                "recorder, replay, rerun viewer, TF publisher, mission monitor, the run_all orchestrator.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "recorder = asv_bringup.recorder:main",
            "replay = asv_bringup.replay_cli:console_main",
            "viewer = asv_bringup.rerun_node:main",
            "tf_publisher = asv_bringup.tf_node:main",
            "mission_monitor = asv_bringup.mission_monitor:console_main",
        ],
    },
)
