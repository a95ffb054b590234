/*
 * fmi2_host.c -- a plain C host for FMI 2.0 co-simulation FMUs.
 *
 * Shipped inside the wingflap package and compiled with the system cc by
 * wingflap.host.compile_host (used by `wingflap check`, the tests and the
 * benchmarks), so that every FMU is also exercised by a host that is not
 * Python (a pythonfmu FMU must then bring up its own interpreter: see
 * wingflap.host.python_preload_env).
 *
 * Usage:  fmi2_host SPEC
 *
 * The spec file, the sequence and the output are those of host_common.h
 * (shared with fmi3_host.c).  In FMI 2.0:
 *
 *   library    /abs/binaries/linux64/X.so
 *   guid       {...}
 *   resources  file:///abs/resources/   (a URI)
 *   param, input, output types: R Real, I Integer (and Enumeration), B Boolean
 *   bench      N     instead of the sequence: time N doSteps           (0)
 *
 * The sequence's FMI calls: 1. fmi2Instantiate (fmi2CoSimulation, visible
 * false), fmi2SetupExperiment with the stop time, fmi2EnterInitializationMode,
 * fmi2ExitInitializationMode; 2. fmi2DoStep, fmi2GetFMUstate; 4.
 * fmi2SetFMUstate, fmi2SerializedFMUstateSize, fmi2SerializeFMUstate,
 * fmi2FreeFMUstate, fmi2DeSerializeFMUstate; 5. fmi2Reset, fmi2Terminate,
 * fmi2FreeInstance.  Every FMI 2.0 function must be exported, claimed or not.
 *
 * Output: that of host_common.h, and with bench N:
 *   BENCH <name> <ns>         doStep_ns, doStep_getAllOutputs_ns,
 *                             setInputs_doStep_getAllOutputs_ns, doStep_cache_miss_ns
 *
 * Build: cc -std=c99 -O2 -Wall -Wextra -Werror -I<fmpy>/c-code fmi2_host.c -ldl -lm
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fmi2Functions.h"

/* Under valgrind --tool=callgrind --collect-atstart=no, only the timed
 * set+step+get loop of the bench is counted: instructions per macro step, a
 * number that a loaded machine does not change.  No-ops otherwise. */
#if defined(__has_include)
#if __has_include(<valgrind/callgrind.h>)
#include <valgrind/callgrind.h>
#endif
#endif
#ifndef CALLGRIND_TOGGLE_COLLECT
#define CALLGRIND_TOGGLE_COLLECT
#endif

/* What host_common.h asks of a host (see its head). */
typedef struct {
    void *dl;
#define FMI2_FN(name) fmi2##name##TYPE *name
    FMI2_FN(Instantiate); FMI2_FN(FreeInstance); FMI2_FN(SetupExperiment);
    FMI2_FN(EnterInitializationMode); FMI2_FN(ExitInitializationMode);
    FMI2_FN(Terminate); FMI2_FN(Reset); FMI2_FN(DoStep);
    FMI2_FN(GetReal); FMI2_FN(GetInteger); FMI2_FN(GetBoolean);
    FMI2_FN(SetReal); FMI2_FN(SetInteger); FMI2_FN(SetBoolean);
    FMI2_FN(GetBooleanStatus); FMI2_FN(GetRealStatus);
#undef FMI2_FN
    /* the FMU-state functions under FMI 3.0's names (host_common.h calls them) */
    fmi2GetFMUstateTYPE *GetFMUState; fmi2SetFMUstateTYPE *SetFMUState; fmi2FreeFMUstateTYPE *FreeFMUState;
    fmi2SerializedFMUstateSizeTYPE *SerializedFMUStateSize; fmi2SerializeFMUstateTYPE *SerializeFMUState;
    fmi2DeSerializeFMUstateTYPE *DeserializeFMUState;
} Api;
typedef fmi2ValueReference ValueReference;
#define VAR_TYPES "RIB"
#define HAS_BENCH 1
#define FMI "fmi2"
#define FMU_STATE "FMUstate"
#define DESERIALIZE "DeSerialize"
#define INSTANTIATED "instantiated"
/* a full run's stage message says the stop time, also when the FMU ended it earlier */
#define END_TIME(steps) spec.stop

#include "host_common.h"

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

static void logger(fmi2ComponentEnvironment env, fmi2String instance,
                   fmi2Status status, fmi2String category, fmi2String message, ...)
{
    char buf[2048];
    va_list ap;
    (void)env;
    va_start(ap, message);
    vsnprintf(buf, sizeof buf, message ? message : "(null)", ap);
    va_end(ap);
    if (status >= fmi2Error) logged_errors++;
    fprintf(stderr, "[%s] status %d %s: %s\n", instance ? instance : "?", (int)status,
            category ? category : "", buf);
}

