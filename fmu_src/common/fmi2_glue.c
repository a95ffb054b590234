/* FMI 2.0 glue, the same for every wingflap model: co-simulation, and Model
 * Exchange for the models that declare it (variables.h: WF_MODEL_EXCHANGE).
 *
 * Owns everything that is not the model: the instance and its state machine,
 * logging, get/set by value reference (the generated variables.h table), the
 * FMU state and its serialisation (wf_core.c), and the calls into the model's
 * hooks (fmu_model.h): its checks and design, its step and its outputs.
 *
 * Every failure returns fmi2Error, logs a message naming the problem (errors
 * are always logged, whatever fmi2SetDebugLogging says) and puts the instance
 * in the error state, from which fmi2Reset, fmi2SetFMUstate and
 * fmi2FreeInstance recover or release it.
 *
 * Model Exchange (FMI 2.0.4 section 3.2.3): the importer owns time and the
 * continuous states x[0 .. MODEL_NCS); after fmi2ExitInitializationMode the
 * instance is in Event Mode, where fmi2NewDiscreteStates runs the model's
 * event update (model_event_update: modes, state jumps, the next time
 * event), then in Continuous-Time Mode, where derivatives, event indicators
 * and outputs are functions of (time, states, inputs) and of the discrete
 * state the last event update left.  The model's discrete state lives in
 * x[MODEL_NCS .. MODEL_NX) and is part of the FMU state. */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "fmi2Functions.h"
#include "wf_core.h"
#include "wf_derivative.h"

#define MSG_LEN 1024

/* The declaration (variables.h) and the model (model.h) must agree. */
#if MODEL_NCS > MODEL_NX
#error "MODEL_NCS continuous states must fit in the model's state x (MODEL_NX)"
#endif
#if WF_MODEL_EXCHANGE && MODEL_NCS != WF_NSTATES
#error "model.h's MODEL_NCS differs from the continuous states the declaration lists (derivative_of)"
#endif
#if WF_MODEL_EXCHANGE && MODEL_NZ != WF_NEVENT_INDICATORS
#error "model.h's MODEL_NZ differs from the declaration's [model] event_indicators"
#endif

typedef enum {
    ST_INSTANTIATED = 1 << 0,
    ST_INIT = 1 << 1,
    ST_STEP = 1 << 2,
    ST_TERMINATED = 1 << 3,
    ST_ERROR = 1 << 4,
    ST_EVENT = 1 << 5,          /* Model Exchange: Event Mode */
    ST_CONT = 1 << 6            /* Model Exchange: Continuous-Time Mode */
} fsm_state_t;

enum { LOG_ERROR, LOG_WARNING, LOG_CALLS, LOG_EVENTS, N_LOG_CATEGORIES };
static const char *LOG_CATEGORY_NAMES[N_LOG_CATEGORIES] = {
    "logStatusError", "logStatusWarning", "logCalls", "logEvents"};

typedef struct {
    uint32_t magic;
    wf_core_t core;
} fmu_state_t;

#define STATE_MAGIC 0x57465354u   /* "WFST" */

/* The host's callbacks, copied member by member: the FMI 2.0.0 headers declare
 * the members of fmi2CallbackFunctions const, so the struct cannot be assigned. */
typedef struct {
    fmi2CallbackLogger logger;
    fmi2CallbackAllocateMemory allocateMemory;
    fmi2CallbackFreeMemory freeMemory;
    fmi2ComponentEnvironment componentEnvironment;
} callbacks_t;

typedef struct {
    wf_core_t core;
    model_t model;
    int type;                   /* WF_INTERFACE_CS or WF_INTERFACE_ME, fixed at instantiation */
    int prepared;               /* model holds the design for core.values */
    const char *fname;          /* FMI function being run (prefix of event messages) */
    char *name;
    callbacks_t cb;
    int log_on[N_LOG_CATEGORIES];
} instance_t;

static void copy_callbacks(callbacks_t *cb, const fmi2CallbackFunctions *f)
{
    cb->logger = f->logger;
    cb->allocateMemory = f->allocateMemory;
    cb->freeMemory = f->freeMemory;
    cb->componentEnvironment = f->componentEnvironment;
}

/* ------------------------------------------------------------- logging */

static void vlog_msg(instance_t *inst, fmi2Status status, int cat, const char *fmt, va_list ap)
{
    char buf[MSG_LEN];
    if (!inst || !inst->cb.logger) return;
    if (cat != LOG_ERROR && !inst->log_on[cat]) return;
    vsnprintf(buf, sizeof buf, fmt, ap);
    /* The logger is printf-like: a literal '%' in the text must not be read
     * as a conversion by hosts that format the message. */
    for (char *p = buf; *p; p++)
        if (*p == '%') *p = '#';
    inst->cb.logger(inst->cb.componentEnvironment, inst->name, status,
                    LOG_CATEGORY_NAMES[cat], buf);
}

static void log_calls(instance_t *inst, const char *fmt, ...)
{
    va_list ap;
    if (!inst->log_on[LOG_CALLS]) return;
    va_start(ap, fmt);
    vlog_msg(inst, fmi2OK, LOG_CALLS, fmt, ap);
    va_end(ap);
}

static void log_event(instance_t *inst, const char *fmt, ...)
{
    va_list ap;
    if (!inst->log_on[LOG_EVENTS]) return;
    va_start(ap, fmt);
    vlog_msg(inst, fmi2OK, LOG_EVENTS, fmt, ap);
    va_end(ap);
}

