/* cobot_paths.c - pre-planned paths S_P by arc length s_p (paper section III, eqs. 2-3),
 * operation for operation the C mirror of core/paths.py (see cobot_paths.h).
 *
 * Floating-point order follows the Python/numpy expressions: vector expressions are
 * evaluated element by element in the same association, dot products and norms
 * (numpy `@`, np.linalg.norm) are sequential sums, Python's % is floor-modulo, a**3 is
 * pow(a, 3.0), round() rounds half to even. */
#include "cobot_paths.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cobot_linalg.h"
#include "cobot_parse.h"

#define TWO_PI (2.0 * 3.14159265358979323846)
#define SAMPLES_PER_SEGMENT 64  /* Spline.SAMPLES_PER_SEGMENT */
#define CLOSEST_SAMPLE_STRIDE 8 /* Spline.closest samples self._s[::8] */

enum { PATH_LINE, PATH_CIRCLE, PATH_HELIX, PATH_SPLINE };

struct CobotPath {
    int    type, n, closed;
    double length;
    /* line */
    double *origin, *direction;
    /* circle, helix */
    double *center, *e1, *e2, *e3;
    double  radius, rise, speed;
    /* spline: the loop of knot_count points (closed: the first repeated at the end), */
    size_t  knot_count;
    double *knots, *points, *second;                 /* knots; Y; M (knot_count x n) */
    size_t  table_count;                             /* u(s) table */
    double *u_table, *s_table, *du_ds, *d2u_ds2;
    double *start_X, *start_dX, *end_X, *end_dX;     /* X, X' at both ends */
    size_t  sample_count;                            /* closest-point start samples: */
    double *sample_R;                                /* R_p(s_table[8 k]), sample_count x n */
    double *scratch;                                 /* 3 n: R, T, kN in closest */
};

/* 8-point Gauss-Legendre nodes and weights, exactly numpy's leggauss(8). */
static const double GAUSS_NODES[8] = {
    -0.9602898564975362, -0.7966664774136267, -0.525532409916329, -0.18343464249564978,
    0.18343464249564978, 0.525532409916329, 0.7966664774136267, 0.9602898564975362};
static const double GAUSS_WEIGHTS[8] = {
    0.10122853629037706, 0.22238103445337443, 0.3137066458778869, 0.36268378337836166,
    0.36268378337836166, 0.3137066458778869, 0.22238103445337443, 0.10122853629037706};

/* -- helpers ------------------------------------------------------------------------- */

/* Write the message and return the failure status. */
#define fail(message, size, ...) (cobot_write_message((message), (size), __VA_ARGS__), COBOT_PATH_INVALID)

/* a . b, summed in index order from 0 (numpy's a @ b of 1-D arrays calls BLAS ddot, whose
 * order and fused multiply-adds differ between CPUs: the two agree to a few ulps of the
 * terms, not bit for bit). */
static double dot(const double *a, const double *b, int n) { return cobot_dot(a, b, n); }

static double norm(const double *a, int n) { return sqrt(dot(a, a, n)); }

/* Python's float x % y (floor modulo, result with the sign of y). */
static double python_mod(double x, double y)
{
    double mod = fmod(x, y);
    if (mod != 0.0) {
        if ((y < 0.0) != (mod < 0.0)) mod += y;
    } else {
        mod = copysign(0.0, y);
    }
    return mod;
}

/* bisect.bisect_right(a[0:count], x): the index after the last a[i] <= x. */
static size_t bisect_right(const double *a, size_t count, double x)
{
    size_t lo = 0, hi = count;
    while (lo < hi) {
        size_t mid = lo + (hi - lo) / 2;
        if (x < a[mid]) hi = mid;
        else lo = mid + 1;
    }
    return lo;
}

static size_t clamp_index(size_t insertion, size_t count)
{
    /* min(max(insertion - 1, 0), count - 2) */
    size_t k = insertion > 0 ? insertion - 1 : 0;
    return k > count - 2 ? count - 2 : k;
}

static double *new_vector(int n, int *failed)
{
    double *v = (double *)calloc((size_t)(n > 0 ? n : 1), sizeof(double));
    if (v == NULL) *failed = 1;
    return v;
}

static double *copy_vector(const double *source, int n, int *failed)
{
    double *v = new_vector(n, failed);
    if (v != NULL) memcpy(v, source, (size_t)n * sizeof(double));
    return v;
}

/* as_finite_vector: "<name> must be finite, got [...]". Returns 0 when finite. */
static int check_finite(const double *v, int n, const char *name, char *message, size_t size)
{
    int i;
    for (i = 0; i < n; i++) {
        if (!isfinite(v[i])) {
            char list[512];
            cobot_format_double_list(list, sizeof list, v, (size_t)n);
            cobot_write_message(message, size, "%s must be finite, got %s", name, list);
            return 1;
        }
    }
    return 0;
}