static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};

/* --------------------------------------------------------------- library */

static int open_library(void)
{
    int missing = 0;
    memset(&api, 0, sizeof api);
    api.dl = dlopen(spec.library, RTLD_NOW | RTLD_LOCAL);
    if (!api.dl) { report(0, "load", "dlopen %s: %s", spec.library, dlerror()); return 0; }
    /* FMI 2.0 requires every function to be exported, claimed or not */
#define LOAD_AS(member, name) do { \
        *(void **)(&api.member) = dlsym(api.dl, "fmi2" #name); \
        if (!api.member) { report(0, "load", "missing symbol fmi2" #name); missing++; } \
    } while (0)
#define LOAD(name) LOAD_AS(name, name)
    LOAD(Instantiate); LOAD(FreeInstance); LOAD(SetupExperiment);
    LOAD(EnterInitializationMode); LOAD(ExitInitializationMode);
    LOAD(Terminate); LOAD(Reset); LOAD(DoStep);
    LOAD(GetReal); LOAD(GetInteger); LOAD(GetBoolean);
    LOAD(SetReal); LOAD(SetInteger); LOAD(SetBoolean);
    LOAD_AS(GetFMUState, GetFMUstate); LOAD_AS(SetFMUState, SetFMUstate); LOAD_AS(FreeFMUState, FreeFMUstate);
    LOAD_AS(SerializedFMUStateSize, SerializedFMUstateSize); LOAD_AS(SerializeFMUState, SerializeFMUstate);
    LOAD_AS(DeserializeFMUState, DeSerializeFMUstate);
    LOAD(GetBooleanStatus); LOAD(GetRealStatus);
#undef LOAD
#undef LOAD_AS
    return missing == 0;
}

/* ------------------------------------------------------------- variables */

static int set_var(const Inst *in, const Var *v, double x)
{
    if (v->type == 'R') { fmi2Real r = x; return api.SetReal(in->c, &v->vr, 1, &r); }
    if (v->type == 'I') { fmi2Integer k = (fmi2Integer)x; return api.SetInteger(in->c, &v->vr, 1, &k); }
    fmi2Boolean b = x != 0;
    return api.SetBoolean(in->c, &v->vr, 1, &b);
}

static int get_var(const Inst *in, const Var *v, double *x)
{
    fmi2Status st;
    if (v->type == 'R') { fmi2Real r = 0; st = api.GetReal(in->c, &v->vr, 1, &r); *x = r; }
    else if (v->type == 'I') { fmi2Integer k = 0; st = api.GetInteger(in->c, &v->vr, 1, &k); *x = k; }
    else { fmi2Boolean b = 0; st = api.GetBoolean(in->c, &v->vr, 1, &b); *x = b; }
    return st;
}

/* ------------------------------------------------------------------ runs */

static int new_instance(Inst *in, const char *name)
{
    in->c = api.Instantiate(name, fmi2CoSimulation, spec.guid, spec.resources, &callbacks, fmi2False,
                            spec.log ? fmi2True : fmi2False);
    if (!in->c) { call_failed(in->label, "fmi2Instantiate returned NULL"); return 0; }
    return 1;
}

static int initialise(Inst *in, int stop_defined)
{
    return set_vars(in, spec.params, spec.n_params, spec.start)
        && set_vars(in, spec.inputs, spec.n_inputs, spec.start)
        && call_ok(api.SetupExperiment(in->c, fmi2False, 0.0, spec.start, stop_defined ? fmi2True : fmi2False,
                                       spec.stop), in, "fmi2SetupExperiment")
        && call_ok(api.EnterInitializationMode(in->c), in, "fmi2EnterInitializationMode")
        && call_ok(api.ExitInitializationMode(in->c), in, "fmi2ExitInitializationMode");
}

/* FMI 2.0 (4.2.3) lets a slave refuse a step with fmi2Discard and ask to
 * terminate (fmi2GetBooleanStatus(fmi2Terminated) = true), e.g. the
 * Reference-FMUs' Stair at 9 s: a legal end of the run (end_steps = k, the
 * refused step not made).  fmi2Discard without fmi2Terminated is a step the
 * FMU cannot make: a failure (this host never retries with smaller steps). */
static int do_step(Inst *in, long k, double t)
{
    fmi2Status st = api.DoStep(in->c, t, spec.step, fmi2True);
    fmi2Boolean terminated = fmi2False;
    if (st != fmi2Discard) return call_ok(st, in, "fmi2DoStep(t=%.17g, h=%g)", t, spec.step);
    if (!call_ok(api.GetBooleanStatus(in->c, fmi2Terminated, &terminated), in,
                 "fmi2GetBooleanStatus(fmi2Terminated) after fmi2Discard at t=%.17g", t))
        return 0;
    if (!terminated) {
        call_failed(in->label, "fmi2DoStep(t=%.17g, h=%g) returned fmi2Discard but the FMU does not ask to "
                    "terminate (fmi2Terminated = false): a step it cannot make", t, spec.step);
        return 0;
    }
    if (end_steps >= 0) {
        call_failed(in->label, "fmi2DoStep(t=%.17g) asks to terminate at step %ld, but an earlier run "
                    "ended at step %ld", t, k, end_steps);
        return 0;
    }
    end_steps = k;
    ended_early = 1;
    report(1, "end", "the FMU ends the run at t = %.17g: fmi2DoStep returned fmi2Discard with "
           "fmi2Terminated (legal, FMI 2.0 4.2.3); every run stops there", t);
    return 0;
}

/* doStep cost: fixed size (the FMU may cache its step matrices), with all
 * outputs read, and a new size every step (always a cache miss). */
static void bench(void)
{
    Inst in;
    long n = spec.bench, m = spec.bench < 2000 ? spec.bench : 2000;
    double t = spec.start, t0, dt;
    memset(&in, 0, sizeof in);
    if (!(instantiate(&in, "bench") && initialise(&in, 0)
          && call_ok(api.DoStep(in.c, t, spec.step, fmi2True), &in, "fmi2DoStep"))) {  /* warms the step cache */
        free_instances(&in, 1);
        return;
    }
    t += spec.step;
    t0 = now_s();
    for (long k = 0; k < n; k++) {
        api.DoStep(in.c, t, spec.step, fmi2True);
        t += spec.step;
    }
    dt = now_s() - t0;
    printf("BENCH doStep_ns %.1f\n", 1e9 * dt / n);
    t0 = now_s();
    for (long k = 0; k < n; k++) {
        api.DoStep(in.c, t, spec.step, fmi2True);
        t += spec.step;
        get_outputs(&in, NULL, t);
    }
    dt = now_s() - t0;
    printf("BENCH doStep_getAllOutputs_ns %.1f\n", 1e9 * dt / n);
    /* a controller's cost per macro step as a master pays it: every Real
     * input set in one fmi2SetReal, doStep, every Real output read in one
     * fmi2GetReal (two input vectors alternate, so each step sees new values) */
    {
        fmi2ValueReference ivr[MAX_VARS], ovr[MAX_VARS];
        fmi2Real u[2][MAX_VARS], y[MAX_VARS];
        size_t ni = 0, no = 0;
        for (int i = 0; i < spec.n_inputs; i++)
            if (spec.inputs[i].type == 'R') {
                u[0][ni] = spec.inputs[i].value;
                u[1][ni] = spec.inputs[i].value + spec.inputs[i].amp;
                ivr[ni++] = spec.inputs[i].vr;
            }
        for (int i = 0; i < spec.n_outputs; i++)
            if (spec.outputs[i].type == 'R') ovr[no++] = spec.outputs[i].vr;
        t0 = now_s();
        CALLGRIND_TOGGLE_COLLECT;
        for (long k = 0; k < n; k++) {
            if (ni) api.SetReal(in.c, ivr, ni, u[k & 1]);
            api.DoStep(in.c, t, spec.step, fmi2True);
            t += spec.step;
            if (no) api.GetReal(in.c, ovr, no, y);
        }
        CALLGRIND_TOGGLE_COLLECT;
        dt = now_s() - t0;
        printf("BENCH setInputs_doStep_getAllOutputs_ns %.1f\n", 1e9 * dt / n);
    }
    t0 = now_s();
    for (long k = 0; k < m; k++) {
        double h = spec.step * (1.0 + 1e-6 * (k + 1));
        if (!call_ok(api.DoStep(in.c, t, h, fmi2True), &in, "fmi2DoStep(new size h=%.17g)", h)) break;
        t += h;
    }
    dt = now_s() - t0;
    printf("BENCH doStep_cache_miss_ns %.1f\n", 1e9 * dt / m);
    free_instances(&in, 1);
}

int main(int argc, char **argv)
{
    return host_main(argc, argv, "fmi2_host.c");
}