/* Log an error, enter the error state, return fmi2Error. */
static fmi2Status fail(instance_t *inst, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vlog_msg(inst, fmi2Error, LOG_ERROR, fmt, ap);
    va_end(ap);
    inst->core.state = ST_ERROR;
    return fmi2Error;
}

static const char *state_name(int s)
{
    switch (s) {
    case ST_INSTANTIATED: return "Instantiated";
    case ST_INIT: return "InitializationMode";
    case ST_STEP: return "StepMode";
    case ST_TERMINATED: return "Terminated";
    case ST_ERROR: return "Error";
    case ST_EVENT: return "EventMode";
    case ST_CONT: return "ContinuousTimeMode";
    default: return "Unknown";
    }
}

/* Common prologue: non-null instance, call allowed in the current state. */
#define BEGIN(fname, allowed)                                                       \
    instance_t *inst = (instance_t *)c;                                             \
    if (!inst) return fmi2Error;                                                    \
    if (inst->log_on[LOG_CALLS]) log_calls(inst, "%s", fname);                      \
    if (!(inst->core.state & (allowed)))                                            \
        return fail(inst, "%s: illegal call in state %s", fname, state_name(inst->core.state))

#define ALL_STATES (ST_INSTANTIATED | ST_INIT | ST_STEP | ST_TERMINATED | ST_ERROR | ST_EVENT | ST_CONT)
#define SETTABLE (ST_INSTANTIATED | ST_INIT | ST_STEP | ST_EVENT | ST_CONT)
#define GETTABLE (ST_INIT | ST_STEP | ST_TERMINATED | ST_ERROR | ST_EVENT | ST_CONT)
/* The states of a running simulation (after initialisation, before fmi2Terminate). */
#define RUNNING (ST_STEP | ST_EVENT | ST_CONT)

static const char *interface_name(int type)
{
    return type == WF_INTERFACE_ME ? "Model Exchange" : "co-simulation";
}

/* Functions of one interface only, in states both interfaces share. */
#define REQUIRE_INTERFACE(fname, want)                                              \
    if (inst->type != (want))                                                       \
        return fail(inst, "%s: not available in a %s instance (a %s function)", fname, \
                    interface_name(inst->type), interface_name(want))

/* ------------------------------------------------------------- helpers */

static void set_start_values(instance_t *inst)
{
    wf_set_start_values(&inst->core);
    inst->core.interface = inst->type;
    inst->core.state = ST_INSTANTIATED;
    inst->core.last_step_status = fmi2OK;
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

static int check_vr(instance_t *inst, const char *fname, fmi2ValueReference vr, int type)
{
    static const char *TYPE_NAMES[] = {"Real", "Integer"};
    if (vr >= WF_NVARS) {
        fail(inst, "%s: unknown value reference %u", fname, (unsigned)vr);
        return -1;
    }
    if (WF_VARIABLES[vr].type != type) {
        fail(inst, "%s: variable %s (value reference %u) is not of type %s", fname,
             WF_VARIABLES[vr].name, (unsigned)vr, TYPE_NAMES[type]);
        return -1;
    }
    return 0;
}

/* ----------------------------------------------------- inquiry, logging */

FMI2_Export const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
FMI2_Export const char *fmi2GetVersion(void) { return fmi2Version; }

FMI2_Export fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn,
                                           size_t nCategories, const fmi2String categories[])
{
    BEGIN("fmi2SetDebugLogging", ALL_STATES);
    if (nCategories == 0) {
        for (int i = 0; i < N_LOG_CATEGORIES; i++) inst->log_on[i] = loggingOn ? 1 : 0;
        return fmi2OK;
    }
    if (!categories) return fail(inst, "fmi2SetDebugLogging: categories is NULL");
    for (size_t i = 0; i < nCategories; i++) {
        int found = -1;
        if (!categories[i]) return fail(inst, "fmi2SetDebugLogging: category %u is NULL", (unsigned)i);
        for (int j = 0; j < N_LOG_CATEGORIES; j++)
            if (strcmp(categories[i], LOG_CATEGORY_NAMES[j]) == 0) found = j;
        if (found < 0) return fail(inst, "fmi2SetDebugLogging: unknown log category '%s'", categories[i]);
        inst->log_on[found] = loggingOn ? 1 : 0;
    }
    return fmi2OK;
}

/* ------------------------------------------------------------ lifecycle */

