from setuptools import setup

package_name = "global_planner"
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
    description="Traditional and improved RRT* (band constraint, APF-biased steering, cleaning points as key nodes, shortcutting) and cleaning order for moving targets.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "global_planner = global_planner.node:main",
        ],
    },
)
