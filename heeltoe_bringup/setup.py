"""ament_python package heeltoe_bringup: the launch file and the main job that start the whole heeltoe node suite, the goal client."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "heeltoe_bringup"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="heeltoe developers",
    maintainer_email="heeltoe@example.com",
    description="The launch file and the main job that start the whole heeltoe node suite with its parameter files; the optimisation goal client.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "heeltoe_run = heeltoe_bringup.main_job:main",
            "heeltoe_optimise = heeltoe_bringup.optimise_client:main",
        ],
    },
)