FMI2_Export fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType,
                                          fmi2String fmuGUID, fmi2String fmuResourceLocation,
                                          const fmi2CallbackFunctions *functions,
                                          fmi2Boolean visible, fmi2Boolean loggingOn)
{
    instance_t tmp, *inst;
    size_t n;
    (void)fmuResourceLocation;
    (void)visible;
    if (!functions || !functions->logger) return NULL;   /* nobody to tell */
    /* A stack instance to log through until the real one exists. */
    memset(&tmp, 0, sizeof tmp);
    copy_callbacks(&tmp.cb, functions);
    tmp.name = (char *)(instanceName ? instanceName : "?");
    if (!functions->allocateMemory || !functions->freeMemory) {
        fail(&tmp, "fmi2Instantiate: allocateMemory and freeMemory callbacks are required");
        return NULL;
    }
    if (!instanceName || !instanceName[0]) {
        fail(&tmp, "fmi2Instantiate: instanceName is missing or empty");
        return NULL;
    }
    if (!WF_MODEL_EXCHANGE && fmuType != fmi2CoSimulation) {
        fail(&tmp, "fmi2Instantiate: %s supports co-simulation only (fmuType=%d)",
             WF_MODEL_IDENTIFIER, (int)fmuType);
        return NULL;
    }
    if (fmuType != fmi2CoSimulation && fmuType != fmi2ModelExchange) {
        fail(&tmp, "fmi2Instantiate: unknown fmuType=%d (fmi2ModelExchange = %d, fmi2CoSimulation = %d)",
             (int)fmuType, (int)fmi2ModelExchange, (int)fmi2CoSimulation);
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, WF_GUID) != 0) {
        fail(&tmp, "fmi2Instantiate: wrong GUID '%s', expected '%s'", fmuGUID ? fmuGUID : "(null)", WF_GUID);
        return NULL;
    }
    inst = (instance_t *)functions->allocateMemory(1, sizeof(instance_t));
    if (!inst) {
        fail(&tmp, "fmi2Instantiate: out of memory (instance of %u bytes)", (unsigned)sizeof(instance_t));
        return NULL;
    }
    memset(inst, 0, sizeof *inst);
    copy_callbacks(&inst->cb, functions);
    n = strlen(instanceName) + 1;
    inst->name = (char *)functions->allocateMemory(n, 1);
    if (!inst->name) {
        fail(&tmp, "fmi2Instantiate: out of memory (instance name)");
        functions->freeMemory(inst);
        return NULL;
    }
    memcpy(inst->name, instanceName, n);
    for (int i = 0; i < N_LOG_CATEGORIES; i++) inst->log_on[i] = loggingOn ? 1 : 0;
    inst->type = fmuType == fmi2ModelExchange ? WF_INTERFACE_ME : WF_INTERFACE_CS;
    set_start_values(inst);
    log_calls(inst, "fmi2Instantiate");
    return inst;
}

FMI2_Export void fmi2FreeInstance(fmi2Component c)
{
    instance_t *inst = (instance_t *)c;
    fmi2CallbackFreeMemory free_memory;
    if (!inst) return;
    log_calls(inst, "fmi2FreeInstance");
    free_memory = inst->cb.freeMemory;
    free_memory(inst->name);
    free_memory(inst);
}

FMI2_Export fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                                           fmi2Real tolerance, fmi2Real startTime,
                                           fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    BEGIN("fmi2SetupExperiment", ST_INSTANTIATED);
    (void)toleranceDefined;
    (void)tolerance;       /* exact discretisation: no tolerance to honour */
    if (!isfinite(startTime)) return fail(inst, "fmi2SetupExperiment: startTime = %g is not finite", startTime);
    if (stopTimeDefined) {
        if (!isfinite(stopTime)) return fail(inst, "fmi2SetupExperiment: stopTime = %g is not finite", stopTime);
        if (stopTime < startTime)
            return fail(inst, "fmi2SetupExperiment: stopTime = %.17g is before startTime = %.17g",
                        stopTime, startTime);
    }
    inst->core.start_time = startTime;
    inst->core.time = startTime;
    inst->core.stop_defined = stopTimeDefined ? 1 : 0;
    inst->core.stop_time = stopTimeDefined ? stopTime : 0.0;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    BEGIN("fmi2EnterInitializationMode", ST_INSTANTIATED);
    inst->core.state = ST_INIT;
    inst->prepared = 0;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    BEGIN("fmi2ExitInitializationMode", ST_INIT);
    inst->prepared = 0;
    if (refresh_initial(inst, "fmi2ExitInitializationMode") != 0) return fmi2Error;
    inst->core.time = inst->core.start_time;
    /* Model Exchange: Event Mode, where the importer runs the initial event
     * iteration (fmi2NewDiscreteStates) */
    inst->core.state = inst->type == WF_INTERFACE_ME ? ST_EVENT : ST_STEP;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2Terminate(fmi2Component c)
{
    BEGIN("fmi2Terminate", RUNNING);
    inst->core.state = ST_TERMINATED;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2Reset(fmi2Component c)
{
    BEGIN("fmi2Reset", ALL_STATES);
    set_start_values(inst);
    return fmi2OK;
}

/* ------------------------------------------------------------ getters */

/* A local variable: a continuous state or the derivative of one (Model
 * Exchange models; readable in both interfaces, x is the same state). */
static int get_local(instance_t *inst, const char *fname, const wf_variable_t *var, double *y)
{
#if WF_MODEL_EXCHANGE
    if (var->state >= 0) {
        *y = inst->core.x[var->state];
        return 0;
    }
    if (var->derivative >= 0) {
        double dx[MODEL_NCS_ALLOC];
        char msg[MSG_LEN];
        wf_env_t env = env_of(inst, fname, msg);
        if (wf_derivatives(&inst->core, &inst->model, dx, &env) != 0) {
            fail(inst, "%s: %s: %s", fname, var->name, msg);
            return -1;
        }
        *y = dx[var->derivative];
        return 0;
    }
#else
    (void)inst; (void)fname;
#endif
    *y = 0.0;          /* a local the model does not compute (none is declared) */
    (void)var;
    return 0;
}

FMI2_Export fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                   fmi2Real value[])
{
    BEGIN("fmi2GetReal", GETTABLE);
    if (nvr == 0) return fmi2OK;
    if (!vr || !value) return fail(inst, "fmi2GetReal: %s is NULL", vr ? "value" : "vr");
    for (size_t i = 0; i < nvr; i++) {
        const wf_variable_t *var;
        /* The path a master takes every step: a Real output of a prepared
         * instance out of initialisation mode, finite.  Anything else, or a
         * non-finite value (reported below), takes the checked path. */
        if (vr[i] < WF_NVARS && WF_VARIABLES[vr[i]].causality == WF_OUTPUT &&
            WF_VARIABLES[vr[i]].type == WF_REAL && inst->core.state != ST_INIT && inst->prepared) {
            double y = model_get(&inst->model, inst->core.values, inst->core.x, inst->core.time, (int)vr[i]);
            if (isfinite(y)) {
                value[i] = y;
                continue;
            }
        }
        if (check_vr(inst, "fmi2GetReal", vr[i], WF_REAL) != 0) return fmi2Error;
        var = &WF_VARIABLES[vr[i]];
        if (var->causality == WF_OUTPUT || var->causality == WF_CALCULATED_PARAMETER ||
            var->causality == WF_LOCAL) {
            double y;
            if (inst->core.state == ST_INIT && refresh_initial(inst, "fmi2GetReal") != 0) return fmi2Error;
            if (!inst->prepared)
                return fail(inst, "fmi2GetReal: %s %s is not available (no valid parameter set)",
                            var->causality == WF_OUTPUT ? "output" :
                            var->causality == WF_LOCAL ? "variable" : "calculated parameter", var->name);
            if (var->causality == WF_LOCAL) {
                if (get_local(inst, "fmi2GetReal", var, &y) != 0) return fmi2Error;
            } else {
                y = model_get(&inst->model, inst->core.values, inst->core.x, inst->core.time, (int)vr[i]);
            }
            if (!isfinite(y)) {
                char ys[40];
                wf_format_real(y, ys, sizeof ys);
                return fail(inst, "fmi2GetReal: %s = %s is not finite (overflow: the inputs or state are too large)",
                            var->name, ys);
            }
            value[i] = y;
        } else {
            value[i] = inst->core.values[vr[i]];
        }
    }
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                      fmi2Integer value[])
{
    BEGIN("fmi2GetInteger", GETTABLE);
    if (nvr == 0) return fmi2OK;
    if (!vr || !value) return fail(inst, "fmi2GetInteger: %s is NULL", vr ? "value" : "vr");
    for (size_t i = 0; i < nvr; i++) {
        if (check_vr(inst, "fmi2GetInteger", vr[i], WF_INTEGER) != 0) return fmi2Error;
        value[i] = (fmi2Integer)inst->core.values[vr[i]];
    }
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                      fmi2Boolean value[])
{
    BEGIN("fmi2GetBoolean", GETTABLE);
    (void)value;
    if (nvr == 0) return fmi2OK;
    return fail(inst, "fmi2GetBoolean: value reference %u is not a Boolean variable (the model has none)",
                vr ? (unsigned)vr[0] : 0u);
}

