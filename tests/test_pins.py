"""Dependency pins live in one place each: requirements/ (issue 12)."""

from __future__ import annotations

import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PIN = re.compile(r"^([A-Za-z0-9_.\-\[\]]+)==(\S+)$")


def pins(path: Path) -> dict[str, str]:
    """name -> version of every ``name==version`` line of a requirements file (extras dropped)."""
    found = {}
    for line in path.read_text().splitlines():
        match = PIN.match(line.split("#")[0].strip())
        if match:
            found[re.sub(r"\[.*\]", "", match.group(1)).lower().replace("_", "-")] = match.group(2)
    return found


def test_every_pin_matches_the_frozen_closure():
    closure = pins(REPO / "requirements" / "constraints.txt")
    for name in ("python.txt", "not-in-apt.txt", "ros-jazzy.txt"):
        for package, version in pins(REPO / "requirements" / name).items():
            assert closure.get(package) == version, (name, package, version, closure.get(package))


def test_the_dockerfile_and_readme_install_the_pins_from_requirements():
    not_in_apt = REPO / "requirements" / "not-in-apt.txt"
    assert "-r not-in-apt.txt" in (REPO / "requirements" / "python.txt").read_text().splitlines()
    assert set(pins(not_in_apt)) >= {"deap", "rosbags", "mujoco", "mcap", "tqdm"}
    dockerfile = (REPO / "docker" / "Dockerfile").read_text()
    readme = (REPO / "README.md").read_text()
    assert "-r requirements/not-in-apt.txt" in dockerfile
    assert "-r src/heeltoe/requirements/not-in-apt.txt" in readme
    for text in (dockerfile, readme):
        for package in pins(not_in_apt):
            assert not re.search(rf"\b{re.escape(package)}==", text), f"{package} pinned outside requirements/"
