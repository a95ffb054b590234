/* FMI 3.0 glue (co-simulation and Model Exchange), the same for every
 * wingflap model: the FMI 2.0 glue's twin (fmi2_glue.c) on the same model
 * hooks (fmu_model.h) and the same core (wf_core.c), so that one model file
 * gives every FMI flavour (wingflap.build_fmi3 builds with this file in place
 * of fmi2_glue.c; build_native leaves it out).
 *
 * What FMI 3.0 adds over the FMI 2.0 glue:
 *   - the independent variable `time` (value reference WF_NVARS);
 *   - for a model that interpolates its inputs, the input derivatives as
 *     variables der(<input>) (causality input, derivative = the input's value
 *     reference; value references WF_NVARS + 1 + j for input j): FMI 3.0 has
 *     no fmi2SetRealInputDerivatives, an importer sets them with
 *     fmi3SetFloat64 (FMI 3.0, 2.4.7.4: `derivative` "may be used to signal
 *     that an input ... is the derivative of another input");
 *   - the event indicators as variables event_indicator[k] (FMI 3.0 lists
 *     them in ModelStructure by value reference), after the input derivatives;
 *   - the FMI 3.0 state machine: Instantiated, Initialization Mode, Step Mode
 *     (CS, no event mode), Event Mode and Continuous-Time Mode (ME),
 *     Terminated, error.
 * Real variables are Float64, Integer variables Int32 (fmi2Integer's range).
 * Co-simulation steps are wf_do_step and Model Exchange evaluations
 * wf_derivatives, wf_event_indicators and wf_event_update, as in FMI 2.0: the
 * same results, bit for bit.
 *
 * Every failure returns fmi3Error, logs why (errors always, whatever
 * fmi3SetDebugLogging says) and puts the instance in its error state, from
 * which fmi3Reset, fmi3SetFMUState and fmi3FreeInstance recover or release it. */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "wf_core.h"
#include "wf_derivative.h"

#define MSG_LEN 1024

/* FMI 3.0-only variables after the declared ones: time, der(<input>), event indicators */
#define VR_TIME ((fmi3ValueReference)WF_NVARS)
#define N_INPUT_DERS (WF_CAN_INTERPOLATE_INPUTS ? WF_NINPUTS : 0)
#define VR_INPUT_DER0 (VR_TIME + 1u)
#define VR_Z0 (VR_INPUT_DER0 + (fmi3ValueReference)N_INPUT_DERS)
#define N_Z_VARS (WF_MODEL_EXCHANGE ? WF_NEVENT_INDICATORS : 0)
#define N_VR_FMI3 (WF_NVARS + 1 + N_INPUT_DERS + N_Z_VARS)

/* The declaration (variables.h) and the model (model.h) must agree. */
#if MODEL_NCS > MODEL_NX
#error "MODEL_NCS continuous states must fit in the model's state x (MODEL_NX)"
#endif
#if WF_MODEL_EXCHANGE && (MODEL_NCS != WF_NSTATES || MODEL_NZ != WF_NEVENT_INDICATORS)
#error "the declaration's states (derivative_of) or event_indicators differ from model.h's MODEL_NCS, MODEL_NZ"
#endif

/* Machine states: fmi2_glue.c's values (the meanings are the same), so that a
 * serialised core means the same to both glues. */
typedef enum {
    ST_INSTANTIATED = 1 << 0,
    ST_INIT = 1 << 1,
    ST_STEP = 1 << 2,
    ST_TERMINATED = 1 << 3,
    ST_ERROR = 1 << 4,
    ST_EVENT = 1 << 5,
    ST_CONT = 1 << 6
} fsm_state_t;

enum { LOG_ERROR, LOG_WARNING, LOG_CALLS, LOG_EVENTS, N_LOG_CATEGORIES };
static const char *LOG_CATEGORY_NAMES[N_LOG_CATEGORIES] = {
    "logStatusError", "logStatusWarning", "logCalls", "logEvents"};

typedef struct {
    uint32_t magic;
    wf_core_t core;             /* core.interface: the instance's it was taken from */
} fmu_state_t;

#define STATE_MAGIC 0x57463353u   /* "WF3S" */

typedef struct {
    wf_core_t core;
    model_t model;
    int prepared;               /* model holds the design for core.values */
    int type;                   /* WF_INTERFACE_CS or WF_INTERFACE_ME, fixed at instantiation */
    const char *fname;          /* FMI function being run (prefix of event messages) */
    char *name;
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback logger;
    int log_on[N_LOG_CATEGORIES];
} instance_t;

/* ------------------------------------------------------------- logging */

static void vlog_msg(instance_t *inst, fmi3Status status, int cat, const char *fmt, va_list ap)
{
    char buf[MSG_LEN];
    if (!inst || !inst->logger) return;
    if (cat != LOG_ERROR && !inst->log_on[cat]) return;
    /* FMI 3.0's logMessage takes the finished text (not printf-like): no
     * escaping of '%' as in the FMI 2.0 glue. */
    vsnprintf(buf, sizeof buf, fmt, ap);
    inst->logger(inst->env, status, LOG_CATEGORY_NAMES[cat], buf);
}

static void log_calls(instance_t *inst, const char *fmt, ...)
{
    va_list ap;
    if (!inst->log_on[LOG_CALLS]) return;
    va_start(ap, fmt);
    vlog_msg(inst, fmi3OK, LOG_CALLS, fmt, ap);
    va_end(ap);
}

static void log_event(instance_t *inst, const char *fmt, ...)
{
    va_list ap;
    if (!inst->log_on[LOG_EVENTS]) return;
    va_start(ap, fmt);
    vlog_msg(inst, fmi3OK, LOG_EVENTS, fmt, ap);
    va_end(ap);
}

/* Log an error, enter the error state, return fmi3Error. */
static fmi3Status fail(instance_t *inst, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vlog_msg(inst, fmi3Error, LOG_ERROR, fmt, ap);
    va_end(ap);
    inst->core.state = ST_ERROR;
    return fmi3Error;
}

static const char *state_name(int s)
{
    switch (s) {
    case ST_INSTANTIATED: return "Instantiated";
    case ST_INIT: return "InitializationMode";
    case ST_STEP: return "StepMode";
    case ST_EVENT: return "EventMode";
    case ST_CONT: return "ContinuousTimeMode";
    case ST_TERMINATED: return "Terminated";
    case ST_ERROR: return "Error";
    default: return "Unknown";
    }
}

/* Common prologue: non-null instance, call allowed in the current state. */
#define BEGIN(fname, allowed)                                                       \
    instance_t *inst = (instance_t *)instance;                                      \
    if (!inst) return fmi3Error;                                                    \
    if (inst->log_on[LOG_CALLS]) log_calls(inst, "%s", fname);                      \
    if (!(inst->core.state & (allowed)))                                            \
        return fail(inst, "%s: illegal call in state %s", fname, state_name(inst->core.state))

