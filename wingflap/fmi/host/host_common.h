/*
 * host_common.h -- what the plain C hosts fmi2_host.c (FMI 2.0) and
 * fmi3_host.c (FMI 3.0) share: the spec file, the sequence of runs and
 * comparisons, and the output.  The head of each host says what its FMI
 * version does differently; this header names no FMI function itself.
 *
 * Usage:  fmi2_host SPEC   or   fmi3_host SPEC
 *
 * SPEC is a small text file written by wingflap.host.spec_text from the FMU's
 * modelDescription.xml, one item a line ('#' lines are comments):
 *
 *   library    /abs/binaries/<platform>/X.so
 *   guid       {...}
 *   resources  the FMU's resources folder, as its FMI version passes it
 *   time       START STOP STEP
 *   state      GET_SET SERIALIZE  (0/1 each: run those round trips)
 *   param      T VR VALUE NAME          (set before initialisation)
 *   input      T VR VALUE AMP NAME      (VALUE + AMP sin(7.3 t), set before
 *                                        every step, t the step's start)
 *   output     T VR NAME
 *               T a type letter (VAR_TYPES: R, I, B; FMI 3.0 also L)
 *   rounds     R     the sequence below R times in one process       (1)
 *   instances  N     instances alive and stepped together, <= 8       (1)
 *   together   N     after the rounds: one instance alone, then N at once,
 *                    each compared with the alone run (0: no)         (0)
 *   reload     0|1   dlclose and dlopen the library between rounds    (0)
 *                    (never for pythonfmu: its interpreter cannot restart)
 *   quick_exit 0|1   end with _Exit() (pythonfmu 0.7.0, see host_main) (0)
 *   every      K     print the outputs of the first run every K steps (0: never)
 *   bench      N     instead of the sequence: time N doSteps (fmi2_host
 *                    only; fmi3_host accepts 0 alone)                 (0)
 *   log        0|1   instantiate with loggingOn                        (0)
 *   progress   PATH  keep the FMI call under way in PATH (memory-mapped,
 *                    overwritten before each call: what a parent that had
 *                    to kill a hanging host reads)                    (none)
 *
 * One round, with N instances (R rounds; the library is opened once, or once a
 * round with reload 1):
 *   1. instantiate N; set every parameter and input; initialise with the
 *      stop time;
 *   2. step all N in turn from START to STOP, reading every output after every
 *      step (a hash of the bits of all values is the reference); with state:
 *      get each instance's FMU state half way;
 *   3. check instances[r,0-i]: instance i gives instance 0's bits; every
 *      output must be finite at the stop time;
 *   4. with state, per instance: set the state back, run the second half
 *      again: state-restore[r,i]; serialise, free, deserialise, set, run
 *      again: serialize-restore[r,i];
 *   5. reset, initialise, run again: reset-rerun[r,i]; terminate; free.
 * Then with together N: together[i] for each of N instances stepped in turn.
 * Comparisons are exact: the same FMU with the same inputs must give the same
 * bits.  An FMU may end the run before the stop time where its FMI version
 * allows it (each host's do_step): the first run that meets it prints
 * `ok end ...` and its round is made again to there, so that every
 * comparison covers the same steps.  Log messages of the FMU go to stderr.
 *
 * Output (stdout):
 *   Y <round> <instance> <run> <time> <outputs...>  (every K steps, run 0)
 *   ok <name> <detail>  or  FAIL <name> <detail>     one line per comparison
 *                             (names as in 3-5 above, and together[i])
 *   ok call[r,i] <detail>     a stage of instance i in round r passed: its FMI
 *                             calls returned OK or Warning
 *   FAIL call[r,i] <detail>   an FMI call returned Error or worse (the round
 *                             ends there), or an output is not finite
 *   ok end <detail>           the FMU ends the run early (legal)
 *   FAIL load <detail>        the library or one of its functions is missing
 *   INFO <name> <value>
 *   PASS: ... (exit status 0)  or  FAIL: ... (exit status 1); bad usage or an
 *   unusable spec: FAIL: ... with exit status 2.
 * Each host adds its own lines (fmi2_host: BENCH; fmi3_host: ok load).
 *
 * A host includes this file once, after its FMI header and these:
 *   Api             its table of FMI functions: dl (the dlopen handle) and the
 *                   functions called here, under FMI 3.0's names: FreeInstance,
 *                   Reset, Terminate, GetFMUState, SetFMUState, FreeFMUState,
 *                   SerializedFMUStateSize, SerializeFMUState, DeserializeFMUState
 *   ValueReference  its value reference type
 *   VAR_TYPES       the type letters of spec variables ("RIB")
 *   HAS_BENCH       1: the host has bench() (spec `bench N`); 0: bench must be 0
 *   FMI, FMU_STATE, DESERIALIZE
 *                   how messages spell the FMI functions ("fmi2", "FMUstate",
 *                   "DeSerialize": fmi2GetFMUstate, fmi2DeSerializeFMUstate)
 *   INSTANTIATED    the first words of the stage message of step 1
 *   END_TIME(steps) the time that the stage message of a full run ends at
 * and it defines, after the include, the functions declared under "each
 * host's" below.  Build: cc -std=c99 -O2 -Wall -Wextra -Werror
 * -I<fmpy>/c-code fmiN_host.c -ldl -lm (this header beside the .c file).
 */
