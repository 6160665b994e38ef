/* ehservo C support: exact Mamdani inference (ehservo.fuzzy.inference). Included by the assembler (ehservo.export.c_units) when a unit's C
   calls one of its ehs_ functions; PFX_ becomes the export prefix, a token @ NAME @ (no spaces) a number of the Python package. */
/* ---- exact Mamdani inference: a line-by-line port of ehservo.fuzzy.inference -------------
   (max-min or product inference, max or bounded-sum aggregation, exact centroid, bisector or
   mean of maximum of the piecewise-linear aggregate; AND/OR rules, NOT terms; Sugeno systems'
   weighted average/sum; see that module for the algorithm).
   c: layout, ftab/itab: the tables, fw: the scratch (written by every call). */
static inline double ehs_fz_trapezoid(double a, double b, double c, double d, double x)
{
    if (isnan(x)) {
        return x;
    }
    if (x < a || x > d) {
        return 0.0;
    }
    if (x < b) {
        return (x - a) / (b - a);
    }
    if (x <= c) {
        return 1.0;
    }
    return (d - x) / (d - c);
}

static inline double ehs_fz_gaussian(double mean, double sigma, double x)
{
    const double z = (x - mean) / sigma;
    return exp(-0.5 * z * z);
}

/* MATLAB's smf and zmf (ehservo.fuzzy.membership.s_value, z_value) */
static inline double ehs_fz_s(double a, double b, double x)
{
    if (isnan(x)) {
        return x;
    }
    if (x <= a) {
        return 0.0;
    }
    if (x <= 0.5 * (a + b)) {
        const double z = (x - a) / (b - a);
        return 2.0 * z * z;
    }
    if (x < b) {
        const double z = (x - b) / (b - a);
        return 1.0 - 2.0 * z * z;
    }
    return 1.0;
}

static inline double ehs_fz_z(double a, double b, double x)
{
    if (isnan(x)) {
        return x;
    }
    if (x <= a) {
        return 1.0;
    }
    if (x <= 0.5 * (a + b)) {
        const double z = (x - a) / (b - a);
        return 1.0 - 2.0 * z * z;
    }
    if (x < b) {
        const double z = (x - b) / (b - a);
        return 2.0 * z * z;
    }
    return 0.0;
}

/* the smooth input sets (ehservo.fuzzy.membership.smooth_value) */
static inline double ehs_fz_smooth(int kind, double p0, double p1, double p2, double p3, double x)
{
    if (isnan(x)) {
        return x;
    }
    if (kind == @KIND_GAUSSIAN2@) {
        double y = 1.0;
        if (x < p1) {
            y = ehs_fz_gaussian(p1, p0, x);
        }
        if (x > p3) {
            y *= ehs_fz_gaussian(p3, p2, x);
        }
        return y;
    }
    if (kind == @KIND_BELL@) {
        const double z = (x - p2) / p0;
        return 1.0 / (1.0 + pow(z * z, p1));
    }
    if (kind == @KIND_SIGMOID@) {
        const double t = p0 * (x - p1);
        double et;
        if (t >= 0.0) {
            return 1.0 / (1.0 + exp(-t));
        }
        et = exp(t);
        return et / (1.0 + et);
    }
    if (kind == @KIND_ZSHAPE@) {
        return ehs_fz_z(p0, p1, x);
    }
    if (kind == @KIND_SSHAPE@) {
        return ehs_fz_s(p0, p1, x);
    }
    /* pimf: S-shape up on [a, b], plateau, Z-shape down on [c, d] */
    if (x <= p2) {
        return ehs_fz_s(p0, p1, x);
    }
    return ehs_fz_z(p2, p3, x);
}

