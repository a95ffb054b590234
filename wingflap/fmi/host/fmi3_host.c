/*
 * fmi3_host.c -- a plain C host for FMI 3.0 co-simulation FMUs: the twin of
 * fmi2_host.c (the same spec file, sequence and output format: host_common.h).
 *
 * Shipped inside the wingflap package and compiled with the system cc by
 * wingflap.host.compile_host3 (used by `wingflap check`, its `host` check of
 * an FMI 3.0 FMU, and the tests).
 *
 * Usage:  fmi3_host SPEC
 *
 * The spec file as in host_common.h; in FMI 3.0:
 *
 *   library    /abs/binaries/x86_64-linux/X.so
 *   guid       {...}              the instantiationToken
 *   resources  /abs/resources/    a native path with a trailing '/' (FMI 3.0
 *                                 passes a path, not a URI as FMI 2.0 does)
 *   param, input, output types: R Float64, I Int32, L Int64 (and Enumeration),
 *               B Boolean; scalars only (arrays and other types are neither
 *               set nor read)
 *   bench      0     accepted for the spec format's sake; must be 0 (no timing here)
 *
 * The sequence's FMI calls:
 *   1. fmi3InstantiateCoSimulation N times (visible false, eventModeUsed
 *      false, earlyReturnAllowed false, no intermediate update); set every
 *      parameter and input; fmi3EnterInitializationMode with the stop time;
 *      fmi3ExitInitializationMode (to Step Mode: no event mode);
 *   2. fmi3DoStep, fmi3GetFMUState half way;
 *   4. fmi3SetFMUState; fmi3SerializedFMUStateSize, fmi3SerializeFMUState,
 *      fmi3FreeFMUState, fmi3DeserializeFMUState, fmi3SetFMUState;
 *   5. fmi3Reset, initialise, fmi3Terminate, fmi3FreeInstance.
 * A step that returns earlyReturn = true (not allowed here), or fmi3Discard
 * without terminateSimulation, is a failure; terminateSimulation = true is a
 * legal end of the run (FMI 3.0 4.2.2): every run then stops there.  The
 * library must export the functions the spec uses (the typed getters and
 * setters of its variables, the FMU-state functions as far as claimed) and
 * fmi3GetVersion must give "3.0".
 *
 * Output: that of host_common.h, and
 *   ok load ...               the library loaded, fmi3GetVersion = "3.0"
 *
 * Build: cc -std=c99 -O2 -Wall -Wextra -Werror -I<fmpy>/c-code fmi3_host.c -ldl -lm
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <stdio.h>
#include <string.h>

#include "fmi3Functions.h"

/* What host_common.h asks of a host (see its head). */
typedef struct {
    void *dl;
#define FMI3_FN(name) fmi3##name##TYPE *name
    FMI3_FN(GetVersion); FMI3_FN(InstantiateCoSimulation); FMI3_FN(FreeInstance);
    FMI3_FN(EnterInitializationMode); FMI3_FN(ExitInitializationMode);
    FMI3_FN(Terminate); FMI3_FN(Reset); FMI3_FN(DoStep);
    FMI3_FN(GetFloat64); FMI3_FN(GetInt32); FMI3_FN(GetInt64); FMI3_FN(GetBoolean);
    FMI3_FN(SetFloat64); FMI3_FN(SetInt32); FMI3_FN(SetInt64); FMI3_FN(SetBoolean);
    FMI3_FN(GetFMUState); FMI3_FN(SetFMUState); FMI3_FN(FreeFMUState);
    FMI3_FN(SerializedFMUStateSize); FMI3_FN(SerializeFMUState); FMI3_FN(DeserializeFMUState);
#undef FMI3_FN
} Api;
typedef fmi3ValueReference ValueReference;
#define VAR_TYPES "RILB"
#define HAS_BENCH 0
#define FMI "fmi3"
#define FMU_STATE "FMUState"
#define DESERIALIZE "Deserialize"
#define INSTANTIATED "instantiated (co-simulation, no event mode, no early return)"
/* a full run's stage message says where the run ended */
#define END_TIME(steps) (spec.start + (steps) * spec.step)

