"""ament_python package heeltoe_recording: Crash-tolerant rosbag2 recording of the suite's topics, its reader, salvage and analysis; the recorder node."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "heeltoe_recording"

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
    description="Crash-tolerant rosbag2 recording of the suite's topics, its reader, salvage and analysis; the recorder node.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "recorder_node = heeltoe_recording.ros.recorder_node:main",
            "bag_salvage = heeltoe_recording.bag_salvage:main",
            "bag_analysis = heeltoe_recording.bag_analysis:main",
        ],
    },
)