void cobot_path_free(CobotPath *path)
{
    if (path == NULL) return;
    free(path->origin); free(path->direction);
    free(path->center); free(path->e1); free(path->e2); free(path->e3);
    free(path->knots); free(path->points); free(path->second);
    free(path->u_table); free(path->s_table); free(path->du_ds); free(path->d2u_ds2);
    free(path->start_X); free(path->start_dX); free(path->end_X); free(path->end_dX);
    free(path->sample_R);
    free(path->scratch);
    free(path);
}

int cobot_path_dimension(const CobotPath *path) { return path->n; }
int cobot_path_is_closed(const CobotPath *path) { return path->closed; }
double cobot_path_length(const CobotPath *path) { return path->length; }

/* -- line ---------------------------------------------------------------------------- */

static CobotPathStatus line_create(CobotPath *p, const CobotPathSpec *spec, char *message, size_t size)
{
    int n = p->n, i, failed = 0;
    double length;
    if (check_finite(spec->point, n, "line point", message, size)
        || check_finite(spec->direction, n, "line direction", message, size))
        return COBOT_PATH_INVALID;
    length = norm(spec->direction, n);
    if (length == 0.0) return fail(message, size, "line direction must be non-zero");
    p->origin = copy_vector(spec->point, n, &failed);
    p->direction = new_vector(n, &failed);
    if (failed) return COBOT_PATH_NO_MEMORY;
    for (i = 0; i < n; i++) p->direction[i] = spec->direction[i] / length;
    return COBOT_PATH_OK;
}

static void line_point(const CobotPath *p, double s, double *R, double *T, double *kN)
{
    int i;
    for (i = 0; i < p->n; i++) {
        R[i] = p->origin[i] + s * p->direction[i];
        T[i] = p->direction[i];
        kN[i] = 0.0;
    }
}

static double line_closest(const CobotPath *p, const double *R, double *distance)
{
    int i, n = p->n;
    double s = 0.0, sum = 0.0;
    for (i = 0; i < n; i++) s += (R[i] - p->origin[i]) * p->direction[i];
    for (i = 0; i < n; i++) {
        double e = (R[i] - p->origin[i]) - s * p->direction[i];
        sum += e * e;
    }
    *distance = sqrt(sum);
    return s;
}

/* -- circle and helix frames --------------------------------------------------------- */

/* _orthonormal_pair: e1/|e1| and e2 minus its e1 part, normalised. */
static CobotPathStatus orthonormal_pair(CobotPath *p, const double *a1, const double *a2,
                                        const char *name, char *message, size_t size)
{
    int n = p->n, i, failed = 0;
    char label[64];
    double n1, n2, c;
    snprintf(label, sizeof label, "%s first axis", name);
    if (check_finite(a1, n, label, message, size)) return COBOT_PATH_INVALID;
    snprintf(label, sizeof label, "%s second axis", name);
    if (check_finite(a2, n, label, message, size)) return COBOT_PATH_INVALID;
    n1 = norm(a1, n);
    if (n1 == 0.0) return fail(message, size, "%s: the first axis must be non-zero", name);
    p->e1 = new_vector(n, &failed);
    p->e2 = new_vector(n, &failed);
    if (failed) return COBOT_PATH_NO_MEMORY;
    for (i = 0; i < n; i++) p->e1[i] = a1[i] / n1;
    c = dot(p->e1, a2, n);
    for (i = 0; i < n; i++) p->e2[i] = a2[i] - p->e1[i] * c;
    n2 = norm(p->e2, n);
    if (n2 < 1e-12) return fail(message, size, "%s: the two axes must not be parallel", name);
    for (i = 0; i < n; i++) p->e2[i] = p->e2[i] / n2;
    return COBOT_PATH_OK;
}

/* The axes of the spec, or the unit vectors e_1, e_2, e_3 of np.eye(n) when NULL. */
static const double *axis_or_unit(const double *axis, double *unit, int n, int k)
{
    int i;
    if (axis != NULL) return axis;
    for (i = 0; i < n; i++) unit[i] = (i == k) ? 1.0 : 0.0;
    return unit;
}

static CobotPathStatus frame_create(CobotPath *p, const CobotPathSpec *spec, const char *name,
                                    char *message, size_t size)
{
    int failed = 0;
    CobotPathStatus status;
    double *u1 = new_vector(p->n, &failed), *u2 = new_vector(p->n, &failed);
    if (failed) status = COBOT_PATH_NO_MEMORY;
    else status = orthonormal_pair(p, axis_or_unit(spec->axis1, u1, p->n, 0),
                                   axis_or_unit(spec->axis2, u2, p->n, 1), name, message, size);
    free(u1);
    free(u2);
    return status;
}