#define ALL_STATES (ST_INSTANTIATED | ST_INIT | ST_STEP | ST_EVENT | ST_CONT | ST_TERMINATED | ST_ERROR)
#define GETTABLE (ST_INIT | ST_STEP | ST_EVENT | ST_CONT | ST_TERMINATED | ST_ERROR)
#define SETTABLE (ST_INSTANTIATED | ST_INIT | ST_STEP | ST_EVENT | ST_CONT)
#define DESIGNED (ST_STEP | ST_EVENT | ST_CONT | ST_TERMINATED)   /* states that hold a design */
#define ME_EVALUATE (ST_INIT | ST_EVENT | ST_CONT | ST_TERMINATED | ST_ERROR)

/* ------------------------------------------------------------- helpers */

static const char *interface_name(int type)
{
    return type == WF_INTERFACE_ME ? "Model Exchange" : "co-simulation";
}

static void set_start_values(instance_t *inst)
{
    wf_set_start_values(&inst->core);
    inst->core.interface = inst->type;
    inst->core.state = ST_INSTANTIATED;
    inst->core.last_step_status = fmi3OK;
    inst->prepared = 0;
}

static void event_to_log(void *ctx, const char *text)
{
    instance_t *inst = (instance_t *)ctx;
    log_event(inst, "%s: %s", inst->fname ? inst->fname : "?", text);
}

/* The environment a model hook reports through: msg for errors, the event log. */
static wf_env_t env_of(instance_t *inst, const char *fname, char *msg)
{
    wf_env_t env;
    env.msg = msg;
    env.len = MSG_LEN;
    env.event = inst->log_on[LOG_EVENTS] ? event_to_log : NULL;
    env.ctx = inst;
    inst->fname = fname;
    msg[0] = 0;
    return env;
}

/* Check the parameters in values and build the model's design into *m. */
static int build(instance_t *inst, const char *fname, const double *values, model_t *m)
{
    char msg[MSG_LEN];
    wf_env_t env = env_of(inst, fname, msg);
    if (wf_build(values, m, &env) != 0) {
        fail(inst, "%s: %s", fname, msg);
        return -1;
    }
    return 0;
}

/* In initialization mode the outputs are those of the initial state with the
 * current parameters and inputs. */
static int refresh_initial(instance_t *inst, const char *fname)
{
    if (inst->prepared) return 0;
    if (build(inst, fname, inst->core.values, &inst->model) != 0) return -1;
    model_initial_state(&inst->model, inst->core.values, inst->core.x);
    inst->prepared = 1;
    return 0;
}

/* The name of any value reference of this FMU (declared or FMI 3.0-only). */
static const char *vr_name(fmi3ValueReference vr, char *buf, size_t len)
{
    if (vr < (fmi3ValueReference)WF_NVARS) return WF_VARIABLES[vr].name;
    if (vr == VR_TIME) return "time";
    if (vr >= VR_Z0) snprintf(buf, len, "event_indicator[%u]", (unsigned)(vr - VR_Z0 + 1));
    else snprintf(buf, len, "der(%s)", WF_VARIABLES[WF_INPUT_VRS[vr - VR_INPUT_DER0]].name);
    return buf;
}

/* Is vr a variable of this FMU of FMI type `type` (WF_REAL: Float64,
 * WF_INTEGER: Int32)?  Logs and fails when not. */
static int check_vr(instance_t *inst, const char *fname, fmi3ValueReference vr, int type)
{
    static const char *TYPE_NAMES[] = {"Float64", "Int32"};
    char buf[80];
    int vtype;
    if (vr >= (fmi3ValueReference)N_VR_FMI3) {
        fail(inst, "%s: unknown value reference %u", fname, (unsigned)vr);
        return -1;
    }
    vtype = vr < (fmi3ValueReference)WF_NVARS ? WF_VARIABLES[vr].type : WF_REAL;
    if (vtype != type) {
        fail(inst, "%s: variable %s (value reference %u) is not of type %s (it is %s)", fname,
             vr_name(vr, buf, sizeof buf), (unsigned)vr, TYPE_NAMES[type], TYPE_NAMES[vtype]);
        return -1;
    }
    return 0;
}

/* The array arguments of a getter or setter: all our variables are scalars. */
static int check_arrays(instance_t *inst, const char *fname, const void *vr, size_t nvr,
                        const void *values, size_t nValues)
{
    if (nvr == 0) return 0;
    if (!vr || !values) {
        fail(inst, "%s: %s is NULL", fname, vr ? "values" : "valueReferences");
        return -1;
    }
    if (nValues != nvr) {
        fail(inst, "%s: nValues = %u but %u value references given (every variable is a scalar)",
             fname, (unsigned)nValues, (unsigned)nvr);
        return -1;
    }
    return 0;
}

/* A getter or setter of a type the model has no variable of. */
static fmi3Status no_such_type(instance_t *inst, const char *fname, const fmi3ValueReference vr[],
                               size_t nvr, const char *type)
{
    char buf[80];
    if (nvr == 0) return fmi3OK;
    if (!vr) return fail(inst, "%s: valueReferences is NULL", fname);
    if (vr[0] >= (fmi3ValueReference)N_VR_FMI3)
        return fail(inst, "%s: unknown value reference %u", fname, (unsigned)vr[0]);
    return fail(inst, "%s: variable %s (value reference %u) is not of type %s (the model has no %s variables)",
                fname, vr_name(vr[0], buf, sizeof buf), (unsigned)vr[0], type, type);
}

/* ----------------------------------------------------- inquiry, logging */

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[])
{
    BEGIN("fmi3SetDebugLogging", ALL_STATES);
    if (nCategories == 0) {
        for (int i = 0; i < N_LOG_CATEGORIES; i++) inst->log_on[i] = loggingOn ? 1 : 0;
        return fmi3OK;
    }
    if (!categories) return fail(inst, "fmi3SetDebugLogging: categories is NULL");
    for (size_t i = 0; i < nCategories; i++) {
        int found = -1;
        if (!categories[i]) return fail(inst, "fmi3SetDebugLogging: category %u is NULL", (unsigned)i);
        for (int j = 0; j < N_LOG_CATEGORIES; j++)
            if (strcmp(categories[i], LOG_CATEGORY_NAMES[j]) == 0) found = j;
        if (found < 0) return fail(inst, "fmi3SetDebugLogging: unknown log category '%s'", categories[i]);
        inst->log_on[found] = loggingOn ? 1 : 0;
    }
    return fmi3OK;
}

/* ------------------------------------------------------------ lifecycle */