FMI2_Export fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                     fmi2String value[])
{
    BEGIN("fmi2GetString", GETTABLE);
    (void)value;
    if (nvr == 0) return fmi2OK;
    return fail(inst, "fmi2GetString: value reference %u is not a String variable (the model has none)",
                vr ? (unsigned)vr[0] : 0u);
}

/* ------------------------------------------------------------ setters */

/* May variable vr be set in the current state? */
static int check_settable(instance_t *inst, const char *fname, fmi2ValueReference vr)
{
    const wf_variable_t *var = &WF_VARIABLES[vr];
    if (var->causality == WF_OUTPUT || var->causality == WF_CALCULATED_PARAMETER) {
        fail(inst, "%s: %s is %s and cannot be set", fname, var->name,
             var->causality == WF_OUTPUT ? "an output" : "a calculated parameter");
        return -1;
    }
    if (var->causality == WF_LOCAL) {
        fail(inst, "%s: %s is calculated by the model and cannot be set%s", fname, var->name,
             var->state >= 0 ? " (an importer sets the continuous states with fmi2SetContinuousStates)" : "");
        return -1;
    }
    if (var->causality == WF_PARAMETER && var->variability == WF_FIXED &&
        !(inst->core.state & (ST_INSTANTIATED | ST_INIT))) {
        fail(inst, "%s: fixed parameter %s cannot be set after initialization", fname, var->name);
        return -1;
    }
    /* FMI 2.0 Model Exchange: in Continuous-Time Mode only continuous inputs */
    if (var->causality == WF_PARAMETER && inst->core.state == ST_CONT) {
        fail(inst, "%s: tunable parameter %s can be set in Event Mode only, not in Continuous-Time Mode",
             fname, var->name);
        return -1;
    }
    return 0;
}

/* Set a tunable parameter during stepping: redesign first, so that a refused
 * value never touches the instance.  The same value again changes nothing. */
static fmi2Status set_tunable(instance_t *inst, const char *fname, fmi2ValueReference vr, double x)
{
    double values[WF_NVARS];
    model_t m;
    if (inst->core.values[vr] == x) return fmi2OK;
    memcpy(values, inst->core.values, sizeof values);
    values[vr] = x;
    if (build(inst, fname, values, &m) != 0) return fmi2Error;
    inst->core.values[vr] = x;
    inst->model = m;
    log_event(inst, "%s: %s changed at t = %.17g; design redone, step cache cleared", fname,
              WF_VARIABLES[vr].name, inst->core.time);
    return fmi2OK;
}

