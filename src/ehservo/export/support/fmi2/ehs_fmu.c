/* ehservo's FMI 2.0 co-simulation wrapper (copied into every native FMU's sources/ by
   ehservo.export.fmu_native; do not edit there).

   The model (ehs_model.h, generated) is plain data behind five functions: defaults, get/set of a
   value reference, start (end of initialisation: the parameter checks), step (n integration
   steps). This file is the FMI state machine around it, and the communication-time rules of
   ehservo.export.fmu (the pythonfmu FMU) in C:

   - time is an integer count of integration steps h; doStep at a time that is not the FMU's
     (within min(h/2, TIME_TOL + GRID_RTOL |t|)) or of a length that is not a whole number of h
     fails with fmi2Error and a message, never silently (ehservo.sim.stepper.steps_in);
   - parameters are fixed: settable until initialisation ends;
   - an FMU state (fmi2GetFMUstate) is a copy of the model: it has no pointers.

   Memory comes from the master's allocateMemory/freeMemory, as FMI 2.0 asks. */

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "fmi2Functions.h"
#include "ehs_model.h"

typedef enum { EHS_INSTANTIATED, EHS_INIT, EHS_STEPPING, EHS_TERMINATED, EHS_FAILED } ehs_phase;

typedef struct {
    fmi2CallbackFunctions cb;
    char name[128];
    int logging;
    ehs_phase phase;
    double t_start;
    ehs_model m;
} ehs_instance;

typedef struct {
    ehs_phase phase;
    double t_start;
    ehs_model m;
} ehs_state;

static void ehs_log(ehs_instance *c, fmi2Status status, const char *category, const char *msg)
{
    /* errors always reach the master (a failed step must be explained); the rest only with logging on */
    if (c->cb.logger != NULL && (c->logging || status >= fmi2Error)) {
        c->cb.logger(c->cb.componentEnvironment, c->name, status, category, msg);
    }
}

static fmi2Status ehs_fail(ehs_instance *c, fmi2Status status, const char *msg)
{
    ehs_log(c, status, "logStatusError", msg);
    if (status >= fmi2Error) {
        c->phase = EHS_FAILED;
    }
    return status;
}

/* Python's math.ulp for a finite x >= 0 */
static double ehs_ulp(double x)
{
    return nextafter(x, INFINITY) - x;
}

/* ---------------------------------------------------------------- common functions */
FMI2_Export const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
FMI2_Export const char *fmi2GetVersion(void) { return fmi2Version; }

FMI2_Export fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean loggingOn, size_t n,
                                           const fmi2String categories[])
{
    ehs_instance *c = (ehs_instance *)comp;
    (void)n;
    (void)categories;
    if (c == NULL) {
        return fmi2Error;
    }
    c->logging = loggingOn ? 1 : 0;
    return fmi2OK;
}

FMI2_Export fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                          fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                                          fmi2Boolean visible, fmi2Boolean loggingOn)
{
    ehs_instance *c;
    (void)fmuResourceLocation; /* the FMU reads no file: everything is compiled in */
    (void)visible;
    if (functions == NULL || functions->allocateMemory == NULL || functions->freeMemory == NULL) {
        return NULL;
    }
    if (fmuType != fmi2CoSimulation || fmuGUID == NULL || strcmp(fmuGUID, EHS_GUID) != 0) {
        if (functions->logger != NULL) {
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                              fmuType != fmi2CoSimulation ? "this FMU supports co-simulation only"
                                                          : "the GUID is not this FMU's (" EHS_GUID ")");
        }
        return NULL;
    }
    c = (ehs_instance *)functions->allocateMemory(1, sizeof(ehs_instance));
    if (c == NULL) {
        return NULL;
    }
    memset(c, 0, sizeof *c);
    c->cb = *functions;
    snprintf(c->name, sizeof c->name, "%s", instanceName != NULL ? instanceName : EHS_MODEL_IDENTIFIER);
    c->logging = loggingOn ? 1 : 0;
    c->phase = EHS_INSTANTIATED;
    ehs_model_defaults(&c->m);
    return c;
}

FMI2_Export void fmi2FreeInstance(fmi2Component comp)
{
    ehs_instance *c = (ehs_instance *)comp;
    if (c != NULL) {
        c->cb.freeMemory(c);
    }
}