#ifndef WINGFLAP_HOST_COMMON_H
#define WINGFLAP_HOST_COMMON_H

#include <dlfcn.h>
#include <fcntl.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <unistd.h>

#define MAX_VARS 4096
#define MAX_INSTANCES 8
#define NAME_LEN 256

/* The FMI functions as messages name them (fmi2GetFMUstate, fmi3GetFMUState, ...). */
#define FMI_GET_STATE   FMI "Get" FMU_STATE
#define FMI_SET_STATE   FMI "Set" FMU_STATE
#define FMI_FREE_STATE  FMI "Free" FMU_STATE
#define FMI_STATE_SIZE  FMI "Serialized" FMU_STATE "Size"
#define FMI_SERIALIZE   FMI "Serialize" FMU_STATE
#define FMI_DESERIALIZE FMI DESERIALIZE FMU_STATE

/* fmi2Status and fmi3Status number alike: OK 0, Warning 1, Discard 2, Error 3,
 * Fatal 4; the shared code takes either as an int. */
enum { STATUS_WARNING = 1 };

typedef struct {
    char type;              /* a letter of VAR_TYPES */
    ValueReference vr;
    double value;
    double amp;             /* inputs: value + amp sin(7.3 t) */
    char name[NAME_LEN];
} Var;

typedef struct {
    char library[4096], guid[256], resources[4096], progress[4096];
    double start, stop, step;
    int can_get_set, can_serialize, quick_exit, reload, log;
    int rounds, instances, together;
    long every, bench;
    Var params[MAX_VARS], inputs[MAX_VARS], outputs[MAX_VARS];
    int n_params, n_inputs, n_outputs;
} Spec;

/* One instance and what its runs gave. */
typedef struct {
    void *c;                /* the fmi2Component or fmi3Instance */
    char label[32];         /* "r,i": names the instance in messages */
    double *y;              /* outputs after the last step */
    uint64_t head, tail;    /* hashes of the outputs from step 0 to mid, mid to end */
    void *state;            /* the fmi2FMUstate or fmi3FMUState */
} Inst;

static Spec spec;
static Api api;
static int failures = 0;
static int logged_errors = 0;

/* The progress file (spec `progress PATH`): a page the kernel keeps when the
 * host is killed, so no write can be lost and no call costs a system call. */
#define PROGRESS_SIZE 512
static char *progress_map = NULL;

