/* A small, correct FMI 2.0 co-simulation FMU for tests/test_check_defects.py,
 * and, with one -D flag, the same FMU with exactly one defect that `wingflap
 * check` must catch (and no other).  x' = u - x stepped exactly (zero-order
 * hold: x <- u + (x - u) e^-h), one state per instance.
 * Variables: x output (vr 0), u input (vr 1), c constant = 2 (vr 2).
 *
 *   -DHANG_DOSTEP      fmi2DoStep from t = 0.3 s never returns
 *   -DEXTRA_SYMBOL     exports a global helper function beside fmi2*
 *   -DIGNORE_STEP      fmi2DoStep makes its own 0.01 s step, whatever it is asked
 *   -DIGNORE_START     fmi2SetupExperiment's startTime ignored: its clock starts at 0
 *   -DACCEPT_CONSTANT  fmi2SetReal on the constant c returns fmi2OK
 *   -DACCEPT_OUTPUT    fmi2SetReal on the output x returns fmi2OK (and sets it)
 *   -DCRASH_NULL       no check of the instance pointer: a NULL instance crashes
 *   -DLEAK             fmi2FreeInstance forgets to free the instance
 *   -DUSE_AFTER_FREE   fmi2FreeInstance reads the instance after freeing it
 */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>
#include "fmi2Functions.h"

#define GUID "{8c4e810f-3df3-4a00-8276-176fa3c9d000}"
enum { VR_X = 0, VR_U = 1, VR_C = 2 };
enum { INSTANTIATED, INITIALISATION, STEPPING, TERMINATED };

typedef struct {
    double x, u, time, start;
    int state;
    fmi2CallbackFunctions cb;
    char name[64];
} Inst;

#ifdef EXTRA_SYMBOL
int defect_helper_table_size(void) { return 42; }
#endif

static fmi2Status refuse(Inst *in, const char *why)
{
    if (in && in->cb.logger) in->cb.logger(in->cb.componentEnvironment, in->name, fmi2Error, "logStatusError", why);
    return fmi2Error;
}

#ifdef CRASH_NULL
#define CHECK(c) Inst *in = (Inst *)(c)
#else
#define CHECK(c) Inst *in = (Inst *)(c); if (!in) return fmi2Error
#endif

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[])
{ (void)on; (void)n; (void)cat; CHECK(c); (void)in; return fmi2OK; }

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String res,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean log)
{
    Inst *in;
    (void)res; (void)visible; (void)log;
    if (type != fmi2CoSimulation || !guid || strcmp(guid, GUID) != 0 || !cb) return NULL;
    in = calloc(1, sizeof *in);
    if (!in) return NULL;
    in->cb = *cb;
    strncpy(in->name, name ? name : "?", sizeof in->name - 1);
    in->x = 1.0;
    return in;
}

void fmi2FreeInstance(fmi2Component c)
{
    Inst *in = (Inst *)c;
    if (!in) return;
#if defined(LEAK)
    in->state = TERMINATED;
#elif defined(USE_AFTER_FREE)
    Inst *volatile stale = in;     /* volatile: the compiler would see the bug itself */
    free(in);
    if (stale->state == STEPPING) stale->x = 0;     /* reads and writes freed memory */
#else
    free(in);
#endif
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tol_on, fmi2Real tol, fmi2Real start,
                               fmi2Boolean stop_on, fmi2Real stop)
{
    (void)tol_on; (void)tol; (void)stop_on; (void)stop;
    CHECK(c);
    if (in->state != INSTANTIATED) return refuse(in, "fmi2SetupExperiment: only after fmi2Instantiate");
#ifdef IGNORE_START
    (void)start;
    in->start = in->time = 0.0;
#else
    in->start = in->time = start;
#endif
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{ CHECK(c); if (in->state != INSTANTIATED) return refuse(in, "not instantiated"); in->state = INITIALISATION; return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{ CHECK(c); if (in->state != INITIALISATION) return refuse(in, "not initialising"); in->state = STEPPING; return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { CHECK(c); in->state = TERMINATED; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c)
{ CHECK(c); in->state = INSTANTIATED; in->x = 1.0; in->u = 0.0; in->time = in->start = 0.0; return fmi2OK; }

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_prior)
{
    (void)no_prior;
    CHECK(c);
    if (in->state != STEPPING) return refuse(in, "fmi2DoStep: not initialised");
    if (!(h > 0)) return refuse(in, "fmi2DoStep: communicationStepSize must be > 0");
#if !defined(IGNORE_STEP) && !defined(IGNORE_START)
    if (fabs(t - in->time) > 1e-9 * fmax(1.0, fabs(t))) return refuse(in, "fmi2DoStep: not at the FMU's time");
#else
    (void)t;
#endif
#ifdef HANG_DOSTEP
    if (in->time >= 0.3 - 1e-9) for (;;) sleep(1);
#endif
#ifdef IGNORE_STEP
    h = 0.01;
#endif
    in->x = in->u + (in->x - in->u) * exp(-h);
    in->time += h;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) { CHECK(c); return refuse(in, "fmi2CancelStep: no asynchronous steps"); }

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[])
{
    CHECK(c);
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == VR_X) v[i] = in->x;
        else if (vr[i] == VR_U) v[i] = in->u;
        else if (vr[i] == VR_C) v[i] = 2.0;
        else return refuse(in, "fmi2GetReal: unknown value reference");
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[])
{
    CHECK(c);
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == VR_U) in->u = v[i];
#ifdef ACCEPT_OUTPUT
        else if (vr[i] == VR_X) in->x = v[i];
