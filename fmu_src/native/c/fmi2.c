/* mew native FMU: FMI 2.0 co-simulation entry points over the shared core (mew_core.h).
 * State machine: Instantiated -> (SetupExperiment) -> InitializationMode -> StepComplete -> Terminated;
 * any call in a state where FMI 2.0 does not allow it returns fmi2Error with a logged message, as does
 * any other error (then only Reset / FreeInstance / getters help).  A Discarded step commits nothing
 * and leaves the instance at fmi2LastSuccessfulTime in StepComplete, so a master can retry (also
 * without SetFMUstate: the state was not advanced). */
#include "fmi2Functions.h"
#include "mew_core.h"

typedef struct {
    fmi2CallbackFunctions cb;
} fmi2_host_t;

static void fmi2_log(void *inst, int status, const char *category, const char *message) {
    mew_inst_t *c = (mew_inst_t *)inst;
    fmi2_host_t *h = (fmi2_host_t *)c->host;
    if (h && h->cb.logger) h->cb.logger(h->cb.componentEnvironment, c->name, (fmi2Status)status, category, message);
}

#define INST ((mew_inst_t *)c)
#define GUARD(mask, fn) \
    if (!c) return fmi2Error; \
    if (!mew_allowed(INST, (mask), fn)) return fmi2Error;
#define M_GET (ST_INIT | ST_STEP | ST_TERMINATED | ST_ERROR)
#define M_ALL (ST_INSTANTIATED | ST_INIT | ST_STEP | ST_TERMINATED | ST_ERROR)

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    GUARD(M_ALL, "fmi2SetDebugLogging");
    (void)nCategories;
    (void)categories;
    INST->logging_on = loggingOn ? 1 : 0;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    (void)fmuResourceLocation;
    (void)visible;
    if (!functions || !functions->logger) return NULL;
    fmi2_host_t *h = (fmi2_host_t *)calloc(1, sizeof(fmi2_host_t));
    if (!h) return NULL;
    h->cb = *functions;
    mew_inst_t *c = mew_new(instanceName, loggingOn, fmi2_log, h);
    if (!c) { free(h); return NULL; }
    if (fmuType != fmi2CoSimulation) {
        mew_logf(c, MEW_ERROR, "logStatusError", "fmi2Instantiate: this FMU supports co-simulation only");
        free(c); free(h);
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, MEW_TOKEN) != 0) {
        mew_logf(c, MEW_ERROR, "logStatusError", "fmi2Instantiate: GUID %s does not match this FMU (%s)",
                 fmuGUID ? fmuGUID : "(null)", MEW_TOKEN);
        free(c); free(h);
        return NULL;
    }
#ifdef MEW_ROLLING
    char msg[600];
    if (mew_roll_open(fmuResourceLocation, msg, sizeof msg)) {
        mew_logf(c, MEW_ERROR, "logStatusError", "fmi2Instantiate: %s", msg);
        free(c); free(h);
        return NULL;
    }
#endif
    return c;
}

