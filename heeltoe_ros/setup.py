"""ament_python package heeltoe_ros: Suite-wide ROS glue: node main, typed parameters from YAML defaults, shared QoS profiles, node processes, the loopback-only DDS environment."""

from setuptools import find_packages, setup

PACKAGE = "heeltoe_ros"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={PACKAGE: ["fastdds_profile.xml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="heeltoe developers",
    maintainer_email="heeltoe@example.com",
    description="Suite-wide ROS glue: node main, typed parameters from YAML defaults, shared QoS profiles, node processes, the loopback-only DDS environment.",
    license="Apache-2.0",
)