static void open_progress(void)
{
    int fd;
    if (!spec.progress[0]) return;
    fd = open(spec.progress, O_RDWR | O_CREAT | O_TRUNC, 0644);
    if (fd < 0 || ftruncate(fd, PROGRESS_SIZE) != 0) { if (fd >= 0) close(fd); return; }
    progress_map = mmap(NULL, PROGRESS_SIZE, PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0);
    if (progress_map == MAP_FAILED) progress_map = NULL;
    close(fd);
}

/* Say which FMI call starts now (no-op without a progress file). */
static void at(const char *fmt, ...)
{
    va_list ap;
    if (!progress_map) return;
    va_start(ap, fmt);
    vsnprintf(progress_map, PROGRESS_SIZE, fmt, ap);
    va_end(ap);
}

/* --------------------------------------------------------- each host's */

/* dlopen spec.library and fill api; 0 (reported) when it cannot. */
static int open_library(void);
/* Instantiate in->c under the instance name; 0 (reported) when it fails. */
static int new_instance(Inst *in, const char *name);
/* Set every parameter and input, initialise (stop_defined: with the stop
 * time; 0 only in fmi2_host's bench). */
static int initialise(Inst *in, int stop_defined);
/* Set variable v to x, get output v into *x: the FMI call's status. */
static int set_var(const Inst *in, const Var *v, double x);
static int get_var(const Inst *in, const Var *v, double *x);
/* The doStep of step k at time t; 0 stops the run: a failure, or the FMU's
 * early end (then ended_early is set, nothing is counted as failed). */
static int do_step(Inst *in, long k, double t);
#if HAS_BENCH
static void bench(void);
#endif

/* ------------------------------------------------------------------ util */

static void report(int ok, const char *name, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    printf("%s %s ", ok ? "ok" : "FAIL", name);
    vprintf(fmt, ap);
    putchar('\n');
    va_end(ap);
    if (!ok) failures++;
    fflush(stdout);
}

static void usage_error(const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    fputs("FAIL: ", stdout);
    vprintf(fmt, ap);
    putchar('\n');
    va_end(ap);
    exit(2);
}

/* A stage named by instance, "call[r,i]": failed (an FMI call or a value it
 * gave) or passed (its calls returned OK or Warning). */
static void call_vreport(int ok, const char *label, const char *fmt, va_list ap)
{
    char what[1024], name[48];
    vsnprintf(what, sizeof what, fmt, ap);
    snprintf(name, sizeof name, "call[%s]", label);
    report(ok, name, "%s", what);
}

static void call_failed(const char *label, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    call_vreport(0, label, fmt, ap);
    va_end(ap);
}

static void call_passed(const char *label, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    call_vreport(1, label, fmt, ap);
    va_end(ap);
}

/* An FMI call's status: above Warning is a failure naming the call. */
static int call_ok(int st, const Inst *in, const char *fmt, ...)
{
    char what[600];
    va_list ap;
    if (st <= STATUS_WARNING) return 1;
    va_start(ap, fmt);
    vsnprintf(what, sizeof what, fmt, ap);
    va_end(ap);
    call_failed(in->label, "%s returned status %d", what, st);
    return 0;
}

/* FNV-1a over the bits of a double: exact, and order matters. */
static uint64_t hash_double(uint64_t h, double x)
{
    unsigned char b[sizeof x];
    memcpy(b, &x, sizeof x);
    for (size_t k = 0; k < sizeof x; k++) h = (h ^ b[k]) * 1099511628211ULL;
    return h;
}

#define HASH_SEED 14695981039346656037ULL

/* ------------------------------------------------------------------ spec */

