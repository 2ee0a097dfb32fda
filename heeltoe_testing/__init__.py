"""Test support for heeltoe's test suites and benchmarks: code only tests use, kept out of
the installed ROS packages.  Not a ROS package; importable from the repository root
(pytest.ini's ``pythonpath``; benchmarks put the root on their path)."""
