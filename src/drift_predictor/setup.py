from setuptools import setup

package_name = "drift_predictor"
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
    description="Floater tracking (Kalman filter, global assignment), flow-field estimation and drift prediction with a query API for the planner.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "floater_tracker = drift_predictor.tracker_node:main",
            "drift_predictor = drift_predictor.predictor_node:main",
        ],
    },
)