static void read_spec(const char *path)
{
    FILE *f = fopen(path, "r");
    char line[8192], key[32];
    int lineno = 0;
    Spec *s = &spec;
    if (!f) usage_error("cannot open spec file %s", path);
    memset(s, 0, sizeof *s);
    s->rounds = 1;
    s->instances = 1;
    s->step = -1;
    while (fgets(line, sizeof line, f)) {
        const char *rest;
        lineno++;
        line[strcspn(line, "\r\n")] = 0;
        if (sscanf(line, "%31s", key) != 1 || key[0] == '#') continue;
        rest = strstr(line, key) + strlen(key);
        while (*rest == ' ' || *rest == '\t') rest++;
#define NUMBERS(n, fmt, ...) \
        do { if (sscanf(rest, fmt, __VA_ARGS__) != n) usage_error("%s:%d: bad %s line", path, lineno, key); } while (0)
        if (!strcmp(key, "library")) snprintf(s->library, sizeof s->library, "%s", rest);
        else if (!strcmp(key, "guid")) snprintf(s->guid, sizeof s->guid, "%s", rest);
        else if (!strcmp(key, "resources")) snprintf(s->resources, sizeof s->resources, "%s", rest);
        else if (!strcmp(key, "progress")) snprintf(s->progress, sizeof s->progress, "%s", rest);
        else if (!strcmp(key, "time")) NUMBERS(3, "%lf %lf %lf", &s->start, &s->stop, &s->step);
        else if (!strcmp(key, "state")) NUMBERS(2, "%d %d", &s->can_get_set, &s->can_serialize);
        else if (!strcmp(key, "quick_exit")) NUMBERS(1, "%d", &s->quick_exit);
        else if (!strcmp(key, "reload")) NUMBERS(1, "%d", &s->reload);
        else if (!strcmp(key, "log")) NUMBERS(1, "%d", &s->log);
        else if (!strcmp(key, "rounds")) NUMBERS(1, "%d", &s->rounds);
        else if (!strcmp(key, "instances")) NUMBERS(1, "%d", &s->instances);
        else if (!strcmp(key, "together")) NUMBERS(1, "%d", &s->together);
        else if (!strcmp(key, "every")) NUMBERS(1, "%ld", &s->every);
        else if (!strcmp(key, "bench")) NUMBERS(1, "%ld", &s->bench);
        else if (!strcmp(key, "param") || !strcmp(key, "input") || !strcmp(key, "output")) {
            Var *list = key[0] == 'p' ? s->params : key[0] == 'i' ? s->inputs : s->outputs;
            int *count = key[0] == 'p' ? &s->n_params : key[0] == 'i' ? &s->n_inputs : &s->n_outputs;
            Var *v;
            int n;
            if (*count >= MAX_VARS) usage_error("%s:%d: more than %d %ss", path, lineno, MAX_VARS, key);
            v = &list[(*count)++];
            if (key[0] == 'p') n = sscanf(rest, " %c %u %lf %255[^\n]", &v->type, &v->vr, &v->value, v->name) - 4;
            else if (key[0] == 'i') n = sscanf(rest, " %c %u %lf %lf %255[^\n]", &v->type, &v->vr, &v->value, &v->amp, v->name) - 5;
            else n = sscanf(rest, " %c %u %255[^\n]", &v->type, &v->vr, v->name) - 3;
            if (n != 0 || !strchr(VAR_TYPES, v->type)) usage_error("%s:%d: bad %s line: %s", path, lineno, key, rest);
        } else usage_error("%s:%d: unknown spec key %s", path, lineno, key);
#undef NUMBERS
    }
    fclose(f);
    if (!s->library[0] || !s->guid[0]) usage_error("%s: library and guid are required", path);
    if (!(s->step > 0) || !(s->stop > s->start)) usage_error("%s: need time START STOP STEP with STOP > START, STEP > 0", path);
    if (s->instances < 1 || s->instances > MAX_INSTANCES) usage_error("%s: instances must be 1..%d", path, MAX_INSTANCES);
    if (s->together < 0 || s->together > MAX_INSTANCES) usage_error("%s: together must be 0..%d", path, MAX_INSTANCES);
#if HAS_BENCH
    if (s->rounds < 1 || s->every < 0 || s->bench < 0) usage_error("%s: bad rounds, every or bench", path);
#else
    if (s->rounds < 1 || s->every < 0) usage_error("%s: bad rounds or every", path);
    if (s->bench != 0) usage_error("%s: bench is not provided by the FMI 3.0 host (fmi2_host.c has it)", path);
#endif
}

