/* cosim_loop.c -- the compiled fixed-step loop of wingflap.master.
 *
 * wingflap.master loads, parameterises and initialises the FMUs with fmpy,
 * then hands this loop a plan (wf_plan_t): per FMU its component handle and
 * four FMI functions, the links between FMUs with their value references and
 * buffers, the step order, the time grid and the record array.  The loop makes
 * exactly the FMI calls of the Python loop (wingflap/cosim/loops.py), in the same order
 * with the same values (the tests hold the two to bit-identical trajectories),
 * and stops at the first status above fmi2Warning, leaving in the plan which
 * FMU, which call and which step; Python builds the message with the FMU's log.
 * The semantics (Gauss-Seidel/Jacobi, multi-rate, delays, input derivatives,
 * recording) are those of docs/master.md.
 *
 * No allocation and no libc beyond memcpy: every buffer belongs to Python.
 * Compiled on first use by wingflap.host.compile_cosim_loop with
 * -ffp-contract=off, so that the one arithmetic expression on values,
 * v + d (t - t_f), rounds exactly as Python's.  The plan's layout is mirrored
 * by the ctypes structures in wingflap/cosim/plan.py (_CFmu, _CLink, _CRecord, _CPlan):
 * change both together.  Every integer is int64_t and every pointer 8 bytes,
 * so that the layout has no padding to get wrong.
 *
 * pythonfmu FMUs take the GIL inside their fmi2 functions (and the FMUs'
 * logger is a ctypes callback, which takes it too): Python calls this loop
 * through ctypes.CDLL, which releases the GIL for the call. */
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "fmi2FunctionTypes.h"

/* The failed call, reported in wf_plan_t.err_call (wingflap/cosim/loops.py: _CALL_NAMES). */
enum { CALL_GET = 0, CALL_GET_DER = 1, CALL_SET = 2, CALL_SET_DER = 3, CALL_DO_STEP = 4, CALL_RECORD = 5 };

typedef struct {
    fmi2Component c;
    fmi2GetRealTYPE *get_real;
    fmi2SetRealTYPE *set_real;
    fmi2DoStepTYPE *do_step;
    fmi2SetRealInputDerivativesTYPE *set_der;
    const int64_t *ratio;     /* per segment: its communication step in master steps */
    int64_t n_in;             /* links into it, in the order their inputs are set */
    const int64_t *in;
    int64_t n_pre;            /* links out of it fetched at the start of a master step it is due in */
    const int64_t *pre;
    int64_t n_post;           /* links out of it fetched right after it steps */
    const int64_t *post;
    /* state of the run */
    int64_t next;             /* master step of its next communication point */
    int64_t count;            /* communication points it has reached, the current one included */
    int64_t due;              /* it steps in the current master step */
} wf_fmu_t;

typedef struct {
    int64_t sender, receiver;
    int64_t n;                            /* values */
    const fmi2ValueReference *src_vr, *dst_vr;
    int64_t nd;                           /* derivatives (delay 0 only) */
    const fmi2ValueReference *dsrc_vr, *ddst_vr;
    const fmi2Integer *dorder;            /* 1 */
    const int64_t *dvalue;                /* the value (index < n) each derivative belongs to */
    int64_t delay;                        /* N: in communication points of the sender */
    int64_t width;                        /* n + nd: doubles per ring slot (values, then derivatives) */
    double *ring;                         /* (delay + 1) slots: slot j % (delay + 1) holds point j */
    const double *initial;                /* n: the sender's outputs after initialisation (delay > 0) */
    double *scratch;                      /* n: values continued along their derivatives */
    double t_fetch;                       /* time of the value in slot 0 (links with derivatives) */
} wf_link_t;

typedef struct {
    int64_t fmu;
    int64_t n;
    const fmi2ValueReference *vr;
    int64_t col;                          /* first column in the record array */
    int64_t at_point;                     /* 1: refreshed when the FMU reaches a communication
                                             point (its state outputs); 0: when it steps */
} wf_record_t;

