/* A plain C host for FMI 2.0 co-simulation FMUs (test harness).
 *
 * Generic: the variables come from a file (one per line, tab-separated:
 *   vr  type  causality  variability  start  name
 * with start "-" when there is none), written by the test from the
 * modelDescription.  The host dlopen()s the unzipped binary with
 * RTLD_NOW | RTLD_LOCAL and runs the full call sequence:
 *
 *   instantiate, set every parameter and input to its start value (then the
 *   --set overrides), setup experiment, enter/exit initialization, step to
 *   the stop time printing every output, [--state: get/set FMU state and
 *   serialize/deserialize at mid-run, re-run from the restored state and
 *   demand bit-identical outputs], reset and run again (bit-identical),
 *   terminate, free;  --instances N at once (lockstep, bit-identical),
 *   --repeat R times in one process (dlopen/dlclose each time).
 *
 * Output (stdout):  "Y <repeat> <instance> <run> <time> <outputs...>" lines,
 * "CHECK <name> ok|FAILED ...", "BENCH <name> <value>" and a final "DONE"
 * (exit status 0) or "FAILED" (exit status 1).  Log messages go to stderr.
 *
 * Build: cc -std=c99 -Wall -Wextra -Werror -I<fmpy>/c-code host.c -ldl
 *
 * Usage: host BINARY.so --guid GUID --vars FILE [--resources URI]
 *             [--start T0] [--stop T] [--step H] [--every K] [--set NAME=VALUE]...
 *             [--state] [--instances N] [--repeat R] [--bench N] [--log]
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

#define MAX_VARS 4096
#define MAX_SETS 256
#define MAX_INSTANCES 8

typedef struct {
    unsigned vr;
    char type[16], causality[32], variability[32];
    char *start;   /* NULL when none */
    char *name;
} var_t;

typedef struct {
    void *dl;
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *freeInstance;
    fmi2SetDebugLoggingTYPE *setDebugLogging;
    fmi2SetupExperimentTYPE *setupExperiment;
    fmi2EnterInitializationModeTYPE *enterInit;
    fmi2ExitInitializationModeTYPE *exitInit;
    fmi2TerminateTYPE *terminate;
    fmi2ResetTYPE *reset;
    fmi2GetRealTYPE *getReal;
    fmi2GetIntegerTYPE *getInteger;
    fmi2GetBooleanTYPE *getBoolean;
    fmi2SetRealTYPE *setReal;
    fmi2SetIntegerTYPE *setInteger;
    fmi2SetBooleanTYPE *setBoolean;
    fmi2SetStringTYPE *setString;
    fmi2GetFMUstateTYPE *getFMUstate;
    fmi2SetFMUstateTYPE *setFMUstate;
    fmi2FreeFMUstateTYPE *freeFMUstate;
    fmi2SerializedFMUstateSizeTYPE *serializedSize;
    fmi2SerializeFMUstateTYPE *serialize;
    fmi2DeSerializeFMUstateTYPE *deserialize;
    fmi2DoStepTYPE *doStep;
} api_t;

static struct {
    const char *binary, *guid, *vars_file, *resources;
    double start, stop, step;
    long every, bench;
    int state, instances, repeat, log;
    const char *sets[MAX_SETS];
    int nsets;
} opt = {NULL, NULL, NULL, "file:///tmp/", 0.0, 1.0, 1e-3, 1, 0, 0, 1, 1, 0, {NULL}, 0};

static var_t vars[MAX_VARS];
static int nvars;
static int nout;            /* outputs of type Real, Integer, Boolean */
static int out_index[MAX_VARS];
static int failures;

/* ------------------------------------------------------------------ util */

static void die(const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    fprintf(stderr, "host: ");
    vfprintf(stderr, fmt, ap);
    fprintf(stderr, "\n");
    va_end(ap);
    printf("FAILED\n");
    exit(2);
}

static void check(const char *what, int ok, const char *detail)
{
    printf("CHECK %s %s%s%s\n", what, ok ? "ok" : "FAILED", detail ? " " : "", detail ? detail : "");
    if (!ok) failures++;
}

static void status_ok(fmi2Status s, const char *call)
{
    if (s > fmi2Warning) die("%s returned status %d", call, (int)s);
}

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    (void)env;
    fprintf(stderr, "LOG [%s] status=%d %s: %s\n", name ? name : "?", (int)status,
            category ? category : "?", message ? message : "");
}

static void *load(void *dl, const char *sym, int required)
{
    void *f = dlsym(dl, sym);
    if (!f && required) die("symbol %s not found: %s", sym, dlerror());
    return f;
}

