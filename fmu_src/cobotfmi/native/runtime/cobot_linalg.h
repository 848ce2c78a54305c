/* cobot_linalg.h - sizes, error messages and small dense linear algebra of the C runtime.
 *
 * Everything of the runtime reports a problem as a non-zero status plus a message in a
 * CobotMessage (no printing, no global state).
 */
#ifndef COBOT_LINALG_H
#define COBOT_LINALG_H

#include <math.h>
#include <stddef.h>

#define COBOT_MAX_TASK 8          /* largest task dimension n */
#define COBOT_MAX_JOINTS 16       /* largest joint dimension N */
#define COBOT_MAX_CVTS 8          /* largest number of CVTs p */
#define COBOT_MAX_PARAMETERS 32   /* largest number of architecture parameters */
#define COBOT_MESSAGE_SIZE 640

typedef struct CobotMessage {
    char text[COBOT_MESSAGE_SIZE];
} CobotMessage;

/* Write a printf-style message (if m is not NULL); returns 1, the failure status. */
int cobot_fail(CobotMessage *m, const char *format, ...);

/* Prepend "prefix" to the message already in m; returns 1. */
int cobot_fail_prefix(CobotMessage *m, const char *prefix);

/* "[a, b, c]" with %.17g elements, into text (always NUL-terminated). */
void cobot_format_vector(char *text, size_t size, const double *x, int count);

/* cos d and sin d for |d| <= 1/64 by their Taylor series to d^8 and d^7 (the first term
 * left out is below 2e-22 of the result: equal to libm's to an ulp); 0 for a larger |d| or
 * NaN. With the angle-addition formulas it gives the (cos, sin) of an angle next to one
 * whose (cos, sin) are known for a few multiplications instead of a sincos. */
static inline int cobot_small_angle_cos_sin(double d, double *c, double *s)
{
    double d2;
    if (!(fabs(d) <= 0.015625)) {
        return 0;
    }
    d2 = d * d;
    *s = d - d * d2 * (1.0 / 6.0 - d2 * (1.0 / 120.0 - d2 * (1.0 / 5040.0)));
    *c = 1.0 - d2 * (0.5 - d2 * (1.0 / 24.0 - d2 * (1.0 / 720.0 - d2 * (1.0 / 40320.0))));
    return 1;
}

/* Sum_k a[k] b[k], in index order from 0.0, without fused multiply-adds (numpy's dot calls
 * BLAS, whose kernel and so its last bits depend on the CPU). Inline: it is called a few
 * dozen times per step with n <= 3. */
static inline double cobot_dot(const double *a, const double *b, int count)
{
    double sum = 0.0;
    int k;
    for (k = 0; k < count; k++) {
        sum += a[k] * b[k];
    }
    return sum;
}

/* Singular value decomposition of the rows x cols matrix A (row-major), by one-sided
 * (Hestenes) Jacobi rotations on A padded with zero rows to at least cols rows.
 * singular_values[cols] in decreasing order (zeros beyond min(rows, cols)); Vt[cols][cols]
 * with the right singular vectors as rows, in the same order (as numpy.linalg.svd).
 * Returns 0, or 1 when cols > COBOT_MAX_JOINTS or rows > 2 * COBOT_MAX_CVTS, or when the
 * rotations do not converge in 100 sweeps (non-finite input). */
int cobot_svd(const double *A, int rows, int cols, double *singular_values, double *Vt);

#endif