/* Store one checked value of a parameter or input. */
static fmi2Status set_value(instance_t *inst, const char *fname, fmi2ValueReference vr, double x)
{
    const wf_variable_t *var = &WF_VARIABLES[vr];
    if (var->causality == WF_PARAMETER && (inst->core.state & (ST_STEP | ST_EVENT)))
        return set_tunable(inst, fname, vr, x);
    inst->core.values[vr] = x;
    if (var->causality == WF_PARAMETER) inst->prepared = 0;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                   const fmi2Real value[])
{
    BEGIN("fmi2SetReal", SETTABLE);
    if (nvr == 0) return fmi2OK;
    if (!vr || !value) return fail(inst, "fmi2SetReal: %s is NULL", vr ? "value" : "vr");
    for (size_t i = 0; i < nvr; i++) {
        const wf_variable_t *var;
        /* The path a master takes every step: a finite value for a Real input
         * (settable in every state that allows fmi2SetReal).  The same checks
         * as below, without the calls. */
        if (vr[i] < WF_NVARS && WF_VARIABLES[vr[i]].causality == WF_INPUT &&
            WF_VARIABLES[vr[i]].type == WF_REAL && isfinite(value[i])) {
            inst->core.values[vr[i]] = value[i];
            continue;
        }
        if (check_vr(inst, "fmi2SetReal", vr[i], WF_REAL) != 0) return fmi2Error;
        if (check_settable(inst, "fmi2SetReal", vr[i]) != 0) return fmi2Error;
        var = &WF_VARIABLES[vr[i]];
        if (!isfinite(value[i])) {
            char xs[40];
            wf_format_real(value[i], xs, sizeof xs);
            return fail(inst, "fmi2SetReal: %s %s = %s is not finite",
                        var->causality == WF_INPUT ? "input" : "parameter", var->name, xs);
        }
        if (set_value(inst, "fmi2SetReal", vr[i], value[i]) != fmi2OK) return fmi2Error;
    }
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                      const fmi2Integer value[])
{
    BEGIN("fmi2SetInteger", SETTABLE);
    if (nvr == 0) return fmi2OK;
    if (!vr || !value) return fail(inst, "fmi2SetInteger: %s is NULL", vr ? "value" : "vr");
    for (size_t i = 0; i < nvr; i++) {
        if (check_vr(inst, "fmi2SetInteger", vr[i], WF_INTEGER) != 0) return fmi2Error;
        if (check_settable(inst, "fmi2SetInteger", vr[i]) != 0) return fmi2Error;
        if (set_value(inst, "fmi2SetInteger", vr[i], (double)value[i]) != fmi2OK) return fmi2Error;
    }
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                      const fmi2Boolean value[])
{
    BEGIN("fmi2SetBoolean", SETTABLE);
    (void)value;
    if (nvr == 0) return fmi2OK;
    return fail(inst, "fmi2SetBoolean: value reference %u is not a Boolean variable (the model has none)",
                vr ? (unsigned)vr[0] : 0u);
}

FMI2_Export fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                     const fmi2String value[])
{
    BEGIN("fmi2SetString", SETTABLE);
    (void)value;
    if (nvr == 0) return fmi2OK;
    return fail(inst, "fmi2SetString: value reference %u is not a String variable (the model has none)",
                vr ? (unsigned)vr[0] : 0u);
}

/* ------------------------------------------------------------ FMU state */

#define FMUSTATE_STATES (ST_INSTANTIATED | ST_INIT | ST_STEP | ST_TERMINATED | ST_EVENT | ST_CONT)

/* Is s a machine state an instance of this interface can be in (and be saved in)? */
static int valid_machine_state(int type, int s)
{
    if (s == ST_INSTANTIATED || s == ST_INIT || s == ST_TERMINATED) return 1;
    return type == WF_INTERFACE_ME ? (s == ST_EVENT || s == ST_CONT) : s == ST_STEP;
}

/* The designed states: a running or terminated simulation. */
#define DESIGNED (ST_STEP | ST_EVENT | ST_CONT | ST_TERMINATED)

FMI2_Export fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    fmu_state_t *s;
    BEGIN("fmi2GetFMUstate", FMUSTATE_STATES);
    if (!FMUstate) return fail(inst, "fmi2GetFMUstate: FMUstate is NULL");
    s = (fmu_state_t *)*FMUstate;
    if (s && s->magic != STATE_MAGIC) return fail(inst, "fmi2GetFMUstate: *FMUstate is not a state of this FMU");
    if (!s) {
        s = (fmu_state_t *)inst->cb.allocateMemory(1, sizeof(fmu_state_t));
        if (!s) return fail(inst, "fmi2GetFMUstate: out of memory (%u bytes)", (unsigned)sizeof(fmu_state_t));
        s->magic = STATE_MAGIC;
    }
    s->core = inst->core;
    *FMUstate = s;
    return fmi2OK;
}

/* Validate a core (from memory or a byte stream) and make it current. */
static fmi2Status restore_core(instance_t *inst, const char *fname, const wf_core_t *k)
{
    model_t m;
    int designed = 0;
    if (k->interface != inst->type)
        return fail(inst, "%s: the FMU state is of a %s instance, this instance is %s", fname,
                    interface_name(k->interface), interface_name(inst->type));
    if (!valid_machine_state(inst->type, k->state))
        return fail(inst, "%s: the FMU state holds an invalid machine state %d", fname, (int)k->state);
    if (k->state & DESIGNED) {
        if (build(inst, fname, k->values, &m) != 0) return fmi2Error;
        designed = 1;
    }
    inst->core = *k;
    inst->prepared = 0;
    if (designed) {
        inst->model = m;
        inst->prepared = 1;
    }
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    const fmu_state_t *s = (const fmu_state_t *)FMUstate;
    BEGIN("fmi2SetFMUstate", FMUSTATE_STATES | ST_ERROR);
    if (!s) return fail(inst, "fmi2SetFMUstate: FMUstate is NULL");
    if (s->magic != STATE_MAGIC) return fail(inst, "fmi2SetFMUstate: FMUstate is not a state of this FMU");
    return restore_core(inst, "fmi2SetFMUstate", &s->core);
}