/* membership of x in a compiled set of code kind (ehservo.fuzzy.membership.mf_value) */
static inline double ehs_fz_mf(int kind, double p0, double p1, double p2, double p3, double x)
{
    if (kind == @KIND_TRAPEZOID@) {
        return ehs_fz_trapezoid(p0, p1, p2, p3, x);
    }
    if (kind == @KIND_GAUSSIAN@) {
        return ehs_fz_gaussian(p0, p1, x);
    }
    return ehs_fz_smooth(kind, p0, p1, p2, p3, x);
}

static inline void ehs_fz_fire(const PFX_fz_layout *c, const double *ftab, const int *itab, double *fw)
{
    const int n_in = c->n_inputs;
    const int nt = c->max_terms;
    for (int i = 0; i < n_in; ++i) {
        const double xi = ehs_min2(ehs_max2(fw[c->w_x + i], ftab[c->f_universe + 2 * i]),
                                   ftab[c->f_universe + 2 * i + 1]);
        for (int t = 0; t < nt; ++t) {
            const int kind = itab[c->i_kind + i * nt + t];
            if (kind >= 0) {
                const int q = c->f_par + (i * nt + t) * @N_MF_PAR@;
                fw[c->w_mu + i * nt + t] = ehs_fz_mf(kind, ftab[q], ftab[q + 1], ftab[q + 2], ftab[q + 3], xi);
            }
        }
    }
    for (int s = 0; s < c->n_slots; ++s) {
        fw[c->w_strength + s] = 0.0;
    }
    for (int r = 0; r < c->n_rules; ++r) {
        const int conj = itab[c->i_conn + r] == @CONN_AND@;
        double st = conj ? 1.0 : 0.0;
        int slot;
        for (int i = 0; i < n_in; ++i) {
            const int t = itab[c->i_ante + r * n_in + i];
            double mu;
            if (t == @ANTE_ANY@) {
                continue;
            }
            if (t >= 0) {
                mu = fw[c->w_mu + i * nt + t];
            } else {
                mu = 1.0 - fw[c->w_mu + i * nt + (@NOT_BASE@ - t)]; /* NOT: Zadeh's complement */
            }
            if (conj) {
                if (c->and_op == @AND_MIN@) {
                    st = ehs_min2(st, mu);
                } else {
                    st *= mu;
                }
            } else if (c->or_op == @OR_MAX@) {
                st = ehs_max2(st, mu);
            } else {
                st = st + mu - st * mu; /* probor */
            }
        }
        st *= ftab[c->f_weight + r];
        slot = c->w_strength + itab[c->i_slot + r];
        if (c->aggregation == @AGG_MAX@) {
            fw[slot] = ehs_max2(fw[slot], st);
        } else {
            fw[slot] += st;
        }
    }
}