typedef struct {
    int64_t n_fmus;
    wf_fmu_t *fmus;
    int64_t n_order;
    const int64_t *order;                 /* Gauss-Seidel step order (Jacobi: any) */
    wf_link_t *links;
    int64_t n_records;
    const wf_record_t *records;
    int64_t jacobi;
    int64_t n_steps;
    const double *grid;                   /* n_steps + 1 communication points (s) */
    int64_t n_segments;
    const int64_t *segment_end;           /* master step at which each segment ends */
    int64_t segment;                      /* the current one */
    double *data;                         /* (n_steps + 1) x n_cols, row-major */
    int64_t n_cols;
    /* the failure, when a call returns more than fmi2Warning */
    int64_t err_fmu, err_call, err_status, err_step;
} wf_plan_t;

static int fail(wf_plan_t *p, int64_t fmu, int64_t call, int status, int64_t k)
{
    p->err_fmu = fmu;
    p->err_call = call;
    p->err_status = status;
    p->err_step = k;
    return -1;
}

/* Read a link's values (and derivatives) from its sender into the ring slot of
 * the sender's current communication point. */
static int fetch(wf_plan_t *p, wf_link_t *L, int64_t k)
{
    wf_fmu_t *s = &p->fmus[L->sender];
    double *slot = L->delay ? L->ring + ((s->count - 1) % (L->delay + 1)) * L->width : L->ring;
    int st = s->get_real(s->c, L->src_vr, (size_t)L->n, slot);
    if (st > fmi2Warning) return fail(p, L->sender, CALL_GET, st, k);
    if (L->nd) {
        st = s->get_real(s->c, L->dsrc_vr, (size_t)L->nd, slot + L->n);
        if (st > fmi2Warning) return fail(p, L->sender, CALL_GET_DER, st, k);
        L->t_fetch = p->grid[k];
    }
    return 0;
}

/* Set the inputs of FMU r at master step k from its links. */
static int set_inputs(wf_plan_t *p, int64_t r, int64_t k)
{
    const wf_fmu_t *R = &p->fmus[r];
    const double t = p->grid[k];
    for (int64_t j = 0; j < R->n_in; j++) {
        wf_link_t *L = &p->links[R->in[j]];
        const double *v = L->ring;
        int st;
        if (L->delay > 0) {
            /* the sender's value N communication points back; its initial
             * output until it has made N steps */
            const int64_t i = p->fmus[L->sender].count - 1 - L->delay;
            v = i < 0 ? L->initial : L->ring + (i % (L->delay + 1)) * L->width;
        }
        if (L->nd && t != L->t_fetch) {
            /* between the sender's communication points: its line continued */
            memcpy(L->scratch, v, (size_t)L->n * sizeof *v);
            for (int64_t m = 0; m < L->nd; m++) {
                const int64_t a = L->dvalue[m];
                L->scratch[a] = v[a] + v[L->n + m] * (t - L->t_fetch);
            }
            st = R->set_real(R->c, L->dst_vr, (size_t)L->n, L->scratch);
        } else {
            st = R->set_real(R->c, L->dst_vr, (size_t)L->n, v);
        }
        if (st > fmi2Warning) return fail(p, r, CALL_SET, st, k);
        if (L->nd) {
            st = R->set_der(R->c, L->ddst_vr, (size_t)L->nd, L->dorder, v + L->n);
            if (st > fmi2Warning) return fail(p, r, CALL_SET_DER, st, k);
        }
    }
    return 0;
}

/* The start of master step k: which FMUs are due, and the links read at t_k. */
static int begin_step(wf_plan_t *p, int64_t k)
{
    while (p->segment < p->n_segments - 1 && k >= p->segment_end[p->segment]) p->segment++;
    for (int64_t i = 0; i < p->n_fmus; i++) {
        wf_fmu_t *f = &p->fmus[i];
        f->due = f->next == k;
        if (f->due) f->count++;
    }
    for (int64_t i = 0; i < p->n_fmus; i++) {
        const wf_fmu_t *f = &p->fmus[i];
        if (!f->due) continue;
        for (int64_t j = 0; j < f->n_pre; j++)
            if (fetch(p, &p->links[f->pre[j]], k) != 0) return -1;
    }
    return 0;
}