FMI2_Export fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    fmu_state_t *s;
    BEGIN("fmi2FreeFMUstate", ALL_STATES);
    if (!FMUstate || !*FMUstate) return fmi2OK;   /* freeing nothing is harmless */
    s = (fmu_state_t *)*FMUstate;
    if (s->magic != STATE_MAGIC) return fail(inst, "fmi2FreeFMUstate: FMUstate is not a state of this FMU");
    s->magic = 0;
    inst->cb.freeMemory(s);
    *FMUstate = NULL;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    BEGIN("fmi2SerializedFMUstateSize", ALL_STATES);
    if (!FMUstate || ((fmu_state_t *)FMUstate)->magic != STATE_MAGIC)
        return fail(inst, "fmi2SerializedFMUstateSize: FMUstate is NULL or not a state of this FMU");
    if (!size) return fail(inst, "fmi2SerializedFMUstateSize: size is NULL");
    *size = WF_SER_SIZE;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate,
                                             fmi2Byte serializedState[], size_t size)
{
    const fmu_state_t *s = (const fmu_state_t *)FMUstate;
    BEGIN("fmi2SerializeFMUstate", ALL_STATES);
    if (!s || s->magic != STATE_MAGIC)
        return fail(inst, "fmi2SerializeFMUstate: FMUstate is NULL or not a state of this FMU");
    if (!serializedState) return fail(inst, "fmi2SerializeFMUstate: serializedState is NULL");
    if (size < WF_SER_SIZE)
        return fail(inst, "fmi2SerializeFMUstate: buffer of %u bytes is too small (%u needed)",
                    (unsigned)size, (unsigned)WF_SER_SIZE);
    wf_serialize(&s->core, (unsigned char *)serializedState);
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[],
                                               size_t size, fmi2FMUstate *FMUstate)
{
    const char *fn = "fmi2DeSerializeFMUstate";
    wf_core_t k;
    fmu_state_t *s;
    char msg[MSG_LEN];
    wf_env_t env;
    BEGIN("fmi2DeSerializeFMUstate", ALL_STATES);
    if (!serializedState) return fail(inst, "%s: serializedState is NULL", fn);
    if (!FMUstate) return fail(inst, "%s: FMUstate is NULL", fn);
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
    if ((k.state & DESIGNED) && wf_check_parameters(k.values, &env) != 0)
        return fail(inst, "%s: %s", fn, msg);
    s = (fmu_state_t *)*FMUstate;
    if (s && s->magic != STATE_MAGIC) return fail(inst, "%s: *FMUstate is not a state of this FMU", fn);
    if (!s) {
        s = (fmu_state_t *)inst->cb.allocateMemory(1, sizeof(fmu_state_t));
        if (!s) return fail(inst, "%s: out of memory", fn);
        s->magic = STATE_MAGIC;
    }
    s->core = k;
    *FMUstate = s;
    return fmi2OK;
}

/* ------------------------------------------------- partial derivatives */

/* FMI 2.0 section 2.1.9: unknowns = outputs and state derivatives, knowns =
 * inputs and continuous states (after initialisation; in Initialization
 * Mode the inputs only), in both interfaces: the ModelStructure lists the
 * Derivatives in co-simulation too (one binary).  wf_derivative.c checks. */
static fmi2Status me_prepare(instance_t *inst, const char *fname);

FMI2_Export fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                                    size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                                    size_t nKnown, const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    const char *fn = "fmi2GetDirectionalDerivative";
    BEGIN("fmi2GetDirectionalDerivative", GETTABLE);
#if WF_DIRECTIONAL_DERIVATIVES
    {
        char msg[MSG_LEN];
        wf_env_t env;
        if ((nUnknown && (!vUnknown_ref || !dvUnknown)) || (nKnown && (!vKnown_ref || !dvKnown)))
            return fail(inst, "%s: %s is NULL", fn, nUnknown && !vUnknown_ref ? "vUnknown_ref" :
                        nUnknown && !dvUnknown ? "dvUnknown" : !vKnown_ref ? "vKnown_ref" : "dvKnown");
        if (me_prepare(inst, fn) != fmi2OK) return fmi2Error;
        env = env_of(inst, fn, msg);
        if (wf_directional_derivative(&inst->core, &inst->model, inst->core.state == ST_INIT, vUnknown_ref,
                                      nUnknown, vKnown_ref, nKnown, dvKnown, 0, 0, dvUnknown, &env) != 0)
            return fail(inst, "%s: %s", fn, msg);
        return fmi2OK;
    }
#else
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    return fail(inst, "%s: %s does not provide directional derivatives (providesDirectionalDerivative=false)",
                fn, WF_MODEL_IDENTIFIER);
#endif
}

/* ---------------------------------------------------------- co-simulation */

