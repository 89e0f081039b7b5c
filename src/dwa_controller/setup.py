from setuptools import setup

package_name = "dwa_controller"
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
    description="Vectorised dynamic-window local controller with Nav2-style critics, current-aware rollouts, segment manager and progress checking.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "dwa_controller = dwa_controller.node:main",
        ],
    },
)
