/* mew native FMU: FMI 3.0 co-simulation entry points over the shared core (mew_core.h).
 * State machine: Instantiated -> InitializationMode -> StepMode -> Terminated (no event mode, no
 * configuration mode, no clocks); a call in a state where FMI 3.0 does not allow it returns fmi3Error
 * with a logged message.  Model-exchange and scheduled-execution functions exist (hosts resolve every
 * symbol) and return fmi3Error.  A Discarded step commits nothing: lastSuccessfulTime = its start. */
#include "fmi3Functions.h"
#include "mew_core.h"

typedef struct {
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
} fmi3_host_t;

static void fmi3_log(void *inst, int status, const char *category, const char *message) {
    mew_inst_t *c = (mew_inst_t *)inst;
    fmi3_host_t *h = (fmi3_host_t *)c->host;
    if (h && h->log) h->log(h->env, (fmi3Status)status, category, message);
}

#define INST ((mew_inst_t *)instance)
#define GUARD(mask, fn) \
    if (!instance) return fmi3Error; \
    if (!mew_allowed(INST, (mask), fn)) return fmi3Error;
#define M_GET (ST_INIT | ST_STEP | ST_TERMINATED | ST_ERROR)
#define M_ALL (ST_INSTANTIATED | ST_INIT | ST_STEP | ST_TERMINATED | ST_ERROR)
#define M_STATE (ST_INSTANTIATED | ST_INIT | ST_STEP | ST_TERMINATED)
#define UNSUPPORTED(fn) \
    GUARD(M_ALL, #fn); \
    return (fmi3Status)mew_fail(INST, #fn ": not supported by this co-simulation FMU");

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    GUARD(M_ALL, "fmi3SetDebugLogging");
    (void)nCategories; (void)categories;
    INST->logging_on = loggingOn ? 1 : 0;
    return fmi3OK;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    if (logMessage) logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                               "fmi3InstantiateModelExchange: this FMU supports co-simulation only");
    return NULL;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)visible; (void)earlyReturnAllowed; (void)requiredIntermediateVariables;
    (void)nRequiredIntermediateVariables; (void)intermediateUpdate;
    fmi3_host_t *h = (fmi3_host_t *)calloc(1, sizeof(fmi3_host_t));
    if (!h) return NULL;
    h->env = instanceEnvironment;
    h->log = logMessage;
    mew_inst_t *c = mew_new(instanceName, loggingOn, fmi3_log, h);
    if (!c) { free(h); return NULL; }
    if (!instantiationToken || strcmp(instantiationToken, MEW_TOKEN) != 0) {
        mew_logf(c, MEW_ERROR, "logStatusError", "fmi3InstantiateCoSimulation: instantiation token %s does not "
                 "match this FMU (%s)", instantiationToken ? instantiationToken : "(null)", MEW_TOKEN);
        free(c); free(h);
        return NULL;
    }
    if (eventModeUsed) {
        mew_logf(c, MEW_ERROR, "logStatusError", "fmi3InstantiateCoSimulation: this FMU has no event mode "
                 "(hasEventMode=false); instantiate with eventModeUsed=false");
        free(c); free(h);
        return NULL;
    }
#ifdef MEW_ROLLING
    char msg[600];
    if (mew_roll_open(resourcePath, msg, sizeof msg)) {
        mew_logf(c, MEW_ERROR, "logStatusError", "fmi3InstantiateCoSimulation: %s", msg);
        free(c); free(h);
        return NULL;
    }
#endif
    return c;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible,
                                               fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    if (logMessage) logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                               "fmi3InstantiateScheduledExecution: this FMU supports co-simulation only");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) {
    if (!instance) return;
#ifdef MEW_ROLLING
    mew_roll_close();
#endif
    free(INST->host);
    free(instance);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    GUARD(ST_INSTANTIATED, "fmi3EnterInitializationMode");
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    if (mew_setup(INST, startTime) != MEW_OK) return fmi3Error;
    INST->d.state = ST_INIT;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    GUARD(ST_INIT, "fmi3ExitInitializationMode");
    return (fmi3Status)mew_exit_init(INST);
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) { UNSUPPORTED(fmi3EnterEventMode) }