static void close_library(void)
{
    if (api.dl) dlclose(api.dl);
    api.dl = NULL;
}

/* ------------------------------------------------------------- variables */

static int set_vars(const Inst *in, const Var *v, int n, double t)
{
    for (int i = 0; i < n; i++) {
        double x = v[i].type == 'R' ? v[i].value + v[i].amp * sin(7.3 * t) : v[i].value;
        if (!call_ok(set_var(in, &v[i], x), in, "set %s = %.17g (t=%g)", v[i].name, x, t)) return 0;
    }
    return 1;
}

/* Read every output into in->y; fold the bits into *h. */
static int get_outputs(Inst *in, uint64_t *h, double t)
{
    for (int i = 0; i < spec.n_outputs; i++) {
        const Var *v = &spec.outputs[i];
        double x = 0;
        if (!call_ok(get_var(in, v, &x), in, "get %s (t=%g)", v->name, t)) return 0;
        in->y[i] = x;
        if (h) *h = hash_double(*h, x);
    }
    return 1;
}

static void print_outputs(int round, int inst, double t, const double *y)
{
    printf("Y %d %d 0 %.17g", round, inst, t);
    for (int k = 0; k < spec.n_outputs; k++) printf(" %.17g", y[k]);
    putchar('\n');
}

/* ------------------------------------------------------------------ runs */

/* Steps the FMU lets a run make: to the stop time, or fewer once a run found
 * that the FMU ends the simulation earlier (do_step sets end_steps).  The
 * first run that meets it stops (ended_early) and its round is made again to
 * there, so every comparison covers the same steps; a normal FMU never pays
 * for it. */
static long end_steps = -1;
static int ended_early = 0;
/* A later run that the FMU ends at another step than the first (fmi3_host:
 * terminateSimulation is legal at any step, e.g. the Reference-FMUs' Stair
 * keeps its request over fmi3Reset): that run's comparison is not made. */
static long short_end = -1;

static long n_steps(void)
{
    return end_steps >= 0 ? end_steps : lround((spec.stop - spec.start) / spec.step);
}

static int instantiate(Inst *in, const char *label)
{
    char name[48];
    snprintf(in->label, sizeof in->label, "%s", label);
    snprintf(name, sizeof name, "host[%s]", label);
    in->state = NULL;
    in->y = calloc((size_t)spec.n_outputs + 1, sizeof(double));
    if (!in->y) usage_error("out of memory");
    at(FMI "Instantiate (instance %s)", label);
    return new_instance(in, name);
}

/* Step instances in[0..n-1] in turn from step k0 to k1, each step: set the
 * inputs, do_step, read every output into the hash h[i] (from k0 == 0 the
 * outputs after initialisation too).  print: Y rows of run 0 for round. */
static int run_steps(Inst *in, int n, long k0, long k1, uint64_t *h, int print, int round)
{
    long nsteps = n_steps();
    for (int i = 0; i < n; i++) {
        h[i] = HASH_SEED;
        if (k0 == 0) {
            if (!get_outputs(&in[i], &h[i], spec.start)) return 0;
            if (print) print_outputs(round, i, spec.start, in[i].y);
        }
    }
    for (long k = k0; k < k1; k++) {
        double t = spec.start + (double)k * spec.step;
        for (int i = 0; i < n; i++) {
            at(FMI "Set* of the inputs at t = %.10g s (instance %s)", t, in[i].label);
            if (!set_vars(&in[i], spec.inputs, spec.n_inputs, t)) return 0;
            at(FMI "DoStep at t = %.10g s (instance %s, h = %g s)", t, in[i].label, spec.step);
            if (!do_step(&in[i], k, t)) return 0;
            at(FMI "Get* of the outputs at t = %.10g s (instance %s)", t + spec.step, in[i].label);
            if (!get_outputs(&in[i], &h[i], t + spec.step)) return 0;
            if (print && ((k + 1) % spec.every == 0 || k + 1 == nsteps))
                print_outputs(round, i, spec.start + (k + 1) * spec.step, in[i].y);
        }
    }
    return 1;
}

