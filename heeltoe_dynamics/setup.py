"""ament_python package heeltoe_dynamics: Dynamic model by Lagrange and Kane, contact phases, joint torques, ground reactions and ZMP; the dynamics node."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "heeltoe_dynamics"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={PACKAGE: []},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="heeltoe developers",
    maintainer_email="heeltoe@example.com",
    description="Dynamic model by Lagrange and Kane, contact phases, joint torques, ground reactions and ZMP; the dynamics node.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "dynamics_node = heeltoe_dynamics.ros.dynamics_node:main",
            "dynamics_figures = heeltoe_dynamics.figures:main",
        ],
    },
)