static int check_radius(double radius, const char *name, char *message, size_t size)
{
    char text[40];
    if (isfinite(radius) && radius > 0.0) return 0;
    cobot_format_double(text, sizeof text, radius);
    cobot_write_message(message, size, "%s radius must be positive and finite, got %s", name, text);
    return 1;
}

/* -- circle -------------------------------------------------------------------------- */

static CobotPathStatus circle_create(CobotPath *p, const CobotPathSpec *spec, char *message, size_t size)
{
    int failed = 0;
    if (check_finite(spec->center, p->n, "circle centre", message, size)) return COBOT_PATH_INVALID;
    p->center = copy_vector(spec->center, p->n, &failed);
    if (failed) return COBOT_PATH_NO_MEMORY;
    p->closed = 1;
    if (check_radius(spec->radius, "circle", message, size)) return COBOT_PATH_INVALID;
    p->radius = spec->radius;
    p->length = 2.0 * 3.14159265358979323846 * p->radius;
    return frame_create(p, spec, "circle", message, size);
}

static void circle_point(const CobotPath *p, double s, double *R, double *T, double *kN)
{
    double a = p->radius, c = cos(s / a), sn = sin(s / a);
    int i;
    for (i = 0; i < p->n; i++) {
        double radial = c * p->e1[i] + sn * p->e2[i];
        R[i] = p->center[i] + a * radial;
        T[i] = -sn * p->e1[i] + c * p->e2[i];
        kN[i] = -radial / a;
    }
}

/* atan2(d . e2, d . e1) with d = R - centre. */
static double frame_angle(const CobotPath *p, const double *R)
{
    double x = 0.0, y = 0.0;
    int i;
    for (i = 0; i < p->n; i++) {
        double d = R[i] - p->center[i];
        y += d * p->e2[i];
    }
    for (i = 0; i < p->n; i++) {
        double d = R[i] - p->center[i];
        x += d * p->e1[i];
    }
    return atan2(y, x);
}

/* |R_p(s) - R|, with the path point computed into the scratch space. */
static double distance_at(CobotPath *p, double s, const double *R);

static double circle_closest(CobotPath *p, const double *R, double *distance)
{
    double s = python_mod(frame_angle(p, R), TWO_PI) * p->radius;
    *distance = distance_at(p, s, R);
    return s;
}

/* -- helix --------------------------------------------------------------------------- */

/* e3 minus its parts along e1 and e2 (both taken from the given e3), normalised. */
static CobotPathStatus helix_third_axis(CobotPath *p, const double *a3, char *message, size_t size)
{
    int n = p->n, i, failed = 0;
    double c1, c2, length;
    if (check_finite(a3, n, "helix third axis", message, size)) return COBOT_PATH_INVALID;
    p->e3 = new_vector(n, &failed);
    if (failed) return COBOT_PATH_NO_MEMORY;
    c1 = dot(p->e1, a3, n);
    c2 = dot(p->e2, a3, n);
    for (i = 0; i < n; i++) p->e3[i] = a3[i] - p->e1[i] * c1 - p->e2[i] * c2;
    length = norm(p->e3, n);
    if (length < 1e-12)
        return fail(message, size, "helix: the third axis must not lie in the plane of the first two");
    for (i = 0; i < n; i++) p->e3[i] = p->e3[i] / length;
    return COBOT_PATH_OK;
}

static CobotPathStatus helix_create(CobotPath *p, const CobotPathSpec *spec, char *message, size_t size)
{
    int failed = 0;
    CobotPathStatus status;
    double *u3;
    if (check_finite(spec->center, p->n, "helix centre", message, size)) return COBOT_PATH_INVALID;
    if (p->n < 3)
        return fail(message, size, "a helix needs a task space of dimension >= 3, got %d", p->n);
    if (check_radius(spec->radius, "helix", message, size)) return COBOT_PATH_INVALID;
    if (!isfinite(spec->rise_per_radian)) return fail(message, size, "helix rise per radian must be finite");
    p->center = copy_vector(spec->center, p->n, &failed);
    if (failed) return COBOT_PATH_NO_MEMORY;
    status = frame_create(p, spec, "helix", message, size);
    if (status != COBOT_PATH_OK) return status;
    u3 = new_vector(p->n, &failed);
    if (failed) return COBOT_PATH_NO_MEMORY;
    status = helix_third_axis(p, axis_or_unit(spec->axis3, u3, p->n, 2), message, size);
    free(u3);
    p->radius = spec->radius;
    p->rise = spec->rise_per_radian;
    p->speed = hypot(p->radius, p->rise);
    p->length = INFINITY;
    return status;
}

