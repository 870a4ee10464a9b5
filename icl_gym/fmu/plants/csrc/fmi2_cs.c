/* FMI 2.0 co-simulation over a plant.h model: instantiate, set/get Float64 ("Real"), reset, FMU state
   get/set/serialize, and doStep. Everything else is in fmi2_stubs.c. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "plant.h"

typedef struct {
    PlantState s;
    fmi2CallbackFunctions cb;
    char name[128];
} Instance;

/* The message is passed as the format string, with no arguments (it holds no '%'): an importer that formats
   (fmpy's default logger) and one that takes the string as it is (icl_runtime.fmu) both read it right. */
static void log_error(Instance *m, const char *what) {
    if (m && m->cb.logger) m->cb.logger(m->cb.componentEnvironment, m->name, fmi2Error, "logStatusError", what);
}

static fmi2Status check_vrs(Instance *m, const fmi2ValueReference vr[], size_t nvr) {
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= (fmi2ValueReference)PLANT.n_vars) {
            char msg[96];
            snprintf(msg, sizeof msg, "value reference %u out of range [0, %d)", vr[i], PLANT.n_vars);
            log_error(m, msg);
            return fmi2Error;
        }
    }
    return fmi2OK;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories, const fmi2String categories[]) {
    (void)c; (void)loggingOn; (void)nCategories; (void)categories;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    (void)fmuResourceLocation; (void)visible; (void)loggingOn;
    Instance tmp;
    memset(&tmp, 0, sizeof tmp);
    if (functions) tmp.cb = *functions;
    snprintf(tmp.name, sizeof tmp.name, "%s", instanceName ? instanceName : "plant");
    if (fmuType != fmi2CoSimulation) {
        log_error(&tmp, "this FMU supports co-simulation only");
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, PLANT.token) != 0) {
        log_error(&tmp, "GUID does not match this binary's modelDescription.xml");
        return NULL;
    }
    Instance *m = (Instance *)calloc(1, sizeof(Instance));
    if (!m) return NULL;
    *m = tmp;
    plant_reset(&m->s);
    return m;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    if (!c) return fmi2Error;
    plant_set_time(&((Instance *)c)->s, startTime);
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) { return c ? fmi2OK : fmi2Error; }

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Instance *m = (Instance *)c;
    if (!m) return fmi2Error;
    const char *why = PLANT.check(m->s.v);
    if (why) {
        log_error(m, why);
        return fmi2Error;
    }
    PLANT.outputs(m->s.v);
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) { return c ? fmi2OK : fmi2Error; }

fmi2Status fmi2Reset(fmi2Component c) {
    if (!c) return fmi2Error;
    plant_reset(&((Instance *)c)->s);
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    Instance *m = (Instance *)c;
    if (!m || check_vrs(m, vr, nvr) != fmi2OK) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) value[i] = m->s.v[vr[i]];
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    Instance *m = (Instance *)c;
    if (!m || check_vrs(m, vr, nvr) != fmi2OK) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) m->s.v[vr[i]] = value[i];
    PLANT.outputs(m->s.v);
    return fmi2OK;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    Instance *m = (Instance *)c;
    if (!m || !FMUstate) return fmi2Error;
    PlantState *copy = *FMUstate ? (PlantState *)*FMUstate : (PlantState *)malloc(sizeof(PlantState));
    if (!copy) return fmi2Error;
    *copy = m->s;
    *FMUstate = copy;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    if (!c || !FMUstate) return fmi2Error;
    ((Instance *)c)->s = *(PlantState *)FMUstate;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    (void)c;
    if (FMUstate) {
        free(*FMUstate);
        *FMUstate = NULL;
    }
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    (void)c; (void)FMUstate;
    *size = sizeof(PlantState);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    (void)c;
    if (!FMUstate || size != sizeof(PlantState)) return fmi2Error;
    memcpy(serializedState, FMUstate, sizeof(PlantState));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size, fmi2FMUstate *FMUstate) {
    (void)c;
    if (size != sizeof(PlantState)) return fmi2Error;
    PlantState *copy = (PlantState *)malloc(sizeof(PlantState));
    if (!copy) return fmi2Error;
    memcpy(copy, serializedState, sizeof(PlantState));
    *FMUstate = copy;
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    (void)currentCommunicationPoint; (void)noSetFMUStatePriorToCurrentPoint;
    Instance *m = (Instance *)c;
    if (!m) return fmi2Error;
    const char *why = plant_do_step(&m->s, communicationStepSize);
    if (why) {
        log_error(m, why);
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)c; (void)s;
    *value = fmi2OK;
    return fmi2OK;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    if (!c || s != fmi2LastSuccessfulTime) return fmi2Discard;
    *value = ((Instance *)c)->s.time;
    return fmi2OK;
}
