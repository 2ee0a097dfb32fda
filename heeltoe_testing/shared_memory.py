"""Clean-up of Fast DDS shared memory that killed test nodes leave behind (the test session
runs it once at its start)."""

from __future__ import annotations

import time
from pathlib import Path


def remove_orphaned_shared_memory(directory: Path = Path("/dev/shm"), older_than_s: float = 60.0) -> int:
    """Delete Fast DDS segments no process maps any more; returns how many were removed.

    A participant killed by SIGKILL (the crash tests do this on purpose) leaves its
    segment, 32 MB with ``fastdds_profile.xml``, behind.  A segment is removed only if it
    is older than ``older_than_s`` and absent from every process's memory map (Linux
    ``/proc/*/maps``); port files are left alone.
    """
    now = time.time()

    def age(path: Path) -> float:  # 0 for a file another session removed meanwhile
        try:
            return now - path.stat().st_mtime
        except FileNotFoundError:
            return 0.0

    candidates = [path for path in directory.glob("fastrtps_*") if not path.name.startswith("fastrtps_port")
                  and not path.name.endswith("_el") and age(path) > older_than_s]
    if not candidates:
        return 0
    mapped: set[str] = set()
    for maps in Path("/proc").glob("[0-9]*/maps"):
        try:
            mapped.update(line.rsplit(None, 1)[-1] for line in maps.read_text().splitlines() if "/fastrtps_" in line)
        except OSError:
            continue
    removed = 0
    for path in candidates:
        if str(path) not in mapped:
            for stale in (path, path.with_name(path.name + "_el")):
                stale.unlink(missing_ok=True)
            removed += 1
    return removed
