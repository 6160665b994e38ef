/* ehservo C support: table lookup (ehservo.fuzzy.lookup). Included by the assembler (ehservo.export.c_units) when a unit's C
   calls one of its ehs_ functions; PFX_ becomes the export prefix, a token @ NAME @ (no spaces) a number of the Python package. */
/* interval i of the sorted breakpoints bp[n] holding x (clipped) and the fraction in it
   (ehservo.fuzzy.lookup.locate) */
static inline double ehs_locate(const double *bp, int n, double x, int *i)
{
    int lo;
    int hi;
    if (x <= bp[0]) {
        *i = 0;
        return 0.0;
    }
    if (x >= bp[n - 1]) {
        *i = n - 2;
        return 1.0;
    }
    lo = 0;
    hi = n - 1;
    while (hi - lo > 1) {
        const int mid = (lo + hi) / 2;
        if (bp[mid] <= x) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    *i = lo;
    return (x - bp[lo]) / (bp[lo + 1] - bp[lo]);
}

/* bilinear interpolation of table[i * nc + j] at (x on rows[nr], y on cols[nc]), inputs clipped
   (ehservo.fuzzy.lookup.interp2) */
static inline double ehs_interp2(const double *rows, int nr, const double *cols, int nc, const double *table,
                                 double x, double y)
{
    int i;
    int j;
    double tx;
    double ty;
    double a;
    double b;
    if (isnan(x) || isnan(y)) {
        return (double)NAN;
    }
    tx = ehs_locate(rows, nr, x, &i);
    ty = ehs_locate(cols, nc, y, &j);
    a = (1.0 - ty) * table[i * nc + j] + ty * table[i * nc + j + 1];
    b = (1.0 - ty) * table[(i + 1) * nc + j] + ty * table[(i + 1) * nc + j + 1];
    return (1.0 - tx) * a + tx * b;
}