static void open_api(api_t *a)
{
    memset(a, 0, sizeof *a);
    a->dl = dlopen(opt.binary, RTLD_NOW | RTLD_LOCAL);
    if (!a->dl) die("dlopen(%s): %s", opt.binary, dlerror());
    a->instantiate = (fmi2InstantiateTYPE *)load(a->dl, "fmi2Instantiate", 1);
    a->freeInstance = (fmi2FreeInstanceTYPE *)load(a->dl, "fmi2FreeInstance", 1);
    a->setDebugLogging = (fmi2SetDebugLoggingTYPE *)load(a->dl, "fmi2SetDebugLogging", 1);
    a->setupExperiment = (fmi2SetupExperimentTYPE *)load(a->dl, "fmi2SetupExperiment", 1);
    a->enterInit = (fmi2EnterInitializationModeTYPE *)load(a->dl, "fmi2EnterInitializationMode", 1);
    a->exitInit = (fmi2ExitInitializationModeTYPE *)load(a->dl, "fmi2ExitInitializationMode", 1);
    a->terminate = (fmi2TerminateTYPE *)load(a->dl, "fmi2Terminate", 1);
    a->reset = (fmi2ResetTYPE *)load(a->dl, "fmi2Reset", 1);
    a->getReal = (fmi2GetRealTYPE *)load(a->dl, "fmi2GetReal", 1);
    a->getInteger = (fmi2GetIntegerTYPE *)load(a->dl, "fmi2GetInteger", 1);
    a->getBoolean = (fmi2GetBooleanTYPE *)load(a->dl, "fmi2GetBoolean", 1);
    a->setReal = (fmi2SetRealTYPE *)load(a->dl, "fmi2SetReal", 1);
    a->setInteger = (fmi2SetIntegerTYPE *)load(a->dl, "fmi2SetInteger", 1);
    a->setBoolean = (fmi2SetBooleanTYPE *)load(a->dl, "fmi2SetBoolean", 1);
    a->setString = (fmi2SetStringTYPE *)load(a->dl, "fmi2SetString", 1);
    a->doStep = (fmi2DoStepTYPE *)load(a->dl, "fmi2DoStep", 1);
    /* FMU state functions only when asked for (not every FMU provides them) */
    a->getFMUstate = (fmi2GetFMUstateTYPE *)load(a->dl, "fmi2GetFMUstate", opt.state);
    a->setFMUstate = (fmi2SetFMUstateTYPE *)load(a->dl, "fmi2SetFMUstate", opt.state);
    a->freeFMUstate = (fmi2FreeFMUstateTYPE *)load(a->dl, "fmi2FreeFMUstate", opt.state);
    a->serializedSize = (fmi2SerializedFMUstateSizeTYPE *)load(a->dl, "fmi2SerializedFMUstateSize", opt.state);
    a->serialize = (fmi2SerializeFMUstateTYPE *)load(a->dl, "fmi2SerializeFMUstate", opt.state);
    a->deserialize = (fmi2DeSerializeFMUstateTYPE *)load(a->dl, "fmi2DeSerializeFMUstate", opt.state);
}

/* ------------------------------------------------------------- variables */

static char *dupstr(const char *s)
{
    size_t n = strlen(s) + 1;
    char *d = malloc(n);
    if (!d) die("out of memory");
    memcpy(d, s, n);
    return d;
}

static void read_vars(const char *path)
{
    char line[8192];
    FILE *f = fopen(path, "r");
    if (!f) die("cannot open variables file %s", path);
    while (fgets(line, sizeof line, f)) {
        char *field[6];
        int n = 0;
        char *p = line, *tab;
        line[strcspn(line, "\r\n")] = 0;
        if (!line[0] || line[0] == '#') continue;
        while (n < 5 && (tab = strchr(p, '\t'))) {
            *tab = 0;
            field[n++] = p;
            p = tab + 1;
        }
        field[n++] = p;
        if (n != 6) die("%s: bad line (need 6 tab-separated fields)", path);
        if (nvars >= MAX_VARS) die("too many variables");
        var_t *v = &vars[nvars];
        v->vr = (unsigned)strtoul(field[0], NULL, 10);
        snprintf(v->type, sizeof v->type, "%s", field[1]);
        snprintf(v->causality, sizeof v->causality, "%s", field[2]);
        snprintf(v->variability, sizeof v->variability, "%s", field[3]);
        v->start = strcmp(field[4], "-") == 0 ? NULL : dupstr(field[4]);
        v->name = dupstr(field[5]);
        if (strcmp(v->causality, "output") == 0 && strcmp(v->type, "String") != 0) out_index[nout++] = nvars;
        nvars++;
    }
    fclose(f);
}