FMI2_Export fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                                   const fmi2Integer order[], const fmi2Real value[])
{
    BEGIN("fmi2SetRealInputDerivatives", SETTABLE);
    REQUIRE_INTERFACE("fmi2SetRealInputDerivatives", WF_INTERFACE_CS);
    if (nvr == 0) return fmi2OK;
    if (!WF_CAN_INTERPOLATE_INPUTS)
        return fail(inst, "fmi2SetRealInputDerivatives: %s does not interpolate inputs "
                    "(canInterpolateInputs=false)", WF_MODEL_IDENTIFIER);
    if (!vr || !order || !value)
        return fail(inst, "fmi2SetRealInputDerivatives: %s is NULL", !vr ? "vr" : !order ? "order" : "value");
    for (size_t i = 0; i < nvr; i++) {
        const wf_variable_t *var;
        if (check_vr(inst, "fmi2SetRealInputDerivatives", vr[i], WF_REAL) != 0) return fmi2Error;
        var = &WF_VARIABLES[vr[i]];
        if (var->causality != WF_INPUT)
            return fail(inst, "fmi2SetRealInputDerivatives: %s is not an input", var->name);
        if (order[i] != 1)
            return fail(inst, "fmi2SetRealInputDerivatives: order %d of input %s not supported "
                        "(only 1: first-order hold)", (int)order[i], var->name);
        if (!isfinite(value[i]))
            return fail(inst, "fmi2SetRealInputDerivatives: derivative of input %s = %g is not finite",
                        var->name, value[i]);
        inst->core.wd[var->index] = value[i];
    }
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                                    const fmi2Integer order[], fmi2Real value[])
{
    BEGIN("fmi2GetRealOutputDerivatives", GETTABLE);
    (void)vr; (void)order; (void)value;
    REQUIRE_INTERFACE("fmi2GetRealOutputDerivatives", WF_INTERFACE_CS);
    if (nvr == 0) return fmi2OK;
    return fail(inst, "fmi2GetRealOutputDerivatives: not provided (maxOutputDerivativeOrder=0)");
}

FMI2_Export fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                                  fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    char msg[MSG_LEN];
    wf_env_t env;
    BEGIN("fmi2DoStep", ST_STEP);
    (void)noSetFMUStatePriorToCurrentPoint;
    env = env_of(inst, "fmi2DoStep", msg);
    if (wf_check_step(&inst->core, currentCommunicationPoint, communicationStepSize, &env) != 0 ||
        wf_do_step(&inst->core, &inst->model, communicationStepSize, &env) != 0) {
        inst->core.last_step_status = fmi2Error;
        return fail(inst, "fmi2DoStep: %s", msg);
    }
    inst->core.last_step_status = fmi2OK;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2CancelStep(fmi2Component c)
{
    BEGIN("fmi2CancelStep", ALL_STATES);
    return fail(inst, "fmi2CancelStep: not supported (fmi2DoStep never returns fmi2Pending)");
}

FMI2_Export fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    BEGIN("fmi2GetStatus", ST_STEP | ST_TERMINATED);
    REQUIRE_INTERFACE("fmi2GetStatus", WF_INTERFACE_CS);
    if (!value) return fail(inst, "fmi2GetStatus: value is NULL");
    if (s != fmi2DoStepStatus)
        return fail(inst, "fmi2GetStatus: status kind %d not available (only fmi2DoStepStatus)", (int)s);
    *value = (fmi2Status)inst->core.last_step_status;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    BEGIN("fmi2GetRealStatus", ST_STEP | ST_TERMINATED);
    REQUIRE_INTERFACE("fmi2GetRealStatus", WF_INTERFACE_CS);
    if (!value) return fail(inst, "fmi2GetRealStatus: value is NULL");
    if (s != fmi2LastSuccessfulTime)
        return fail(inst, "fmi2GetRealStatus: status kind %d not available (only fmi2LastSuccessfulTime)", (int)s);
    *value = inst->core.time;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    BEGIN("fmi2GetIntegerStatus", ST_STEP | ST_TERMINATED);
    REQUIRE_INTERFACE("fmi2GetIntegerStatus", WF_INTERFACE_CS);
    (void)value;
    return fail(inst, "fmi2GetIntegerStatus: status kind %d not available (FMI 2.0 defines no integer status)",
                (int)s);
}

FMI2_Export fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    BEGIN("fmi2GetBooleanStatus", ST_STEP | ST_TERMINATED);
    REQUIRE_INTERFACE("fmi2GetBooleanStatus", WF_INTERFACE_CS);
    if (!value) return fail(inst, "fmi2GetBooleanStatus: value is NULL");
    if (s != fmi2Terminated)
        return fail(inst, "fmi2GetBooleanStatus: status kind %d not available (only fmi2Terminated)", (int)s);
    *value = fmi2False;   /* no model asks to end the simulation */
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    BEGIN("fmi2GetStringStatus", ST_STEP | ST_TERMINATED);
    REQUIRE_INTERFACE("fmi2GetStringStatus", WF_INTERFACE_CS);
    (void)value;
    return fail(inst, "fmi2GetStringStatus: status kind %d not available (no asynchronous step is ever pending)",
                (int)s);
}

/* --------------------------------------------------------- model exchange */

#define ME_STATES (ST_EVENT | ST_CONT)

/* A vector argument of nx entries where the model has n. */
static fmi2Status check_vector(instance_t *inst, const char *fname, const char *what, const void *p,
                               size_t nx, int n)
{
    if (nx != (size_t)n)
        return fail(inst, "%s: %s has %u entries, %s has %d", fname, what, (unsigned)nx, WF_MODEL_IDENTIFIER, n);
    if (n > 0 && !p) return fail(inst, "%s: %s is NULL", fname, what);
    return fmi2OK;
}