static instance_t *instantiate(const char *fname, fmi3String instanceName, fmi3String token,
                               fmi3Boolean loggingOn, fmi3InstanceEnvironment env,
                               fmi3LogMessageCallback logger, int me)
{
    instance_t tmp, *inst;
    size_t n;
    /* A stack instance to log through until the real one exists (no
     * logMessage: FMI 3.0 allows it, nothing can be told). */
    memset(&tmp, 0, sizeof tmp);
    tmp.logger = logger;
    tmp.env = env;
    if (!instanceName || !instanceName[0]) {
        fail(&tmp, "%s: instanceName is missing or empty", fname);
        return NULL;
    }
    if (!token || strcmp(token, WF_GUID) != 0) {
        fail(&tmp, "%s: wrong instantiationToken '%s', expected '%s'", fname, token ? token : "(null)", WF_GUID);
        return NULL;
    }
    if (me && !WF_MODEL_EXCHANGE) {
        fail(&tmp, "%s: %s provides co-simulation only (no Model Exchange)", fname, WF_MODEL_IDENTIFIER);
        return NULL;
    }
    inst = (instance_t *)calloc(1, sizeof(instance_t));
    if (!inst) {
        fail(&tmp, "%s: out of memory (instance of %u bytes)", fname, (unsigned)sizeof(instance_t));
        return NULL;
    }
    n = strlen(instanceName) + 1;
    inst->name = (char *)malloc(n);
    if (!inst->name) {
        fail(&tmp, "%s: out of memory (instance name)", fname);
        free(inst);
        return NULL;
    }
    memcpy(inst->name, instanceName, n);
    inst->logger = logger;
    inst->env = env;
    inst->type = me ? WF_INTERFACE_ME : WF_INTERFACE_CS;
    for (int i = 0; i < N_LOG_CATEGORIES; i++) inst->log_on[i] = loggingOn ? 1 : 0;
    set_start_values(inst);
    log_calls(inst, "%s", fname);
    return inst;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible,
                                         fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
                                         fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate)
{
    /* Never returns early, never calls intermediateUpdate (both declared false). */
    (void)resourcePath; (void)visible; (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables; (void)nRequiredIntermediateVariables; (void)intermediateUpdate;
    if (eventModeUsed) {
        instance_t tmp;
        memset(&tmp, 0, sizeof tmp);
        tmp.logger = logMessage;
        tmp.env = instanceEnvironment;
        fail(&tmp, "fmi3InstantiateCoSimulation: eventModeUsed = true, but %s has no event mode "
             "(hasEventMode = false)", WF_MODEL_IDENTIFIER);
        return NULL;
    }
    return instantiate("fmi3InstantiateCoSimulation", instanceName, instantiationToken, loggingOn,
                       instanceEnvironment, logMessage, 0);
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage)
{
    (void)resourcePath; (void)visible;
    return instantiate("fmi3InstantiateModelExchange", instanceName, instantiationToken, loggingOn,
                       instanceEnvironment, logMessage, 1);
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible,
                                               fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage,
                                               fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption)
{
    instance_t tmp;
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    memset(&tmp, 0, sizeof tmp);
    tmp.logger = logMessage;
    tmp.env = instanceEnvironment;
    fail(&tmp, "fmi3InstantiateScheduledExecution: %s does not provide Scheduled Execution", WF_MODEL_IDENTIFIER);
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance)
{
    instance_t *inst = (instance_t *)instance;
    if (!inst) return;
    log_calls(inst, "fmi3FreeInstance");
    free(inst->name);
    free(inst);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    BEGIN("fmi3EnterInitializationMode", ST_INSTANTIATED);
    (void)toleranceDefined;
    (void)tolerance;       /* exact discretisation, closed-form derivatives: no tolerance to honour */
    if (!isfinite(startTime))
        return fail(inst, "fmi3EnterInitializationMode: startTime = %g is not finite", startTime);
    if (stopTimeDefined) {
        if (!isfinite(stopTime))
            return fail(inst, "fmi3EnterInitializationMode: stopTime = %g is not finite", stopTime);
        if (stopTime < startTime)
            return fail(inst, "fmi3EnterInitializationMode: stopTime = %.17g is before startTime = %.17g",
                        stopTime, startTime);
    }
    inst->core.start_time = startTime;
    inst->core.time = startTime;
    inst->core.stop_defined = stopTimeDefined ? 1 : 0;
    inst->core.stop_time = stopTimeDefined ? stopTime : 0.0;
    inst->core.state = ST_INIT;
    inst->prepared = 0;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    BEGIN("fmi3ExitInitializationMode", ST_INIT);
    inst->prepared = 0;
    if (refresh_initial(inst, "fmi3ExitInitializationMode") != 0) return fmi3Error;
    inst->core.time = inst->core.start_time;
    /* co-simulation without event mode goes straight to Step Mode; Model
     * Exchange to Event Mode (the initial event iteration) */
    inst->core.state = inst->type == WF_INTERFACE_ME ? ST_EVENT : ST_STEP;
    return fmi3OK;
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance)
{
    BEGIN("fmi3EnterEventMode", ST_CONT | ST_STEP);
    if (inst->type != WF_INTERFACE_ME)
        return fail(inst, "fmi3EnterEventMode: %s has no event mode in co-simulation (hasEventMode = false)",
                    WF_MODEL_IDENTIFIER);
    inst->core.state = ST_EVENT;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance)
{
    BEGIN("fmi3Terminate", ST_STEP | ST_EVENT | ST_CONT);
    inst->core.state = ST_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance)
{
    BEGIN("fmi3Reset", ALL_STATES);
    set_start_values(inst);
    return fmi3OK;
}

/* ------------------------------------------------------------ getters */

/* A value the model computes (output, calculated parameter, local: state,
 * derivative, event indicator) needs a design: in Initialization Mode that of
 * the values set so far, with the initial state. */
static int designed(instance_t *inst, const char *fname, const char *what, const char *name)
{
    if (inst->core.state == ST_INIT && refresh_initial(inst, fname) != 0) return -1;
    if (!inst->prepared) {
        fail(inst, "%s: %s %s is not available (no valid parameter set)", fname, what, name);
        return -1;
    }
    return 0;
}

/* A local variable: a continuous state, a state derivative (declared, Model
 * Exchange models; readable in both interfaces, x is the same state) or an
 * event indicator (FMI 3.0's variables). */
static int get_local(instance_t *inst, const char *fname, fmi3ValueReference vr, double *out)
{
    char buf[80];
    const char *name = vr_name(vr, buf, sizeof buf);
    if (designed(inst, fname, "local variable", name) != 0) return -1;
#if WF_MODEL_EXCHANGE
    {
        char msg[MSG_LEN];
        wf_env_t env = env_of(inst, fname, msg);
        if (vr >= VR_Z0) {
            double z[MODEL_NZ_ALLOC];
            if (wf_event_indicators(&inst->core, &inst->model, z, &env) != 0) {
                fail(inst, "%s: %s: %s", fname, name, msg);
                return -1;
            }
            *out = z[vr - VR_Z0];
            return 0;
        }
        if (WF_VARIABLES[vr].derivative >= 0) {
            double dx[MODEL_NCS_ALLOC];
            if (wf_derivatives(&inst->core, &inst->model, dx, &env) != 0) {
                fail(inst, "%s: %s: %s", fname, name, msg);
                return -1;
            }
            *out = dx[WF_VARIABLES[vr].derivative];
            return 0;
        }
        if (WF_VARIABLES[vr].state >= 0) {
            *out = inst->core.x[WF_VARIABLES[vr].state];
            return 0;
        }
    }
#endif
    *out = 0.0;          /* a local the model does not compute (none is declared) */
    return 0;
}

/* One Float64 value: declared variables as in FMI 2.0, then time, the input
 * derivatives and the event indicators. */
static int get_real(instance_t *inst, const char *fname, fmi3ValueReference vr, double *out)
{
    const wf_variable_t *var;
    if (vr == VR_TIME) {
        *out = inst->core.time;
        return 0;
    }
    if (vr >= VR_Z0) return get_local(inst, fname, vr, out);
    if (vr >= VR_INPUT_DER0) {
        *out = inst->core.wd[vr - VR_INPUT_DER0];
        return 0;
    }
    var = &WF_VARIABLES[vr];
    if (var->causality == WF_OUTPUT || var->causality == WF_CALCULATED_PARAMETER) {
        double y;
        if (designed(inst, fname, var->causality == WF_OUTPUT ? "output" : "calculated parameter",
                     var->name) != 0)
            return -1;
        y = model_get(&inst->model, inst->core.values, inst->core.x, inst->core.time, (int)vr);
        if (!isfinite(y)) {
            char ys[40];
            wf_format_real(y, ys, sizeof ys);
            fail(inst, "%s: %s = %s is not finite (overflow: the inputs or state are too large)",
                 fname, var->name, ys);
            return -1;
        }
        *out = y;
        return 0;
    }
    if (var->causality != WF_PARAMETER && var->causality != WF_INPUT) return get_local(inst, fname, vr, out);
    *out = inst->core.values[vr];
    return 0;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues)
{
    const char *fn = "fmi3GetFloat64";
    BEGIN("fmi3GetFloat64", GETTABLE);
    if (check_arrays(inst, fn, valueReferences, nValueReferences, values, nValues) != 0) return fmi3Error;
    for (size_t i = 0; i < nValueReferences; i++) {
        if (check_vr(inst, fn, valueReferences[i], WF_REAL) != 0) return fmi3Error;
        if (get_real(inst, fn, valueReferences[i], &values[i]) != 0) return fmi3Error;
    }
    return fmi3OK;
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, fmi3Int32 values[], size_t nValues)
{
    const char *fn = "fmi3GetInt32";
    BEGIN("fmi3GetInt32", GETTABLE);
    if (check_arrays(inst, fn, valueReferences, nValueReferences, values, nValues) != 0) return fmi3Error;
    for (size_t i = 0; i < nValueReferences; i++) {
        if (check_vr(inst, fn, valueReferences[i], WF_INTEGER) != 0) return fmi3Error;
        values[i] = (fmi3Int32)inst->core.values[valueReferences[i]];
    }
    return fmi3OK;
}

/* The getters of types the models have no variables of. */
#define NO_GETTER(NAME, CTYPE, TYPE)                                                          \
    fmi3Status NAME(fmi3Instance instance, const fmi3ValueReference valueReferences[],        \
                    size_t nValueReferences, CTYPE values[], size_t nValues)                  \
    {                                                                                         \
        BEGIN(#NAME, GETTABLE);                                                               \
        (void)values; (void)nValues;                                                          \
        return no_such_type(inst, #NAME, valueReferences, nValueReferences, TYPE);            \
    }

NO_GETTER(fmi3GetFloat32, fmi3Float32, "Float32")
NO_GETTER(fmi3GetInt8, fmi3Int8, "Int8")
NO_GETTER(fmi3GetUInt8, fmi3UInt8, "UInt8")
NO_GETTER(fmi3GetInt16, fmi3Int16, "Int16")
NO_GETTER(fmi3GetUInt16, fmi3UInt16, "UInt16")
NO_GETTER(fmi3GetUInt32, fmi3UInt32, "UInt32")
NO_GETTER(fmi3GetInt64, fmi3Int64, "Int64")
NO_GETTER(fmi3GetUInt64, fmi3UInt64, "UInt64")
NO_GETTER(fmi3GetBoolean, fmi3Boolean, "Boolean")
NO_GETTER(fmi3GetString, fmi3String, "String")

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, size_t valueSizes[], fmi3Binary values[], size_t nValues)
{
    BEGIN("fmi3GetBinary", GETTABLE);
    (void)valueSizes; (void)values; (void)nValues;
    return no_such_type(inst, "fmi3GetBinary", valueReferences, nValueReferences, "Binary");
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, fmi3Clock values[])
{
    BEGIN("fmi3GetClock", GETTABLE);
    (void)values;
    return no_such_type(inst, "fmi3GetClock", valueReferences, nValueReferences, "Clock");
}

/* ------------------------------------------------------------ setters */

/* May variable vr be set in the current state? */
static int check_settable(instance_t *inst, const char *fname, fmi3ValueReference vr)
{
    const wf_variable_t *var;
    const int s = inst->core.state;
    if (vr == VR_TIME) {
        fail(inst, "%s: time is the independent variable: it is set by fmi3EnterInitializationMode "
             "and fmi3SetTime, not by a setter", fname);
        return -1;
    }
    if (vr >= VR_Z0) {
        char buf[80];
        fail(inst, "%s: %s is a local variable and cannot be set", fname, vr_name(vr, buf, sizeof buf));
        return -1;
    }
    if (vr >= VR_INPUT_DER0) return 0;                 /* an input derivative: as an input */
    var = &WF_VARIABLES[vr];
    if (var->causality != WF_PARAMETER && var->causality != WF_INPUT) {
        fail(inst, "%s: %s is %s and cannot be set%s", fname, var->name,
             var->causality == WF_OUTPUT ? "an output" : var->causality == WF_CALCULATED_PARAMETER
             ? "a calculated parameter" : "a local variable",
             var->state >= 0 ? " (an importer sets the continuous states with fmi3SetContinuousStates)" : "");
        return -1;
    }
    if (var->causality == WF_PARAMETER) {
        if (var->variability == WF_FIXED && !(s & (ST_INSTANTIATED | ST_INIT))) {
            fail(inst, "%s: fixed parameter %s cannot be set after initialization", fname, var->name);
            return -1;
        }
        if (s == ST_CONT) {
            fail(inst, "%s: tunable parameter %s cannot be set in Continuous-Time Mode "
                 "(only in Event Mode)", fname, var->name);
            return -1;
        }
    }
    return 0;
}

/* Set a tunable parameter after initialisation: redesign first, so that a
 * refused value never touches the instance.  The same value again changes nothing. */
static fmi3Status set_tunable(instance_t *inst, const char *fname, fmi3ValueReference vr, double x)
{
    double values[WF_NVARS];
    model_t m;
    if (inst->core.values[vr] == x) return fmi3OK;
    memcpy(values, inst->core.values, sizeof values);
    values[vr] = x;
    if (build(inst, fname, values, &m) != 0) return fmi3Error;
    inst->core.values[vr] = x;
    inst->model = m;
    log_event(inst, "%s: %s changed at t = %.17g; design redone, step cache cleared", fname,
              WF_VARIABLES[vr].name, inst->core.time);
    return fmi3OK;
}

/* Store one checked value of a parameter, input or input derivative. */
static fmi3Status set_value(instance_t *inst, const char *fname, fmi3ValueReference vr, double x)
{
    const wf_variable_t *var;
    if (vr >= VR_INPUT_DER0) {
        inst->core.wd[vr - VR_INPUT_DER0] = x;
        return fmi3OK;
    }
    var = &WF_VARIABLES[vr];
    if (var->causality == WF_PARAMETER && (inst->core.state & (ST_STEP | ST_EVENT)))
        return set_tunable(inst, fname, vr, x);
    inst->core.values[vr] = x;
    if (var->causality == WF_PARAMETER) inst->prepared = 0;
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues)
{
    const char *fn = "fmi3SetFloat64";
    BEGIN("fmi3SetFloat64", SETTABLE);
    if (check_arrays(inst, fn, valueReferences, nValueReferences, values, nValues) != 0) return fmi3Error;
    for (size_t i = 0; i < nValueReferences; i++) {
        const fmi3ValueReference vr = valueReferences[i];
        if (check_vr(inst, fn, vr, WF_REAL) != 0) return fmi3Error;
        if (check_settable(inst, fn, vr) != 0) return fmi3Error;
        if (!isfinite(values[i])) {
            char xs[40], buf[80];
            wf_format_real(values[i], xs, sizeof xs);
            return fail(inst, "%s: %s %s = %s is not finite", fn,
                        vr >= VR_INPUT_DER0 ? "input derivative"
                        : WF_VARIABLES[vr].causality == WF_INPUT ? "input" : "parameter",
                        vr_name(vr, buf, sizeof buf), xs);
        }
        if (set_value(inst, fn, vr, values[i]) != fmi3OK) return fmi3Error;
    }
    return fmi3OK;
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, const fmi3Int32 values[], size_t nValues)
{
    const char *fn = "fmi3SetInt32";
    BEGIN("fmi3SetInt32", SETTABLE);
    if (check_arrays(inst, fn, valueReferences, nValueReferences, values, nValues) != 0) return fmi3Error;
    for (size_t i = 0; i < nValueReferences; i++) {
        if (check_vr(inst, fn, valueReferences[i], WF_INTEGER) != 0) return fmi3Error;
        if (check_settable(inst, fn, valueReferences[i]) != 0) return fmi3Error;
        if (set_value(inst, fn, valueReferences[i], (double)values[i]) != fmi3OK) return fmi3Error;
    }
    return fmi3OK;
}

#define NO_SETTER(NAME, CTYPE, TYPE)                                                          \
    fmi3Status NAME(fmi3Instance instance, const fmi3ValueReference valueReferences[],        \
                    size_t nValueReferences, const CTYPE values[], size_t nValues)            \
    {                                                                                         \
        BEGIN(#NAME, SETTABLE);                                                               \
        (void)values; (void)nValues;                                                          \
        return no_such_type(inst, #NAME, valueReferences, nValueReferences, TYPE);            \
    }

NO_SETTER(fmi3SetFloat32, fmi3Float32, "Float32")
NO_SETTER(fmi3SetInt8, fmi3Int8, "Int8")
NO_SETTER(fmi3SetUInt8, fmi3UInt8, "UInt8")
NO_SETTER(fmi3SetInt16, fmi3Int16, "Int16")
NO_SETTER(fmi3SetUInt16, fmi3UInt16, "UInt16")
NO_SETTER(fmi3SetUInt32, fmi3UInt32, "UInt32")
NO_SETTER(fmi3SetInt64, fmi3Int64, "Int64")
NO_SETTER(fmi3SetUInt64, fmi3UInt64, "UInt64")
NO_SETTER(fmi3SetBoolean, fmi3Boolean, "Boolean")
NO_SETTER(fmi3SetString, fmi3String, "String")

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, const size_t valueSizes[], const fmi3Binary values[],
                         size_t nValues)
{
    BEGIN("fmi3SetBinary", SETTABLE);
    (void)valueSizes; (void)values; (void)nValues;
    return no_such_type(inst, "fmi3SetBinary", valueReferences, nValueReferences, "Binary");
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, const fmi3Clock values[])
{
    BEGIN("fmi3SetClock", SETTABLE);
    (void)values;
    return no_such_type(inst, "fmi3SetClock", valueReferences, nValueReferences, "Clock");
}

/* ------------------------------------------------ variable dependencies */

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t *nDependencies)
{
    BEGIN("fmi3GetNumberOfVariableDependencies", ALL_STATES);
    (void)valueReference; (void)nDependencies;
    return fail(inst, "fmi3GetNumberOfVariableDependencies: not provided (providesPerElementDependencies = "
                "false; modelDescription.xml's ModelStructure lists the dependencies)");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[], size_t nDependencies)
{
    BEGIN("fmi3GetVariableDependencies", ALL_STATES);
    (void)dependent; (void)elementIndicesOfDependent; (void)independents;
    (void)elementIndicesOfIndependents; (void)dependencyKinds; (void)nDependencies;
    return fail(inst, "fmi3GetVariableDependencies: not provided (providesPerElementDependencies = false)");
}

/* ------------------------------------------------------------ FMU state */

#define FMUSTATE_STATES (ST_INSTANTIATED | ST_INIT | ST_STEP | ST_EVENT | ST_CONT | ST_TERMINATED)

/* Is s a machine state an instance of this interface can be in (and be saved in)? */
static int valid_machine_state(int type, int s)
{
    if (s == ST_INSTANTIATED || s == ST_INIT || s == ST_TERMINATED) return 1;
    return type == WF_INTERFACE_ME ? (s == ST_EVENT || s == ST_CONT) : s == ST_STEP;
}

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    fmu_state_t *s;
    BEGIN("fmi3GetFMUState", FMUSTATE_STATES);
    if (!FMUState) return fail(inst, "fmi3GetFMUState: FMUState is NULL");
    s = (fmu_state_t *)*FMUState;
    if (s && s->magic != STATE_MAGIC) return fail(inst, "fmi3GetFMUState: *FMUState is not a state of this FMU");
    if (!s) {
        s = (fmu_state_t *)calloc(1, sizeof(fmu_state_t));
        if (!s) return fail(inst, "fmi3GetFMUState: out of memory (%u bytes)", (unsigned)sizeof(fmu_state_t));
        s->magic = STATE_MAGIC;
    }
    s->core = inst->core;
    *FMUState = s;
    return fmi3OK;
}

/* Validate a core (from memory or a byte stream) and make it current. */
static fmi3Status restore_core(instance_t *inst, const char *fname, const wf_core_t *k)
{
    model_t m;
    int designed = 0;
    if (k->interface != inst->type)
        return fail(inst, "%s: the FMU state is of a %s instance, this instance is %s", fname,
                    interface_name(k->interface), interface_name(inst->type));
    if (!valid_machine_state(inst->type, k->state))
        return fail(inst, "%s: the FMU state holds an invalid machine state %d", fname, (int)k->state);
    if (k->state & DESIGNED) {
        if (build(inst, fname, k->values, &m) != 0) return fmi3Error;
        designed = 1;
    }
    inst->core = *k;
    inst->prepared = 0;
    if (designed) {
        inst->model = m;
        inst->prepared = 1;
    }
    return fmi3OK;
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState)
{
    const fmu_state_t *s = (const fmu_state_t *)FMUState;
    BEGIN("fmi3SetFMUState", FMUSTATE_STATES | ST_ERROR);
    if (!s) return fail(inst, "fmi3SetFMUState: FMUState is NULL");
    if (s->magic != STATE_MAGIC) return fail(inst, "fmi3SetFMUState: FMUState is not a state of this FMU");
    return restore_core(inst, "fmi3SetFMUState", &s->core);
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    fmu_state_t *s;
    BEGIN("fmi3FreeFMUState", ALL_STATES);
    if (!FMUState || !*FMUState) return fmi3OK;   /* freeing nothing is harmless */
    s = (fmu_state_t *)*FMUState;
    if (s->magic != STATE_MAGIC) return fail(inst, "fmi3FreeFMUState: FMUState is not a state of this FMU");
    s->magic = 0;
    free(s);
    *FMUState = NULL;
    return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size)
{
    BEGIN("fmi3SerializedFMUStateSize", ALL_STATES);
    if (!FMUState || ((fmu_state_t *)FMUState)->magic != STATE_MAGIC)
        return fail(inst, "fmi3SerializedFMUStateSize: FMUState is NULL or not a state of this FMU");
    if (!size) return fail(inst, "fmi3SerializedFMUStateSize: size is NULL");
    *size = WF_SER_SIZE;
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size)
{
    const fmu_state_t *s = (const fmu_state_t *)FMUState;
    BEGIN("fmi3SerializeFMUState", ALL_STATES);
    if (!s || s->magic != STATE_MAGIC)
        return fail(inst, "fmi3SerializeFMUState: FMUState is NULL or not a state of this FMU");
    if (!serializedState) return fail(inst, "fmi3SerializeFMUState: serializedState is NULL");
    if (size < WF_SER_SIZE)
        return fail(inst, "fmi3SerializeFMUState: buffer of %u bytes is too small (%u needed)",
                    (unsigned)size, (unsigned)WF_SER_SIZE);
    wf_serialize(&s->core, (unsigned char *)serializedState);
    return fmi3OK;
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState)
{
    const char *fn = "fmi3DeserializeFMUState";
    wf_core_t k;
    fmu_state_t *s;
    char msg[MSG_LEN];
    wf_env_t env;
    BEGIN("fmi3DeserializeFMUState", ALL_STATES);
    if (!serializedState) return fail(inst, "%s: serializedState is NULL", fn);
    if (!FMUState) return fail(inst, "%s: FMUState is NULL", fn);
    env = env_of(inst, fn, msg);
    if (wf_deserialize((const unsigned char *)serializedState, size, &k, &env) != 0)
        return fail(inst, "%s: %s", fn, msg);
    /* Even with a good checksum, trust nothing: check every field. */
    if (k.interface != WF_INTERFACE_ME && k.interface != WF_INTERFACE_CS)
        return fail(inst, "%s: invalid interface %d", fn, (int)k.interface);
    if (k.interface != inst->type)
        return fail(inst, "%s: the state is of a %s instance, this instance is %s", fn,
                    interface_name(k.interface), interface_name(inst->type));
    if (!valid_machine_state(inst->type, k.state))
        return fail(inst, "%s: invalid machine state %d", fn, (int)k.state);
    if (wf_check_finite(&k, &env) != 0) return fail(inst, "%s: %s", fn, msg);
    if ((k.state & DESIGNED) && wf_check_parameters(k.values, &env) != 0) return fail(inst, "%s: %s", fn, msg);
    s = (fmu_state_t *)*FMUState;
    if (s && s->magic != STATE_MAGIC) return fail(inst, "%s: *FMUState is not a state of this FMU", fn);
    if (!s) {
        s = (fmu_state_t *)calloc(1, sizeof(fmu_state_t));
        if (!s) return fail(inst, "%s: out of memory", fn);
        s->magic = STATE_MAGIC;
    }
    s->core = k;
    *FMUState = s;
    return fmi3OK;
}

/* ------------------------------------------------- partial derivatives */

static int me_ready(instance_t *inst, const char *fname);

/* FMI 3.0 section 2.2.11: unknowns = outputs and continuous-state
 * derivatives, knowns = inputs and continuous states (after initialisation;
 * in Initialization Mode the inputs only), in both interfaces, as FMI 2.0.
 * Every variable is a scalar: nSeed = nKnowns, nSensitivity = nUnknowns. */
fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                        size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns,
                                        const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[],
                                        size_t nSensitivity)
{
    const char *fn = "fmi3GetDirectionalDerivative";
    BEGIN("fmi3GetDirectionalDerivative", GETTABLE);
#if WF_DIRECTIONAL_DERIVATIVES
    {
        char msg[MSG_LEN], buf[80];
        wf_env_t env;
        if (nSeed != nKnowns || nSensitivity != nUnknowns)
            return fail(inst, "%s: nSeed = %u and nSensitivity = %u must equal nKnowns = %u and nUnknowns = %u "
                        "(every variable is a scalar)", fn, (unsigned)nSeed, (unsigned)nSensitivity,
                        (unsigned)nKnowns, (unsigned)nUnknowns);
        if ((nUnknowns && (!unknowns || !sensitivity)) || (nKnowns && (!knowns || !seed)))
            return fail(inst, "%s: %s is NULL", fn, nUnknowns && !unknowns ? "unknowns" :
                        nUnknowns && !sensitivity ? "sensitivity" : !knowns ? "knowns" : "seed");
        /* FMI 3.0's own variables: the input derivatives der(u) are inputs the
         * equations do not depend on (a zero column, passed on as such); time
         * and the event indicators are neither knowns nor unknowns */
        for (size_t i = 0; i < nUnknowns + nKnowns; i++) {
            fmi3ValueReference vr = i < nUnknowns ? unknowns[i] : knowns[i - nUnknowns];
            int input_der = vr >= VR_INPUT_DER0 && vr < VR_Z0;
            if (vr >= (fmi3ValueReference)WF_NVARS && vr < (fmi3ValueReference)N_VR_FMI3 &&
                !(input_der && i >= nUnknowns))
                return fail(inst, "%s: %s (value reference %u) is %s", fn, vr_name(vr, buf, sizeof buf),
                            (unsigned)vr, input_der ? "an input (the input derivative), not an unknown"
                                                    : "neither a known nor an unknown");
        }
        if (me_ready(inst, fn) != 0) return fmi3Error;
        env = env_of(inst, fn, msg);
        if (wf_directional_derivative(&inst->core, &inst->model, inst->core.state == ST_INIT, unknowns,
                                      nUnknowns, knowns, nKnowns, seed, VR_INPUT_DER0, VR_Z0, sensitivity, &env) != 0)
            return fail(inst, "%s: %s", fn, msg);
        return fmi3OK;
    }
#else
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed;
    (void)sensitivity; (void)nSensitivity;
    return fail(inst, "%s: %s does not provide directional derivatives (providesDirectionalDerivatives = false)",
                fn, WF_MODEL_IDENTIFIER);
#endif
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                    size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns,
                                    const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[],
                                    size_t nSensitivity)
{
    BEGIN("fmi3GetAdjointDerivative", ALL_STATES);
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed;
    (void)sensitivity; (void)nSensitivity;
    return fail(inst, "fmi3GetAdjointDerivative: not provided (providesAdjointDerivatives = false)");
}