static int find_var(const char *name)
{
    for (int i = 0; i < nvars; i++)
        if (strcmp(vars[i].name, name) == 0) return i;
    return -1;
}

static void set_value(api_t *a, fmi2Component c, const var_t *v, const char *text)
{
    fmi2ValueReference vr = v->vr;
    char call[600];
    snprintf(call, sizeof call, "set %s = %s", v->name, text);
    if (strcmp(v->type, "Real") == 0) {
        fmi2Real x = strtod(text, NULL);
        status_ok(a->setReal(c, &vr, 1, &x), call);
    } else if (strcmp(v->type, "Integer") == 0 || strcmp(v->type, "Enumeration") == 0) {
        fmi2Integer x = (fmi2Integer)strtol(text, NULL, 10);
        status_ok(a->setInteger(c, &vr, 1, &x), call);
    } else if (strcmp(v->type, "Boolean") == 0) {
        fmi2Boolean x = (strcmp(text, "true") == 0 || strcmp(text, "1") == 0) ? fmi2True : fmi2False;
        status_ok(a->setBoolean(c, &vr, 1, &x), call);
    } else if (strcmp(v->type, "String") == 0) {
        fmi2String x = text;
        status_ok(a->setString(c, &vr, 1, &x), call);
    } else {
        die("variable %s: unsupported type %s", v->name, v->type);
    }
}

static int is_settable_start(const var_t *v)
{
    if (!v->start || strcmp(v->variability, "constant") == 0) return 0;
    return strcmp(v->causality, "parameter") == 0 || strcmp(v->causality, "input") == 0;
}

/* Every parameter and input to its start value, then the overrides. */
static void set_starts(api_t *a, fmi2Component c)
{
    for (int i = 0; i < nvars; i++)
        if (is_settable_start(&vars[i])) set_value(a, c, &vars[i], vars[i].start);
    for (int k = 0; k < opt.nsets; k++) {
        char name[512];
        const char *eq = strchr(opt.sets[k], '=');
        int i;
        if (!eq || (size_t)(eq - opt.sets[k]) >= sizeof name) die("bad --set %s", opt.sets[k]);
        memcpy(name, opt.sets[k], eq - opt.sets[k]);
        name[eq - opt.sets[k]] = 0;
        if ((i = find_var(name)) < 0) die("--set: no variable named %s", name);
        set_value(a, c, &vars[i], eq + 1);
    }
}

/* Outputs as doubles (Integer and Boolean converted exactly). */
static void get_outputs(api_t *a, fmi2Component c, double *y)
{
    for (int k = 0; k < nout; k++) {
        const var_t *v = &vars[out_index[k]];
        fmi2ValueReference vr = v->vr;
        if (strcmp(v->type, "Real") == 0) {
            fmi2Real x;
            status_ok(a->getReal(c, &vr, 1, &x), "fmi2GetReal");
            y[k] = x;
        } else if (strcmp(v->type, "Boolean") == 0) {
            fmi2Boolean x;
            status_ok(a->getBoolean(c, &vr, 1, &x), "fmi2GetBoolean");
            y[k] = x;
        } else {
            fmi2Integer x;
            status_ok(a->getInteger(c, &vr, 1, &x), "fmi2GetInteger");
            y[k] = x;
        }
    }
}

static void print_outputs(int rep, int inst, int run, double t, const double *y)
{
    printf("Y %d %d %d %.17g", rep, inst, run, t);
    for (int k = 0; k < nout; k++) printf(" %.17g", y[k]);
    printf("\n");
}

/* ------------------------------------------------------------------ runs */

static fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};

static fmi2Component instantiate(api_t *a, int i)
{
    char name[64];
    fmi2Component c;
    snprintf(name, sizeof name, "host%d", i);
    c = a->instantiate(name, fmi2CoSimulation, opt.guid, opt.resources, &callbacks, fmi2False,
                       opt.log ? fmi2True : fmi2False);
    if (!c) die("fmi2Instantiate returned NULL");
    return c;
}

static void initialize(api_t *a, fmi2Component c, int stop_defined)
{
    set_starts(a, c);
    status_ok(a->setupExperiment(c, fmi2False, 0.0, opt.start, stop_defined ? fmi2True : fmi2False, opt.stop),
              "fmi2SetupExperiment");
    status_ok(a->enterInit(c), "fmi2EnterInitializationMode");
    status_ok(a->exitInit(c), "fmi2ExitInitializationMode");
}

static long n_steps(void)
{
    return (long)floor((opt.stop - opt.start) / opt.step + 0.5);
}

