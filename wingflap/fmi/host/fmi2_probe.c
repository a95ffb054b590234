/*
 * fmi2_probe.c -- the calls FMI 2.0 forbids, and the start time, put to an
 * FMI 2.0 co-simulation FMU (wingflap check's `negative` and `starttime`).
 *
 * Usage:  fmi2_probe SPEC PROBE...      PROBE: negative | starttime
 *
 * SPEC, one item a line (written by wingflap.check.defects):
 *   library  /abs/binaries/linux64/X.so      guid {...}
 *   resources file:///abs/resources/        time START STOP STEP
 *   progress PATH                            (memory-mapped: the call under way)
 *   var KIND T VR NAME   KIND: constant, output (one that is not a continuous
 *                        state), T: R (Real), I (Integer, Enumeration), B (Boolean)
 *
 * Each probe runs in a child process of its own (fork), so that a crash is
 * the probe's, not the end of the others.  Output (stdout), one line each:
 *   ok <probe> <detail>  |  FAIL <probe> <detail>  |  NA <probe> <why>
 * and a last line PASS or FAIL.  FMI 2.0 (2.1.5 and the state machines of
 * 4.2.4): fmi2SetXXX is not allowed on constants or on outputs; fmi2DoStep
 * is not allowed before
 * fmi2ExitInitializationMode; a call "not allowed in the current state"
 * must return fmi2Error (2.1.3), and a NULL instance is no instance.
 *
 * Build: cc -std=c99 -O2 -Wall -Wextra -Werror -I<fmpy>/c-code fmi2_probe.c -ldl -lm
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <fcntl.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/wait.h>
#include <unistd.h>

#include "fmi2Functions.h"

#define MAX_VARS 64
typedef struct { char kind[16]; char type; fmi2ValueReference vr; char name[256]; } Var;

static char library[4096], guid[256], resources[4096], progress_path[4096];
static double t_start = 0, t_stop = 1, h = 1e-3;
static Var vars[MAX_VARS];
static int n_vars = 0, failures = 0;
static char *progress = NULL;
static void *dl = NULL;

static void copy(char *dst, size_t size, const char *src)
{
    size_t k = strlen(src);
    if (k >= size) k = size - 1;
    memcpy(dst, src, k);
    dst[k] = 0;
}

static void at(const char *fmt, ...)
{
    va_list ap;
    if (!progress) return;
    va_start(ap, fmt);
    vsnprintf(progress, 512, fmt, ap);
    va_end(ap);
}

static void logger(fmi2ComponentEnvironment e, fmi2String inst, fmi2Status st, fmi2String cat, fmi2String msg, ...)
{
    (void)e; (void)cat;
    fprintf(stderr, "[%s] status %d: %s\n", inst ? inst : "?", (int)st, msg ? msg : "");
}
static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};

static void *sym(const char *name)
{
    void *p = dlsym(dl, name);
    if (!p) { printf("FAIL load missing symbol %s\n", name); fflush(stdout); exit(1); }
    return p;
}
#define FN(name) ((fmi2##name##TYPE *)sym("fmi2" #name))

static const char *status_name(int st)
{
    static const char *names[] = {"fmi2OK", "fmi2Warning", "fmi2Discard", "fmi2Error", "fmi2Fatal", "fmi2Pending"};
    return st >= 0 && st <= 5 ? names[st] : "an unknown status";
}

static const Var *find(const char *kind, char type)
{
    for (int i = 0; i < n_vars; i++)
        if (!strcmp(vars[i].kind, kind) && (!type || vars[i].type == type)) return &vars[i];
    return NULL;
}

static int set_one(fmi2Component c, const Var *v)
{
    if (v->type == 'R') { fmi2Real x = 1.5; return FN(SetReal)(c, &v->vr, 1, &x); }
    if (v->type == 'I') { fmi2Integer k = 1; return FN(SetInteger)(c, &v->vr, 1, &k); }
    fmi2Boolean b = fmi2True;
    return FN(SetBoolean)(c, &v->vr, 1, &b);
}

static fmi2Component instantiate(void)
{
    at("fmi2Instantiate");
    return FN(Instantiate)("probe", fmi2CoSimulation, guid, resources, &callbacks, fmi2False, fmi2False);
}

static int initialise(fmi2Component c, double start)
{
    at("fmi2SetupExperiment(startTime = %.17g), fmi2EnterInitializationMode, fmi2ExitInitializationMode", start);
    return FN(SetupExperiment)(c, fmi2False, 0.0, start, fmi2True, t_stop > start ? t_stop : start + 100 * h) <= fmi2Warning
        && FN(EnterInitializationMode)(c) <= fmi2Warning && FN(ExitInitializationMode)(c) <= fmi2Warning;
}

/* A forbidden call must give fmi2Error (or fmi2Fatal); what it gave, in the result line. */
static void expect_error(const char *probe, int st, const char *what)
{
    if (st >= fmi2Error) printf("ok %s %s returned %s\n", probe, what, status_name(st));
    else printf("FAIL %s %s returned %s: FMI 2.0 forbids it, it must return fmi2Error\n", probe, what, status_name(st));
}