fmi3Status fmi3Terminate(fmi3Instance instance) {
    GUARD(ST_STEP, "fmi3Terminate");
    INST->d.state = ST_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    GUARD(M_ALL, "fmi3Reset");
    mew_reset_dyn(INST);
    return fmi3OK;
}

/* ---- getters and setters */
#define NO_VARS(T, fn) \
    GUARD(M_ALL, #fn); \
    (void)values; (void)nValues; \
    if (nValueReferences == 0) return fmi3OK; \
    return (fmi3Status)mew_fail(INST, #fn ": this FMU has no " #T " variables (value reference given)");

fmi3Status fmi3GetFloat32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          fmi3Float32 values[], size_t nValues) { (void)valueReferences; NO_VARS(Float32, fmi3GetFloat32) }

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          fmi3Float64 values[], size_t nValues) {
    GUARD(M_GET, "fmi3GetFloat64");
    if (nValues != nValueReferences) return (fmi3Status)mew_fail(INST, "fmi3GetFloat64: nValues != nValueReferences");
    return (fmi3Status)mew_get_real(INST, valueReferences, nValueReferences, values);
}

#define NO_INT(T) \
    fmi3Status fmi3Get##T(fmi3Instance instance, const fmi3ValueReference valueReferences[], \
                          size_t nValueReferences, fmi3##T values[], size_t nValues) { \
        (void)valueReferences; NO_VARS(T, fmi3Get##T) } \
    fmi3Status fmi3Set##T(fmi3Instance instance, const fmi3ValueReference valueReferences[], \
                          size_t nValueReferences, const fmi3##T values[], size_t nValues) { \
        (void)valueReferences; NO_VARS(T, fmi3Set##T) }
NO_INT(Int8)
NO_INT(UInt8)
NO_INT(Int16)
NO_INT(UInt16)
NO_INT(UInt32)
NO_INT(Int64)
NO_INT(UInt64)

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Int32 values[], size_t nValues) {
    GUARD(M_GET, "fmi3GetInt32");
    if (nValues != nValueReferences) return (fmi3Status)mew_fail(INST, "fmi3GetInt32: nValues != nValueReferences");
    return (fmi3Status)mew_get_int(INST, valueReferences, nValueReferences, values);
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          fmi3Boolean values[], size_t nValues) {
    GUARD(M_GET, "fmi3GetBoolean");
    int tmp[64];
    if (nValues != nValueReferences || nValues > 64)
        return (fmi3Status)mew_fail(INST, "fmi3GetBoolean: nValues != nValueReferences or more than 64 values");
    int st = mew_get_bool(INST, valueReferences, nValueReferences, tmp);
    if (st == MEW_OK)
        for (size_t i = 0; i < nValues; ++i) values[i] = tmp[i] ? fmi3True : fmi3False;
    return (fmi3Status)st;
}

fmi3Status fmi3GetString(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         fmi3String values[], size_t nValues) { (void)valueReferences; NO_VARS(String, fmi3GetString) }

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    (void)valueReferences; (void)valueSizes; NO_VARS(Binary, fmi3GetBinary)
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Clock values[]) {
    size_t nValues = 0;
    (void)valueReferences; NO_VARS(Clock, fmi3GetClock)
}

