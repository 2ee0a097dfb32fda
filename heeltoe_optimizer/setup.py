"""ament_python package heeltoe_optimizer: Energy and stability objectives, genetic optimisation across speeds, the pattern store and server, bag recording."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "heeltoe_optimizer"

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
    description="Energy and stability objectives, genetic optimisation across speeds, the pattern store and server, bag recording.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "optimizer_node = heeltoe_optimizer.optimizer_node:main",
            "pattern_io = heeltoe_optimizer.pattern_io:main",
            "bag_salvage = heeltoe_optimizer.bag_salvage:main",
            "pattern_server_node = heeltoe_optimizer.pattern_server_node:main",
            "recorder_node = heeltoe_optimizer.recorder_node:main",
            "bag_analysis = heeltoe_optimizer.bag_analysis:main",
            "studies = heeltoe_optimizer.studies:main",
            "reproduction_report = heeltoe_optimizer.report:main",
            "heeltoe_run = heeltoe_optimizer.main_job:main",
            "heeltoe_optimise = heeltoe_optimizer.optimise_client:main",
            "physics_check = heeltoe_optimizer.physics_check:main",
        ],
    },
)