/* helix_point with c = cos(sigma), sn = sin(sigma) given. */
static void helix_point_at(const CobotPath *p, double sigma, double c, double sn, double *R,
                           double *T, double *kN)
{
    double a = p->radius, b = p->rise, L = p->speed;
    int i;
    for (i = 0; i < p->n; i++) {
        double radial = c * p->e1[i] + sn * p->e2[i];
        R[i] = p->center[i] + a * radial + b * sigma * p->e3[i];
        T[i] = (a * (-sn * p->e1[i] + c * p->e2[i]) + b * p->e3[i]) / L;
        kN[i] = -a * radial / (L * L);
    }
}

static void helix_point(const CobotPath *p, double s, double *R, double *T, double *kN)
{
    const double sigma = s / p->speed;
    helix_point_at(p, sigma, cos(sigma), sin(sigma), R, T, kN);
}

/* Newton on f(s) = (R_p(s) - R) . T_p(s), f'(s) = 1 + (R_p(s) - R) . kN_p(s)
 * (Path._refine_closest). */
static double refine_closest(CobotPath *p, const double *R, double s, double *distance);

static double helix_closest(CobotPath *p, const double *R, double *distance)
{
    double angle = frame_angle(p, R), best_s = 0.0, best_d = INFINITY;
    int k, i;
    if (p->rise != 0.0) {
        double along = 0.0;
        for (i = 0; i < p->n; i++) along += (R[i] - p->center[i]) * p->e3[i];
        angle += TWO_PI * nearbyint((along / p->rise - angle) / TWO_PI);
    }
    for (k = -1; k <= 1; k++) {
        double d, s = refine_closest(p, R, (angle + TWO_PI * (double)k) * p->speed, &d);
        if (d < best_d || k == -1) {
            best_s = s;
            best_d = d;
        }
    }
    *distance = best_d;
    return best_s;
}

/* -- spline: construction ------------------------------------------------------------ */

/* Solve A X = B (A: size x size, B: size x columns, both row-major, overwritten; the
 * solution replaces B) by LU with partial pivoting as LAPACK dgesv does (first largest
 * pivot, multipliers times the pivot's reciprocal). Returns 1 when A is singular. */
static int solve_dense(double *A, double *B, size_t size, size_t columns)
{
    size_t k, i, j;
    for (k = 0; k < size; k++) {
        size_t pivot = k;
        double reciprocal;
        for (i = k + 1; i < size; i++)
            if (fabs(A[i * size + k]) > fabs(A[pivot * size + k])) pivot = i;
        if (A[pivot * size + k] == 0.0) return 1;
        if (pivot != k) {
            for (j = 0; j < size; j++) {
                double t = A[k * size + j]; A[k * size + j] = A[pivot * size + j]; A[pivot * size + j] = t;
            }
            for (j = 0; j < columns; j++) {
                double t = B[k * columns + j]; B[k * columns + j] = B[pivot * columns + j]; B[pivot * columns + j] = t;
            }
        }
        reciprocal = 1.0 / A[k * size + k];
        for (i = k + 1; i < size; i++) {
            double factor = A[i * size + k] * reciprocal;
            if (factor == 0.0) continue;
            for (j = k + 1; j < size; j++) A[i * size + j] -= factor * A[k * size + j];
            for (j = 0; j < columns; j++) B[i * columns + j] -= factor * B[k * columns + j];
        }
    }
    for (k = size; k-- > 0;) {
        for (j = 0; j < columns; j++) B[k * columns + j] /= A[k * size + k];
        for (i = 0; i < k; i++) {
            double factor = A[i * size + k];
            if (factor == 0.0) continue;
            for (j = 0; j < columns; j++) B[i * columns + j] -= B[k * columns + j] * factor;
        }
    }
    return 0;
}

/* Spline._second_derivatives: the second derivatives M at the knots (natural ends for
 * an open spline, periodic for a closed one) into p->second. */
