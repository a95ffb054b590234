/*
 * check_host.c -- a plain C importer for FMI 2.0 co-simulation FMUs.
 *
 * `wingflap check` compiles this file with the system cc at check time and
 * runs it on an unpacked FMU, so that every FMU is also exercised by a host
 * that is not Python (a pythonfmu FMU must then bring up its own interpreter).
 * The FMU's interface comes from a small spec file written by wingflap.check
 * from modelDescription.xml, one item a line:
 *
 *   library   /abs/binaries/linux64/X.so
 *   guid      {...}
 *   resources file:///abs/resources
 *   time      START STOP STEP
 *   state     CAN_GET_SET CAN_SERIALIZE            (0/1 each)
 *   param     R|I|B VR VALUE                        (set to its start value)
 *   input     R|I|B VR VALUE AMP   (VALUE + AMP sin(7.3 t), t the step's start)
 *   output    R|I|B VR
 *   quick_exit 0|1     1: end with _Exit() (pythonfmu 0.7.0, see main)
 *
 * What it does (each step prints "ok: ..." or "FAIL: ..."; exit status 0
 * only if nothing failed):
 *   1. instantiate, set every parameter to its start value, initialise, step
 *      from START to STOP, get every output at every step (a checksum of all
 *      values is the reference);
 *   2. where claimed: get the FMU state half way, run on, set it back, run
 *      again and compare; serialise, free, deserialise, set, compare;
 *   3. fmi2Reset, run again, compare; terminate, free;
 *   4. all of 1-3 a second time in the same process;
 *   5. two instances at once, stepped in lock-step, each equal to 1.
 * Comparisons are exact: the same FMU with the same inputs must give the same
 * bits.  Log messages of the FMU go to stderr.
 */
#include <dlfcn.h>
#include <unistd.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define MAX_VARS 4096

typedef struct {
    char type;              /* 'R', 'I', 'B' */
    fmi2ValueReference vr;
    double value;
    double amp;             /* inputs: value + amp sin(7.3 t) */
} Var;

typedef struct {
    char library[4096], guid[256], resources[4096];
    double start, stop, step;
    int can_get_set, can_serialize, quick_exit;
    Var params[MAX_VARS], inputs[MAX_VARS], outputs[MAX_VARS];
    int n_params, n_inputs, n_outputs;
} Spec;

typedef struct {
    void *dl;
#define FMI2_FN(name) fmi2##name##TYPE *name
    FMI2_FN(Instantiate); FMI2_FN(FreeInstance); FMI2_FN(SetupExperiment);
    FMI2_FN(EnterInitializationMode); FMI2_FN(ExitInitializationMode);
    FMI2_FN(Terminate); FMI2_FN(Reset); FMI2_FN(DoStep);
    FMI2_FN(GetReal); FMI2_FN(GetInteger); FMI2_FN(GetBoolean);
    FMI2_FN(SetReal); FMI2_FN(SetInteger); FMI2_FN(SetBoolean);
    FMI2_FN(GetFMUstate); FMI2_FN(SetFMUstate); FMI2_FN(FreeFMUstate);
    FMI2_FN(SerializedFMUstateSize); FMI2_FN(SerializeFMUstate);
    FMI2_FN(DeSerializeFMUstate);
#undef FMI2_FN
} Api;

static int failures = 0;
static int logged_errors = 0;

static void check(int ok, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    fputs(ok ? "ok: " : "FAIL: ", stdout);
    vprintf(fmt, ap);
    fputc('\n', stdout);
    va_end(ap);
    if (!ok) failures++;
    fflush(stdout);
}

static void logger(fmi2ComponentEnvironment env, fmi2String instance,
                   fmi2Status status, fmi2String category, fmi2String message, ...)
{
    (void)env;
    char buf[2048];
    va_list ap;
    va_start(ap, message);
    vsnprintf(buf, sizeof buf, message ? message : "(null)", ap);
    va_end(ap);
    if (status >= fmi2Error) logged_errors++;
    fprintf(stderr, "[%s] status %d %s: %s\n", instance ? instance : "?", (int)status,
            category ? category : "", buf);
}

static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};

