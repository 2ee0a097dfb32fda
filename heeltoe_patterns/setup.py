"""ament_python package heeltoe_patterns: The pattern store, the pattern server node and controller trajectories: what a robot computer needs to serve stored walks (no GA, sympy or numba)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "heeltoe_patterns"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="heeltoe developers",
    maintainer_email="heeltoe@example.com",
    description="The pattern store, the pattern server node and controller trajectories: what a robot computer needs to serve stored walks (no GA, sympy or numba).",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "pattern_server_node = heeltoe_patterns.ros.pattern_server_node:main",
            "pattern_io = heeltoe_patterns.pattern_io:main",
        ],
    },
)
