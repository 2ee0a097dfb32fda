"""ament_python package heeltoe_optimizer: Energy and stability objectives, realisability, genetic and Pareto optimisation across speeds; the optimiser node; paper-reproduction studies."""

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
    description="Energy and stability objectives, realisability, genetic and Pareto optimisation across speeds; the optimiser node; paper-reproduction studies.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "optimizer_node = heeltoe_optimizer.ros.optimizer_node:main",
            "studies = heeltoe_optimizer.reproduction.studies:main",
            "reproduction_report = heeltoe_optimizer.reproduction.report:main",
            "physics_check = heeltoe_optimizer.physics_check:main",
        ],
    },
)
