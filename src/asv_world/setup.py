from setuptools import setup

package_name = "asv_world"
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
    description="The world a mission runs in: scenario schema and the flow model, shared by the boat and UAV simulators.",
    license="Apache-2.0",
)