/* the aggregate as linear pieces (y0, y1, m0, m1) at w_pieces; returns their number */
static inline int ehs_fz_aggregate(const PFX_fz_layout *c, const double *ftab, const int *itab, double *fw)
{
    const int clip = c->implication == @IMPL_MIN@;
    const int n_out = c->n_out_terms;
    const int ws0 = c->w_strength;
    const int fp = c->w_fp;
    const int fq = c->w_fq;
    const int sub = c->w_sub;
    const int lw = c->w_lw;
    const int l0 = c->w_l0;
    const int l1 = c->w_l1;
    const int pc = c->w_pieces;
    int n = 0;
    for (int j = 0; j < c->n_bp - 1; ++j) {
        const double y0 = ftab[c->f_bp + j];
        const double y1 = ftab[c->f_bp + j + 1];
        const double h = y1 - y0;
        const int lin = c->f_lin + j * n_out * 2;
        int na = 0;
        int ns;
        for (int s = 0; s < c->n_slots; ++s) {
            const double ws = fw[ws0 + s];
            if (ws > 0.0) {
                const int k = itab[c->i_slot_term + s];
                const double a0 = ftab[lin + 2 * k];
                const double a1 = ftab[lin + 2 * k + 1];
                if (a0 > 0.0 || a1 > 0.0) {
                    fw[lw + na] = ws;
                    fw[l0 + na] = a0;
                    fw[l1 + na] = a1;
                    na += 1;
                }
            }
        }
        if (na == 0) {
            continue;
        }
        /* sub-intervals: split where a clipped set crosses its clip level */
        ns = 1;
        fw[sub] = y0;
        if (clip) {
            for (int u = 0; u < na; ++u) {
                const double ws = fw[lw + u];
                const double a0 = fw[l0 + u];
                const double a1 = fw[l1 + u];
                if ((a0 < ws && ws < a1) || (a1 < ws && ws < a0)) {
                    const double t = y0 + h * ((ws - a0) / (a1 - a0));
                    int m = ns;
                    while (m > 1 && fw[sub + m - 1] > t) {
                        fw[sub + m] = fw[sub + m - 1];
                        m -= 1;
                    }
                    fw[sub + m] = t;
                    ns += 1;
                }
            }
        }
        fw[sub + ns] = y1;
        ns += 1;
        for (int m = 0; m < ns - 1; ++m) {
            const double p = fw[sub + m];
            const double q = fw[sub + m + 1];
            double tp;
            double tq;
            if (!(q > p)) {
                continue;
            }
            tp = (p - y0) / h;
            tq = (q - y0) / h;
            for (int u = 0; u < na; ++u) {
                const double ws = fw[lw + u];
                const double a0 = fw[l0 + u];
                const double d = fw[l1 + u] - a0;
                const double lp = a0 + d * tp;
                const double lq = a0 + d * tq;
                if (clip) {
                    fw[fp + u] = ehs_min2(ws, lp);
                    fw[fq + u] = ehs_min2(ws, lq);
                } else {
                    fw[fp + u] = ws * lp;
                    fw[fq + u] = ws * lq;
                }
            }
            if (na == 1 && c->aggregation == @AGG_MAX@) {
                const int row = pc + n * @N_PIECE@;
                fw[row] = p;
                fw[row + 1] = q;
                fw[row + 2] = fw[fp];
                fw[row + 3] = fw[fq];
                n += 1;
                continue;
            }
            if (c->aggregation == @AGG_MAX@) {
                /* upper envelope of na lines on [p, q] in t in [0, 1] */
                int cur = 0;
                double t0 = 0.0;
                for (int u = 1; u < na; ++u) {
                    if (fw[fp + u] > fw[fp + cur] || (fw[fp + u] == fw[fp + cur] && fw[fq + u] > fw[fq + cur])) {
                        cur = u;
                    }
                }
                for (;;) {
                    const double f0 = fw[fp + cur];
                    const double slope = fw[fq + cur] - f0;
                    double t1 = 1.0;
                    int nxt = -1;
                    double best = slope;
                    for (int u = 0; u < na; ++u) {
                        const double su = fw[fq + u] - fw[fp + u];
                        if (su > slope) {
                            const double tx = ehs_max2((f0 - fw[fp + u]) / (su - slope), t0);
                            if (tx < t1 || (tx == t1 && nxt >= 0 && su > best)) {
                                t1 = tx;
                                nxt = u;
                                best = su;
                            }
                        }
                    }
                    if (t1 > t0) {
                        const int row = pc + n * @N_PIECE@;
                        fw[row] = p + (q - p) * t0;
                        fw[row + 1] = t1 >= 1.0 ? q : p + (q - p) * t1;
                        fw[row + 2] = f0 + slope * t0;
                        fw[row + 3] = t1 >= 1.0 ? fw[fq + cur] : f0 + slope * t1;
                        n += 1;
                    }
                    if (nxt < 0) {
                        break;
                    }
                    cur = nxt;
                    t0 = t1;
                }
            } else {
                double sp = 0.0;
                double sq = 0.0;
                for (int u = 0; u < na; ++u) {
                    sp += fw[fp + u];
                    sq += fw[fq + u];
                }
                if ((sp > 1.0 && sq < 1.0) || (sp < 1.0 && sq > 1.0)) {
                    /* the bounded sum min(1, sum) bends where the sum crosses 1 */
                    const double t = p + (q - p) * ((1.0 - sp) / (sq - sp));
                    if (t > p) {
                        const int row = pc + n * @N_PIECE@;
                        fw[row] = p;
                        fw[row + 1] = t;
                        fw[row + 2] = ehs_min2(sp, 1.0);
                        fw[row + 3] = 1.0;
                        n += 1;
                    }
                    if (q > t) {
                        const int row = pc + n * @N_PIECE@;
                        fw[row] = t;
                        fw[row + 1] = q;
                        fw[row + 2] = 1.0;
                        fw[row + 3] = ehs_min2(sq, 1.0);
                        n += 1;
                    }
                } else {
                    const int row = pc + n * @N_PIECE@;
                    fw[row] = p;
                    fw[row + 1] = q;
                    fw[row + 2] = ehs_min2(sp, 1.0);
                    fw[row + 3] = ehs_min2(sq, 1.0);
                    n += 1;
                }
            }
        }
    }
    return n;
}