#include "host_common.h"

/* FMI 3.0 hands the message over formatted; the instance environment is the
 * Inst (its label names the instance). */
static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message)
{
    const Inst *in = (const Inst *)env;
    if (status >= fmi3Error) logged_errors++;
    fprintf(stderr, "[host[%s]] status %d %s: %s\n", in ? in->label : "?", (int)status,
            category ? category : "", message ? message : "(null)");
}

/* --------------------------------------------------------------- library */

static int open_library(void)
{
    int missing = 0;
    const char *version;
    memset(&api, 0, sizeof api);
    api.dl = dlopen(spec.library, RTLD_NOW | RTLD_LOCAL);
    if (!api.dl) { report(0, "load", "dlopen %s: %s", spec.library, dlerror()); return 0; }
#define LOAD(name, needed) do { \
        *(void **)(&api.name) = dlsym(api.dl, "fmi3" #name); \
        if (!api.name && (needed)) { report(0, "load", "missing symbol fmi3" #name); missing++; } \
    } while (0)
    LOAD(GetVersion, 1); LOAD(InstantiateCoSimulation, 1); LOAD(FreeInstance, 1);
    LOAD(EnterInitializationMode, 1); LOAD(ExitInitializationMode, 1);
    LOAD(Terminate, 1); LOAD(Reset, 1); LOAD(DoStep, 1);
    /* the typed getters and setters: needed where the spec has a variable of that type */
    {
        int has[256] = {0};
        for (int i = 0; i < spec.n_params; i++) has[(unsigned char)spec.params[i].type] |= 2;
        for (int i = 0; i < spec.n_inputs; i++) has[(unsigned char)spec.inputs[i].type] |= 2;
        for (int i = 0; i < spec.n_outputs; i++) has[(unsigned char)spec.outputs[i].type] |= 1;
        LOAD(GetFloat64, has['R'] & 1); LOAD(SetFloat64, has['R'] & 2);
        LOAD(GetInt32, has['I'] & 1); LOAD(SetInt32, has['I'] & 2);
        LOAD(GetInt64, has['L'] & 1); LOAD(SetInt64, has['L'] & 2);
        LOAD(GetBoolean, has['B'] & 1); LOAD(SetBoolean, has['B'] & 2);
    }
    /* the FMU-state functions: needed as far as the FMU claims them */
    LOAD(GetFMUState, spec.can_get_set); LOAD(SetFMUState, spec.can_get_set);
    LOAD(FreeFMUState, spec.can_get_set);
    LOAD(SerializedFMUStateSize, spec.can_serialize); LOAD(SerializeFMUState, spec.can_serialize);
    LOAD(DeserializeFMUState, spec.can_serialize);
#undef LOAD
    if (missing) return 0;
    version = api.GetVersion();
    if (!version || strcmp(version, fmi3Version) != 0) {
        report(0, "load", "fmi3GetVersion() = \"%s\", expected \"%s\"", version ? version : "(null)", fmi3Version);
        return 0;
    }
    report(1, "load", "%s, fmi3GetVersion() = \"%s\"", spec.library, version);
    return 1;
}

/* ------------------------------------------------------------- variables */

static int set_var(const Inst *in, const Var *v, double x)
{
    if (v->type == 'R') { fmi3Float64 r = x; return api.SetFloat64(in->c, &v->vr, 1, &r, 1); }
    if (v->type == 'I') { fmi3Int32 k = (fmi3Int32)x; return api.SetInt32(in->c, &v->vr, 1, &k, 1); }
    if (v->type == 'L') { fmi3Int64 k = (fmi3Int64)x; return api.SetInt64(in->c, &v->vr, 1, &k, 1); }
    fmi3Boolean b = x != 0;
    return api.SetBoolean(in->c, &v->vr, 1, &b, 1);
}

static int get_var(const Inst *in, const Var *v, double *x)
{
    fmi3Status st;
    if (v->type == 'R') { fmi3Float64 r = 0; st = api.GetFloat64(in->c, &v->vr, 1, &r, 1); *x = r; }
    else if (v->type == 'I') { fmi3Int32 k = 0; st = api.GetInt32(in->c, &v->vr, 1, &k, 1); *x = k; }
    else if (v->type == 'L') { fmi3Int64 k = 0; st = api.GetInt64(in->c, &v->vr, 1, &k, 1); *x = (double)k; }
    else { fmi3Boolean b = 0; st = api.GetBoolean(in->c, &v->vr, 1, &b, 1); *x = b; }
    return st;
}

/* ------------------------------------------------------------------ runs */

static int new_instance(Inst *in, const char *name)
{
    /* no event mode, no early return, no intermediate update: the plain
     * step-by-step importer every FMI 3.0 CS FMU must support */
    in->c = api.InstantiateCoSimulation(name, spec.guid, spec.resources, fmi3False,
                                        spec.log ? fmi3True : fmi3False, fmi3False, fmi3False,
                                        NULL, 0, (fmi3InstanceEnvironment)in, logger, NULL);
    if (!in->c) { call_failed(in->label, "fmi3InstantiateCoSimulation returned NULL"); return 0; }
    return 1;
}

static int initialise(Inst *in, int stop_defined)
{
    return set_vars(in, spec.params, spec.n_params, spec.start)
        && set_vars(in, spec.inputs, spec.n_inputs, spec.start)
        && call_ok(api.EnterInitializationMode(in->c, fmi3False, 0.0, spec.start,
                                               stop_defined ? fmi3True : fmi3False, spec.stop), in,
                   "fmi3EnterInitializationMode")
        && call_ok(api.ExitInitializationMode(in->c), in, "fmi3ExitInitializationMode");
}

/* terminateSimulation = true is the FMU's end of the run (FMI 3.0 4.2.2: a
 * legal end): with fmi3OK the step that asked was made (end_steps = k + 1,
 * the run ends after it), with fmi3Discard it was not (end_steps = k). */
static int do_step(Inst *in, long k, double t)
{
    fmi3Boolean event = fmi3False, terminate = fmi3False, early = fmi3False;
    fmi3Float64 last = t;
    fmi3Status st = api.DoStep(in->c, t, spec.step, fmi3True, &event, &terminate, &early, &last);
    long end;
    (void)event;    /* eventModeUsed = false: the FMU handles its events itself */
    if (st > fmi3Discard) return call_ok(st, in, "fmi3DoStep(t=%.17g, h=%g)", t, spec.step);
    if (early) {
        call_failed(in->label, "fmi3DoStep(t=%.17g, h=%g) returned earlyReturn = true (lastSuccessfulTime "
                    "%.17g), but the host instantiated it with earlyReturnAllowed = false", t, spec.step, last);
        return 0;
    }
    if (!terminate) {
        if (st == fmi3Discard) {
            call_failed(in->label, "fmi3DoStep(t=%.17g, h=%g) returned fmi3Discard but the FMU does not ask "
                        "to terminate (terminateSimulation = false): a step it cannot make", t, spec.step);
            return 0;
        }
        return 1;
    }
    end = st == fmi3Discard ? k : k + 1;
    if (end_steps >= 0) {
        if (end == end_steps) return 1;   /* the last step of a run cut to the FMU's end: asks again */
        /* legal at any step (FMI 3.0 4.2.2); the caller leaves this run uncompared */
        report(1, "end", "fmi3DoStep(t=%.17g) asks to terminate after %ld steps, an earlier run after %ld: "
               "this run is not compared", t, end, end_steps);
        short_end = end;
        return 0;
    }
    end_steps = end;
    ended_early = 1;
    report(1, "end", "the FMU ends the run at t = %.17g: fmi3DoStep returned status %d with "
           "terminateSimulation = true (legal, FMI 3.0 4.2.2); every run stops there",
           st == fmi3Discard ? t : t + spec.step, (int)st);
    return 0;
}

int main(int argc, char **argv)
{
    return host_main(argc, argv, "fmi3_host.c");
}
