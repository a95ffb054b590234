/* FMI 2.0 co-simulation glue for a linear state-space model.
 *
 * Owns everything that is not physics: the instance and its state machine,
 * logging, get/set by value reference (the generated variables.h table),
 * exact discrete-time stepping x+ = Phi x + Gamma0 w + Gamma1 w' with a small
 * cache of step sizes, FMU state and its serialisation.  The physics (A, B,
 * C, D, x0 and the parameter checks) comes from model.h.
 *
 * Every failure returns fmi2Error, logs a message naming the problem (errors
 * are always logged, whatever fmi2SetDebugLogging says) and puts the instance
 * in the error state, from which fmi2Reset, fmi2SetFMUstate and
 * fmi2FreeInstance recover or release it. */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "fmi2Functions.h"
#include "linalg.h"
#include "model.h"

#define NX WF_NX
#define NU WF_NU
#define NY WF_NY
#define NAUG (NX + 2 * NU)
#define CACHE_SIZE 4
#define MSG_LEN 1024
#define TIME_RTOL 1e-9          /* relative tolerance on communication points */

#if NAUG > LINALG_NMAX
#error "augmented matrix larger than LINALG_NMAX"
#endif

typedef enum {
    ST_INSTANTIATED = 1 << 0,
    ST_INIT = 1 << 1,
    ST_STEP = 1 << 2,
    ST_TERMINATED = 1 << 3,
    ST_ERROR = 1 << 4
} fsm_state_t;

enum { LOG_ERROR, LOG_WARNING, LOG_CALLS, LOG_EVENTS, N_LOG_CATEGORIES };
static const char *LOG_CATEGORY_NAMES[N_LOG_CATEGORIES] = {
    "logStatusError", "logStatusWarning", "logCalls", "logEvents"};

/* Everything an FMU state holds: enough to continue bit-exactly. */
typedef struct {
    int32_t state;              /* fsm_state_t */
    int32_t stop_defined;
    int32_t last_step_status;
    double start_time, stop_time, time;
    double values[WF_NVARS];    /* parameters and inputs by value reference */
    double wd[NU];              /* input derivatives (order 1) */
    double x[NX];
} core_t;

typedef struct {
    double h;                   /* step size; 0 = empty slot */
    uint64_t last_use;
    double Phi[NX * NX], G0[NX * NU], G1[NX * NU];
} cache_entry_t;

typedef struct {
    uint32_t magic;
    core_t core;
} fmu_state_t;

#define STATE_MAGIC 0x57465354u   /* "WFST" */

typedef struct {
    core_t core;
    wf_plant_t plant;
    int plant_valid;
    cache_entry_t cache[CACHE_SIZE];
    uint64_t use_counter;
    char *name;
    fmi2CallbackFunctions cb;
    int log_on[N_LOG_CATEGORIES];
} instance_t;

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
    default: return "Unknown";
    }
}

/* Common prologue: non-null instance, call allowed in the current state. */
#define BEGIN(fname, allowed)                                                       \
    instance_t *inst = (instance_t *)c;                                             \
    if (!inst) return fmi2Error;                                                    \
    log_calls(inst, "%s", fname);                                                   \
    if (!(inst->core.state & (allowed)))                                            \
        return fail(inst, "%s: illegal call in state %s", fname, state_name(inst->core.state))

#define ALL_STATES (ST_INSTANTIATED | ST_INIT | ST_STEP | ST_TERMINATED | ST_ERROR)
#define SETTABLE (ST_INSTANTIATED | ST_INIT | ST_STEP)
#define GETTABLE (ST_INIT | ST_STEP | ST_TERMINATED | ST_ERROR)

/* ------------------------------------------------------------- helpers */

static void set_start_values(instance_t *inst)
{
    core_t *k = &inst->core;
    memset(k, 0, sizeof *k);
    for (int vr = 0; vr < WF_NVARS; vr++) k->values[vr] = WF_VARIABLES[vr].start;
    k->state = ST_INSTANTIATED;
    k->last_step_status = fmi2OK;
    inst->plant_valid = 0;
    for (int i = 0; i < CACHE_SIZE; i++) inst->cache[i].h = 0.0;
}