void fmi2FreeInstance(fmi2Component c) {
    if (!c) return;
#ifdef MEW_ROLLING
    mew_roll_close();
#endif
    free(INST->host);
    free(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    GUARD(ST_INSTANTIATED, "fmi2SetupExperiment");
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    return (fmi2Status)mew_setup(INST, startTime);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    GUARD(ST_INSTANTIATED, "fmi2EnterInitializationMode");
    INST->d.state = ST_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    GUARD(ST_INIT, "fmi2ExitInitializationMode");
    return (fmi2Status)mew_exit_init(INST);
}

fmi2Status fmi2Terminate(fmi2Component c) {
    GUARD(ST_STEP, "fmi2Terminate");
    INST->d.state = ST_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    GUARD(M_ALL, "fmi2Reset");
    mew_reset_dyn(INST);
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    GUARD(M_GET, "fmi2GetReal");
    if (nvr && (!vr || !value)) return (fmi2Status)mew_fail(INST, "fmi2GetReal: null argument");
    return (fmi2Status)mew_get_real(INST, vr, nvr, value);
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    GUARD(M_GET, "fmi2GetInteger");
    if (nvr && (!vr || !value)) return (fmi2Status)mew_fail(INST, "fmi2GetInteger: null argument");
    return (fmi2Status)mew_get_int(INST, vr, nvr, value);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    GUARD(M_GET, "fmi2GetBoolean");
    if (nvr && (!vr || !value)) return (fmi2Status)mew_fail(INST, "fmi2GetBoolean: null argument");
    return (fmi2Status)mew_get_bool(INST, vr, nvr, value);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    GUARD(M_GET, "fmi2GetString");
    (void)vr;
    (void)value;
    if (nvr == 0) return fmi2OK;
    return (fmi2Status)mew_fail(INST, "fmi2GetString: this FMU has no String variables");
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    GUARD(ST_INSTANTIATED | ST_INIT | ST_STEP, "fmi2SetReal");
    if (nvr && (!vr || !value)) return (fmi2Status)mew_fail(INST, "fmi2SetReal: null argument");
    return (fmi2Status)mew_set_real(INST, vr, nvr, value);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    GUARD(ST_INSTANTIATED | ST_INIT | ST_STEP, "fmi2SetInteger");
    (void)value;
    return (fmi2Status)mew_set_refused(INST, "Integer", vr, nvr);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    GUARD(ST_INSTANTIATED | ST_INIT | ST_STEP, "fmi2SetBoolean");
    (void)value;
    return (fmi2Status)mew_set_refused(INST, "Boolean", vr, nvr);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    GUARD(ST_INSTANTIATED | ST_INIT | ST_STEP, "fmi2SetString");
    (void)value;
    return (fmi2Status)mew_set_refused(INST, "String", vr, nvr);
}

/* ---- FMU state */
#define M_STATE (ST_INSTANTIATED | ST_INIT | ST_STEP | ST_TERMINATED)
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    GUARD(M_STATE, "fmi2GetFMUstate");
    if (!FMUstate) return (fmi2Status)mew_fail(INST, "fmi2GetFMUstate: null argument");
    mew_snapshot_t *s = (mew_snapshot_t *)(*FMUstate ? *FMUstate : calloc(1, sizeof(mew_snapshot_t)));
    if (!s) return (fmi2Status)mew_fail(INST, "fmi2GetFMUstate: out of memory");
    mew_snapshot(INST, s);
    *FMUstate = s;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    GUARD(M_STATE, "fmi2SetFMUstate");
    if (!FMUstate) return (fmi2Status)mew_fail(INST, "fmi2SetFMUstate: null state");
    return (fmi2Status)mew_restore(INST, (const mew_snapshot_t *)FMUstate);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    GUARD(M_ALL, "fmi2FreeFMUstate");
    if (FMUstate) { free(*FMUstate); *FMUstate = NULL; }
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    GUARD(M_ALL, "fmi2SerializedFMUstateSize");
    (void)FMUstate;
    if (!size) return (fmi2Status)mew_fail(INST, "fmi2SerializedFMUstateSize: null argument");
    *size = sizeof(mew_snapshot_t);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    GUARD(M_ALL, "fmi2SerializeFMUstate");
    if (!FMUstate || !serializedState || size < sizeof(mew_snapshot_t))
        return (fmi2Status)mew_fail(INST, "fmi2SerializeFMUstate: null state or buffer too small");
    memcpy(serializedState, FMUstate, sizeof(mew_snapshot_t));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    GUARD(M_ALL, "fmi2DeSerializeFMUstate");
    mew_snapshot_t tmp;
    if (!serializedState || !FMUstate || size != sizeof(mew_snapshot_t))
        return (fmi2Status)mew_fail(INST, "fmi2DeSerializeFMUstate: wrong size or null argument");
    memcpy(&tmp, serializedState, sizeof tmp);
    if (tmp.magic != MEW_SNAPSHOT_MAGIC || strncmp(tmp.token, MEW_TOKEN, sizeof tmp.token) != 0)
        return (fmi2Status)mew_fail(INST, "fmi2DeSerializeFMUstate: not a state of this FMU build");
    mew_snapshot_t *s = (mew_snapshot_t *)(*FMUstate ? *FMUstate : malloc(sizeof(mew_snapshot_t)));
    if (!s) return (fmi2Status)mew_fail(INST, "fmi2DeSerializeFMUstate: out of memory");
    *s = tmp;
    *FMUstate = s;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    GUARD(M_ALL, "fmi2GetDirectionalDerivative");
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    return (fmi2Status)mew_fail(INST, "fmi2GetDirectionalDerivative: not provided (providesDirectionalDerivative=false)");
}

/* ---- co-simulation */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    GUARD(M_ALL, "fmi2SetRealInputDerivatives");
    (void)vr; (void)nvr; (void)order; (void)value;
    return (fmi2Status)mew_fail(INST, "fmi2SetRealInputDerivatives: inputs are held constant over a step "
                                      "(canInterpolateInputs=false)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    GUARD(M_ALL, "fmi2GetRealOutputDerivatives");
    (void)vr; (void)nvr; (void)order; (void)value;
    return (fmi2Status)mew_fail(INST, "fmi2GetRealOutputDerivatives: not provided (maxOutputDerivativeOrder=0)");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    GUARD(ST_STEP, "fmi2DoStep");
    (void)noSetFMUStatePriorToCurrentPoint;
    return (fmi2Status)mew_do_step(INST, currentCommunicationPoint, communicationStepSize);
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    GUARD(M_ALL, "fmi2CancelStep");
    return (fmi2Status)mew_fail(INST, "fmi2CancelStep: steps are synchronous (canRunAsynchronuously=false)");
}

#define M_STATUS (ST_STEP | ST_TERMINATED)
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    GUARD(M_STATUS, "fmi2GetStatus");
    (void)s; (void)value;
    return fmi2Discard; /* no asynchronous step: no pending status */
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    GUARD(M_STATUS, "fmi2GetRealStatus");
    if (s != fmi2LastSuccessfulTime || !value) return fmi2Discard;
    *value = INST->d.t_last_ok;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    GUARD(M_STATUS, "fmi2GetIntegerStatus");
    (void)s; (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    GUARD(M_STATUS, "fmi2GetBooleanStatus");
    if (s != fmi2Terminated || !value) return fmi2Discard;
    *value = fmi2False; /* the wheel never asks the master to stop */
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    GUARD(M_STATUS, "fmi2GetStringStatus");
    (void)s; (void)value;
    return fmi2Discard;
}