/* ------------------------------------------- configuration mode, clocks */

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance)
{
    BEGIN("fmi3EnterConfigurationMode", ALL_STATES);
    return fail(inst, "fmi3EnterConfigurationMode: %s has no structural parameters", WF_MODEL_IDENTIFIER);
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance)
{
    BEGIN("fmi3ExitConfigurationMode", ALL_STATES);
    return fail(inst, "fmi3ExitConfigurationMode: not in Configuration Mode (%s has no structural parameters)",
                WF_MODEL_IDENTIFIER);
}

#define NO_CLOCKS(fname)                                                                       \
    if (nValueReferences == 0) return fmi3OK;                                                 \
    return fail(inst, "%s: %s has no clocks", fname, WF_MODEL_IDENTIFIER)

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[])
{
    BEGIN("fmi3GetIntervalDecimal", ALL_STATES);
    (void)valueReferences; (void)intervals; (void)qualifiers;
    NO_CLOCKS("fmi3GetIntervalDecimal");
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[])
{
    BEGIN("fmi3GetIntervalFraction", ALL_STATES);
    (void)valueReferences; (void)counters; (void)resolutions; (void)qualifiers;
    NO_CLOCKS("fmi3GetIntervalFraction");
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, fmi3Float64 shifts[])
{
    BEGIN("fmi3GetShiftDecimal", ALL_STATES);
    (void)valueReferences; (void)shifts;
    NO_CLOCKS("fmi3GetShiftDecimal");
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[])
{
    BEGIN("fmi3GetShiftFraction", ALL_STATES);
    (void)valueReferences; (void)counters; (void)resolutions;
    NO_CLOCKS("fmi3GetShiftFraction");
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, const fmi3Float64 intervals[])
{
    BEGIN("fmi3SetIntervalDecimal", ALL_STATES);
    (void)valueReferences; (void)intervals;
    NO_CLOCKS("fmi3SetIntervalDecimal");
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[])
{
    BEGIN("fmi3SetIntervalFraction", ALL_STATES);
    (void)valueReferences; (void)counters; (void)resolutions;
    NO_CLOCKS("fmi3SetIntervalFraction");
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, const fmi3Float64 shifts[])
{
    BEGIN("fmi3SetShiftDecimal", ALL_STATES);
    (void)valueReferences; (void)shifts;
    NO_CLOCKS("fmi3SetShiftDecimal");
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, const fmi3UInt64 counters[],
                                const fmi3UInt64 resolutions[])
{
    BEGIN("fmi3SetShiftFraction", ALL_STATES);
    (void)valueReferences; (void)counters; (void)resolutions;
    NO_CLOCKS("fmi3SetShiftFraction");
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance)
{
    BEGIN("fmi3EvaluateDiscreteStates", ALL_STATES);
    return fail(inst, "fmi3EvaluateDiscreteStates: not provided (providesEvaluateDiscreteStates = false)");
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime)
{
    BEGIN("fmi3ActivateModelPartition", ALL_STATES);
    (void)clockReference; (void)activationTime;
    return fail(inst, "fmi3ActivateModelPartition: %s does not provide Scheduled Execution", WF_MODEL_IDENTIFIER);
}