static CobotPathStatus spline_second_derivatives(CobotPath *p, char *message, size_t size)
{
    size_t m = p->knot_count - 1, unknowns = p->closed ? m : m + 1, i, j, n = (size_t)p->n;
    const double *Y = p->points, *knots = p->knots;
    double *A = (double *)calloc(unknowns * unknowns, sizeof(double));
    double *rhs = (double *)calloc(unknowns * n, sizeof(double));
    int singular;
    if (A == NULL || rhs == NULL) {
        free(A); free(rhs);
        cobot_write_message(message, size, "spline: out of memory for %lu waypoints", (unsigned long)m);
        return COBOT_PATH_NO_MEMORY;
    }
    if (!p->closed) A[0] = A[m * unknowns + m] = 1.0;  /* natural ends */
    for (i = p->closed ? 0 : 1; i < m; i++) {
        size_t before = p->closed ? (i + m - 1) % m : i - 1, after = p->closed ? (i + 1) % m : i + 1;
        double hp = knots[(i + m - 1) % m + 1] - knots[(i + m - 1) % m], hn = knots[i + 1] - knots[i];
        const double *Y_prev = Y + (p->closed && i == 0 ? m - 1 : i - 1) * n;
        A[i * unknowns + before] += hp / 6.0;
        A[i * unknowns + i] += (hp + hn) / 3.0;
        A[i * unknowns + after] += hn / 6.0;
        for (j = 0; j < n; j++)
            rhs[i * n + j] = (Y[(i + 1) * n + j] - Y[i * n + j]) / hn - (Y[i * n + j] - Y_prev[j]) / hp;
    }
    singular = solve_dense(A, rhs, unknowns, n);
    if (!singular) {
        memcpy(p->second, rhs, unknowns * n * sizeof(double));
        if (p->closed) memcpy(p->second + m * n, rhs, n * sizeof(double));  /* M_m = M_0 */
    }
    free(A);
    free(rhs);
    if (singular) return fail(message, size, "spline: the waypoints give a singular spline system");
    return COBOT_PATH_OK;
}

/* Spline._local: X, X', X'' at spline parameter u (any of the outputs may be NULL). */
static void spline_local(const CobotPath *p, double u, double *X, double *dX, double *d2X)
{
    size_t k = clamp_index(bisect_right(p->knots, p->knot_count, u), p->knot_count), n = (size_t)p->n, i;
    double u0 = p->knots[k], u1 = p->knots[k + 1], h = u1 - u0;
    double a = (u1 - u) / h, b = (u - u0) / h;
    double ca = pow(a, 3.0) - a, cb = pow(b, 3.0) - b, h2 = h * h / 6.0, h1 = h / 6.0;
    double da = 1.0 - 3.0 * a * a, db = 3.0 * b * b - 1.0;
    const double *Y0 = p->points + k * n, *Y1 = Y0 + n, *M0 = p->second + k * n, *M1 = M0 + n;
    for (i = 0; i < n; i++) {
        if (X != NULL) X[i] = a * Y0[i] + b * Y1[i] + (ca * M0[i] + cb * M1[i]) * h2;
        if (dX != NULL) dX[i] = (Y1[i] - Y0[i]) / h + (da * M0[i] + db * M1[i]) * h1;
        if (d2X != NULL) d2X[i] = a * M0[i] + b * M1[i];
    }
}

/* |X'(u)|, with X' into the scratch space. */
static double spline_speed(const CobotPath *p, double u, double *scratch)
{
    spline_local(p, u, NULL, scratch, NULL);
    return norm(scratch, p->n);
}

/* Spline._tabulate: s(u) by 8-point Gauss-Legendre quadrature on SAMPLES_PER_SEGMENT
 * equal sub-intervals of every segment (edges as np.linspace gives them), then
 * du/ds = 1/|X'| and d2u/ds2 = -(X' . X'')/|X'|^4 at every tabulated u. */
static void spline_tabulate(CobotPath *p)
{
    size_t segments = p->knot_count - 1, k, j, q, row = 0;
    double *dX = p->scratch, *d2X = p->scratch + p->n;
    p->u_table[0] = 0.0;
    p->s_table[0] = 0.0;
    for (k = 0; k < segments; k++) {
        double start = p->knots[k], stop = p->knots[k + 1];
        double step = (stop - start) / (double)SAMPLES_PER_SEGMENT;
        for (j = 0; j < SAMPLES_PER_SEGMENT; j++) {
            double u0 = (double)j * step + start;
            double u1 = (j + 1 == SAMPLES_PER_SEGMENT) ? stop : (double)(j + 1) * step + start;
            double mid = 0.5 * (u0 + u1), half = 0.5 * (u1 - u0), sum = 0.0;
            for (q = 0; q < 8; q++) sum += GAUSS_WEIGHTS[q] * spline_speed(p, mid + half * GAUSS_NODES[q], dX);
            row++;
            p->u_table[row] = u1;
            p->s_table[row] = p->s_table[row - 1] + half * sum;
        }
    }
    for (row = 0; row < p->table_count; row++) {
        double speed2;
        spline_local(p, p->u_table[row], NULL, dX, d2X);
        speed2 = dot(dX, dX, p->n);
        p->du_ds[row] = 1.0 / sqrt(speed2);
        p->d2u_ds2[row] = -dot(dX, d2X, p->n) / (speed2 * speed2);
    }
    p->length = p->s_table[p->table_count - 1];
    spline_local(p, 0.0, p->start_X, p->start_dX, NULL);
    spline_local(p, p->knots[p->knot_count - 1], p->end_X, p->end_dX, NULL);
}

/* Check the waypoints as Spline.__init__ does, before anything is allocated; *count
 * becomes the number kept (a closed spline drops a last waypoint repeating the first). */
