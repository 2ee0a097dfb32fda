# One stored Pareto front (energy per metre against stability margin) at one speed.
int64 id
float64 speed             # m/s
int64 seed
uint32 member_count
float64 hypervolume       # J/m x m, against the reference point below
float64 reference_energy  # J/m
float64 reference_margin  # m
string created            # UTC, ISO 8601