/* ------------------------------------------------------- Model Exchange */

/* Every ME function refuses a co-simulation instance. */
#define ME_ONLY(fname)                                                                        \
    if (inst->type != WF_INTERFACE_ME)                                                        \
        return fail(inst, "%s: not available in a co-simulation instance (a Model Exchange function)", fname)

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined, fmi3Float64 *nextEventTime)
{
    const char *fn = "fmi3UpdateDiscreteStates";
    BEGIN("fmi3UpdateDiscreteStates", ST_EVENT);
    ME_ONLY(fn);
    if (!discreteStatesNeedUpdate || !terminateSimulation || !nominalsOfContinuousStatesChanged ||
        !valuesOfContinuousStatesChanged || !nextEventTimeDefined || !nextEventTime)
        return fail(inst, "%s: an output argument is NULL", fn);
#if WF_MODEL_EXCHANGE
    {
        char msg[MSG_LEN];
        wf_env_t env = env_of(inst, fn, msg);
        wf_event_info_t ev;
        if (wf_event_update(&inst->core, &inst->model, &ev, &env) != 0) return fail(inst, "%s: %s", fn, msg);
        *discreteStatesNeedUpdate = ev.again ? true : false;
        *terminateSimulation = ev.terminate ? true : false;
        *nominalsOfContinuousStatesChanged = false;   /* nominals are 1 */
        *valuesOfContinuousStatesChanged = ev.states_changed ? true : false;
        *nextEventTimeDefined = ev.next_time_defined ? true : false;
        *nextEventTime = ev.next_time_defined ? ev.next_time : 0.0;
        if (ev.next_time_defined)
            log_event(inst, "%s: t = %.17g, next time event at %.17g", fn, inst->core.time, ev.next_time);
    }
#endif
    return fmi3OK;
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance)
{
    BEGIN("fmi3EnterContinuousTimeMode", ST_EVENT);
    ME_ONLY("fmi3EnterContinuousTimeMode");
    inst->core.state = ST_CONT;
    return fmi3OK;
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation)
{
    BEGIN("fmi3CompletedIntegratorStep", ST_CONT);
    ME_ONLY("fmi3CompletedIntegratorStep");
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!enterEventMode || !terminateSimulation)
        return fail(inst, "fmi3CompletedIntegratorStep: %s is NULL", enterEventMode ? "terminateSimulation"
                                                                                    : "enterEventMode");
    *enterEventMode = false;        /* no step events (needsCompletedIntegratorStep = false) */
    *terminateSimulation = false;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time)
{
    BEGIN("fmi3SetTime", ST_EVENT | ST_CONT);
    ME_ONLY("fmi3SetTime");
    if (!isfinite(time)) return fail(inst, "fmi3SetTime: time = %g is not finite", time);
    inst->core.time = time;
    return fmi3OK;
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates)
{
    BEGIN("fmi3SetContinuousStates", ST_CONT);
    ME_ONLY("fmi3SetContinuousStates");
    if (nContinuousStates != (size_t)MODEL_NCS)
        return fail(inst, "fmi3SetContinuousStates: nContinuousStates = %u, %s has %d",
                    (unsigned)nContinuousStates, WF_MODEL_IDENTIFIER, MODEL_NCS);
    if (MODEL_NCS == 0) return fmi3OK;
    if (!continuousStates) return fail(inst, "fmi3SetContinuousStates: continuousStates is NULL");
    for (int i = 0; i < MODEL_NCS; i++)
        if (!isfinite(continuousStates[i]))
            return fail(inst, "fmi3SetContinuousStates: state %d = %g is not finite", i, continuousStates[i]);
    for (int i = 0; i < MODEL_NCS; i++) inst->core.x[i] = continuousStates[i];
    return fmi3OK;
}