static CobotPathStatus spline_check(const CobotPathSpec *spec, size_t *count, char *message, size_t size)
{
    size_t m = spec->waypoint_count, n = (size_t)spec->dimension, i, j, loop;
    const double *P = spec->waypoints;
    double scale = 1.0;
    if (m == 0) return fail(message, size, "spline waypoints must be an (m, n) array with n >= 2, got shape (0,)");
    if (n < 2)
        return fail(message, size, "spline waypoints must be an (m, n) array with n >= 2, got shape (%lu, %lu)",
                    (unsigned long)m, (unsigned long)n);
    for (i = 0; i < m * n; i++)
        if (!isfinite(P[i])) return fail(message, size, "spline waypoints must be finite");
    if (spec->closed && m > 1) {
        int same = 1;
        for (j = 0; j < n; j++) same = same && fabs(P[j] - P[(m - 1) * n + j]) <= 1e-12;
        if (same) m--;
    }
    if (m < 3)
        return fail(message, size, "a %s spline needs at least 3 distinct waypoints, got %lu",
                    spec->closed ? "closed" : "open", (unsigned long)m);
    for (i = 0; i < m * n; i++) if (fabs(P[i]) > scale) scale = fabs(P[i]);
    loop = spec->closed ? m : m - 1;
    for (i = 0; i < loop; i++) {
        const double *a = P + i * n, *b = P + ((i + 1) % m) * n;
        double sum = 0.0;
        for (j = 0; j < n; j++) sum += (b[j] - a[j]) * (b[j] - a[j]);
        if (sqrt(sum) < 1e-12 * scale) {
            char list[512];
            cobot_format_double_list(list, sizeof list, a, n);
            return fail(message, size, "spline waypoints %lu and %lu coincide at %s; expected distinct "
                        "consecutive waypoints", (unsigned long)(i + 1), (unsigned long)((i + 1) % m + 1), list);
        }
    }
    *count = m;
    return COBOT_PATH_OK;
}

/* The points Spline.closest starts from, R_p at every 8th tabulated s, computed once. */
static CobotPathStatus spline_samples(CobotPath *p, char *message, size_t size)
{
    size_t k, n = (size_t)p->n;
    double *T = p->scratch + n, *kN = p->scratch + 2 * n;
    p->sample_count = (p->table_count - 1) / CLOSEST_SAMPLE_STRIDE + 1;
    p->sample_R = (double *)calloc(p->sample_count * n, sizeof(double));
    if (p->sample_R == NULL) {
        cobot_write_message(message, size, "spline: out of memory for %lu closest-point samples", (unsigned long)p->sample_count);
        return COBOT_PATH_NO_MEMORY;
    }
    for (k = 0; k < p->sample_count; k++)
        cobot_path_point(p, p->s_table[k * CLOSEST_SAMPLE_STRIDE], p->sample_R + k * n, T, kN);
    return COBOT_PATH_OK;
}

static CobotPathStatus spline_create(CobotPath *p, const CobotPathSpec *spec, char *message, size_t size)
{
    size_t m = 0, n = (size_t)p->n, i, j;
    int failed = 0;
    CobotPathStatus status = spline_check(spec, &m, message, size);
    if (status != COBOT_PATH_OK) return status;
    p->closed = spec->closed != 0;
    p->knot_count = p->closed ? m + 1 : m;
    p->table_count = (p->knot_count - 1) * SAMPLES_PER_SEGMENT + 1;
    p->knots = (double *)calloc(p->knot_count, sizeof(double));
    p->points = (double *)calloc(p->knot_count * n, sizeof(double));
    p->second = (double *)calloc(p->knot_count * n, sizeof(double));
    p->u_table = (double *)calloc(p->table_count, sizeof(double));
    p->s_table = (double *)calloc(p->table_count, sizeof(double));
    p->du_ds = (double *)calloc(p->table_count, sizeof(double));
    p->d2u_ds2 = (double *)calloc(p->table_count, sizeof(double));
    p->start_X = new_vector(p->n, &failed); p->start_dX = new_vector(p->n, &failed);
    p->end_X = new_vector(p->n, &failed); p->end_dX = new_vector(p->n, &failed);
    if (failed || !p->knots || !p->points || !p->second || !p->u_table || !p->s_table || !p->du_ds || !p->d2u_ds2) {
        cobot_write_message(message, size, "spline: out of memory for %lu waypoints", (unsigned long)m);
        return COBOT_PATH_NO_MEMORY;
    }
    memcpy(p->points, spec->waypoints, m * n * sizeof(double));
    if (p->closed) memcpy(p->points + m * n, spec->waypoints, n * sizeof(double));
    for (i = 0; i + 1 < p->knot_count; i++) {
        double sum = 0.0;
        for (j = 0; j < n; j++) {
            double d = p->points[(i + 1) * n + j] - p->points[i * n + j];
            sum += d * d;
        }
        p->knots[i + 1] = p->knots[i] + sqrt(sum);
    }
    status = spline_second_derivatives(p, message, size);
    if (status != COBOT_PATH_OK) return status;
    spline_tabulate(p);
    return spline_samples(p, message, size);
}

