"""ament_python package heeltoe_planner: Walking-pattern planner with heel-off and toe-off: ankle and hip splines, inverse kinematics, the planner node."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "heeltoe_planner"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={PACKAGE: ["urdf/*.urdf"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
        (f"share/{PACKAGE}/urdf", glob(f"{PACKAGE}/urdf/*.urdf")),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="heeltoe developers",
    maintainer_email="heeltoe@example.com",
    description="Walking-pattern planner with heel-off and toe-off: ankle and hip splines, inverse kinematics, the planner node.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "planner_node = heeltoe_planner.ros.planner_node:main",
            "plan_figures = heeltoe_planner.figures:main",
        ],
    },
)
