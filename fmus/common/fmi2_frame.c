/* A minimal FMI 2.0 co-simulation frame around a stateless contact model.
 *
 * The model (one .c file that includes this one after defining its variables) provides:
 *   #define N_REALS ...            number of fmi2Real variables, value references 0 .. N_REALS-1
 *   static const double START[N_REALS];   start values
 *   static int model_step(double *r, double step_size, char *message);  outputs from inputs; 0 = ok
 *   static int model_check(const double *r, char *message);   parameters usable; 0 = ok (at initialisation)
 *   #define N_BOOLEANS ...         number of fmi2Boolean outputs, value references 0 .. N_BOOLEANS-1
 *   static int model_boolean(const double *r, size_t index);   their values, computed from the reals
 * Every other FMI 2.0 function exists (fmpy binds them all) and reports an error if not supported.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <math.h>
#include "fmi2Functions.h"

typedef struct {
    double r[N_REALS];
    const fmi2CallbackFunctions *callbacks;
    char name[128];
    int logging;
} Instance;

static void log_message(Instance *inst, fmi2Status status, const char *category, const char *message) {
    if (inst && inst->callbacks && inst->callbacks->logger && (inst->logging || status >= fmi2Warning))
        inst->callbacks->logger(inst->callbacks->componentEnvironment, inst->name, status, category, "%s", message);
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String categories[]) {
    ((Instance *)c)->logging = on;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *callbacks, fmi2Boolean visible, fmi2Boolean logging) {
    const char *refusal = type != fmi2CoSimulation ? "only co-simulation is supported"
                        : strcmp(guid, MODEL_GUID) != 0 ? "GUID does not match " MODEL_GUID " of " MODEL_IDENTIFIER : NULL;
    if (refusal) {  /* no instance yet: tell the master why through its logger */
        if (callbacks && callbacks->logger)
            callbacks->logger(callbacks->componentEnvironment, name, fmi2Error, "logStatusError", "%s", refusal);
        return NULL;
    }
    Instance *inst = calloc(1, sizeof(Instance));
    if (!inst) return NULL;
    memcpy(inst->r, START, sizeof(START));
    inst->callbacks = callbacks;
    inst->logging = logging;
    snprintf(inst->name, sizeof(inst->name), "%s", name ? name : "instance");
    log_message(inst, fmi2OK, "logAll", "instantiated " MODEL_IDENTIFIER);
    return inst;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDefined, fmi2Real tol, fmi2Real t0,
                               fmi2Boolean stopDefined, fmi2Real stop) { return fmi2OK; }
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    char message[256] = "";
    if (model_check(((Instance *)c)->r, message)) {
        log_message((Instance *)c, fmi2Error, "logStatusError", message);
        return fmi2Error;
    }
    return fmi2OK;
}
fmi2Status fmi2Terminate(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) {
    memcpy(((Instance *)c)->r, START, sizeof(START));
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    Instance *inst = c;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= N_REALS) { log_message(inst, fmi2Error, "logStatusError", "fmi2GetReal: unknown value reference"); return fmi2Error; }
        value[i] = inst->r[vr[i]];
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    Instance *inst = c;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= N_REALS) { log_message(inst, fmi2Error, "logStatusError", "fmi2SetReal: unknown value reference"); return fmi2Error; }
        inst->r[vr[i]] = value[i];
    }
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    Instance *inst = c;
    char message[256] = "";
    int failed = model_step(inst->r, h, message);
    if (failed) {
        log_message(inst, fmi2Error, "logStatusError", message);
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    Instance *inst = c;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= N_BOOLEANS) { log_message(inst, fmi2Error, "logStatusError", "fmi2GetBoolean: unknown value reference"); return fmi2Error; }
        value[i] = model_boolean(inst->r, vr[i]) ? fmi2True : fmi2False;
    }
    return fmi2OK;
}

/* not supported: integers, setting booleans, strings, FMU state, derivatives, model exchange */
#define UNSUPPORTED(...) { log_message((Instance *)c, fmi2Error, "logStatusError", "not supported by " MODEL_IDENTIFIER); return fmi2Error; }
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) UNSUPPORTED()
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) UNSUPPORTED()
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) UNSUPPORTED()
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) UNSUPPORTED()
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) UNSUPPORTED()
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) UNSUPPORTED()
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) UNSUPPORTED()
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) UNSUPPORTED()
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) UNSUPPORTED()
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) UNSUPPORTED()
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) UNSUPPORTED()
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real du[], fmi2Real dz[]) UNSUPPORTED()
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real v[]) UNSUPPORTED()
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real v[]) UNSUPPORTED()
fmi2Status fmi2CancelStep(fmi2Component c) UNSUPPORTED()
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v) UNSUPPORTED()
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v) UNSUPPORTED()
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v) UNSUPPORTED()
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v) UNSUPPORTED()
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v) UNSUPPORTED()
fmi2Status fmi2EnterEventMode(fmi2Component c) UNSUPPORTED()
fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *e) UNSUPPORTED()
fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) UNSUPPORTED()
fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean b, fmi2Boolean *e, fmi2Boolean *t) UNSUPPORTED()
fmi2Status fmi2SetTime(fmi2Component c, fmi2Real t) UNSUPPORTED()
fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t n) UNSUPPORTED()
fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real d[], size_t n) UNSUPPORTED()
fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real e[], size_t n) UNSUPPORTED()
fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t n) UNSUPPORTED()
fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t n) UNSUPPORTED()
