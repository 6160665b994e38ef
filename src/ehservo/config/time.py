"""The one time tolerance of every time grid in ehservo.

Times are computed from integer ticks (t = k·Ts, t = i·h), never accumulated, so they
differ from the "intended" decimal time only by the rounding of one product (~1e-16 s
relative). These tolerances are far larger than that and far smaller than any step or
sample time a user can set (sim.h >= 1e-8 s).
"""

#: Absolute tolerance [s] for "this sample is at (or after) that switching time": a step at
#: t0 applies from the samples t >= t0 − TIME_TOL; a table time t_i is held from k·Ts >= t_i − TIME_TOL.
TIME_TOL = 1e-9
#: Relative tolerance for "Ts is an integer multiple of h" and "t_end is a multiple of Ts".
GRID_RTOL = 1e-9