/* the probes: each in its own process */
static void probe_set_constant(void)
{
    const Var *v = find("constant", 'R');
    if (!v) v = find("constant", 0);
    if (!v) { printf("NA set-constant the FMU has no constant\n"); return; }
    fmi2Component c = instantiate();
    if (!c) { printf("FAIL set-constant fmi2Instantiate returned NULL\n"); return; }
    char what[400];
    snprintf(what, sizeof what, "fmi2Set%s on the constant %s (after fmi2Instantiate)",
             v->type == 'R' ? "Real" : v->type == 'I' ? "Integer" : "Boolean", v->name);
    at("%s", what);
    expect_error("set-constant", set_one(c, v), what);
}

static void probe_set_output(void)
{
    const Var *v = find("output", 'R');
    if (!v) v = find("output", 0);
    if (!v) { printf("NA set-output the FMU has no output\n"); return; }
    fmi2Component c = instantiate();
    if (!c || !initialise(c, t_start)) { printf("FAIL set-output could not instantiate and initialise\n"); return; }
    char what[400];
    snprintf(what, sizeof what, "fmi2Set%s on the output %s (after initialisation)",
             v->type == 'R' ? "Real" : v->type == 'I' ? "Integer" : "Boolean", v->name);
    at("%s", what);
    expect_error("set-output", set_one(c, v), what);
}

static void probe_step_before_init(void)
{
    fmi2Component c = instantiate();
    if (!c) { printf("FAIL dostep-before-init fmi2Instantiate returned NULL\n"); return; }
    at("fmi2DoStep before fmi2EnterInitializationMode");
    expect_error("dostep-before-init", FN(DoStep)(c, t_start, h, fmi2True),
                 "fmi2DoStep before initialisation (after fmi2Instantiate only)");
}

static void probe_null_instance(void)
{
    const Var *v = find("output", 'R');
    fmi2ValueReference vr = v ? v->vr : 0;
    fmi2Real x = 0;
    at("fmi2GetReal on a NULL instance (no fmi2Instantiate)");
    expect_error("null-instance", FN(GetReal)(NULL, &vr, 1, &x), "fmi2GetReal on a NULL instance");
}

/* startTime: a run from S' = START + (STOP - START)/4; after 3 steps the
 * FMU's fmi2LastSuccessfulTime must be S' + 3 h (where the FMU gives it). */
