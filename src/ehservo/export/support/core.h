/* ehservo C support: Python's min/max. Included by the assembler (ehservo.export.c_units) when a unit's C
   calls one of its ehs_ functions; PFX_ becomes the export prefix, a token @ NAME @ (no spaces) a number of the Python package. */
/* Python's max(a, b) / min(a, b) as the simulation evaluates them: the first argument
   unless the second compares greater (less), so NaNs and signed zeros come out the same. */
static inline double ehs_max2(double a, double b) { return b > a ? b : a; }
static inline double ehs_min2(double a, double b) { return b < a ? b : a; }