static int read_spec(const char *path, Spec *s)
{
    FILE *f = fopen(path, "r");
    if (!f) { perror(path); return 0; }
    char line[8192], key[32];
    memset(s, 0, sizeof *s);
    while (fgets(line, sizeof line, f)) {
        if (sscanf(line, "%31s", key) != 1) continue;
        const char *rest = line + strlen(key);
        while (*rest == ' ' || *rest == '\t') rest++;
        char type;
        unsigned vr;
        double value = 0, amp = 0;
        if (!strcmp(key, "library")) sscanf(rest, "%4095[^\n]", s->library);
        else if (!strcmp(key, "guid")) sscanf(rest, "%255[^\n]", s->guid);
        else if (!strcmp(key, "resources")) sscanf(rest, "%4095[^\n]", s->resources);
        else if (!strcmp(key, "time")) sscanf(rest, "%lf %lf %lf", &s->start, &s->stop, &s->step);
        else if (!strcmp(key, "state")) sscanf(rest, "%d %d", &s->can_get_set, &s->can_serialize);
        else if (!strcmp(key, "quick_exit")) sscanf(rest, "%d", &s->quick_exit);
        else if (!strcmp(key, "param") || !strcmp(key, "input") || !strcmp(key, "output")) {
            int n = sscanf(rest, " %c %u %lf %lf", &type, &vr, &value, &amp);
            Var *list = key[0] == 'p' ? s->params : key[0] == 'i' ? s->inputs : s->outputs;
            int *count = key[0] == 'p' ? &s->n_params : key[0] == 'i' ? &s->n_inputs : &s->n_outputs;
            if (n < 2 || *count >= MAX_VARS) { fprintf(stderr, "bad spec line: %s", line); fclose(f); return 0; }
            list[*count].type = type;
            list[*count].vr = vr;
            list[*count].value = value;
            list[*count].amp = amp;
            (*count)++;
        } else { fprintf(stderr, "unknown spec key: %s\n", key); fclose(f); return 0; }
    }
    fclose(f);
    return s->library[0] && s->step > 0 && s->stop > s->start;
}