/* exact integral of mu, of (y - ref) mu, and max mu over n pieces */
static inline void ehs_fz_integrate(const double *pieces, int start, int n, double ref,
                                    double *area, double *moment, double *height)
{
    double ar = 0.0;
    double mo = 0.0;
    double he = 0.0;
    for (int k = 0; k < n; ++k) {
        const int row = start + k * @N_PIECE@;
        const double za = pieces[row] - ref;
        const double zb = pieces[row + 1] - ref;
        const double ma = pieces[row + 2];
        const double mb = pieces[row + 3];
        const double h = zb - za;
        ar += 0.5 * h * (ma + mb);
        mo += h * (ma * (2.0 * za + zb) + mb * (za + 2.0 * zb)) * @SIXTH@;
        he = ehs_max2(ehs_max2(he, ma), mb);
    }
    *area = ar;
    *moment = mo;
    *height = he;
}

static inline double ehs_fz_bisector(const double *pieces, int start, int n, double area)
{
    const double target = 0.5 * area;
    const double tol = @BISECT_RTOL@ * area;
    double cum = 0.0;
    double left = 0.0;
    int have_left = 0;
    for (int k = 0; k < n; ++k) {
        const int row = start + k * @N_PIECE@;
        const double ya = pieces[row];
        const double yb = pieces[row + 1];
        const double ma = pieces[row + 2];
        const double mb = pieces[row + 3];
        const double h = yb - ya;
        const double a = 0.5 * h * (ma + mb);
        if (!(a > 0.0)) {
            continue;
        }
        if (have_left) {
            return 0.5 * (left + ya);
        }
        if (cum + a >= target - tol) {
            if (cum + a <= target + tol) {
                left = yb;
                have_left = 1;
            } else {
                const double r = target - cum;
                const double s = (mb - ma) / h;
                const double den = ma + sqrt(ehs_max2(ma * ma + 2.0 * s * r, 0.0));
                const double t = den > 0.0 ? (2.0 * r) / den : 0.0;
                return ya + ehs_min2(ehs_max2(t, 0.0), h);
            }
        }
        cum += a;
    }
    return have_left ? left : (double)NAN;
}

static inline double ehs_fz_mean_of_maximum(const double *pieces, int start, int n, double height)
{
    const double top = height - @MOM_RTOL@ * height;
    double length = 0.0;
    double length_mid = 0.0;
    int n_pts = 0;
    double pt_sum = 0.0;
    double last = (double)NAN;
    for (int k = 0; k < n; ++k) {
        const int row = start + k * @N_PIECE@;
        const double ya = pieces[row];
        const double yb = pieces[row + 1];
        const double ma = pieces[row + 2];
        const double mb = pieces[row + 3];
        if (ma >= top && mb >= top) {
            length += yb - ya;
            length_mid += (yb - ya) * (0.5 * (ya + yb));
        } else if (ma >= top || mb >= top) {
            const double y = ma >= top ? ya : yb;
            if (y != last) {
                n_pts += 1;
                pt_sum += y;
                last = y;
            }
        }
    }
    if (length > 0.0) {
        return length_mid / length;
    }
    return pt_sum / (double)n_pts;
}