/* The ME evaluation functions need a design: in Initialization Mode that of
 * the values set so far (with the initial state), as the getters. */
static int me_ready(instance_t *inst, const char *fname)
{
    if (inst->core.state == ST_INIT && refresh_initial(inst, fname) != 0) return -1;
    if (!inst->prepared) {
        fail(inst, "%s: not available (no valid parameter set)", fname);
        return -1;
    }
    return 0;
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates)
{
    const char *fn = "fmi3GetContinuousStateDerivatives";
    BEGIN("fmi3GetContinuousStateDerivatives", ME_EVALUATE);
    ME_ONLY(fn);
    if (nContinuousStates != (size_t)MODEL_NCS)
        return fail(inst, "%s: nContinuousStates = %u, %s has %d", fn, (unsigned)nContinuousStates,
                    WF_MODEL_IDENTIFIER, MODEL_NCS);
    if (MODEL_NCS == 0) return fmi3OK;
    if (!derivatives) return fail(inst, "%s: derivatives is NULL", fn);
    if (me_ready(inst, fn) != 0) return fmi3Error;
#if WF_MODEL_EXCHANGE
    {
        double dx[MODEL_NCS_ALLOC];
        char msg[MSG_LEN];
        wf_env_t env = env_of(inst, fn, msg);
        if (wf_derivatives(&inst->core, &inst->model, dx, &env) != 0) return fail(inst, "%s: %s", fn, msg);
        for (int i = 0; i < MODEL_NCS; i++) derivatives[i] = dx[i];
    }
#endif
    return fmi3OK;
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators)
{
    const char *fn = "fmi3GetEventIndicators";
    BEGIN("fmi3GetEventIndicators", ME_EVALUATE);
    ME_ONLY(fn);
    if (nEventIndicators != (size_t)MODEL_NZ)
        return fail(inst, "%s: nEventIndicators = %u, %s has %d", fn, (unsigned)nEventIndicators,
                    WF_MODEL_IDENTIFIER, MODEL_NZ);
    if (MODEL_NZ == 0) return fmi3OK;
    if (!eventIndicators) return fail(inst, "%s: eventIndicators is NULL", fn);
    if (me_ready(inst, fn) != 0) return fmi3Error;
#if WF_MODEL_EXCHANGE
    {
        double z[MODEL_NZ_ALLOC];
        char msg[MSG_LEN];
        wf_env_t env = env_of(inst, fn, msg);
        if (wf_event_indicators(&inst->core, &inst->model, z, &env) != 0) return fail(inst, "%s: %s", fn, msg);
        for (int i = 0; i < MODEL_NZ; i++) eventIndicators[i] = z[i];
    }
#endif
    return fmi3OK;
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates)
{
    const char *fn = "fmi3GetContinuousStates";
    BEGIN("fmi3GetContinuousStates", ME_EVALUATE);
    ME_ONLY(fn);
    if (nContinuousStates != (size_t)MODEL_NCS)
        return fail(inst, "%s: nContinuousStates = %u, %s has %d", fn, (unsigned)nContinuousStates,
                    WF_MODEL_IDENTIFIER, MODEL_NCS);
    if (MODEL_NCS == 0) return fmi3OK;
    if (!continuousStates) return fail(inst, "%s: continuousStates is NULL", fn);
    if (me_ready(inst, fn) != 0) return fmi3Error;
    for (int i = 0; i < MODEL_NCS; i++) continuousStates[i] = inst->core.x[i];
    return fmi3OK;
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                             size_t nContinuousStates)
{
    const char *fn = "fmi3GetNominalsOfContinuousStates";
    BEGIN("fmi3GetNominalsOfContinuousStates", ME_EVALUATE);
    ME_ONLY(fn);
    if (nContinuousStates != (size_t)MODEL_NCS)
        return fail(inst, "%s: nContinuousStates = %u, %s has %d", fn, (unsigned)nContinuousStates,
                    WF_MODEL_IDENTIFIER, MODEL_NCS);
    if (MODEL_NCS == 0) return fmi3OK;
    if (!nominals) return fail(inst, "%s: nominals is NULL", fn);
    for (int i = 0; i < MODEL_NCS; i++) nominals[i] = 1.0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators)
{
    BEGIN("fmi3GetNumberOfEventIndicators", ALL_STATES);
    if (!nEventIndicators) return fail(inst, "fmi3GetNumberOfEventIndicators: nEventIndicators is NULL");
    *nEventIndicators = (size_t)MODEL_NZ;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates)
{
    BEGIN("fmi3GetNumberOfContinuousStates", ALL_STATES);
    if (!nContinuousStates) return fail(inst, "fmi3GetNumberOfContinuousStates: nContinuousStates is NULL");
    *nContinuousStates = (size_t)MODEL_NCS;
    return fmi3OK;
}