FMI2_Export fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                                           fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    ehs_instance *c = (ehs_instance *)comp;
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    if (c == NULL) {
        return fmi2Error;
    }
    if (c->phase != EHS_INSTANTIATED) {
        return ehs_fail(c, fmi2Error, "fmi2SetupExperiment: only after fmi2Instantiate");
    }
    c->t_start = startTime; /* scenario time 0 is the FMU's start time */
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2EnterInitializationMode(fmi2Component comp)
{
    ehs_instance *c = (ehs_instance *)comp;
    if (c == NULL) {
        return fmi2Error;
    }
    if (c->phase != EHS_INSTANTIATED) {
        return ehs_fail(c, fmi2Error, "fmi2EnterInitializationMode: only after fmi2Instantiate");
    }
    c->phase = EHS_INIT;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2ExitInitializationMode(fmi2Component comp)
{
    ehs_instance *c = (ehs_instance *)comp;
    char msg[512];
    if (c == NULL) {
        return fmi2Error;
    }
    if (c->phase != EHS_INIT) {
        return ehs_fail(c, fmi2Error, "fmi2ExitInitializationMode: only in initialization mode");
    }
    if (ehs_model_start(&c->m, msg, sizeof msg) != 0) {
        return ehs_fail(c, fmi2Error, msg);
    }
    c->phase = EHS_STEPPING;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2Terminate(fmi2Component comp)
{
    ehs_instance *c = (ehs_instance *)comp;
    if (c == NULL) {
        return fmi2Error;
    }
    c->phase = EHS_TERMINATED;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2Reset(fmi2Component comp)
{
    ehs_instance *c = (ehs_instance *)comp;
    if (c == NULL) {
        return fmi2Error;
    }
    /* back to the state after fmi2Instantiate: start values, no experiment */
    ehs_model_defaults(&c->m);
    c->t_start = 0.0;
    c->phase = EHS_INSTANTIATED;
    return fmi2OK;
}

/* ---------------------------------------------------------------- variables */
FMI2_Export fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    ehs_instance *c = (ehs_instance *)comp;
    char msg[160];
    if (c == NULL) {
        return fmi2Error;
    }
    for (size_t i = 0; i < nvr; ++i) {
        if (ehs_model_get_real(&c->m, vr[i], &value[i]) != 0) {
            snprintf(msg, sizeof msg, "fmi2GetReal: unknown value reference %u", (unsigned int)vr[i]);
            return ehs_fail(c, fmi2Error, msg);
        }
    }
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                                   const fmi2Real value[])
{
    ehs_instance *c = (ehs_instance *)comp;
    char msg[512];
    if (c == NULL) {
        return fmi2Error;
    }
    for (size_t i = 0; i < nvr; ++i) {
        if (ehs_model_set_real(&c->m, vr[i], value[i], c->phase >= EHS_STEPPING, msg, sizeof msg) != 0) {
            return ehs_fail(c, fmi2Error, msg);
        }
    }
    return fmi2OK;
}

/* no Integer, Boolean or String variables: a call naming any value reference is an error */
static fmi2Status ehs_no_variables(fmi2Component comp, size_t nvr, const char *what)
{
    ehs_instance *c = (ehs_instance *)comp;
    char msg[160];
    if (c == NULL) {
        return fmi2Error;
    }
    if (nvr == 0) {
        return fmi2OK;
    }
    snprintf(msg, sizeof msg, "%s: this FMU has no variables of that type", what);
    return ehs_fail(c, fmi2Error, msg);
}

FMI2_Export fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer v[])
{
    (void)vr;
    (void)v;
    return ehs_no_variables(c, nvr, "fmi2GetInteger");
}

FMI2_Export fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean v[])
{
    (void)vr;
    (void)v;
    return ehs_no_variables(c, nvr, "fmi2GetBoolean");
}

FMI2_Export fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String v[])
{
    (void)vr;
    (void)v;
    return ehs_no_variables(c, nvr, "fmi2GetString");
}

FMI2_Export fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                      const fmi2Integer v[])
{
    (void)vr;
    (void)v;
    return ehs_no_variables(c, nvr, "fmi2SetInteger");
}

FMI2_Export fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                      const fmi2Boolean v[])
{
    (void)vr;
    (void)v;
    return ehs_no_variables(c, nvr, "fmi2SetBoolean");
}