static int load_api(const char *library, Api *api)
{
    api->dl = dlopen(library, RTLD_NOW | RTLD_LOCAL);
    if (!api->dl) { check(0, "dlopen %s: %s", library, dlerror()); return 0; }
    int missing = 0;
#define LOAD(name) do { \
        *(void **)(&api->name) = dlsym(api->dl, "fmi2" #name); \
        if (!api->name) { check(0, "missing symbol fmi2" #name); missing++; } \
    } while (0)
    LOAD(Instantiate); LOAD(FreeInstance); LOAD(SetupExperiment);
    LOAD(EnterInitializationMode); LOAD(ExitInitializationMode);
    LOAD(Terminate); LOAD(Reset); LOAD(DoStep);
    LOAD(GetReal); LOAD(GetInteger); LOAD(GetBoolean);
    LOAD(SetReal); LOAD(SetInteger); LOAD(SetBoolean);
    LOAD(GetFMUstate); LOAD(SetFMUstate); LOAD(FreeFMUstate);
    LOAD(SerializedFMUstateSize); LOAD(SerializeFMUstate); LOAD(DeSerializeFMUstate);
#undef LOAD
    return missing == 0;
}

static fmi2Status set_vars(const Api *api, fmi2Component c, const Var *v, int n, double t)
{
    fmi2Status worst = fmi2OK;
    for (int i = 0; i < n; i++) {
        fmi2Status st;
        if (v[i].type == 'R') { fmi2Real x = v[i].value + v[i].amp * sin(7.3 * t); st = api->SetReal(c, &v[i].vr, 1, &x); }
        else if (v[i].type == 'I') { fmi2Integer x = (fmi2Integer)v[i].value; st = api->SetInteger(c, &v[i].vr, 1, &x); }
        else { fmi2Boolean x = v[i].value != 0; st = api->SetBoolean(c, &v[i].vr, 1, &x); }
        if (st > worst) worst = st;
    }
    return worst;
}

/* Get every output; fold the values into *sum (a running checksum). */
static fmi2Status get_outputs(const Api *api, fmi2Component c, const Spec *s, double *values, double *sum)
{
    fmi2Status worst = fmi2OK;
    for (int i = 0; i < s->n_outputs; i++) {
        const Var *v = &s->outputs[i];
        fmi2Status st;
        double x;
        if (v->type == 'R') { fmi2Real r = 0; st = api->GetReal(c, &v->vr, 1, &r); x = r; }
        else if (v->type == 'I') { fmi2Integer k = 0; st = api->GetInteger(c, &v->vr, 1, &k); x = k; }
        else { fmi2Boolean b = 0; st = api->GetBoolean(c, &v->vr, 1, &b); x = b; }
        if (st > worst) worst = st;
        if (values) values[i] = x;
        /* weight by position so that swapped outputs change the sum */
        if (sum) *sum = *sum * 1.000001 + (isfinite(x) ? x : 1e300);
    }
    return worst;
}

/* Step from step index k0 to the end; return the checksum of all outputs. */
static int run_steps(const Api *api, fmi2Component c, const Spec *s, long k0, long k1, double *sum)
{
    for (long k = k0; k < k1; k++) {
        double t = s->start + (double)k * s->step;
        if (set_vars(api, c, s->inputs, s->n_inputs, t) > fmi2Warning) return 0;
        fmi2Status st = api->DoStep(c, t, s->step, fmi2True);
        if (st > fmi2Warning) { check(0, "fmi2DoStep(t=%g) returned %d", t, (int)st); return 0; }
        if (get_outputs(api, c, s, NULL, sum) > fmi2Warning) { check(0, "get outputs at t=%g", t); return 0; }
    }
    return 1;
}

static fmi2Component start_instance(const Api *api, const Spec *s, const char *name)
{
    fmi2Component c = api->Instantiate(name, fmi2CoSimulation, s->guid, s->resources,
                                       &callbacks, fmi2False, fmi2False);
    if (!c) { check(0, "fmi2Instantiate(%s) returned NULL", name); return NULL; }
    return c;
}

static int initialise(const Api *api, fmi2Component c, const Spec *s)
{
    fmi2Status st = set_vars(api, c, s->params, s->n_params, 0.0);
    if (st > fmi2Warning) { check(0, "set parameters to their start values: status %d", (int)st); return 0; }
    st = set_vars(api, c, s->inputs, s->n_inputs, s->start);
    if (st > fmi2Warning) { check(0, "set inputs to their start values: status %d", (int)st); return 0; }
    st = api->SetupExperiment(c, fmi2False, 0.0, s->start, fmi2True, s->stop);
    if (st > fmi2Warning) { check(0, "fmi2SetupExperiment: status %d", (int)st); return 0; }
    st = api->EnterInitializationMode(c);
    if (st > fmi2Warning) { check(0, "fmi2EnterInitializationMode: status %d", (int)st); return 0; }
    st = api->ExitInitializationMode(c);
    if (st > fmi2Warning) { check(0, "fmi2ExitInitializationMode: status %d", (int)st); return 0; }
    return 1;
}

static int same(double a, double b) { return a == b || (isnan(a) && isnan(b)); }

/* One full round: steps 1-3 of the header. */
static void round_trip(const Api *api, const Spec *s, int round)
{
    long n = lround((s->stop - s->start) / s->step);
    long half = n / 2;
    char name[64];
    snprintf(name, sizeof name, "check%d", round);
    fmi2Component c = start_instance(api, s, name);
    if (!c) return;
    double ref = 0, sum = 0;
    if (!initialise(api, c, s)) { api->FreeInstance(c); return; }
    check(1, "round %d: instantiated, %d parameters set, initialised", round, s->n_params);
    if (!run_steps(api, c, s, 0, half, &ref)) { api->FreeInstance(c); return; }
    fmi2FMUstate state = NULL;
    double mid = ref;
    if (s->can_get_set) {
        fmi2Status st = api->GetFMUstate(c, &state);
        check(st <= fmi2Warning && state, "round %d: fmi2GetFMUstate at t=%g", round, s->start + half * s->step);
    }
    if (!run_steps(api, c, s, half, n, &ref)) { api->FreeInstance(c); return; }
    double *last = calloc((size_t)s->n_outputs + 1, sizeof(double));
    double *again = calloc((size_t)s->n_outputs + 1, sizeof(double));
    check(get_outputs(api, c, s, last, NULL) <= fmi2Warning,
          "round %d: %ld steps to t=%g, %d outputs read", round, n, s->stop, s->n_outputs);
    int finite = 1;
    for (int i = 0; i < s->n_outputs; i++) finite &= isfinite(last[i]);
    check(finite, "round %d: every output finite at the stop time", round);

    if (s->can_get_set && state) {
        check(api->SetFMUstate(c, state) <= fmi2Warning, "round %d: fmi2SetFMUstate", round);
        sum = mid;
        if (run_steps(api, c, s, half, n, &sum))
            check(same(sum, ref), "round %d: rerun from the restored state gives the same outputs", round);
        if (s->can_serialize) {
            size_t size = 0;
            fmi2Status st = api->SerializedFMUstateSize(c, state, &size);
            check(st <= fmi2Warning && size > 0, "round %d: fmi2SerializedFMUstateSize = %zu", round, size);
            fmi2Byte *bytes = malloc(size ? size : 1);
            st = api->SerializeFMUstate(c, state, bytes, size);
            check(st <= fmi2Warning, "round %d: fmi2SerializeFMUstate", round);
            check(api->FreeFMUstate(c, &state) <= fmi2Warning, "round %d: fmi2FreeFMUstate", round);
            state = NULL;
            st = api->DeSerializeFMUstate(c, bytes, size, &state);
            check(st <= fmi2Warning && state, "round %d: fmi2DeSerializeFMUstate", round);
            if (state) {
                check(api->SetFMUstate(c, state) <= fmi2Warning, "round %d: set the deserialised state", round);
                sum = mid;
                if (run_steps(api, c, s, half, n, &sum))
                    check(same(sum, ref), "round %d: rerun from the deserialised state gives the same outputs", round);
            }
            free(bytes);
        }
        if (state) check(api->FreeFMUstate(c, &state) <= fmi2Warning, "round %d: fmi2FreeFMUstate", round);
    }

    check(api->Reset(c) <= fmi2Warning, "round %d: fmi2Reset", round);
    sum = 0;
    if (initialise(api, c, s) && run_steps(api, c, s, 0, n, &sum)) {
        get_outputs(api, c, s, again, NULL);
        int equal = 1;
        for (int i = 0; i < s->n_outputs; i++) equal &= same(last[i], again[i]);
        check(equal && same(sum, ref), "round %d: run after fmi2Reset gives the same outputs", round);
    }
    check(api->Terminate(c) <= fmi2Warning, "round %d: fmi2Terminate", round);
    api->FreeInstance(c);
    check(1, "round %d: fmi2FreeInstance", round);
    free(last);
    free(again);
}

/* Step 5: two instances alive together must not share state. */
static void two_instances(const Api *api, const Spec *s)
{
    long n = lround((s->stop - s->start) / s->step);
    double single = 0, sa = 0, sb = 0;
    fmi2Component a = start_instance(api, s, "single");
    if (!a) return;
    int ok = initialise(api, a, s) && run_steps(api, a, s, 0, n, &single);
    api->Terminate(a);
    api->FreeInstance(a);
    if (!ok) return;
    a = start_instance(api, s, "first");
    fmi2Component b = start_instance(api, s, "second");
    if (a && b && initialise(api, a, s) && initialise(api, b, s)) {
        int stepped = 1;
        for (long k = 0; k < n && stepped; k++)
            stepped = run_steps(api, a, s, k, k + 1, &sa) && run_steps(api, b, s, k, k + 1, &sb);
        check(stepped && same(sa, single) && same(sb, single),
              "two instances at once, stepped in turn, each give the single-instance outputs");
        api->Terminate(a);
        api->Terminate(b);
    }
    if (a) api->FreeInstance(a);
    if (b) api->FreeInstance(b);
}

int main(int argc, char **argv)
{
    if (argc != 2) { fprintf(stderr, "usage: %s SPEC\n", argv[0]); return 2; }
    static Spec spec;
    if (!read_spec(argv[1], &spec)) { fprintf(stderr, "%s: incomplete spec\n", argv[1]); return 2; }
    Api api;
    if (!load_api(spec.library, &api)) return 1;
    round_trip(&api, &spec, 1);
    round_trip(&api, &spec, 2);
    two_instances(&api, &spec);
    /* The library stays loaded: a pythonfmu FMU cannot restart its
       interpreter after dlclose, and the process ends here anyway. */
    printf("%s: %d failure(s), %d error message(s) logged\n", failures ? "FAIL" : "PASS", failures, logged_errors);
    fflush(stdout);
    fflush(stderr);
    /* pythonfmu 0.7.0 finalises its interpreter from a library destructor
       after an exit handler has freed its state (use after free; with scipy
       loaded the heap then aborts in libgfortran's destructor).  That is
       after every FMI call, outside the standard: end without destructors. */
    if (spec.quick_exit) _Exit(failures ? 1 : 0);
    return failures ? 1 : 0;
}