/* ---------------------------------------------------------- co-simulation */

fmi3Status fmi3EnterStepMode(fmi3Instance instance)
{
    BEGIN("fmi3EnterStepMode", ALL_STATES);
    return fail(inst, "fmi3EnterStepMode: %s has no event mode in co-simulation (hasEventMode = false): "
                "fmi3ExitInitializationMode enters Step Mode", WF_MODEL_IDENTIFIER);
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues)
{
    BEGIN("fmi3GetOutputDerivatives", GETTABLE);
    (void)valueReferences; (void)orders; (void)values; (void)nValues;
    if (nValueReferences == 0) return fmi3OK;
    return fail(inst, "fmi3GetOutputDerivatives: not provided (maxOutputDerivativeOrder = 0)");
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime)
{
    char msg[MSG_LEN];
    wf_env_t env;
    BEGIN("fmi3DoStep", ST_STEP);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!eventHandlingNeeded || !terminateSimulation || !earlyReturn || !lastSuccessfulTime)
        return fail(inst, "fmi3DoStep: %s is NULL", !eventHandlingNeeded ? "eventHandlingNeeded"
                    : !terminateSimulation ? "terminateSimulation" : !earlyReturn ? "earlyReturn"
                    : "lastSuccessfulTime");
    *eventHandlingNeeded = false;
    *terminateSimulation = false;
    *earlyReturn = false;
    *lastSuccessfulTime = inst->core.time;
    env = env_of(inst, "fmi3DoStep", msg);
    if (wf_check_step(&inst->core, currentCommunicationPoint, communicationStepSize, &env) != 0 ||
        wf_do_step(&inst->core, &inst->model, communicationStepSize, &env) != 0) {
        inst->core.last_step_status = fmi3Error;
        return fail(inst, "fmi3DoStep: %s", msg);
    }
    inst->core.last_step_status = fmi3OK;
    *lastSuccessfulTime = inst->core.time;
    return fmi3OK;
}
