/* C of ehservo/plant/valve.py: the servo-proportional valve, spool dynamics (paper eq. 1) and orifice flow
   (eq. 2). A part of the plant models' C (symmetric.c, single_rod.c name it in their "plant parts" line).

   A line-by-line port of the compiled Python: the same IEEE double operations in the same order, Python's
   min/max as ehs_min2/ehs_max2, the same libm calls, so the plant's step is the simulation's bit for bit.
   PLANT_params is the plant's compiled parameter vector (fields by their Python names). */

/* valve.saturate: clip u to [-limit, limit] */
static inline double PLANT_saturate(double u, double limit)
{
    return ehs_min2(ehs_max2(u, -limit), limit);
}

/* valve.spool_derivatives: d(x_v)/dt [m/s] and d(v_v)/dt [m/s^2], eq. (1) in the time domain, with the rate
   limit (the velocity state stops growing at the limit; the plant's project holds it there after each step)
   and the hard travel stop of (1) at +-xv_max (in contact and not moving away, the spool stands still
   outward and the stop takes an outward force: no state beyond the travel, no wind-up; an inward force
   releases it at once) */
static inline void PLANT_spool_derivatives(double x_v, double v_v, double u, const PLANT_params *p,
                                           double *dxv, double *dvv)
{
    const double x_cmd = p->k_v * PLANT_saturate(u, p->u_max);
    double acc = p->omega_v * p->omega_v * (x_cmd - x_v) - 2.0 * p->xi_v * p->omega_v * v_v;
    double dx;
    int at_top, at_bottom;
    if ((v_v >= p->xv_rate_max && acc > 0.0) || (v_v <= -p->xv_rate_max && acc < 0.0)) {
        acc = 0.0;
    }
    dx = PLANT_saturate(v_v, p->xv_rate_max);
    at_top = x_v >= p->xv_max && v_v >= 0.0;
    at_bottom = x_v <= -p->xv_max && v_v <= 0.0;
    if ((at_top && acc > 0.0) || (at_bottom && acc < 0.0)) {
        acc = 0.0;
    }
    if (at_top || at_bottom) {
        dx = 0.0;
    }
    *dxv = dx;
    *dvv = acc;
}

/* valve.spool_project: the spool state after an integration step, velocity clipped to the rate limit,
   position to the travel stop +-xv_max of eq. (1) with an outward velocity there set to 0 (a hard stop:
   no state beyond the travel, no wind-up) */
static inline void PLANT_spool_project(double *x_v, double *v_v, const PLANT_params *p)
{
    double v = PLANT_saturate(*v_v, p->xv_rate_max);
    const double x = PLANT_saturate(*x_v, p->xv_max);
    if ((x >= p->xv_max && v > 0.0) || (x <= -p->xv_max && v < 0.0)) {
        v = 0.0;
    }
    *x_v = x;
    *v_v = v;
}

/* valve.spool_opening [m]: the spool position limited to the travel +-xv_max */
static inline double PLANT_spool_opening(double x_v, const PLANT_params *p)
{
    return PLANT_saturate(x_v, p->xv_max);
}

/* valve.signed_sqrt [sqrt(Pa)]: sgn(dp) sqrt|dp|, linear below dp_lam (bounds the stiffness of (2) near
   P_L = +-P_s, and lets flow reverse instead of giving a NaN) */
static inline double PLANT_signed_sqrt(double dp, double dp_lam)
{
    const double a = fabs(dp);
    if (a >= dp_lam) {
        return copysign(sqrt(a), dp);
    }
    return dp / sqrt(dp_lam);
}

/* valve.load_flow: Q_L [m^3/s], eq. (2): Q_L = C_d w x_v sqrt((P_s - sgn(x_v) P_L)/rho), the port opening
   limited to the travel +-xv_max (the symmetric plant's one flow) */
static inline double PLANT_load_flow(double x_v, double P_L, const PLANT_params *p)
{
    const double xo = PLANT_spool_opening(x_v, p);
    const double s = xo > 0.0 ? 1.0 : (xo < 0.0 ? -1.0 : 0.0);
    return p->C_d * p->w * xo * PLANT_signed_sqrt(p->P_s - s * P_L, p->dp_lam) / sqrt(p->rho);
}