/* -- spline: evaluation -------------------------------------------------------------- */

/* Spline.parameter_at: u(s) by quintic Hermite interpolation in the table. */
static double spline_parameter_at(const CobotPath *p, double s)
{
    size_t j = clamp_index(bisect_right(p->s_table, p->table_count, s), p->table_count);
    double s0 = p->s_table[j], s1 = p->s_table[j + 1], h = s1 - s0;
    double t = (s - s0) / h, t2 = t * t, t3 = t2 * t, t4 = t3 * t, t5 = t4 * t, hh = h * h;
    return ((1 - 10 * t3 + 15 * t4 - 6 * t5) * p->u_table[j]
            + (t - 6 * t3 + 8 * t4 - 3 * t5) * h * p->du_ds[j]
            + 0.5 * (t2 - 3 * t3 + 3 * t4 - t5) * hh * p->d2u_ds2[j]
            + (10 * t3 - 15 * t4 + 6 * t5) * p->u_table[j + 1]
            + (-4 * t3 + 7 * t4 - 3 * t5) * h * p->du_ds[j + 1]
            + 0.5 * (t3 - 2 * t4 + t5) * hh * p->d2u_ds2[j + 1]);
}

static void spline_point(const CobotPath *p, double s, double *R, double *T, double *kN)
{
    int i, n = p->n;
    double speed, c;
    if (p->closed) {
        s = python_mod(s, p->length);
    } else if (s < 0.0 || s > p->length) {  /* straight continuation along the end tangent */
        const double *X = s < 0.0 ? p->start_X : p->end_X, *dX = s < 0.0 ? p->start_dX : p->end_dX;
        double length = norm(dX, n), offset = s < 0.0 ? s : s - p->length;
        for (i = 0; i < n; i++) {
            T[i] = dX[i] / length;
            R[i] = X[i] + offset * T[i];
            kN[i] = 0.0;
        }
        return;
    }
    /* X, X', X'' into R, T, kN; then tangent_and_curvature in place (eqs. 1-3, 8):
       T = X'/|X'|, kN = ((X'' - T (T . X''))/|X'|)/|X'|. */
    spline_local(p, spline_parameter_at(p, s), R, T, kN);
    speed = norm(T, n);
    for (i = 0; i < n; i++) T[i] = T[i] / speed;
    c = dot(T, kN, n);
    for (i = 0; i < n; i++) kN[i] = (kN[i] - T[i] * c) / speed / speed;
}

static double spline_closest(CobotPath *p, const double *R, const double *s_guess, double *distance)
{
    double s;
    if (s_guess == NULL) {
        size_t k, best = 0;
        double best_distance = INFINITY;
        int i;
        for (k = 0; k < p->sample_count; k++) {  /* np.linalg.norm(points - R, axis=1) */
            const double *Rp = p->sample_R + k * (size_t)p->n;
            double sum = 0.0;
            for (i = 0; i < p->n; i++) sum += (Rp[i] - R[i]) * (Rp[i] - R[i]);
            if (sqrt(sum) < best_distance) {
                best_distance = sqrt(sum);
                best = k;
            }
        }
        s = refine_closest(p, R, p->s_table[best * CLOSEST_SAMPLE_STRIDE], distance);
    } else {
        s = refine_closest(p, R, *s_guess, distance);
    }
    return p->closed ? python_mod(s, p->length) : s;
}

/* -- dispatch ------------------------------------------------------------------------ */

void cobot_path_point(const CobotPath *path, double s, double *R, double *T, double *kN)
{
    switch (path->type) {
    case PATH_LINE: line_point(path, s, R, T, kN); break;
    case PATH_CIRCLE: circle_point(path, s, R, T, kN); break;
    case PATH_HELIX: helix_point(path, s, R, T, kN); break;
    default: spline_point(path, s, R, T, kN); break;
    }
}

/* np.linalg.norm(R_p(s) - R), the squares summed in index order. */
static double distance_at(CobotPath *p, double s, const double *R)
{
    double *Rp = p->scratch, sum = 0.0;
    int i;
    cobot_path_point(p, s, Rp, p->scratch + p->n, p->scratch + 2 * p->n);
    for (i = 0; i < p->n; i++) {
        double d = Rp[i] - R[i];
        sum += d * d;
    }
    return sqrt(sum);
}

