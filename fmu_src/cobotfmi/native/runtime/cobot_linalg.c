/* cobot_linalg.c - see cobot_linalg.h. */
#include "cobot_linalg.h"

#include <float.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

int cobot_fail(CobotMessage *m, const char *format, ...)
{
    if (m != NULL) {
        va_list args;
        va_start(args, format);
        vsnprintf(m->text, sizeof m->text, format, args);
        va_end(args);
    }
    return 1;
}

int cobot_fail_prefix(CobotMessage *m, const char *prefix)
{
    if (m != NULL) {
        char copy[COBOT_MESSAGE_SIZE];
        memcpy(copy, m->text, sizeof copy);
        copy[sizeof copy - 1] = '\0';
        snprintf(m->text, sizeof m->text, "%s%s", prefix, copy);
    }
    return 1;
}

void cobot_format_vector(char *text, size_t size, const double *x, int count)
{
    size_t used = 0;
    int k;
    if (size == 0) {
        return;
    }
    text[0] = '\0';
    used += (size_t)snprintf(text, size, "[");
    for (k = 0; k < count && used < size; k++) {
        used += (size_t)snprintf(text + used, size - used, "%s%.17g", k ? ", " : "", x[k]);
    }
    if (used < size) {
        snprintf(text + used, size - used, "]");
    }
}


#define SVD_MAX_ROWS (2 * COBOT_MAX_CVTS > COBOT_MAX_JOINTS ? 2 * COBOT_MAX_CVTS : COBOT_MAX_JOINTS)

/* One Jacobi rotation of columns i and j of U (m rows) and V (n rows); 1 if it rotated.
 * Columns below `negligible` (squared norm) are numerically zero: left alone. */
static int rotate_pair(double *U, int m, double *V, int n, int i, int j, double negligible)
{
    double alpha = 0.0, beta = 0.0, gamma = 0.0, zeta, t, c, s;
    int r;
    for (r = 0; r < m; r++) {
        const double a = U[r * n + i], b = U[r * n + j];
        alpha += a * a;
        beta += b * b;
        gamma += a * b;
    }
    if (gamma == 0.0 || fabs(gamma) <= DBL_EPSILON * sqrt(alpha * beta) || alpha <= negligible
        || beta <= negligible) {
        return 0;
    }
    zeta = (beta - alpha) / (2.0 * gamma);
    t = (zeta >= 0.0 ? 1.0 : -1.0) / (fabs(zeta) + hypot(1.0, zeta));
    c = 1.0 / sqrt(1.0 + t * t);
    s = c * t;
    for (r = 0; r < m; r++) {
        const double a = U[r * n + i], b = U[r * n + j];
        U[r * n + i] = c * a - s * b;
        U[r * n + j] = s * a + c * b;
    }
    for (r = 0; r < n; r++) {
        const double a = V[r * n + i], b = V[r * n + j];
        V[r * n + i] = c * a - s * b;
        V[r * n + j] = s * a + c * b;
    }
    return 1;
}

int cobot_svd(const double *A, int rows, int cols, double *singular_values, double *Vt)
{
    double U[SVD_MAX_ROWS * COBOT_MAX_JOINTS];
    double V[COBOT_MAX_JOINTS * COBOT_MAX_JOINTS];
    double sigma[COBOT_MAX_JOINTS];
    int order[COBOT_MAX_JOINTS];
    const int n = cols, m = rows > cols ? rows : cols;
    int i, j, r, sweep, rotated = 1;
    double negligible = 0.0;
    if (cols < 1 || rows < 1 || cols > COBOT_MAX_JOINTS || rows > SVD_MAX_ROWS) {
        return 1;
    }
    for (r = 0; r < m; r++) {
        for (j = 0; j < n; j++) {
            U[r * n + j] = r < rows ? A[r * n + j] : 0.0;
            negligible += U[r * n + j] * U[r * n + j];
        }
    }
    negligible *= DBL_EPSILON * DBL_EPSILON;   /* |column| below eps |A|_F */
    for (i = 0; i < n; i++) {
        for (j = 0; j < n; j++) {
            V[i * n + j] = i == j ? 1.0 : 0.0;
        }
    }
    for (sweep = 0; sweep < 100 && rotated; sweep++) {
        rotated = 0;
        for (i = 0; i < n - 1; i++) {
            for (j = i + 1; j < n; j++) {
                rotated |= rotate_pair(U, m, V, n, i, j, negligible);
            }
        }
    }
    if (rotated) {
        return 1;
    }
    for (j = 0; j < n; j++) {
        double sum = 0.0;
        for (r = 0; r < m; r++) {
            sum += U[r * n + j] * U[r * n + j];
        }
        sigma[j] = sqrt(sum);
        order[j] = j;
        if (!isfinite(sigma[j])) {
            return 1;
        }
    }
    for (i = 1; i < n; i++) { /* insertion sort, decreasing singular values */
        const int k = order[i];
        for (j = i - 1; j >= 0 && sigma[order[j]] < sigma[k]; j--) {
            order[j + 1] = order[j];
        }
        order[j + 1] = k;
    }
    for (i = 0; i < n; i++) {
        singular_values[i] = sigma[order[i]];
        for (j = 0; j < n; j++) {
            Vt[i * n + j] = V[j * n + order[i]];
        }
    }
    return 0;
}