/* A full run of in[0..n-1] from initialisation to the stop time; with
 * get_state, each instance's FMU state is taken half way. */
static int full_run(Inst *in, int n, int get_state, int print, int round)
{
    long steps = n_steps(), mid = steps / 2;
    uint64_t h[MAX_INSTANCES];
    if (!run_steps(in, n, 0, mid, h, print, round)) return 0;
    for (int i = 0; i < n; i++) in[i].head = h[i];
    if (get_state)
        for (int i = 0; i < n; i++) {
            at(FMI_GET_STATE " (instance %s)", in[i].label);
            if (!call_ok(api.GetFMUState(in[i].c, &in[i].state), &in[i], FMI_GET_STATE "(t=%g)",
                         spec.start + mid * spec.step))
                return 0;
            call_passed(in[i].label, FMI_GET_STATE " at t=%g", spec.start + mid * spec.step);
        }
    if (!run_steps(in, n, mid, steps, h, print, round)) return 0;
    for (int i = 0; i < n; i++) in[i].tail = h[i];
    for (int i = 0; i < n; i++)
        call_passed(in[i].label, "%ld steps of %g s to t=%g, %d outputs read after every step",
                    steps, spec.step, END_TIME(steps), spec.n_outputs);
    return 1;
}

static int same_outputs(const double *a, const double *b)
{
    return spec.n_outputs == 0 || memcmp(a, b, spec.n_outputs * sizeof(double)) == 0;
}

/* Every output finite at the stop time. */
static void check_finite(const Inst *in)
{
    for (int k = 0; k < spec.n_outputs; k++)
        if (!isfinite(in->y[k])) {
            call_failed(in->label, "output %s = %g at the stop time is not finite", spec.outputs[k].name, in->y[k]);
            return;
        }
    call_passed(in->label, "every output finite at the stop time");
}

/* Restore the half-way state and run the second half again; then the same
 * from a serialised and deserialised copy.  ref: outputs at the stop time. */
static int state_checks(Inst *in, int round, int index, const double *ref)
{
    long steps = n_steps(), mid = steps / 2;
    uint64_t h;
    size_t size = 0;
    void *bytes;
    char name[64];
    int ok;

    at(FMI_SET_STATE " and the FMU-state round trips (instance %s)", in->label);
    if (!call_ok(api.SetFMUState(in->c, in->state), in, FMI_SET_STATE)) return 0;
    call_passed(in->label, FMI_SET_STATE);
    if (!run_steps(in, 1, mid, steps, &h, 0, round)) return 0;
    snprintf(name, sizeof name, "state-restore[%d,%d]", round, index);
    report(h == in->tail && same_outputs(in->y, ref), name,
           "re-run from " FMI_SET_STATE " reproduces the outputs bit-exactly");
    if (spec.can_serialize) {
        if (!call_ok(api.SerializedFMUStateSize(in->c, in->state, &size), in, FMI_STATE_SIZE))
            return 0;
        if (size == 0) { call_failed(in->label, FMI_STATE_SIZE " gave 0 bytes"); return 0; }
        call_passed(in->label, FMI_STATE_SIZE " = %lu bytes", (unsigned long)size);
        bytes = malloc(size);
        if (!bytes) usage_error("out of memory");
        ok = call_ok(api.SerializeFMUState(in->c, in->state, bytes, size), in, FMI_SERIALIZE)
            && call_ok(api.FreeFMUState(in->c, &in->state), in, FMI_FREE_STATE);
        in->state = NULL;
        ok = ok && call_ok(api.DeserializeFMUState(in->c, bytes, size, &in->state), in, FMI_DESERIALIZE);
        free(bytes);
        if (!ok) return 0;
        call_passed(in->label, FMI_SERIALIZE ", " FMI_FREE_STATE ", " FMI_DESERIALIZE);
        if (!call_ok(api.SetFMUState(in->c, in->state), in, FMI_SET_STATE "(deserialised)")) return 0;
        call_passed(in->label, FMI_SET_STATE "(deserialised)");
        if (!run_steps(in, 1, mid, steps, &h, 0, round)) return 0;
        snprintf(name, sizeof name, "serialize-restore[%d,%d]", round, index);
        report(h == in->tail && same_outputs(in->y, ref), name,
               "re-run from a deserialised state reproduces the outputs bit-exactly");
        if (index == 0 && round == 0) printf("INFO serialized_size %lu\n", (unsigned long)size);
    }
    if (!call_ok(api.FreeFMUState(in->c, &in->state), in, FMI_FREE_STATE)) return 0;
    in->state = NULL;
    call_passed(in->label, FMI_FREE_STATE);
    return 1;
}