#endif
#ifdef ACCEPT_CONSTANT
        else if (vr[i] == VR_C) continue;
#endif
        else return refuse(in, "fmi2SetReal: only the input u can be set");
    }
    return fmi2OK;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v)
{
    CHECK(c);
    if (s != fmi2LastSuccessfulTime) return fmi2Discard;
    *v = in->time;
    return fmi2OK;
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v)
{ CHECK(c); (void)in; if (s != fmi2Terminated) return fmi2Discard; *v = fmi2False; return fmi2OK; }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v)
{ CHECK(c); (void)in; (void)s; (void)v; return fmi2Discard; }
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v)
{ CHECK(c); (void)in; (void)s; (void)v; return fmi2Discard; }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v)
{ CHECK(c); (void)in; (void)s; (void)v; return fmi2Discard; }

#define NO_VARS(T, name) \
fmi2Status fmi2Get##name(fmi2Component c, const fmi2ValueReference vr[], size_t n, T v[]) \
{ CHECK(c); (void)vr; (void)v; return n ? refuse(in, "no such variable") : fmi2OK; } \
fmi2Status fmi2Set##name(fmi2Component c, const fmi2ValueReference vr[], size_t n, const T v[]) \
{ CHECK(c); (void)vr; (void)v; return n ? refuse(in, "no such variable") : fmi2OK; }
NO_VARS(fmi2Integer, Integer)
NO_VARS(fmi2Boolean, Boolean)
NO_VARS(fmi2String, String)

/* the FMU state: a copy of the instance's numbers */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s)
{ CHECK(c); Inst *copy = malloc(sizeof *copy); if (!copy) return fmi2Error; *copy = *in; *s = copy; return fmi2OK; }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s)
{ CHECK(c); const Inst *k = s; if (!k) return fmi2Error; in->x = k->x; in->u = k->u; in->time = k->time; in->state = k->state; return fmi2OK; }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { CHECK(c); (void)in; free(*s); *s = NULL; return fmi2OK; }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n)
{ CHECK(c); (void)in; (void)s; *n = sizeof(Inst); return fmi2OK; }
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n)
{ CHECK(c); (void)in; if (n != sizeof(Inst)) return fmi2Error; memcpy(b, s, n); return fmi2OK; }
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s)
{ CHECK(c); Inst *k; if (n != sizeof(Inst) || !(k = malloc(n))) return refuse(in, "bad size"); memcpy(k, b, n); *s = k; return fmi2OK; }

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real du[], fmi2Real dz[])
{ CHECK(c); (void)u; (void)nu; (void)z; (void)nz; (void)du; (void)dz; return refuse(in, "no directional derivatives"); }
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer o[], const fmi2Real v[])
{ CHECK(c); (void)vr; (void)n; (void)o; (void)v; return refuse(in, "no input derivatives"); }
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer o[], fmi2Real v[])
{ CHECK(c); (void)vr; (void)n; (void)o; (void)v; return refuse(in, "no output derivatives"); }