static int step_fmu(wf_plan_t *p, int64_t i, int64_t k)
{
    wf_fmu_t *f = &p->fmus[i];
    const int64_t next = k + f->ratio[p->segment];
    int st = f->do_step(f->c, p->grid[k], p->grid[next] - p->grid[k], fmi2True);
    if (st > fmi2Warning) return fail(p, i, CALL_DO_STEP, st, k);
    f->next = next;
    return 0;
}

/* Row `row` of the record array: read what changed, hold the rest. */
static int record(wf_plan_t *p, int64_t row)
{
    double *out = p->data + row * p->n_cols;
    for (int64_t g = 0; g < p->n_records; g++) {
        const wf_record_t *rec = &p->records[g];
        const wf_fmu_t *f = &p->fmus[rec->fmu];
        const int fresh = rec->at_point ? f->next == row : f->due != 0;
        if (fresh) {
            int st = f->get_real(f->c, rec->vr, (size_t)rec->n, out + rec->col);
            if (st > fmi2Warning) return fail(p, rec->fmu, CALL_RECORD, st, row);
        } else {
            memcpy(out + rec->col, out - p->n_cols + rec->col, (size_t)rec->n * sizeof *out);
        }
    }
    return 0;
}

/* t_0: every FMU is due; one exchange, then row 0.  0, or -1 (see err_*). */
int wf_loop_start(wf_plan_t *p)
{
    p->segment = 0;
    for (int64_t i = 0; i < p->n_fmus; i++) {
        p->fmus[i].next = 0;
        p->fmus[i].count = 0;
        p->fmus[i].due = 0;
    }
    if (begin_step(p, 0) != 0) return -1;
    for (int64_t o = 0; o < p->n_order; o++) {
        const int64_t i = p->order[o];
        const wf_fmu_t *f = &p->fmus[i];
        if (set_inputs(p, i, 0) != 0) return -1;
        /* Gauss-Seidel: the receivers after it read its feedthrough outputs
         * from the inputs just set (delayed links give the initial output) */
        for (int64_t j = 0; j < f->n_post; j++) {
            wf_link_t *L = &p->links[f->post[j]];
            if (L->delay == 0 && fetch(p, L, 0) != 0) return -1;
        }
    }
    return record(p, 0);
}

/* Master steps k0 .. k1-1 (after wf_loop_start; resumable).  0, or -1. */
int wf_loop_run(wf_plan_t *p, int64_t k0, int64_t k1)
{
    for (int64_t k = k0; k < k1; k++) {
        if (p->jacobi) {
            if (k > 0) {   /* t_0 was exchanged by wf_loop_start */
                if (begin_step(p, k) != 0) return -1;
                for (int64_t o = 0; o < p->n_order; o++)
                    if (p->fmus[p->order[o]].due && set_inputs(p, p->order[o], k) != 0) return -1;
            }
            for (int64_t o = 0; o < p->n_order; o++)
                if (p->fmus[p->order[o]].due && step_fmu(p, p->order[o], k) != 0) return -1;
        } else {
            if (k > 0 && begin_step(p, k) != 0) return -1;
            for (int64_t o = 0; o < p->n_order; o++) {
                const int64_t i = p->order[o];
                const wf_fmu_t *f = &p->fmus[i];
                if (!f->due) continue;
                if (set_inputs(p, i, k) != 0 || step_fmu(p, i, k) != 0) return -1;
                for (int64_t j = 0; j < f->n_post; j++)
                    if (fetch(p, &p->links[f->post[j]], k) != 0) return -1;
            }
        }
        if (record(p, k + 1) != 0) return -1;
    }
    return 0;
}

/* The layout the Python side must match: sizes of the four structures. */
int64_t wf_loop_layout(int64_t which)
{
    switch (which) {
    case 0: return (int64_t)sizeof(wf_fmu_t);
    case 1: return (int64_t)sizeof(wf_link_t);
    case 2: return (int64_t)sizeof(wf_record_t);
    case 3: return (int64_t)sizeof(wf_plan_t);
    default: return -1;
    }
}