/* Step instances c[0..n-1] in lockstep from step k0 to k1, printing outputs
 * (when print) every opt.every steps and at the end; y[i] gets the final
 * outputs of instance i. */
static void run_steps(api_t *a, fmi2Component *c, int n, long k0, long k1, int rep, int run, int print,
                      double **y)
{
    long nsteps = n_steps();
    for (int i = 0; i < n; i++) {
        get_outputs(a, c[i], y[i]);
        if (print && k0 == 0) print_outputs(rep, i, run, opt.start, y[i]);
    }
    for (long k = k0; k < k1; k++) {
        double t = opt.start + k * opt.step;
        for (int i = 0; i < n; i++) {
            status_ok(a->doStep(c[i], t, opt.step, fmi2True), "fmi2DoStep");
            get_outputs(a, c[i], y[i]);
            if (print && ((k + 1) % opt.every == 0 || k + 1 == nsteps))
                print_outputs(rep, i, run, opt.start + (k + 1) * opt.step, y[i]);
        }
    }
}

static double *alloc_y(void)
{
    double *y = calloc(nout > 0 ? nout : 1, sizeof(double));
    if (!y) die("out of memory");
    return y;
}

static int same(const double *a, const double *b)
{
    return nout == 0 || memcmp(a, b, nout * sizeof(double)) == 0;
}

static void state_checks(api_t *a, fmi2Component c, int rep, int inst)
{
    long n = n_steps(), mid = n / 2;
    fmi2FMUstate s = NULL, s2 = NULL;
    double *yref = alloc_y(), *y = alloc_y();
    size_t size = 0;
    fmi2Byte *buf;
    char what[64];

    run_steps(a, &c, 1, 0, mid, rep, 2, 0, &y);
    status_ok(a->getFMUstate(c, &s), "fmi2GetFMUstate");
    run_steps(a, &c, 1, mid, n, rep, 2, 0, &yref);

    status_ok(a->setFMUstate(c, s), "fmi2SetFMUstate");
    run_steps(a, &c, 1, mid, n, rep, 2, 0, &y);
    snprintf(what, sizeof what, "state-restore[%d,%d]", rep, inst);
    check(what, same(y, yref), "re-run from fmi2SetFMUstate reproduces the outputs bit-exactly");

    status_ok(a->serializedSize(c, s, &size), "fmi2SerializedFMUstateSize");
    buf = malloc(size ? size : 1);
    if (!buf) die("out of memory");
    status_ok(a->serialize(c, s, buf, size), "fmi2SerializeFMUstate");
    status_ok(a->freeFMUstate(c, &s), "fmi2FreeFMUstate");
    status_ok(a->deserialize(c, buf, size, &s2), "fmi2DeSerializeFMUstate");
    status_ok(a->setFMUstate(c, s2), "fmi2SetFMUstate(deserialized)");
    run_steps(a, &c, 1, mid, n, rep, 2, 0, &y);
    snprintf(what, sizeof what, "serialize-restore[%d,%d]", rep, inst);
    check(what, same(y, yref), "re-run from a deserialized state reproduces the outputs bit-exactly");
    status_ok(a->freeFMUstate(c, &s2), "fmi2FreeFMUstate");
    printf("INFO serialized_size %lu\n", (unsigned long)size);
    free(buf);
    free(yref);
    free(y);
}

static void full_sequence(int rep)
{
    api_t a;
    fmi2Component c[MAX_INSTANCES];
    double *y0[MAX_INSTANCES], *y1[MAX_INSTANCES];
    int n = opt.instances;
    long steps = n_steps();
    char what[64];

    open_api(&a);
    for (int i = 0; i < n; i++) {
        c[i] = instantiate(&a, i);
        y0[i] = alloc_y();
        y1[i] = alloc_y();
        initialize(&a, c[i], 1);
    }
    run_steps(&a, c, n, 0, steps, rep, 0, 1, y0);
    for (int i = 1; i < n; i++) {
        snprintf(what, sizeof what, "instances[%d,0-%d]", rep, i);
        check(what, same(y0[0], y0[i]), "instances run at once agree bit-exactly");
    }
    for (int i = 0; i < n; i++) {
        status_ok(a.reset(c[i]), "fmi2Reset");
        initialize(&a, c[i], 1);
    }
    if (opt.state)
        for (int i = 0; i < n; i++) {
            state_checks(&a, c[i], rep, i);
            status_ok(a.reset(c[i]), "fmi2Reset");
            initialize(&a, c[i], 1);
        }
    run_steps(&a, c, n, 0, steps, rep, 1, 0, y1);
    for (int i = 0; i < n; i++) {
        snprintf(what, sizeof what, "reset-rerun[%d,%d]", rep, i);
        check(what, same(y0[i], y1[i]), "run after fmi2Reset reproduces the first run bit-exactly");
        status_ok(a.terminate(c[i]), "fmi2Terminate");
        a.freeInstance(c[i]);
        free(y0[i]);
        free(y1[i]);
    }
    dlclose(a.dl);
}