/* Free what is left of instances in[0..n-1] (after a failure too). */
static void free_instances(Inst *in, int n)
{
    for (int i = 0; i < n; i++) {
        if (in[i].c) {
            if (in[i].state && api.FreeFMUState) api.FreeFMUState(in[i].c, &in[i].state);
            api.FreeInstance(in[i].c);
        }
        free(in[i].y);
        in[i].c = NULL;
        in[i].y = NULL;
    }
}

/* Steps 1-5 of the sequence for round r; 0 when an FMI call failed. */
static int one_round(int round)
{
    Inst in[MAX_INSTANCES];
    double *first[MAX_INSTANCES];
    uint64_t head[MAX_INSTANCES], tail[MAX_INSTANCES];
    int n = spec.instances, state = spec.can_get_set, ok = 1, made = 0;
    char label[32], name[64];

    memset(in, 0, sizeof in);
    memset(first, 0, sizeof first);
    for (int i = 0; i < n && ok; i++) {
        snprintf(label, sizeof label, "%d,%d", round, i);
        made = i + 1;
        ok = instantiate(&in[i], label);
        at("the parameters, inputs and initialisation of instance %s (" FMI "SetupExperiment or "
           FMI "EnterInitializationMode, set, exit) at t = %.10g s", label, spec.start);
        ok = ok && initialise(&in[i], 1);
        if (ok) call_passed(label, INSTANTIATED ", %d parameters and %d inputs set, initialised",
                            spec.n_params, spec.n_inputs);
    }
    ok = ok && full_run(in, n, state, spec.every > 0, round);
    for (int i = 0; i < n && ok; i++) {
        first[i] = malloc(((size_t)spec.n_outputs + 1) * sizeof(double));
        if (!first[i]) usage_error("out of memory");
        memcpy(first[i], in[i].y, spec.n_outputs * sizeof(double));
        head[i] = in[i].head;
        tail[i] = in[i].tail;
        check_finite(&in[i]);
        if (i > 0) {
            snprintf(name, sizeof name, "instances[%d,0-%d]", round, i);
            report(head[i] == head[0] && tail[i] == tail[0] && same_outputs(first[i], first[0]), name,
                   "instances run at once agree bit-exactly");
        }
    }
    for (int i = 0; i < n && ok && state; i++) ok = state_checks(&in[i], round, i, first[i]);
    for (int i = 0; i < n && ok; i++) {
        at(FMI "Reset and initialisation again (instance %s)", in[i].label);
        ok = call_ok(api.Reset(in[i].c), &in[i], FMI "Reset") && initialise(&in[i], 1);
        if (ok) call_passed(in[i].label, FMI "Reset, initialised again");
    }
    ok = ok && full_run(in, n, 0, 0, round);
    if (!ok && short_end >= 0) {     /* a legal end elsewhere: nothing to compare, go on */
        for (int i = 0; i < n; i++) {
            snprintf(name, sizeof name, "reset-rerun[%d,%d]", round, i);
            report(1, name, "not compared: after " FMI "Reset the FMU ends the run after %ld steps, "
                   "the first run after %ld (an end it may ask for at any step)", short_end, end_steps);
        }
        short_end = -1;
        ok = 1;
    } else
    for (int i = 0; i < n && ok; i++) {
        snprintf(name, sizeof name, "reset-rerun[%d,%d]", round, i);
        report(in[i].head == head[i] && in[i].tail == tail[i] && same_outputs(in[i].y, first[i]), name,
               "run after " FMI "Reset reproduces the first run bit-exactly");
    }
    for (int i = 0; i < n && ok; i++) {
        at(FMI "Terminate (instance %s)", in[i].label);
        ok = call_ok(api.Terminate(in[i].c), &in[i], FMI "Terminate");
        if (ok) call_passed(in[i].label, FMI "Terminate");
    }
    at(FMI "FreeInstance (round %d)", round);
    free_instances(in, made);
    if (ok)
        for (int i = 0; i < n; i++) call_passed(in[i].label, FMI "FreeInstance");
    for (int i = 0; i < n; i++) free(first[i]);
    return ok;
}

