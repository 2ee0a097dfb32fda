# One stored optimal pattern, without its samples.
int64 id
string objective        # "min_energy", "max_stability" or "pareto" (a front member)
float64 speed           # m/s
float64 energy_per_metre  # J/m
float64 stability_margin  # m
string created          # UTC, ISO 8601
bool realisable         # every realisability check passed (false for patterns stored before the checks: unchecked)
string[] checks_passed  # kinds of the realisability checks passed
string[] checks_failed  # kinds of those failed
int64 front_id          # the front a "pareto" pattern belongs to; 0: none
uint32 front_member     # its place in that front (by increasing energy)
bool physics_checked     # its complete walk was replayed in MuJoCo (false: never checked, not served without allow_unverified)
bool physics_passed      # ... and passed (realisable in every segment and the replay's verdict)
string physics_reason    # why not: "" if passed, else the verdict's failed criteria, "not realisable" or "never checked"