/* Sugeno output after ehs_fz_fire (ehservo.fuzzy.inference.sugeno_output): weighted average or sum of
   the output terms' linear functions at the clipped inputs */
static inline double ehs_fz_sugeno(const PFX_fz_layout *c, const double *ftab, const int *itab, const double *fw)
{
    const int n_in = c->n_inputs;
    double num = 0.0;
    double den = 0.0;
    for (int s = 0; s < c->n_slots; ++s) {
        const double w = fw[c->w_strength + s];
        int row;
        double z;
        if (w == 0.0) {
            continue;
        }
        row = c->f_coef + itab[c->i_slot_term + s] * (n_in + 1);
        z = ftab[row + n_in];
        for (int i = 0; i < n_in; ++i) {
            const double xi = ehs_min2(ehs_max2(fw[c->w_x + i], ftab[c->f_universe + 2 * i]),
                                       ftab[c->f_universe + 2 * i + 1]);
            z += ftab[row + i] * xi;
        }
        num += w * z;
        den += w;
    }
    if (c->defuzz == @DEFUZZ_WTSUM@) {
        return num;
    }
    if (!(den > 0.0)) {
        return c->default_value;
    }
    return num / den;
}

/* inference on the inputs already stored at fw[c->w_x ...] */
static inline double ehs_fz_infer_core(const PFX_fz_layout *c, const double *ftab, const int *itab, double *fw)
{
    double lo;
    double hi;
    double ref;
    double area;
    double moment;
    double height;
    double y;
    int n;
    for (int i = 0; i < c->n_inputs; ++i) {
        if (isnan(fw[c->w_x + i])) {
            return (double)NAN;
        }
    }
    ehs_fz_fire(c, ftab, itab, fw);
    if (c->defuzz >= @DEFUZZ_WTAVER@) {
        return ehs_fz_sugeno(c, ftab, itab, fw);
    }
    n = ehs_fz_aggregate(c, ftab, itab, fw);
    lo = ftab[c->f_bp];
    hi = ftab[c->f_bp + c->n_bp - 1];
    ref = 0.5 * (lo + hi);
    ehs_fz_integrate(fw, c->w_pieces, n, ref, &area, &moment, &height);
    if (!(area > 0.0)) {
        return c->default_value;
    }
    if (c->defuzz == @DEFUZZ_CENTROID@) {
        y = ref + moment / area;
    } else if (c->defuzz == @DEFUZZ_BISECTOR@) {
        y = ehs_fz_bisector(fw, c->w_pieces, n, area);
    } else {
        y = ehs_fz_mean_of_maximum(fw, c->w_pieces, n, height);
    }
    /* rounding must not push the result outside the universe */
    return ehs_min2(ehs_max2(y, lo), hi);
}

/* crisp output for n_inputs inputs x[] (ehservo.fuzzy.inference.infer) */
static inline double ehs_fz_infer(const PFX_fz_layout *c, const double *ftab, const int *itab, double *fw,
                                  const double *x)
{
    for (int i = 0; i < c->n_inputs; ++i) {
        fw[c->w_x + i] = x[i];
    }
    return ehs_fz_infer_core(c, ftab, itab, fw);
}

/* crisp output of a two-input system (ehservo.fuzzy.inference.infer2); NaN for another size */
static inline double ehs_fz_infer2(const PFX_fz_layout *c, const double *ftab, const int *itab, double *fw,
                                   double x0, double x1)
{
    if (c->n_inputs != 2) {
        return (double)NAN;
    }
    fw[c->w_x] = x0;
    fw[c->w_x + 1] = x1;
    return ehs_fz_infer_core(c, ftab, itab, fw);
}
