"""The one place that sets the ROS 2 network environment for heeltoe's scripts and tests.

Every process that starts rclpy on a development or CI machine must keep DDS on
loopback (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``) and use a domain of its own
(``ROS_DOMAIN_ID``) so parallel runs do not cross-talk.  Processes that start
rclpy themselves (pytest sessions, the main job, benchmarks) claim a free domain
with :func:`claim_domain_id` (an flock held for the process's life).  Shell scripts
read ``python3 ros_environment.py --export``, which keeps a valid ROS_DOMAIN_ID
already set and otherwise derives one from the shell's process id: distinct shells
almost always differ, but only the claimed domains are guaranteed apart.  Fast DDS
reads its transports from ``fastdds_profile.xml`` beside this file: UDP restricted to
127.0.0.1, and shared memory large enough for a GA generation's batch messages.  This
module imports nothing from ROS and runs as a plain file before anything is built.
"""

from __future__ import annotations

import argparse
import fcntl
import os
import random
import tempfile
from pathlib import Path
from typing import IO

DISCOVERY_RANGE = "LOCALHOST"
FASTDDS_PROFILE = Path(__file__).with_name("fastdds_profile.xml")
"""Fast DDS transports of heeltoe's processes: UDP on 127.0.0.1 only, large shared memory."""
DOMAIN_ID_RANGE = range(1, 102)
"""Domains whose DDS ports are valid on Linux with the default ephemeral port range."""

_LOCK_DIR = Path(tempfile.gettempdir()) / "heeltoe-ros-domains"
_held_locks: list[IO[str]] = []


def claim_domain_id(seed: int | None = None) -> int:
    """Claim a ROS domain no other heeltoe process on this machine holds, for this process's life.

    The claim is an exclusive ``flock`` on a file per domain, released when the
    process ends, so a crashed run never leaks its domain.
    """
    _LOCK_DIR.mkdir(parents=True, exist_ok=True)
    candidates = list(DOMAIN_ID_RANGE)
    random.Random(seed if seed is not None else os.getpid()).shuffle(candidates)
    for domain_id in candidates:
        handle = open(_LOCK_DIR / f"{domain_id}.lock", "w")  # noqa: SIM115 - held open for the process lifetime
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.close()
            continue
        _held_locks.append(handle)
        return domain_id
    raise RuntimeError(f"every ROS domain in {DOMAIN_ID_RANGE} is held by another heeltoe process")


def isolated_environment(domain_id: int, log_dir: str | Path | None = None,
                         base: dict[str, str] | None = None) -> dict[str, str]:
    """A copy of ``base`` (default: os.environ) with DDS kept on loopback in ``domain_id``."""
    environment = dict(os.environ if base is None else base)
    environment["ROS_AUTOMATIC_DISCOVERY_RANGE"] = DISCOVERY_RANGE
    environment["ROS_DOMAIN_ID"] = str(domain_id)
    environment["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(FASTDDS_PROFILE)
    environment.pop("ROS_STATIC_PEERS", None)
    environment.pop("ROS_LOCALHOST_ONLY", None)  # deprecated on Jazzy; the range above replaces it
    if log_dir is not None:
        environment["ROS_LOG_DIR"] = str(log_dir)
    return environment


def apply_to_this_process(domain_id: int | None = None) -> int:
    """Set the loopback environment in os.environ (before rclpy.init); returns the domain used."""
    chosen = claim_domain_id() if domain_id is None else domain_id
    os.environ.update(isolated_environment(chosen, base={}))
    return chosen


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--export", action="store_true", help="print shell export lines")
    args = parser.parse_args(argv)
    existing = os.environ.get("ROS_DOMAIN_ID", "")
    domain_id = int(existing) if existing.isdigit() and int(existing) in DOMAIN_ID_RANGE \
        else DOMAIN_ID_RANGE[os.getppid() % len(DOMAIN_ID_RANGE)]
    exports = isolated_environment(domain_id, base={})
    if args.export:
        for name, value in exports.items():
            print(f"export {name}={value}")
        print("unset ROS_STATIC_PEERS ROS_LOCALHOST_ONLY")
    else:
        for name, value in exports.items():
            print(f"{name}={value}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
