/* FMI 3.0 co-simulation over a plant.h model: instantiate, set/get Float64, reset, FMU state
   get/set/serialize, and doStep. Everything else is in fmi3_stubs.c. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "plant.h"

typedef struct {
    PlantState s;
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
    char name[128];
} Instance;

static void log_error(fmi3InstanceEnvironment env, fmi3LogMessageCallback log, const char *what) {
    if (log) log(env, fmi3Error, "logStatusError", what);
}

static fmi3Status check_vrs(Instance *m, const fmi3ValueReference vr[], size_t nvr, size_t nValues) {
    if (nvr != nValues) {
        log_error(m->env, m->log, "nValues must equal nValueReferences (scalar Float64 variables only)");
        return fmi3Error;
    }
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= (fmi3ValueReference)PLANT.n_vars) {
            char msg[96];
            snprintf(msg, sizeof msg, "value reference %u out of range [0, %d)", vr[i], PLANT.n_vars);
            log_error(m->env, m->log, msg);
            return fmi3Error;
        }
    }
    return fmi3OK;
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories, const fmi3String categories[]) {
    (void)instance; (void)loggingOn; (void)nCategories; (void)categories;
    return fmi3OK;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
                                          fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment, fmi3LogMessageCallback logMessage) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    log_error(instanceEnvironment, logMessage, "this FMU supports co-simulation only");
    return NULL;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
                                         fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
                                         fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)resourcePath; (void)visible; (void)loggingOn; (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables; (void)nRequiredIntermediateVariables; (void)intermediateUpdate;
    if (eventModeUsed) {
        log_error(instanceEnvironment, logMessage, "event mode is not supported");
        return NULL;
    }
    if (!instantiationToken || strcmp(instantiationToken, PLANT.token) != 0) {
        log_error(instanceEnvironment, logMessage, "instantiationToken does not match this binary's modelDescription.xml");
        return NULL;
    }
    Instance *m = (Instance *)calloc(1, sizeof(Instance));
    if (!m) return NULL;
    m->env = instanceEnvironment;
    m->log = logMessage;
    snprintf(m->name, sizeof m->name, "%s", instanceName ? instanceName : "plant");
    plant_reset(&m->s);
    return m;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
                                               fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment, fmi3LogMessageCallback logMessage,
                                               fmi3ClockUpdateCallback clockUpdate, fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    log_error(instanceEnvironment, logMessage, "this FMU supports co-simulation only");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) { free(instance); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    if (!instance) return fmi3Error;
    plant_set_time(&((Instance *)instance)->s, startTime);
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    Instance *m = (Instance *)instance;
    if (!m) return fmi3Error;
    const char *why = PLANT.check(m->s.v);
    if (why) {
        log_error(m->env, m->log, why);
        return fmi3Error;
    }
    PLANT.outputs(m->s.v);
    return fmi3OK;
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) { return instance ? fmi3OK : fmi3Error; }
fmi3Status fmi3EnterStepMode(fmi3Instance instance) { return instance ? fmi3OK : fmi3Error; }
fmi3Status fmi3Terminate(fmi3Instance instance) { return instance ? fmi3OK : fmi3Error; }

fmi3Status fmi3Reset(fmi3Instance instance) {
    if (!instance) return fmi3Error;
    plant_reset(&((Instance *)instance)->s);
    return fmi3OK;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          fmi3Float64 values[], size_t nValues) {
    Instance *m = (Instance *)instance;
    if (!m || check_vrs(m, valueReferences, nValueReferences, nValues) != fmi3OK) return fmi3Error;
    for (size_t i = 0; i < nValueReferences; i++) values[i] = m->s.v[valueReferences[i]];
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          const fmi3Float64 values[], size_t nValues) {
    Instance *m = (Instance *)instance;
    if (!m || check_vrs(m, valueReferences, nValueReferences, nValues) != fmi3OK) return fmi3Error;
    for (size_t i = 0; i < nValueReferences; i++) m->s.v[valueReferences[i]] = values[i];
    PLANT.outputs(m->s.v);
    return fmi3OK;
}

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    Instance *m = (Instance *)instance;
    if (!m || !FMUState) return fmi3Error;
    PlantState *copy = *FMUState ? (PlantState *)*FMUState : (PlantState *)malloc(sizeof(PlantState));
    if (!copy) return fmi3Error;
    *copy = m->s;
    *FMUState = copy;
    return fmi3OK;
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    if (!instance || !FMUState) return fmi3Error;
    ((Instance *)instance)->s = *(PlantState *)FMUState;
    return fmi3OK;
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    (void)instance;
    if (FMUState) {
        free(*FMUState);
        *FMUState = NULL;
    }
    return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
    (void)instance; (void)FMUState;
    *size = sizeof(PlantState);
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[], size_t size) {
    (void)instance;
    if (!FMUState || size != sizeof(PlantState)) return fmi3Error;
    memcpy(serializedState, FMUState, sizeof(PlantState));
    return fmi3OK;
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size, fmi3FMUState *FMUState) {
    (void)instance;
    if (size != sizeof(PlantState)) return fmi3Error;
    PlantState *copy = (PlantState *)malloc(sizeof(PlantState));
    if (!copy) return fmi3Error;
    memcpy(copy, serializedState, sizeof(PlantState));
    *FMUState = copy;
    return fmi3OK;
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    (void)currentCommunicationPoint; (void)noSetFMUStatePriorToCurrentPoint;
    Instance *m = (Instance *)instance;
    if (!m) return fmi3Error;
    const char *why = plant_do_step(&m->s, communicationStepSize);
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    if (lastSuccessfulTime) *lastSuccessfulTime = m->s.time;
    if (why) {
        log_error(m->env, m->log, why);
        return fmi3Error;
    }
    return fmi3OK;
}