fmi3Status fmi3SetFloat32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          const fmi3Float32 values[], size_t nValues) { (void)valueReferences; NO_VARS(Float32, fmi3SetFloat32) }

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          const fmi3Float64 values[], size_t nValues) {
    GUARD(ST_INSTANTIATED | ST_INIT | ST_STEP, "fmi3SetFloat64");
    if (nValues != nValueReferences) return (fmi3Status)mew_fail(INST, "fmi3SetFloat64: nValues != nValueReferences");
    return (fmi3Status)mew_set_real(INST, valueReferences, nValueReferences, values);
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Int32 values[], size_t nValues) {
    GUARD(ST_INSTANTIATED | ST_INIT | ST_STEP, "fmi3SetInt32");
    (void)values; (void)nValues;
    return (fmi3Status)mew_set_refused(INST, "Int32", valueReferences, nValueReferences);
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          const fmi3Boolean values[], size_t nValues) {
    GUARD(ST_INSTANTIATED | ST_INIT | ST_STEP, "fmi3SetBoolean");
    (void)values; (void)nValues;
    return (fmi3Status)mew_set_refused(INST, "Boolean", valueReferences, nValueReferences);
}

fmi3Status fmi3SetString(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         const fmi3String values[], size_t nValues) { (void)valueReferences; NO_VARS(String, fmi3SetString) }

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
    (void)valueReferences; (void)valueSizes; NO_VARS(Binary, fmi3SetBinary)
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Clock values[]) {
    size_t nValues = 0;
    (void)valueReferences; NO_VARS(Clock, fmi3SetClock)
}

/* ---- dependencies: declared in modelDescription.xml, not served at run time */
fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t *nDependencies) {
    (void)valueReference; (void)nDependencies;
    UNSUPPORTED(fmi3GetNumberOfVariableDependencies)
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    (void)dependent; (void)elementIndicesOfDependent; (void)independents; (void)elementIndicesOfIndependents;
    (void)dependencyKinds; (void)nDependencies;
    UNSUPPORTED(fmi3GetVariableDependencies)
}

/* ---- FMU state */
fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    GUARD(M_STATE, "fmi3GetFMUState");
    if (!FMUState) return (fmi3Status)mew_fail(INST, "fmi3GetFMUState: null argument");
    mew_snapshot_t *s = (mew_snapshot_t *)(*FMUState ? *FMUState : calloc(1, sizeof(mew_snapshot_t)));
    if (!s) return (fmi3Status)mew_fail(INST, "fmi3GetFMUState: out of memory");
    mew_snapshot(INST, s);
    *FMUState = s;
    return fmi3OK;
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    GUARD(M_STATE, "fmi3SetFMUState");
    if (!FMUState) return (fmi3Status)mew_fail(INST, "fmi3SetFMUState: null state");
    return (fmi3Status)mew_restore(INST, (const mew_snapshot_t *)FMUState);
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    GUARD(M_ALL, "fmi3FreeFMUState");
    if (FMUState) { free(*FMUState); *FMUState = NULL; }
    return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
    GUARD(M_ALL, "fmi3SerializedFMUStateSize");
    (void)FMUState;
    if (!size) return (fmi3Status)mew_fail(INST, "fmi3SerializedFMUStateSize: null argument");
    *size = sizeof(mew_snapshot_t);
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size) {
    GUARD(M_ALL, "fmi3SerializeFMUState");
    if (!FMUState || !serializedState || size < sizeof(mew_snapshot_t))
        return (fmi3Status)mew_fail(INST, "fmi3SerializeFMUState: null state or buffer too small");
    memcpy(serializedState, FMUState, sizeof(mew_snapshot_t));
    return fmi3OK;
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    GUARD(M_ALL, "fmi3DeserializeFMUState");
    mew_snapshot_t tmp;
    if (!serializedState || !FMUState || size != sizeof(mew_snapshot_t))
        return (fmi3Status)mew_fail(INST, "fmi3DeserializeFMUState: wrong size or null argument");
    memcpy(&tmp, serializedState, sizeof tmp);
    if (tmp.magic != MEW_SNAPSHOT_MAGIC || strncmp(tmp.token, MEW_TOKEN, sizeof tmp.token) != 0)
        return (fmi3Status)mew_fail(INST, "fmi3DeserializeFMUState: not a state of this FMU build");
    mew_snapshot_t *s = (mew_snapshot_t *)(*FMUState ? *FMUState : malloc(sizeof(mew_snapshot_t)));
    if (!s) return (fmi3Status)mew_fail(INST, "fmi3DeserializeFMUState: out of memory");
    *s = tmp;
    *FMUState = s;
    return fmi3OK;
}

