/* The wing-flap section's physics: its linear state-space model (SI).
 *
 * Mirrors wingflap/model.py (state_space, check_parameters, initial_state)
 * term by term; the tests hold the two equal.  No FMI here: the glue layer
 * (fmi2_glue.c) owns instances, time and I/O.
 *
 * Variable values are passed as one array indexed by value reference (the
 * generated variables.h), parameters included. */
#ifndef WINGFLAP_MODEL_H
#define WINGFLAP_MODEL_H

#include <stddef.h>

#include "variables.h"

#define WF_NX 10                /* h, alpha, beta, h_dot, alpha_dot, beta_dot, z1, z2, g1, g2 */
#define WF_NU WF_NINPUTS        /* u, w_G, f_b (declaration order) */
#define WF_NY WF_NOUTPUTS       /* declaration order */

typedef struct {
    double A[WF_NX * WF_NX];    /* x' = A x + B w,  y = C x + D w   (row-major) */
    double B[WF_NX * WF_NU];
    double C[WF_NY * WF_NX];
    double D[WF_NY * WF_NU];
    double x0[WF_NX];           /* initial state from the initial-condition parameters */
} wf_plant_t;

/* Check the parameters in declaration order, as model.check_parameters does.
 * Returns 0 when physical, else -1 with the same message as the Python
 * ParameterError in msg. */
int wf_check_parameters(const double *values, char *msg, size_t len);

/* Build the plant for the parameters in values (already checked).
 * Returns 0, or -1 with a message (singular total mass matrix). */
int wf_state_space(const double *values, wf_plant_t *plant, char *msg, size_t len);

/* Format a double as Python's repr() does (shortest round-trip digits), so
 * that messages match the reference model's. buf: at least 32 chars. */
void wf_format_real(double x, char *buf, size_t len);

#endif