static void bench(void)
{
    api_t a;
    fmi2Component c;
    long n = opt.bench, m = opt.bench < 2000 ? opt.bench : 2000;
    double t = opt.start, t0, dt;
    double *y = alloc_y();
    open_api(&a);
    c = instantiate(&a, 0);
    initialize(&a, c, 0);
    status_ok(a.doStep(c, t, opt.step, fmi2True), "fmi2DoStep");   /* warm the step cache */
    t += opt.step;
    t0 = now_s();
    for (long k = 0; k < n; k++) {
        a.doStep(c, t, opt.step, fmi2True);
        t += opt.step;
    }
    dt = now_s() - t0;
    printf("BENCH doStep_ns %.1f\n", 1e9 * dt / n);
    t0 = now_s();
    for (long k = 0; k < n; k++) {
        a.doStep(c, t, opt.step, fmi2True);
        t += opt.step;
        get_outputs(&a, c, y);
    }
    dt = now_s() - t0;
    printf("BENCH doStep_getAllOutputs_ns %.1f\n", 1e9 * dt / n);
    t0 = now_s();
    for (long k = 0; k < m; k++) {   /* a new step size every step: always a cache miss */
        double h = opt.step * (1.0 + 1e-6 * (k + 1));
        status_ok(a.doStep(c, t, h, fmi2True), "fmi2DoStep(new size)");
        t += h;
    }
    dt = now_s() - t0;
    printf("BENCH doStep_cache_miss_ns %.1f\n", 1e9 * dt / m);
    a.freeInstance(c);
    dlclose(a.dl);
    free(y);
}

int main(int argc, char **argv)
{
    if (argc < 2) die("usage: host BINARY.so --guid GUID --vars FILE [options]");
    opt.binary = argv[1];
    for (int i = 2; i < argc; i++) {
        const char *a = argv[i];
        const char *v = i + 1 < argc ? argv[i + 1] : NULL;
#define NEEDV() do { if (!v) die("%s needs a value", a); i++; } while (0)
        if (!strcmp(a, "--guid")) { NEEDV(); opt.guid = v; }
        else if (!strcmp(a, "--vars")) { NEEDV(); opt.vars_file = v; }
        else if (!strcmp(a, "--resources")) { NEEDV(); opt.resources = v; }
        else if (!strcmp(a, "--start")) { NEEDV(); opt.start = strtod(v, NULL); }
        else if (!strcmp(a, "--stop")) { NEEDV(); opt.stop = strtod(v, NULL); }
        else if (!strcmp(a, "--step")) { NEEDV(); opt.step = strtod(v, NULL); }
        else if (!strcmp(a, "--every")) { NEEDV(); opt.every = strtol(v, NULL, 10); }
        else if (!strcmp(a, "--bench")) { NEEDV(); opt.bench = strtol(v, NULL, 10); }
        else if (!strcmp(a, "--instances")) { NEEDV(); opt.instances = (int)strtol(v, NULL, 10); }
        else if (!strcmp(a, "--repeat")) { NEEDV(); opt.repeat = (int)strtol(v, NULL, 10); }
        else if (!strcmp(a, "--set")) { NEEDV(); if (opt.nsets >= MAX_SETS) die("too many --set"); opt.sets[opt.nsets++] = v; }
        else if (!strcmp(a, "--state")) opt.state = 1;
        else if (!strcmp(a, "--log")) opt.log = 1;
        else die("unknown option %s", a);
    }
    if (!opt.guid || !opt.vars_file) die("--guid and --vars are required");
    if (!(opt.step > 0) || opt.stop < opt.start || opt.every < 1) die("bad --start/--stop/--step/--every");
    if (opt.instances < 1 || opt.instances > MAX_INSTANCES || opt.repeat < 1) die("bad --instances/--repeat");
    read_vars(opt.vars_file);
    if (opt.bench > 0) {
        bench();
    } else {
        for (int r = 0; r < opt.repeat; r++) full_sequence(r);
    }
    for (int i = 0; i < nvars; i++) {
        free(vars[i].start);
        free(vars[i].name);
    }
    printf(failures ? "FAILED\n" : "DONE\n");
    return failures ? 1 : 0;
}