/* In Initialization Mode the model is designed and in its initial state first. */
static fmi2Status me_prepare(instance_t *inst, const char *fname)
{
    if (inst->core.state == ST_INIT && refresh_initial(inst, fname) != 0) return fmi2Error;
    if (!inst->prepared) return fail(inst, "%s: not available (no valid parameter set)", fname);
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time)
{
    BEGIN("fmi2SetTime", ME_STATES);
    if (!isfinite(time)) return fail(inst, "fmi2SetTime: time = %g is not finite", time);
    inst->core.time = time;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx)
{
    BEGIN("fmi2SetContinuousStates", ST_CONT);
    if (check_vector(inst, "fmi2SetContinuousStates", "x", x, nx, MODEL_NCS) != fmi2OK) return fmi2Error;
    for (size_t i = 0; i < nx; i++)
        if (!isfinite(x[i])) {
            char xs[40];
            wf_format_real(x[i], xs, sizeof xs);
            return fail(inst, "fmi2SetContinuousStates: x[%u] = %s is not finite", (unsigned)i, xs);
        }
    for (size_t i = 0; i < nx; i++) inst->core.x[i] = x[i];
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx)
{
    BEGIN("fmi2GetContinuousStates", GETTABLE);
    REQUIRE_INTERFACE("fmi2GetContinuousStates", WF_INTERFACE_ME);
    if (check_vector(inst, "fmi2GetContinuousStates", "x", x, nx, MODEL_NCS) != fmi2OK) return fmi2Error;
    if (inst->core.state == ST_INIT && me_prepare(inst, "fmi2GetContinuousStates") != fmi2OK) return fmi2Error;
    for (size_t i = 0; i < nx; i++) x[i] = inst->core.x[i];
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx)
{
    BEGIN("fmi2GetNominalsOfContinuousStates", ALL_STATES);
    REQUIRE_INTERFACE("fmi2GetNominalsOfContinuousStates", WF_INTERFACE_ME);
    if (check_vector(inst, "fmi2GetNominalsOfContinuousStates", "x_nominal", x_nominal, nx, MODEL_NCS) != fmi2OK)
        return fmi2Error;
    /* 1: FMI's default; the states' scales depend on the parameters and
     * inputs (an importer's absolute tolerance is nominal x relative tolerance) */
    for (size_t i = 0; i < nx; i++) x_nominal[i] = 1.0;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx)
{
    BEGIN("fmi2GetDerivatives", GETTABLE);
    REQUIRE_INTERFACE("fmi2GetDerivatives", WF_INTERFACE_ME);
    if (check_vector(inst, "fmi2GetDerivatives", "derivatives", derivatives, nx, MODEL_NCS) != fmi2OK)
        return fmi2Error;
    if (me_prepare(inst, "fmi2GetDerivatives") != fmi2OK) return fmi2Error;
#if WF_MODEL_EXCHANGE
    {
        double dx[MODEL_NCS_ALLOC];
        char msg[MSG_LEN];
        wf_env_t env = env_of(inst, "fmi2GetDerivatives", msg);
        if (wf_derivatives(&inst->core, &inst->model, dx, &env) != 0)
            return fail(inst, "fmi2GetDerivatives: %s", msg);
        for (size_t i = 0; i < nx; i++) derivatives[i] = dx[i];
    }
#endif
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni)
{
    BEGIN("fmi2GetEventIndicators", GETTABLE);
    REQUIRE_INTERFACE("fmi2GetEventIndicators", WF_INTERFACE_ME);
    if (check_vector(inst, "fmi2GetEventIndicators", "eventIndicators", eventIndicators, ni, MODEL_NZ) != fmi2OK)
        return fmi2Error;
    if (me_prepare(inst, "fmi2GetEventIndicators") != fmi2OK) return fmi2Error;
#if WF_MODEL_EXCHANGE
    {
        double z[MODEL_NZ_ALLOC];
        char msg[MSG_LEN];
        wf_env_t env = env_of(inst, "fmi2GetEventIndicators", msg);
        if (wf_event_indicators(&inst->core, &inst->model, z, &env) != 0)
            return fail(inst, "fmi2GetEventIndicators: %s", msg);
        for (size_t i = 0; i < ni; i++) eventIndicators[i] = z[i];
    }
#endif
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2EnterEventMode(fmi2Component c)
{
    BEGIN("fmi2EnterEventMode", ME_STATES);
    inst->core.state = ST_EVENT;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *eventInfo)
{
    BEGIN("fmi2NewDiscreteStates", ST_EVENT);
    if (!eventInfo) return fail(inst, "fmi2NewDiscreteStates: eventInfo is NULL");
#if WF_MODEL_EXCHANGE
    {
        wf_event_info_t ev;
        char msg[MSG_LEN];
        wf_env_t env = env_of(inst, "fmi2NewDiscreteStates", msg);
        if (wf_event_update(&inst->core, &inst->model, &ev, &env) != 0)
            return fail(inst, "fmi2NewDiscreteStates: %s", msg);
        eventInfo->newDiscreteStatesNeeded = ev.again ? fmi2True : fmi2False;
        eventInfo->terminateSimulation = ev.terminate ? fmi2True : fmi2False;
        eventInfo->nominalsOfContinuousStatesChanged = fmi2False;
        eventInfo->valuesOfContinuousStatesChanged = ev.states_changed ? fmi2True : fmi2False;
        eventInfo->nextEventTimeDefined = ev.next_time_defined ? fmi2True : fmi2False;
        eventInfo->nextEventTime = ev.next_time_defined ? ev.next_time : 0.0;
        if (ev.next_time_defined) log_event(inst, "fmi2NewDiscreteStates: t = %.17g, next time event at %.17g",
                                            inst->core.time, ev.next_time);
    }
#endif
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c)
{
    BEGIN("fmi2EnterContinuousTimeMode", ST_EVENT);
    inst->core.state = ST_CONT;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                                   fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation)
{
    BEGIN("fmi2CompletedIntegratorStep", ST_CONT);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!enterEventMode || !terminateSimulation)
        return fail(inst, "fmi2CompletedIntegratorStep: %s is NULL", !enterEventMode ? "enterEventMode"
                                                                                      : "terminateSimulation");
    *enterEventMode = fmi2False;        /* no step events: every event is a state or time event */
    *terminateSimulation = fmi2False;
    return fmi2OK;
}
