/* A minimal FMI 3.0 co-simulation frame around a stateless contact model (Float64 variables only).
 *
 * The model (one .c file that includes this one) provides MODEL_IDENTIFIER, MODEL_TOKEN, N_REALS,
 * START[N_REALS], model_step(double *r, double step_size, char *message) (0 = ok), model_check(const double
 * *r, char *message) (parameters usable, at initialisation; 0 = ok), and N_BOOLEANS Boolean outputs with value
 * references N_FLOATS .. N_FLOATS+N_BOOLEANS-1 computed by model_boolean(const double *r, size_t index). The other
 * FMI 3.0 functions fmpy binds are generated as error-returning stubs at build time (cosim/fmu_build.py) from
 * fmi3FunctionTypes.h, into sources/fmi3_stubs.c.
 *
 * Arrays: a model whose Float64 variables include arrays defines N_FLOATS (its number of Float64 variables) and
 * FLOAT_OFFSETS[N_FLOATS + 1]: value reference k holds r[FLOAT_OFFSETS[k]] .. r[FLOAT_OFFSETS[k + 1] - 1], an
 * array's elements in row-major order (FMI 3.0's serialisation). Without them, value reference k is r[k].
 * A failed initialisation logs the model's reason, then a summary line, as FMU generators commonly do.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <math.h>
#include "fmi3Functions.h"

#ifdef N_FLOATS
#define FLOAT_START(vr) FLOAT_OFFSETS[vr]
#define FLOAT_COUNT(vr) (FLOAT_OFFSETS[(vr) + 1] - FLOAT_OFFSETS[vr])
#else
#define N_FLOATS N_REALS
#define FLOAT_START(vr) (vr)
#define FLOAT_COUNT(vr) 1
#endif

typedef struct {
    double r[N_REALS];
    fmi3InstanceEnvironment environment;
    fmi3LogMessageCallback log;
    int logging;
} Instance;

static void log_message(Instance *inst, fmi3Status status, const char *category, const char *message) {
    if (inst && inst->log && (inst->logging || status >= fmi3Warning)) inst->log(inst->environment, status, category, message);
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean on, size_t n, const fmi3String categories[]) {
    ((Instance *)instance)->logging = on;
    return fmi3OK;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String resources, fmi3Boolean visible,
                                         fmi3Boolean logging, fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference required[], size_t nRequired,
                                         fmi3InstanceEnvironment environment, fmi3LogMessageCallback log,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    if (strcmp(token, MODEL_TOKEN) != 0) {  /* no instance yet: tell the master why through its logger */
        if (log) log(environment, fmi3Error, "logStatusError", "instantiationToken does not match " MODEL_TOKEN " of " MODEL_IDENTIFIER);
        return NULL;
    }
    Instance *inst = calloc(1, sizeof(Instance));
    if (!inst) return NULL;
    memcpy(inst->r, START, sizeof(START));
    inst->environment = environment;
    inst->log = log;
    inst->logging = logging;
    log_message(inst, fmi3OK, "logEvents", "instantiated " MODEL_IDENTIFIER);
    return inst;
}

void fmi3FreeInstance(fmi3Instance instance) { free(instance); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    return fmi3OK;
}
fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    char message[256] = "";
    if (model_check(((Instance *)instance)->r, message)) {
        log_message((Instance *)instance, fmi3Error, "logStatusError", message);
        log_message((Instance *)instance, fmi3Error, "logStatusError", "initialization failed");
        return fmi3Error;
    }
    return fmi3OK;
}
fmi3Status fmi3EnterStepMode(fmi3Instance instance) { return fmi3OK; }
fmi3Status fmi3Terminate(fmi3Instance instance) { return fmi3OK; }
fmi3Status fmi3Reset(fmi3Instance instance) {
    memcpy(((Instance *)instance)->r, START, sizeof(START));
    return fmi3OK;
}

/* the values of value references vr[] <-> values[], an array's elements in turn; 0 if nValues does not match */
static int copy_floats(Instance *inst, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 *values, size_t nValues,
                       int set, const char *function) {
    char message[160];
    size_t needed = 0;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= N_FLOATS) {
            snprintf(message, sizeof message, "%s: unknown value reference", function);
            log_message(inst, fmi3Error, "logStatusError", message);
            return 0;
        }
        needed += FLOAT_COUNT(vr[i]);
    }
    if (needed != nValues) {
        snprintf(message, sizeof message, "%s: nValues %zu does not match the %zu values of the value references",
                 function, nValues, needed);
        log_message(inst, fmi3Error, "logStatusError", message);
        return 0;
    }
    for (size_t i = 0, k = 0; i < nvr; i++) {
        for (size_t j = 0; j < (size_t)FLOAT_COUNT(vr[i]); j++, k++) {
            if (set) inst->r[FLOAT_START(vr[i]) + j] = values[k];
            else values[k] = inst->r[FLOAT_START(vr[i]) + j];
        }
    }
    return 1;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 values[],
                          size_t nValues) {
    return copy_floats(instance, vr, nvr, values, nValues, 0, "fmi3GetFloat64") ? fmi3OK : fmi3Error;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 values[],
                          size_t nValues) {
    return copy_floats(instance, vr, nvr, (fmi3Float64 *)values, nValues, 1, "fmi3SetFloat64") ? fmi3OK : fmi3Error;
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Boolean values[],
                          size_t nValues) {
    Instance *inst = instance;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] < N_FLOATS || vr[i] >= N_FLOATS + N_BOOLEANS) { log_message(inst, fmi3Error, "logStatusError", "fmi3GetBoolean: unknown value reference"); return fmi3Error; }
        values[i] = model_boolean(inst->r, vr[i] - N_FLOATS) ? fmi3True : fmi3False;
    }
    return fmi3OK;
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSetFMUStatePrior,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime) {
    Instance *inst = instance;
    char message[256] = "";
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = t + h;
    if (model_step(inst->r, h, message)) {
        log_message(inst, fmi3Error, "logStatusError", message);
        return fmi3Error;
    }
    return fmi3OK;
}
