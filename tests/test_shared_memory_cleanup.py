"""heeltoe_testing.shared_memory: clean-up of shared memory left by killed DDS participants."""

import mmap
import os

from heeltoe_testing.shared_memory import remove_orphaned_shared_memory


def test_orphaned_fast_dds_segments_are_removed_and_mapped_ones_kept(tmp_path):
    old = 1_000_000_000  # 2001: older than any age limit
    files = {name: tmp_path / name for name in ("fastrtps_orphan", "fastrtps_orphan_el", "fastrtps_alive",
                                                "fastrtps_port7411", "fastrtps_young")}
    for path in files.values():
        path.write_bytes(b"\0" * 4096)
        if path.name != "fastrtps_young":
            os.utime(path, (old, old))
    with open(files["fastrtps_alive"], "r+b") as handle, mmap.mmap(handle.fileno(), 4096):
        assert remove_orphaned_shared_memory(tmp_path) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fastrtps_alive", "fastrtps_port7411", "fastrtps_young"]