FMI2_Export fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                     const fmi2String v[])
{
    (void)vr;
    (void)v;
    return ehs_no_variables(c, nvr, "fmi2SetString");
}

/* ---------------------------------------------------------------- FMU state: a copy of the model */
FMI2_Export fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate)
{
    ehs_instance *c = (ehs_instance *)comp;
    ehs_state *s;
    if (c == NULL || FMUstate == NULL) {
        return fmi2Error;
    }
    s = (ehs_state *)*FMUstate;
    if (s == NULL) {
        s = (ehs_state *)c->cb.allocateMemory(1, sizeof(ehs_state));
        if (s == NULL) {
            return ehs_fail(c, fmi2Error, "fmi2GetFMUstate: out of memory");
        }
    }
    s->phase = c->phase;
    s->t_start = c->t_start;
    s->m = c->m;
    *FMUstate = s;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate FMUstate)
{
    ehs_instance *c = (ehs_instance *)comp;
    const ehs_state *s = (const ehs_state *)FMUstate;
    if (c == NULL || s == NULL) {
        return fmi2Error;
    }
    c->phase = s->phase;
    c->t_start = s->t_start;
    c->m = s->m;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate)
{
    ehs_instance *c = (ehs_instance *)comp;
    if (c == NULL || FMUstate == NULL) {
        return fmi2Error;
    }
    if (*FMUstate != NULL) {
        c->cb.freeMemory(*FMUstate);
        *FMUstate = NULL;
    }
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate FMUstate, size_t *size)
{
    (void)FMUstate;
    if (comp == NULL || size == NULL) {
        return fmi2Error;
    }
    *size = sizeof(ehs_state); /* plain data: the bytes are the state (same binary only) */
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate FMUstate, fmi2Byte data[],
                                             size_t size)
{
    ehs_instance *c = (ehs_instance *)comp;
    if (c == NULL || FMUstate == NULL || size < sizeof(ehs_state)) {
        return c == NULL ? fmi2Error : ehs_fail(c, fmi2Error, "fmi2SerializeFMUstate: buffer too small");
    }
    memcpy(data, FMUstate, sizeof(ehs_state));
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte data[], size_t size,
                                               fmi2FMUstate *FMUstate)
{
    ehs_instance *c = (ehs_instance *)comp;
    ehs_state *s;
    if (c == NULL || FMUstate == NULL) {
        return fmi2Error;
    }
    if (size != sizeof(ehs_state)) {
        return ehs_fail(c, fmi2Error, "fmi2DeSerializeFMUstate: not a state of this FMU (size)");
    }
    s = (ehs_state *)*FMUstate;
    if (s == NULL) {
        s = (ehs_state *)c->cb.allocateMemory(1, sizeof(ehs_state));
        if (s == NULL) {
            return ehs_fail(c, fmi2Error, "fmi2DeSerializeFMUstate: out of memory");
        }
    }
    memcpy(s, data, sizeof(ehs_state));
    *FMUstate = s;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2GetDirectionalDerivative(fmi2Component comp, const fmi2ValueReference vUnknown[],
                                                    size_t nUnknown, const fmi2ValueReference vKnown[],
                                                    size_t nKnown, const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    (void)vUnknown;
    (void)nUnknown;
    (void)vKnown;
    (void)nKnown;
    (void)dvKnown;
    (void)dvUnknown;
    return comp == NULL ? fmi2Error
                        : ehs_fail((ehs_instance *)comp, fmi2Error, "fmi2GetDirectionalDerivative: not provided");
}

/* ---------------------------------------------------------------- co-simulation */
FMI2_Export fmi2Status fmi2SetRealInputDerivatives(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                                                   const fmi2Integer order[], const fmi2Real value[])
{
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    /* inputs are held over a step (canInterpolateInputs = false) */
    return comp == NULL ? fmi2Error
                        : ehs_fail((ehs_instance *)comp, fmi2Error, "fmi2SetRealInputDerivatives: inputs are held");
}

FMI2_Export fmi2Status fmi2GetRealOutputDerivatives(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                                                    const fmi2Integer order[], fmi2Real value[])
{
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return comp == NULL ? fmi2Error
                        : ehs_fail((ehs_instance *)comp, fmi2Error, "fmi2GetRealOutputDerivatives: not provided");
}

FMI2_Export fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real currentCommunicationPoint,
                                  fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    ehs_instance *c = (ehs_instance *)comp;
    char msg[512];
    double h, expected, n_real;
    long long n;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (c == NULL) {
        return fmi2Error;
    }
    if (c->phase != EHS_STEPPING) {
        return ehs_fail(c, fmi2Error, "fmi2DoStep: only after initialisation (and not after an error)");
    }
    h = c->m.h;
    expected = c->t_start + (double)c->m.ticks * h;
    /* a master that accumulates t += dt drifts by its rounding; going back or skipping is >= h */
    if (!(fabs(currentCommunicationPoint - expected) <= fmin(0.5 * h, EHS_TIME_TOL + EHS_GRID_RTOL * fabs(expected)))) {
        snprintf(msg, sizeof msg, "communication point: doStep at t = %.17g s, but the FMU is at t = %.17g s "
                 "(it cannot go back or skip time)", currentCommunicationPoint, expected);
        return ehs_fail(c, fmi2Error, msg);
    }
    if (!(isfinite(communicationStepSize) && communicationStepSize > 0.0)) {
        snprintf(msg, sizeof msg, "communication step: must be a positive, finite time step, got %.17g s",
                 communicationStepSize);
        return ehs_fail(c, fmi2Error, msg);
    }
    /* steps_in: n = round(dt / h) (to even, as Python's round), dt = n h within the grid tolerance */
    n_real = nearbyint(communicationStepSize / h);
    n = (long long)n_real;
    if (n < 1 || fabs(n_real * h - communicationStepSize) >
                     EHS_GRID_RTOL * communicationStepSize +
                         4.0 * ehs_ulp(fabs(currentCommunicationPoint) + communicationStepSize)) {
        snprintf(msg, sizeof msg, "communication step: must be an integer multiple of the integration step h = %g s, "
                 "got %.17g s (dt/h = %.6g); nearest valid: %g s", h, communicationStepSize, communicationStepSize / h,
                 (n > 1 ? (double)n : 1.0) * h);
        return ehs_fail(c, fmi2Error, msg);
    }
    if (n > EHS_MAX_STEPS_PER_CALL) {
        snprintf(msg, sizeof msg, "communication step: %g s is %lld integration steps of %g s; at most %lld",
                 communicationStepSize, n, h, EHS_MAX_STEPS_PER_CALL);
        return ehs_fail(c, fmi2Error, msg);
    }
    if (ehs_model_step(&c->m, n, msg, sizeof msg) != 0) {
        return ehs_fail(c, fmi2Error, msg);
    }
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2CancelStep(fmi2Component comp)
{
    return comp == NULL ? fmi2Error
                        : ehs_fail((ehs_instance *)comp, fmi2Error, "fmi2CancelStep: doStep is synchronous");
}

FMI2_Export fmi2Status fmi2GetStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Status *value)
{
    (void)s;
    (void)value;
    return comp == NULL ? fmi2Error : fmi2Discard; /* doStep never returns fmi2Pending */
}

FMI2_Export fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Real *value)
{
    ehs_instance *c = (ehs_instance *)comp;
    if (c == NULL || value == NULL) {
        return fmi2Error;
    }
    if (s == fmi2LastSuccessfulTime) {
        *value = c->t_start + (double)c->m.ticks * c->m.h;
        return fmi2OK;
    }
    return fmi2Discard;
}

FMI2_Export fmi2Status fmi2GetIntegerStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Integer *value)
{
    (void)s;
    (void)value;
    return comp == NULL ? fmi2Error : fmi2Discard;
}

FMI2_Export fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Boolean *value)
{
    ehs_instance *c = (ehs_instance *)comp;
    if (c == NULL || value == NULL) {
        return fmi2Error;
    }
    if (s == fmi2Terminated) {
        *value = fmi2False;
        return fmi2OK;
    }
    return fmi2Discard;
}

FMI2_Export fmi2Status fmi2GetStringStatus(fmi2Component comp, const fmi2StatusKind s, fmi2String *value)
{
    (void)s;
    (void)value;
    return comp == NULL ? fmi2Error : fmi2Discard;
}