/* One instance alone, then N at once stepped in turn: each must give the
 * alone run's bits (no state shared between instances). */
static int together(int n)
{
    Inst alone, in[MAX_INSTANCES];
    int ok, made = 0;
    char label[32], name[64];

    memset(&alone, 0, sizeof alone);
    memset(in, 0, sizeof in);
    ok = instantiate(&alone, "alone") && initialise(&alone, 1) && full_run(&alone, 1, 0, 0, 0)
        && call_ok(api.Terminate(alone.c), &alone, FMI "Terminate");
    for (int i = 0; i < n && ok; i++) {
        snprintf(label, sizeof label, "together,%d", i);
        made = i + 1;
        ok = instantiate(&in[i], label) && initialise(&in[i], 1);
    }
    ok = ok && full_run(in, n, 0, 0, 0);
    for (int i = 0; i < n && ok; i++) {
        snprintf(name, sizeof name, "together[%d]", i);
        report(in[i].head == alone.head && in[i].tail == alone.tail && same_outputs(in[i].y, alone.y), name,
               "%d instances at once, stepped in turn: instance %d gives the single-instance outputs", n, i);
    }
    for (int i = 0; i < n && ok; i++) ok = call_ok(api.Terminate(in[i].c), &in[i], FMI "Terminate");
    free_instances(&alone, 1);
    free_instances(in, made);
    return ok;
}

/* The rounds (an FMU that ends the run early has its round made again to
 * there), then together. */
static void sequence(void)
{
    int ok = 1;
    for (int r = 0; r < spec.rounds && ok; r++) {
        if (r > 0 && spec.reload) {
            close_library();
            if (!open_library()) break;
        }
        ok = one_round(r);
        if (!ok && ended_early) {      /* the FMU ends the run early: redo the round to there */
            ended_early = 0;
            ok = 1;
            r--;
        }
    }
    if (ok && spec.together > 0) together(spec.together);
}

/* A host's main: source names the host's C file in the usage message. */
static int host_main(int argc, char **argv, const char *source)
{
    if (argc != 2) usage_error("usage: %s SPEC (see the head of %s)", argv[0], source);
    read_spec(argv[1]);
    open_progress();
    at("dlopen of %s", spec.library);
    if (open_library()) {
#if HAS_BENCH
        if (spec.bench > 0) bench();
        else sequence();
#else
        sequence();
#endif
        /* A pythonfmu FMU stays loaded (see quick_exit below). */
        if (!spec.quick_exit) close_library();
    }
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

#endif /* WINGFLAP_HOST_COMMON_H */
