"""Exit codes of every ehservo command (defined once).

=====  =====================================================================
code   meaning
=====  =====================================================================
0      done; warnings (diagnostics) are printed but do not fail the command
1      the work failed: a run diverged, or a claim of the paper does not hold
2      bad input: a wrong value, key, file or path (one line names it); nothing written
3      done, but with warnings, under ``--strict``
130    interrupted (Ctrl-C or SIGTERM, in any phase); nothing half-written
=====  =====================================================================

Signals: Ctrl-C and SIGTERM end a command with 130 and one line wherever they arrive
(start-up, checks, kernel compilation, worker start, chunks, figures, writing); one that
arrives inside an import or while pool workers start takes effect right after it. A
signal in the first moments of the interpreter, before ehservo's first line runs, ends
the process by that signal (nothing is written yet); one after the command has finished
is ignored, so a finished command keeps its status.
"""

OK = 0
FAILED = 1
USAGE = 2
WARNINGS = 3
INTERRUPTED = 130