static void invalidate_cache(instance_t *inst)
{
    for (int i = 0; i < CACHE_SIZE; i++) inst->cache[i].h = 0.0;
}

/* Check the parameters in values and build the plant into *pl. */
static int build_plant(instance_t *inst, const char *fname, const double *values, wf_plant_t *pl)
{
    char msg[MSG_LEN];
    if (wf_check_parameters(values, msg, sizeof msg) != 0 ||
        wf_state_space(values, pl, msg, sizeof msg) != 0) {
        fail(inst, "%s: %s", fname, msg);
        return -1;
    }
    return 0;
}

/* In initialization mode the outputs are those of the initial state with the
 * current parameters and inputs. */
static int refresh_initial(instance_t *inst, const char *fname)
{
    if (inst->plant_valid) return 0;
    if (build_plant(inst, fname, inst->core.values, &inst->plant) != 0) return -1;
    memcpy(inst->core.x, inst->plant.x0, sizeof inst->core.x);
    inst->plant_valid = 1;
    return 0;
}

static double output_value(const instance_t *inst, int row)
{
    const double *Cr = &inst->plant.C[row * NX], *Dr = &inst->plant.D[row * NU];
    double y = 0.0;
    for (int j = 0; j < NX; j++) y += Cr[j] * inst->core.x[j];
    for (int j = 0; j < NU; j++) y += Dr[j] * inst->core.values[WF_INPUT_VRS[j]];
    return y;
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
    tmp.cb = *functions;
    tmp.name = (char *)(instanceName ? instanceName : "?");
    if (!functions->allocateMemory || !functions->freeMemory) {
        fail(&tmp, "fmi2Instantiate: allocateMemory and freeMemory callbacks are required");
        return NULL;
    }
    if (!instanceName || !instanceName[0]) {
        fail(&tmp, "fmi2Instantiate: instanceName is missing or empty");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        fail(&tmp, "fmi2Instantiate: %s supports co-simulation only (fmuType=%d)",
             WF_MODEL_IDENTIFIER, (int)fmuType);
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
    inst->cb = *functions;
    n = strlen(instanceName) + 1;
    inst->name = (char *)functions->allocateMemory(n, 1);
    if (!inst->name) {
        fail(&tmp, "fmi2Instantiate: out of memory (instance name)");
        functions->freeMemory(inst);
        return NULL;
    }
    memcpy(inst->name, instanceName, n);
    for (int i = 0; i < N_LOG_CATEGORIES; i++) inst->log_on[i] = loggingOn ? 1 : 0;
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
    inst->plant_valid = 0;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    BEGIN("fmi2ExitInitializationMode", ST_INIT);
    inst->plant_valid = 0;
    if (refresh_initial(inst, "fmi2ExitInitializationMode") != 0) return fmi2Error;
    invalidate_cache(inst);
    inst->core.time = inst->core.start_time;
    inst->core.state = ST_STEP;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2Terminate(fmi2Component c)
{
    BEGIN("fmi2Terminate", ST_STEP);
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

FMI2_Export fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                   fmi2Real value[])
{
    BEGIN("fmi2GetReal", GETTABLE);
    if (nvr == 0) return fmi2OK;
    if (!vr || !value) return fail(inst, "fmi2GetReal: %s is NULL", vr ? "value" : "vr");
    for (size_t i = 0; i < nvr; i++) {
        const wf_variable_t *var;
        if (check_vr(inst, "fmi2GetReal", vr[i], WF_REAL) != 0) return fmi2Error;
        var = &WF_VARIABLES[vr[i]];
        if (var->causality == WF_OUTPUT) {
            if (inst->core.state == ST_INIT && refresh_initial(inst, "fmi2GetReal") != 0) return fmi2Error;
            if (!inst->plant_valid)
                return fail(inst, "fmi2GetReal: output %s is not available (no valid parameter set)", var->name);
            value[i] = output_value(inst, var->index);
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
    if (var->causality == WF_OUTPUT) {
        fail(inst, "%s: %s is an output and cannot be set", fname, var->name);
        return -1;
    }
    if (var->causality == WF_PARAMETER && var->variability == WF_FIXED &&
        !(inst->core.state & (ST_INSTANTIATED | ST_INIT))) {
        fail(inst, "%s: fixed parameter %s cannot be set after initialization", fname, var->name);
        return -1;
    }
    return 0;
}

/* Set a tunable parameter during stepping: rebuild the plant first, so that
 * a non-physical value is refused before it touches the instance. */
static fmi2Status set_tunable(instance_t *inst, fmi2ValueReference vr, double x)
{
    double values[WF_NVARS];
    wf_plant_t pl;
    memcpy(values, inst->core.values, sizeof values);
    values[vr] = x;
    if (build_plant(inst, "fmi2SetReal", values, &pl) != 0) return fmi2Error;
    inst->core.values[vr] = x;
    inst->plant = pl;
    invalidate_cache(inst);
    log_event(inst, "fmi2SetReal: %s changed at t = %.17g; step cache cleared", WF_VARIABLES[vr].name,
              inst->core.time);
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
        if (check_vr(inst, "fmi2SetReal", vr[i], WF_REAL) != 0) return fmi2Error;
        if (check_settable(inst, "fmi2SetReal", vr[i]) != 0) return fmi2Error;
        var = &WF_VARIABLES[vr[i]];
        if (!isfinite(value[i])) {
            char xs[40];
            wf_format_real(value[i], xs, sizeof xs);
            return fail(inst, "fmi2SetReal: %s %s = %s is not finite",
                        var->causality == WF_INPUT ? "input" : "parameter", var->name, xs);
        }
        if (var->causality == WF_PARAMETER && inst->core.state == ST_STEP) {
            if (set_tunable(inst, vr[i], value[i]) != fmi2OK) return fmi2Error;
        } else {
            inst->core.values[vr[i]] = value[i];
            if (var->causality == WF_PARAMETER) inst->plant_valid = 0;
        }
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
        inst->core.values[vr[i]] = (double)value[i];
        inst->plant_valid = 0;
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

#define FMUSTATE_STATES (ST_INSTANTIATED | ST_INIT | ST_STEP | ST_TERMINATED)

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
static fmi2Status restore_core(instance_t *inst, const char *fname, const core_t *k)
{
    wf_plant_t pl;
    int have_plant = 0;
    if (k->state != ST_INSTANTIATED && k->state != ST_INIT && k->state != ST_STEP && k->state != ST_TERMINATED)
        return fail(inst, "%s: the FMU state holds an invalid machine state %d", fname, (int)k->state);
    if (k->state == ST_STEP || k->state == ST_TERMINATED) {
        if (build_plant(inst, fname, k->values, &pl) != 0) return fmi2Error;
        have_plant = 1;
    }
    inst->core = *k;
    inst->plant_valid = 0;
    if (have_plant) {
        inst->plant = pl;
        inst->plant_valid = 1;
    }
    invalidate_cache(inst);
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

/* Serialised layout (little-endian host order):
 *   magic[8] = "WFLAPST\0" | u32 version | u32 n_values | u32 nx | u32 nu |
 *   u64 total size | u64 FNV-1a checksum of the payload | payload
 *   payload: i32 state, stop_defined, last_step_status;
 *            f64 start_time, stop_time, time, values[n_values], wd[nu], x[nx] */
static const char SER_MAGIC[8] = {'W', 'F', 'L', 'A', 'P', 'S', 'T', 0};
#define SER_VERSION 1u
#define SER_HEADER (8 + 4 * 4 + 8 + 8)
#define SER_PAYLOAD (3 * 4 + 8 * (3 + WF_NVARS + NU + NX))
#define SER_SIZE (SER_HEADER + SER_PAYLOAD)

static uint64_t fnv1a(const unsigned char *p, size_t n)
{
    uint64_t h = 14695981039346656037ull;
    for (size_t i = 0; i < n; i++) {
        h ^= p[i];
        h *= 1099511628211ull;
    }
    return h;
}

static unsigned char *put(unsigned char *p, const void *src, size_t n)
{
    memcpy(p, src, n);
    return p + n;
}

static const unsigned char *get(const unsigned char *p, void *dst, size_t n)
{
    memcpy(dst, p, n);
    return p + n;
}

FMI2_Export fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    BEGIN("fmi2SerializedFMUstateSize", ALL_STATES);
    if (!FMUstate || ((fmu_state_t *)FMUstate)->magic != STATE_MAGIC)
        return fail(inst, "fmi2SerializedFMUstateSize: FMUstate is NULL or not a state of this FMU");
    if (!size) return fail(inst, "fmi2SerializedFMUstateSize: size is NULL");
    *size = SER_SIZE;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate,
                                             fmi2Byte serializedState[], size_t size)
{
    const fmu_state_t *s = (const fmu_state_t *)FMUstate;
    unsigned char *p, *payload;
    uint32_t u32;
    uint64_t u64;
    BEGIN("fmi2SerializeFMUstate", ALL_STATES);
    if (!s || s->magic != STATE_MAGIC)
        return fail(inst, "fmi2SerializeFMUstate: FMUstate is NULL or not a state of this FMU");
    if (!serializedState) return fail(inst, "fmi2SerializeFMUstate: serializedState is NULL");
    if (size < SER_SIZE)
        return fail(inst, "fmi2SerializeFMUstate: buffer of %u bytes is too small (%u needed)",
                    (unsigned)size, (unsigned)SER_SIZE);
    p = (unsigned char *)serializedState;
    p = put(p, SER_MAGIC, 8);
    u32 = SER_VERSION; p = put(p, &u32, 4);
    u32 = WF_NVARS; p = put(p, &u32, 4);
    u32 = NX; p = put(p, &u32, 4);
    u32 = NU; p = put(p, &u32, 4);
    u64 = SER_SIZE; p = put(p, &u64, 8);
    p += 8;                                /* checksum, written last */
    payload = p;
    p = put(p, &s->core.state, 4);
    p = put(p, &s->core.stop_defined, 4);
    p = put(p, &s->core.last_step_status, 4);
    p = put(p, &s->core.start_time, 8);
    p = put(p, &s->core.stop_time, 8);
    p = put(p, &s->core.time, 8);
    p = put(p, s->core.values, sizeof s->core.values);
    p = put(p, s->core.wd, sizeof s->core.wd);
    p = put(p, s->core.x, sizeof s->core.x);
    u64 = fnv1a(payload, SER_PAYLOAD);
    memcpy(payload - 8, &u64, 8);
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[],
                                               size_t size, fmi2FMUstate *FMUstate)
{
    const unsigned char *p = (const unsigned char *)serializedState;
    const char *fn = "fmi2DeSerializeFMUstate";
    char magic[8];
    uint32_t version, nvals, nx, nu;
    uint64_t total, checksum;
    core_t k;
    fmu_state_t *s;
    char msg[MSG_LEN];
    BEGIN("fmi2DeSerializeFMUstate", ALL_STATES);
    if (!serializedState) return fail(inst, "%s: serializedState is NULL", fn);
    if (!FMUstate) return fail(inst, "%s: FMUstate is NULL", fn);
    if (size < SER_HEADER) return fail(inst, "%s: truncated state (%u bytes, header needs %u)", fn,
                                       (unsigned)size, (unsigned)SER_HEADER);
    p = get(p, magic, 8);
    if (memcmp(magic, SER_MAGIC, 8) != 0) return fail(inst, "%s: not a %s state (bad magic)", fn, WF_MODEL_IDENTIFIER);
    p = get(p, &version, 4);
    p = get(p, &nvals, 4);
    p = get(p, &nx, 4);
    p = get(p, &nu, 4);
    p = get(p, &total, 8);
    p = get(p, &checksum, 8);
    if (version != SER_VERSION) return fail(inst, "%s: unsupported state version %u (expected %u)", fn,
                                            (unsigned)version, SER_VERSION);
    if (nvals != WF_NVARS || nx != NX || nu != NU)
        return fail(inst, "%s: state of another model (%u variables, %u states, %u inputs)", fn,
                    (unsigned)nvals, (unsigned)nx, (unsigned)nu);
    if (total != SER_SIZE || size != SER_SIZE)
        return fail(inst, "%s: wrong size: %u bytes given, header says %u, expected %u", fn,
                    (unsigned)size, (unsigned)total, (unsigned)SER_SIZE);
    if (fnv1a(p, SER_PAYLOAD) != checksum) return fail(inst, "%s: checksum mismatch (corrupted state)", fn);
    memset(&k, 0, sizeof k);
    p = get(p, &k.state, 4);
    p = get(p, &k.stop_defined, 4);
    p = get(p, &k.last_step_status, 4);
    p = get(p, &k.start_time, 8);
    p = get(p, &k.stop_time, 8);
    p = get(p, &k.time, 8);
    p = get(p, k.values, sizeof k.values);
    p = get(p, k.wd, sizeof k.wd);
    get(p, k.x, sizeof k.x);
    /* Even with a good checksum, trust nothing: check every field. */
    if (k.state != ST_INSTANTIATED && k.state != ST_INIT && k.state != ST_STEP && k.state != ST_TERMINATED)
        return fail(inst, "%s: invalid machine state %d", fn, (int)k.state);
    if (!isfinite(k.start_time) || !isfinite(k.stop_time) || !isfinite(k.time))
        return fail(inst, "%s: non-finite time in state", fn);
    for (int i = 0; i < WF_NVARS; i++)
        if (!isfinite(k.values[i])) return fail(inst, "%s: %s is not finite in state", fn, WF_VARIABLES[i].name);
    for (int i = 0; i < NU; i++)
        if (!isfinite(k.wd[i])) return fail(inst, "%s: input derivative %d not finite in state", fn, i);
    for (int i = 0; i < NX; i++)
        if (!isfinite(k.x[i])) return fail(inst, "%s: state x%d not finite in state", fn, i);
    if ((k.state == ST_STEP || k.state == ST_TERMINATED) && wf_check_parameters(k.values, msg, sizeof msg) != 0)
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

/* ------------------------------------------------- not provided by CS FMU */

FMI2_Export fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                                    size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                                    size_t nKnown, const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    BEGIN("fmi2GetDirectionalDerivative", ALL_STATES);
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    return fail(inst, "fmi2GetDirectionalDerivative: not provided (providesDirectionalDerivative=false)");
}

/* ---------------------------------------------------------- co-simulation */

FMI2_Export fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                                   const fmi2Integer order[], const fmi2Real value[])
{
    BEGIN("fmi2SetRealInputDerivatives", SETTABLE);
    if (nvr == 0) return fmi2OK;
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
    if (nvr == 0) return fmi2OK;
    return fail(inst, "fmi2GetRealOutputDerivatives: not provided (maxOutputDerivativeOrder=0)");
}

/* Phi, Gamma0, Gamma1 for step h from one exponential of the augmented matrix
 * [[A, B, 0], [0, 0, I], [0, 0, 0]] h (as model.discretize). */
static const cache_entry_t *discretization(instance_t *inst, double h)
{
    cache_entry_t *e = NULL;
    double E[NAUG * NAUG], F[NAUG * NAUG];
    int rc;
    for (int i = 0; i < CACHE_SIZE; i++) {
        if (inst->cache[i].h == h) {
            inst->cache[i].last_use = ++inst->use_counter;
            return &inst->cache[i];
        }
    }
    for (int i = 0; i < CACHE_SIZE; i++)      /* least recently used slot */
        if (!e || inst->cache[i].last_use < e->last_use) e = &inst->cache[i];
    memset(E, 0, sizeof E);
    for (int i = 0; i < NX; i++) {
        for (int j = 0; j < NX; j++) E[i * NAUG + j] = inst->plant.A[i * NX + j] * h;
        for (int j = 0; j < NU; j++) E[i * NAUG + NX + j] = inst->plant.B[i * NU + j] * h;
    }
    for (int j = 0; j < NU; j++) E[(NX + j) * NAUG + NX + NU + j] = h;
    rc = linalg_expm(NAUG, E, F);
    if (rc != 0) {
        fail(inst, "fmi2DoStep: matrix exponential failed for step %.17g (code %d)", h, rc);
        return NULL;
    }
    for (int i = 0; i < NX; i++) {
        for (int j = 0; j < NX; j++) e->Phi[i * NX + j] = F[i * NAUG + j];
        for (int j = 0; j < NU; j++) {
            e->G0[i * NU + j] = F[i * NAUG + NX + j];
            e->G1[i * NU + j] = F[i * NAUG + NX + NU + j];
        }
    }
    e->h = h;
    e->last_use = ++inst->use_counter;
    log_event(inst, "fmi2DoStep: discretised for step size %.17g", h);
    return e;
}

FMI2_Export fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                                  fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    const double t = currentCommunicationPoint, h = communicationStepSize;
    const cache_entry_t *e;
    double w[NU], xn[NX];
    core_t *k;
    BEGIN("fmi2DoStep", ST_STEP);
    (void)noSetFMUStatePriorToCurrentPoint;
    k = &inst->core;
    if (!isfinite(t)) return fail(inst, "fmi2DoStep: currentCommunicationPoint = %g is not finite", t);
    if (!(h > 0) || !isfinite(h))
        return fail(inst, "fmi2DoStep: communicationStepSize = %.17g must be finite and > 0", h);
    if (fabs(t - k->time) > TIME_RTOL * fmax(1.0, fabs(k->time)))
        return fail(inst, "fmi2DoStep: currentCommunicationPoint = %.17g does not match the FMU's time %.17g",
                    t, k->time);
    if (k->stop_defined && t + h > k->stop_time + TIME_RTOL * fmax(1.0, fabs(k->stop_time)))
        return fail(inst, "fmi2DoStep: step to t = %.17g goes past stopTime = %.17g", t + h, k->stop_time);
    e = discretization(inst, h);
    if (!e) return fmi2Error;
    for (int j = 0; j < NU; j++) w[j] = k->values[WF_INPUT_VRS[j]];
    for (int i = 0; i < NX; i++) {
        const double *P = &e->Phi[i * NX], *G0 = &e->G0[i * NU], *G1 = &e->G1[i * NU];
        double s = 0.0;
        for (int j = 0; j < NX; j++) s += P[j] * k->x[j];
        for (int j = 0; j < NU; j++) s += G0[j] * w[j] + G1[j] * k->wd[j];
        xn[i] = s;
    }
    for (int i = 0; i < NX; i++) {
        if (!isfinite(xn[i])) {
            k->last_step_status = fmi2Error;
            return fail(inst, "fmi2DoStep: state %d is not finite after the step to t = %.17g", i, t + h);
        }
    }
    memcpy(k->x, xn, sizeof xn);
    /* First-order hold: the inputs now stand at the end of the step. */
    for (int j = 0; j < NU; j++) k->values[WF_INPUT_VRS[j]] = w[j] + h * k->wd[j];
    k->time = t + h;
    k->last_step_status = fmi2OK;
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
    if (!value) return fail(inst, "fmi2GetStatus: value is NULL");
    if (s != fmi2DoStepStatus)
        return fail(inst, "fmi2GetStatus: status kind %d not available (only fmi2DoStepStatus)", (int)s);
    *value = (fmi2Status)inst->core.last_step_status;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    BEGIN("fmi2GetRealStatus", ST_STEP | ST_TERMINATED);
    if (!value) return fail(inst, "fmi2GetRealStatus: value is NULL");
    if (s != fmi2LastSuccessfulTime)
        return fail(inst, "fmi2GetRealStatus: status kind %d not available (only fmi2LastSuccessfulTime)", (int)s);
    *value = inst->core.time;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    BEGIN("fmi2GetIntegerStatus", ST_STEP | ST_TERMINATED);
    (void)value;
    return fail(inst, "fmi2GetIntegerStatus: status kind %d not available (FMI 2.0 defines no integer status)",
                (int)s);
}

FMI2_Export fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    BEGIN("fmi2GetBooleanStatus", ST_STEP | ST_TERMINATED);
    if (!value) return fail(inst, "fmi2GetBooleanStatus: value is NULL");
    if (s != fmi2Terminated)
        return fail(inst, "fmi2GetBooleanStatus: status kind %d not available (only fmi2Terminated)", (int)s);
    *value = fmi2False;   /* the plant never asks to end the simulation */
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    BEGIN("fmi2GetStringStatus", ST_STEP | ST_TERMINATED);
    (void)value;
    return fail(inst, "fmi2GetStringStatus: status kind %d not available (no asynchronous step is ever pending)",
                (int)s);
}