static double refine_closest(CobotPath *p, const double *R, double s, double *distance)
{
    double *Rp = p->scratch, *T = p->scratch + p->n, *kN = p->scratch + 2 * p->n;
    double sigma_last = 0.0, c_last = 0.0, sn_last = 0.0;
    int iteration, i;
    for (iteration = 0; iteration < 30; iteration++) {
        double f = 0.0, curvature = 0.0, fp, step;
        if (p->type == PATH_HELIX) {
            /* the iterates' cos and sin from the last iterate's by the angle-addition
             * formulas (each within a few ulps of libm's; the first one exact) */
            const double sigma = s / p->speed;
            double c, sn, cd, sd;
            if (iteration > 0 && cobot_small_angle_cos_sin(sigma - sigma_last, &cd, &sd)) {
                c = c_last * cd - sn_last * sd;
                sn = sn_last * cd + c_last * sd;
            } else {
                c = cos(sigma);
                sn = sin(sigma);
            }
            helix_point_at(p, sigma, c, sn, Rp, T, kN);
            sigma_last = sigma;
            c_last = c;
            sn_last = sn;
        } else {
            cobot_path_point(p, s, Rp, T, kN);
        }
        for (i = 0; i < p->n; i++) f += (Rp[i] - R[i]) * T[i];
        for (i = 0; i < p->n; i++) curvature += (Rp[i] - R[i]) * kN[i];
        fp = 1.0 + curvature;
        step = fp > 0.1 ? f / fp : f;
        s -= step;
        if (fabs(step) < 1e-13) {
            /* |R_p(s) - R| at the point before the last step, the one just evaluated: it
             * differs from the Python's distance at s by at most |step| < 1e-13, as
             * |d/ds |R_p - R|| = |f| / |R_p - R| <= |T_p| = 1; one path point less */
            double sum = 0.0;
            for (i = 0; i < p->n; i++) sum += (Rp[i] - R[i]) * (Rp[i] - R[i]);
            *distance = sqrt(sum);
            return s;
        }
    }
    *distance = distance_at(p, s, R);
    return s;
}

double cobot_path_closest(CobotPath *path, const double *R, const double *s_guess, double *distance)
{
    double d = 0.0, s;
    switch (path->type) {
    case PATH_LINE: s = line_closest(path, R, &d); break;
    case PATH_CIRCLE: s = circle_closest(path, R, &d); break;
    case PATH_HELIX: s = s_guess ? refine_closest(path, R, *s_guess, &d) : helix_closest(path, R, &d); break;
    default: s = spline_closest(path, R, s_guess, &d); break;
    }
    if (distance != NULL) *distance = d;
    return s;
}

/* -- creation ------------------------------------------------------------------------ */

CobotPathStatus cobot_path_create(const CobotPathSpec *spec, CobotPath **path, char *message, size_t message_size)
{
    static const char *const names[4] = {"line", "circle", "helix", "spline"};
    CobotPath *p;
    CobotPathStatus status;
    int type = -1, k;
    *path = NULL;
    if (message_size > 0) message[0] = '\0';
    for (k = 0; k < 4 && spec->type != NULL; k++) if (strcmp(spec->type, names[k]) == 0) type = k;
    if (type < 0) {
        char text[256];
        text[0] = '\0';
        if (spec->type != NULL) cobot_repr_string(text, sizeof text, spec->type);
        return fail(message, message_size, "path_type = %s; expected one of ['line', 'circle', 'helix', "
                    "'spline']", spec->type != NULL ? text : "None");
    }
    if (spec->dimension < 1) return fail(message, message_size, "path dimension must be >= 1, got %d", spec->dimension);
    p = (CobotPath *)calloc(1, sizeof(CobotPath));
    if (p == NULL) {
        cobot_write_message(message, message_size, "%s path: out of memory", names[type]);
        return COBOT_PATH_NO_MEMORY;
    }
    p->type = type;
    p->n = spec->dimension;
    p->length = INFINITY;
    p->scratch = (double *)calloc(3 * (size_t)p->n, sizeof(double));
    if (p->scratch == NULL) status = COBOT_PATH_NO_MEMORY;
    else if (type == PATH_LINE) status = line_create(p, spec, message, message_size);
    else if (type == PATH_CIRCLE) status = circle_create(p, spec, message, message_size);
    else if (type == PATH_HELIX) status = helix_create(p, spec, message, message_size);
    else status = spline_create(p, spec, message, message_size);
    if (status == COBOT_PATH_NO_MEMORY && (message_size == 0 || message[0] == '\0'))
        cobot_write_message(message, message_size, "%s path: out of memory", names[type]);
    if (status != COBOT_PATH_OK) {
        cobot_path_free(p);
        return status;
    }
    *path = p;
    return COBOT_PATH_OK;
}