/* ---- derivatives, configuration, clocks, model exchange, scheduled execution: not supported */
fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                        size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
    (void)nSensitivity;
    UNSUPPORTED(fmi3GetDirectionalDerivative)
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
    (void)nSensitivity;
    UNSUPPORTED(fmi3GetAdjointDerivative)
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) { UNSUPPORTED(fmi3EnterConfigurationMode) }
fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) { UNSUPPORTED(fmi3ExitConfigurationMode) }

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]) {
    (void)valueReferences; (void)nValueReferences; (void)intervals; (void)qualifiers;
    UNSUPPORTED(fmi3GetIntervalDecimal)
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions; (void)qualifiers;
    UNSUPPORTED(fmi3GetIntervalFraction)
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, fmi3Float64 shifts[]) {
    (void)valueReferences; (void)nValueReferences; (void)shifts;
    UNSUPPORTED(fmi3GetShiftDecimal)
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    UNSUPPORTED(fmi3GetShiftFraction)
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, const fmi3Float64 intervals[]) {
    (void)valueReferences; (void)nValueReferences; (void)intervals;
    UNSUPPORTED(fmi3SetIntervalDecimal)
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    UNSUPPORTED(fmi3SetIntervalFraction)
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, const fmi3Float64 shifts[]) {
    (void)valueReferences; (void)nValueReferences; (void)shifts;
    UNSUPPORTED(fmi3SetShiftDecimal)
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    UNSUPPORTED(fmi3SetShiftFraction)
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) { UNSUPPORTED(fmi3EvaluateDiscreteStates) }

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    (void)discreteStatesNeedUpdate; (void)terminateSimulation; (void)nominalsOfContinuousStatesChanged;
    (void)valuesOfContinuousStatesChanged; (void)nextEventTimeDefined; (void)nextEventTime;
    UNSUPPORTED(fmi3UpdateDiscreteStates)
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) { UNSUPPORTED(fmi3EnterContinuousTimeMode) }

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint; (void)enterEventMode; (void)terminateSimulation;
    UNSUPPORTED(fmi3CompletedIntegratorStep)
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) { (void)time; UNSUPPORTED(fmi3SetTime) }

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    (void)continuousStates; (void)nContinuousStates;
    UNSUPPORTED(fmi3SetContinuousStates)
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates) {
    (void)derivatives; (void)nContinuousStates;
    UNSUPPORTED(fmi3GetContinuousStateDerivatives)
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators) {
    (void)eventIndicators; (void)nEventIndicators;
    UNSUPPORTED(fmi3GetEventIndicators)
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates) {
    (void)continuousStates; (void)nContinuousStates;
    UNSUPPORTED(fmi3GetContinuousStates)
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nContinuousStates) {
    (void)nominals; (void)nContinuousStates;
    UNSUPPORTED(fmi3GetNominalsOfContinuousStates)
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators) {
    (void)nEventIndicators;
    UNSUPPORTED(fmi3GetNumberOfEventIndicators)
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
    (void)nContinuousStates;
    UNSUPPORTED(fmi3GetNumberOfContinuousStates)
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance) { UNSUPPORTED(fmi3EnterStepMode) }

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues) {
    (void)valueReferences; (void)nValueReferences; (void)orders; (void)values; (void)nValues;
    UNSUPPORTED(fmi3GetOutputDerivatives)
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    GUARD(ST_STEP, "fmi3DoStep");
    (void)noSetFMUStatePriorToCurrentPoint;
    int st = mew_do_step(INST, currentCommunicationPoint, communicationStepSize);
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    if (lastSuccessfulTime) *lastSuccessfulTime = INST->d.t_last_ok;
    return (fmi3Status)st;
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference; (void)activationTime;
    UNSUPPORTED(fmi3ActivateModelPartition)
}