static void probe_start_time(void)
{
    double s = t_start + 0.25 * (t_stop - t_start), t = s, last = NAN;
    fmi2Component c = instantiate();
    if (!c) { printf("FAIL start-time fmi2Instantiate returned NULL\n"); return; }
    if (!initialise(c, s)) { printf("NA start-time the FMU refuses startTime = %.10g s\n", s); return; }
    for (int k = 0; k < 3; k++, t += h) {
        at("fmi2DoStep at t = %.10g s (run from startTime = %.10g s)", t, s);
        int st = FN(DoStep)(c, t, h, fmi2True);
        if (st > fmi2Warning) {
            printf("FAIL start-time fmi2DoStep(t = %.10g s, h = %g s) returned %s after fmi2SetupExperiment"
                   "(startTime = %.10g s): it does not follow its start time\n", t, h, status_name(st), s);
            return;
        }
    }
    at("fmi2GetRealStatus(fmi2LastSuccessfulTime)");
    int st = FN(GetRealStatus)(c, fmi2LastSuccessfulTime, &last);
    if (st != fmi2OK) { printf("NA start-time fmi2GetRealStatus(fmi2LastSuccessfulTime) returned %s (optional in FMI 2.0): "
                               "the FMU does not report its time\n", status_name(st)); return; }
    /* at the host's time, or between the start and it (the Reference-FMUs'
     * Feedthrough and Resource, which have no state, keep startTime) */
    if (last >= s - 1e-9 * fmax(1.0, fabs(s)) && last <= t + 1e-9 * fmax(1.0, fabs(t)))
        printf("ok start-time from startTime = %.10g s, 3 steps of %g s: fmi2LastSuccessfulTime = %.10g s\n", s, h, last);
    else
        printf("FAIL start-time from startTime = %.10g s, 3 steps of %g s: fmi2LastSuccessfulTime = %.10g s, "
               "expected %.10g s, or at least the start (the FMU ignores startTime?)\n", s, h, last, t);
}

static void run_probe(const char *name, void (*probe)(void))
{
    pid_t pid;
    int status = 0;
    fflush(stdout);
    pid = fork();
    if (pid < 0) { printf("FAIL %s fork failed\n", name); failures++; return; }
    if (pid == 0) {
        probe();
        fflush(stdout);
        _exit(0);     /* the instance is left to the exit: a probe tests one call */
    }
    waitpid(pid, &status, 0);
    if (WIFSIGNALED(status)) {
        printf("FAIL %s the FMU crashed (signal %d) in: %s\n", name, WTERMSIG(status), progress ? progress : "?");
        failures++;
    }
}

int main(int argc, char **argv)
{
    FILE *f;
    char line[8192];
    if (argc < 3) { printf("FAIL: usage: %s SPEC negative|starttime...\n", argv[0]); return 2; }
    if (!(f = fopen(argv[1], "r"))) { printf("FAIL: cannot open %s\n", argv[1]); return 2; }
    while (fgets(line, sizeof line, f)) {
        line[strcspn(line, "\r\n")] = 0;
        if (!strncmp(line, "library ", 8)) copy(library, sizeof library, line + 8);
        else if (!strncmp(line, "guid ", 5)) copy(guid, sizeof guid, line + 5);
        else if (!strncmp(line, "resources ", 10)) copy(resources, sizeof resources, line + 10);
        else if (!strncmp(line, "progress ", 9)) copy(progress_path, sizeof progress_path, line + 9);
        else if (!strncmp(line, "time ", 5)) {
            if (sscanf(line + 5, "%lf %lf %lf", &t_start, &t_stop, &h) != 3 || !(h > 0)) { printf("FAIL: bad time line\n"); return 2; }
        } else if (!strncmp(line, "var ", 4) && n_vars < MAX_VARS) {
            Var *v = &vars[n_vars];
            if (sscanf(line + 4, "%15s %c %u %255[^\n]", v->kind, &v->type, &v->vr, v->name) == 4) n_vars++;
        }
    }
    fclose(f);
    if (progress_path[0]) {
        int fd = open(progress_path, O_RDWR | O_CREAT | O_TRUNC, 0644);
        if (fd >= 0 && ftruncate(fd, 512) == 0) {
            progress = mmap(NULL, 512, PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0);
            if (progress == MAP_FAILED) progress = NULL;
        }
        if (fd >= 0) close(fd);
    }
    at("dlopen of %s", library);
    if (!(dl = dlopen(library, RTLD_NOW | RTLD_LOCAL))) { printf("FAIL load dlopen: %s\n", dlerror()); return 1; }
    for (int i = 2; i < argc; i++) {
        if (!strcmp(argv[i], "negative")) {
            run_probe("set-constant", probe_set_constant);
            run_probe("set-output", probe_set_output);
            run_probe("dostep-before-init", probe_step_before_init);
            run_probe("null-instance", probe_null_instance);
        } else if (!strcmp(argv[i], "starttime")) {
            run_probe("start-time", probe_start_time);
        } else { printf("FAIL: unknown probe %s\n", argv[i]); return 2; }
    }
    printf("%s\n", failures ? "FAIL" : "DONE");
    return 0;
}
