/* C of ehservo/sensing/chain.py: the rig's measurement chain at a controller sample (acquire, transduce,
   count), for the native closed-loop FMU (ehservo.export.fmu_native). The output path (saturation, DAC, delay:
   chain.actuate) is not here: the exported controller models it (its u_applied).

   A line-by-line port of the compiled Python: the same IEEE double operations in the same order, Python's
   min/max as ehs_min2/ehs_max2, libm's floor, so the controller reads the simulation's measured channels bit
   for bit. The compiled chain (ChainParams) is generated as constants: CHAIN_CHAN[channel][column] (the
   per-channel table), CHAIN_NOISE_AT(k, channel) (the seeded noise, drawn before the run; 0 after its last row),
   CHAIN_PRESSURE_MODE, CHAIN_ALPHA, CHAIN_P_SPLIT, CHAIN_I_PA, CHAIN_I_PB; a NAME between at signs is the index
   NAME of chain.py. cs is the chain's state (two filter states and the previous true input per channel, then
   the held command and the started flag). */

/* chain.count: x as a device with resolution q reports it (nearest count; q = 0: exact) */
static inline double CHAIN_count(double x, double q)
{
    if (q > 0.0) {
        return q * floor(x / q + 0.5);
    }
    return x;
}

/* chain.transduce: channel c's reading of the true value w at sample k: the transducer's dynamics (exact
   first-order-hold map at Ts), offset and noise, its resolution, the converter's range and codes */
static double CHAIN_transduce(double w, int c, double *cs, long long k)
{
    const double *row = CHAIN_CHAN[c];
    double y = w;
    double noise;
    if (row[@FILTERED@] != 0.0) {
        const int j = c * @STATE_PER_CHANNEL@;
        if (cs[@STARTED@] == 0.0) { /* a transducer that has been on: at rest at the first value */
            cs[j] = w;
            cs[j + 1] = 0.0;
        } else {
            const double z0 = cs[j];
            const double z1 = cs[j + 1];
            const double wp = cs[j + 2];
            cs[j] = row[@PHI@] * z0 + row[@PHI@ + 1] * z1 + row[@GA@] * wp + row[@GB@] * w;
            cs[j + 1] = row[@PHI@ + 2] * z0 + row[@PHI@ + 3] * z1 + row[@GA@ + 1] * wp + row[@GB@ + 1] * w;
        }
        cs[j + 2] = w;
        y = cs[j];
    }
    noise = CHAIN_NOISE_AT(k, c); /* cp.noise[k, c] if k < cp.noise.shape[0] else 0.0 */
    y = CHAIN_count(y + row[@OFFSET@] + noise, row[@RESOLUTION@]);
    if (row[@HI@] > row[@LO@]) {
        y = ehs_min2(ehs_max2(y, row[@LO@]), row[@HI@]);
        if (row[@STEP@] > 0.0) {
            y = row[@LO@] + CHAIN_count(y - row[@LO@], row[@STEP@]);
            y = ehs_min2(y, row[@HI@] - row[@STEP@]); /* the top code of a 2^bits converter */
        }
    }
    return y;
}

/* chain.acquire: what the chain delivers at sample k from the plant outputs o (x, v, a, p_L, ...); a channel
   the rig does not have is NaN (no unit reads it: the configuration check guarantees that). p_A, p_B are the
   chamber transducers' readings (chambers mode; NaN otherwise), p_L their combination p_A - alpha*p_B */
static void CHAIN_acquire(double *cs, long long k, const double *o, double *x, double *v, double *a, double *p_L,
                          double *p_A, double *p_B)
{
    *x = CHAIN_transduce(o[0], @POS@, cs, k);
    *v = CHAIN_CHAN[@VEL@][@PRESENT@] != 0.0 ? CHAIN_transduce(o[1], @VEL@, cs, k) : NAN;
    *a = CHAIN_CHAN[@ACC@][@PRESENT@] != 0.0 ? CHAIN_transduce(o[2], @ACC@, cs, k) : NAN;
    *p_L = NAN;
    *p_A = NAN;
    *p_B = NAN;
    if (CHAIN_PRESSURE_MODE == @LOAD@) {
        *p_L = CHAIN_transduce(o[3], @P_A@, cs, k);
    } else if (CHAIN_PRESSURE_MODE == @CHAMBERS@) {
        double pa, pb, ra, rb;
        if (CHAIN_I_PA >= 0.0) {
            pa = o[(int)CHAIN_I_PA];
            pb = o[(int)CHAIN_I_PB];
        } else {
            pa = 0.5 * (CHAIN_P_SPLIT + o[3]);
            pb = 0.5 * (CHAIN_P_SPLIT - o[3]);
        }
        ra = CHAIN_transduce(pa, @P_A@, cs, k); /* in Python's order (C leaves the operands' order open) */
        rb = CHAIN_transduce(pb, @P_B@, cs, k);
        *p_L = ra - CHAIN_ALPHA * rb;
        *p_A = ra;
        *p_B = rb;
    }
    cs[@STARTED@] = 1.0;
}
