# One stored optimal pattern, without its samples.
int64 id
string objective        # "min_energy" or "max_stability"
float64 speed           # m/s
float64 energy_per_metre  # J/m
float64 stability_margin  # m
string created          # UTC, ISO 8601
bool realisable         # every realisability check passed (false for patterns stored before the checks: unchecked)
string[] checks_passed  # kinds of the realisability checks passed
string[] checks_failed  # kinds of those failed
