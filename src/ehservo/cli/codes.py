"""Exit codes of every ehservo command (defined once).

=====  =====================================================================
code   meaning
=====  =====================================================================
0      done; warnings (diagnostics) are printed but do not fail the command
1      the work failed: a run diverged, or a claim of the paper does not hold
2      bad input: a wrong value, key, file or path (one line names it); nothing written
3      done, but with warnings, under ``--strict``
130    interrupted (Ctrl-C); nothing half-written
=====  =====================================================================
"""

OK = 0
FAILED = 1
USAGE = 2
WARNINGS = 3
INTERRUPTED = 130
