/* cobot_kinematics.c - see cobot_kinematics.h. Comments name the Python it mirrors. */
#include "cobot_kinematics.h"

#include <math.h>
#include <string.h>

#define PI 3.141592653589793
#define TWO_PI (2.0 * PI)

static double sqrt2(void)
{
    return sqrt(2.0); /* cvt.SQRT2 = math.sqrt(2.0) */
}

int cobot_kinematics_init(CobotKinematics *k, const double *parameters, CobotMessage *m)
{
    double margins[COBOT_MAX_PARAMETERS + 16];
    int i, all_wheels = 1;
    memset(k, 0, sizeof *k);
    k->n = cobot_arch_task_dimension;
    k->N = cobot_arch_joint_dimension;
    k->p = cobot_arch_cvt_count;
    k->parameter_count = cobot_arch_parameter_count;
    if (k->n > COBOT_MAX_TASK || k->N > COBOT_MAX_JOINTS || k->p > COBOT_MAX_CVTS
        || k->parameter_count > COBOT_MAX_PARAMETERS
        || cobot_arch_parameter_condition_count > (int)(sizeof margins / sizeof margins[0])) {
        return cobot_fail(m, "%s: the architecture is too large for this runtime (n = %d, N = %d, "
                          "p = %d, %d parameters; at most %d, %d, %d, %d)", cobot_arch_name, k->n,
                          k->N, k->p, k->parameter_count, COBOT_MAX_TASK, COBOT_MAX_JOINTS,
                          COBOT_MAX_CVTS, COBOT_MAX_PARAMETERS);
    }
    if (COBOT_N(k) != k->n || COBOT_P(k) != k->p) {
        return cobot_fail(m, "%s: config.h declares %d task coordinates and %d CVTs, the "
                          "architecture's maps %d and %d: the FMU's sources do not belong "
                          "together", cobot_arch_name, COBOT_N(k), COBOT_P(k), k->n, k->p);
    }
    for (i = 0; i < k->parameter_count; i++) {
        const double value = parameters ? parameters[i] : cobot_arch_parameter_defaults[i];
        if (!isfinite(value)) {
            return cobot_fail(m, "%s: parameter %s must be finite, got %g", cobot_arch_name,
                              cobot_arch_parameter_names[i], value);
        }
        if ((cobot_arch_parameter_has_minimum[i] && value < cobot_arch_parameter_minimum[i])
            || (cobot_arch_parameter_has_maximum[i] && value > cobot_arch_parameter_maximum[i])) {
            char low[32] = "None", high[32] = "None";
            if (cobot_arch_parameter_has_minimum[i]) {
                cobot_format_vector(low, sizeof low, &cobot_arch_parameter_minimum[i], 1);
            }
            if (cobot_arch_parameter_has_maximum[i]) {
                cobot_format_vector(high, sizeof high, &cobot_arch_parameter_maximum[i], 1);
            }
            return cobot_fail(m, "%s: parameter %s = %.17g %s is outside its range %s, %s",
                              cobot_arch_name, cobot_arch_parameter_names[i], value,
                              cobot_arch_parameter_units[i], low, high);
        }
        k->parameters[i] = value;
    }
    cobot_arch_parameter_margins(k->parameters, margins);
    for (i = 0; i < cobot_arch_parameter_condition_count; i++) {
        if (!(margins[i] > COBOT_DOMAIN_TOLERANCE)) {
            return cobot_fail(m, "%s: invalid parameters: %s", cobot_arch_name,
                              cobot_arch_parameter_condition_messages[i]);
        }
    }
    for (i = 0; i < k->p; i++) {
        k->kinds[i] = cobot_arch_cvt_kinds[i];
        all_wheels = all_wheels && k->kinds[i] == COBOT_CVT_WHEEL;
    }
    k->redundant = k->p >= k->n;
    k->unit_tangent_maps = all_wheels;
    k->fast_null_vector = k->p == k->n - 1 && (k->n == 2 || k->n == 3);
    k->fast_redundant_3 = k->p == 3 && k->n == 3;
    return 0;
}

int cobot_check_configuration(const CobotKinematics *k, const double *R, CobotMessage *m)
{
    double margins[64];
    char text[COBOT_MESSAGE_SIZE / 2];
    int i;
    for (i = 0; i < k->n; i++) {
        if (!isfinite(R[i])) {
            cobot_format_vector(text, sizeof text, R, k->n);
            return cobot_fail(m, "%s configuration R must be finite, got %s", cobot_arch_name, text);
        }
    }
    if (cobot_arch_domain_count > 64) {
        return cobot_fail(m, "%s: too many domain conditions", cobot_arch_name);
    }
    cobot_arch_domain_margins(R, k->parameters, margins);
    for (i = 0; i < cobot_arch_domain_count; i++) {
        if (!(margins[i] > COBOT_DOMAIN_TOLERANCE)) {
            cobot_format_vector(text, sizeof text, R, k->n);
            return cobot_fail(m, "%s: configuration R = %s is singular: %s", cobot_arch_name, text,
                              cobot_arch_domain_messages[i]);
        }
    }
    return 0;
}

/* -- CVTs (cvt.py) ------------------------------------------------------------------- */

double cobot_wrap_angle(double angle)
{
    const double x = angle + PI;
    double mod;
    if (x > 0.0 && x < TWO_PI) {   /* fmod(x, TWO_PI) == x: the common case, without the call */
        return x - PI;
    }
    mod = fmod(x, TWO_PI);  /* Python's float %: the sign of the divisor */
    if (mod != 0.0) {
        if (mod < 0.0) {
            mod += TWO_PI;
        }
    } else {
        mod = copysign(0.0, TWO_PI);
    }
    return mod - PI;
}

void cobot_cvt_raw_tangent(const CobotKinematics *k, int i, double phi, double *t)
{
    switch (k->kinds[i]) {
    case COBOT_CVT_WHEEL:
        t[0] = cos(phi);
        t[1] = sin(phi);
        return;
    case COBOT_CVT_TETRAHEDRAL: {
        const double s = sin(phi), c = cos(phi);
        t[0] = s - sqrt2() * c;
        t[1] = s + sqrt2() * c;
        return;
    }
    default:
        cobot_arch_cvt_tangent(i, phi, k->parameters, t);
    }
}

void cobot_cvt_tangent(const CobotKinematics *k, int i, double phi, double *t)
{
    double norm;
    if (k->kinds[i] == COBOT_CVT_WHEEL) {
        t[0] = cos(phi);
        t[1] = sin(phi);
        return;
    }
    cobot_cvt_raw_tangent(k, i, phi, t);
    norm = hypot(t[0], t[1]);
    t[0] /= norm;
    t[1] /= norm;
}

static double cvt_beta(const CobotKinematics *k, int i, double phi)
{
    double t[2];
    cobot_cvt_raw_tangent(k, i, phi, t);
    return atan2(t[1], t[0]);
}

double cobot_cvt_beta_rate(const CobotKinematics *k, int i, double phi)
{
    switch (k->kinds[i]) {
    case COBOT_CVT_WHEEL:
        return 1.0;
    case COBOT_CVT_TETRAHEDRAL: {
        const double c = cos(phi);
        return -sqrt2() / (1.0 + c * c);
    }
    default: {
        double X[2], dX[2];
        cobot_arch_cvt_tangent(i, phi, k->parameters, X);
        cobot_arch_cvt_tangent_derivative(i, phi, k->parameters, dX);
        return (X[0] * dX[1] - X[1] * dX[0]) / (X[0] * X[0] + X[1] * X[1]);
    }
    }
}

/* TangentMapCVT._solve_angle: coarse search over linspace(-pi, pi, 361), then Newton. */
static double solve_angle_generic(const CobotKinematics *k, int i, double beta_target)
{
    const double step = TWO_PI / 360.0;
    double phi = 0.0, best = INFINITY;
    int g;
    for (g = 0; g < 361; g++) {
        const double grid = g == 360 ? PI : (double)g * step + (-PI);
        const double error = fabs(cobot_wrap_angle(cvt_beta(k, i, grid) - beta_target));
        if (error < best) {   /* numpy.argmin: the first minimum */
            best = error;
            phi = grid;
        }
    }
    for (g = 0; g < 50; g++) {
        const double delta = cobot_wrap_angle(cvt_beta(k, i, phi) - beta_target)
                             / cobot_cvt_beta_rate(k, i, phi);
        phi -= delta;
        if (fabs(delta) < 1e-15) {
            break;
        }
    }
    return phi;
}

double cobot_wheel_turn(const double *t, const double *direction)
{
    const double y = t[0] * direction[1] - t[1] * direction[0];
    const double x = t[0] * direction[0] + t[1] * direction[1];
    if (x > 0.0 && fabs(y) <= 0.015625 * x) {   /* atan z = z - z^3/3 + ... - z^9/9 + O(z^11) */
        const double z = y / x, z2 = z * z;
        return z - z * z2 * (1.0 / 3.0 - z2 * (1.0 / 5.0 - z2 * (1.0 / 7.0 - z2 * (1.0 / 9.0))));
    }
    return atan2(y, x);
}

int cobot_cvt_steering_angle(const CobotKinematics *k, int i, const double *direction,
                             const double *near, double *phi, CobotMessage *m)
{
    const double d0 = direction[0], d1 = direction[1];
    const double beta_target = atan2(d1, d0);
    double angle;
    if (!(isfinite(d0) && isfinite(d1)) || !(d0 * d0 + d1 * d1 > 0.0)) {
        return cobot_fail(m, "%s: direction must be a finite non-zero 2-vector, got [%.17g, %.17g]",
                          cobot_arch_cvt_names[i], d0, d1);
    }
    switch (k->kinds[i]) {
    case COBOT_CVT_WHEEL:
        angle = beta_target;
        break;
    case COBOT_CVT_TETRAHEDRAL: {
        const double t1 = cos(beta_target), t2 = sin(beta_target);
        angle = atan2(t1 + t2, (t2 - t1) / sqrt2());
        break;
    }
    default:
        angle = solve_angle_generic(k, i, beta_target);
    }
    if (near != NULL) {
        angle = *near + cobot_wrap_angle(angle - *near);
    }
    *phi = angle;
    return 0;
}

void cobot_angles(const CobotKinematics *k, const double *phi, CobotAngles *a)
{
    int i;
    a->phi = phi;
    for (i = 0; i < COBOT_P(k); i++) {
        double *t = a->raw + 2 * i;
        cobot_cvt_raw_tangent(k, i, phi[i], t);
        /* a wheel's (cos, sin) is a unit vector: its hypot is 1.0, or 1 -/+ 1 ulp for 1 to 2
         * % of the angles (glibc's and CPython's hypot alike, not the same angles); taken
         * as 1.0, as cobot_coupling_tangents always did */
        a->norm[i] = k->kinds[i] == COBOT_CVT_WHEEL ? 1.0 : hypot(t[0], t[1]);
    }
}

void cobot_angles_near(const CobotKinematics *k, const CobotAngles *near, const double *phi,
                       CobotAngles *a)
{
    int i;
    a->phi = phi;
    for (i = 0; i < COBOT_P(k); i++) {
        double *t = a->raw + 2 * i, c, s;
        const double *t0 = near->raw + 2 * i;
        if (k->kinds[i] == COBOT_CVT_WHEEL && cobot_small_angle_cos_sin(phi[i] - near->phi[i], &c, &s)) {
            t[0] = t0[0] * c - t0[1] * s;   /* cos(a + d) = cos a cos d - sin a sin d */
            t[1] = t0[1] * c + t0[0] * s;   /* sin(a + d) = sin a cos d + cos a sin d */
            a->norm[i] = 1.0;
        } else {
            cobot_cvt_raw_tangent(k, i, phi[i], t);
            a->norm[i] = k->kinds[i] == COBOT_CVT_WHEEL ? 1.0 : hypot(t[0], t[1]);
        }
    }
}

/* cobot_coupling_tangents from the angles' raw tangents. */
static void coupling_tangents_at(const CobotKinematics *k, const CobotAngles *a, double *tangents)
{
    int i;
    for (i = 0; i < COBOT_P(k); i++) {
        const double *t = a->raw + 2 * i;
        if (k->unit_tangent_maps) {   /* divided by 1.0: unchanged */
            tangents[2 * i] = t[0];
            tangents[2 * i + 1] = t[1];
        } else {
            tangents[2 * i] = t[0] / a->norm[i];
            tangents[2 * i + 1] = t[1] / a->norm[i];
        }
    }
}

void cobot_coupling_tangents(const CobotKinematics *k, const double *phi, double *tangents)
{
    CobotAngles a;
    cobot_angles(k, phi, &a);
    coupling_tangents_at(k, &a, tangents);
}

/* -- forward tangent transformation (kinematics.task_tangent, transforms.py) ----------- */

static void orient(double *T, const double *reference, int n)
{
    int j;
    if (cobot_dot(T, reference, n) < 0.0) {
        for (j = 0; j < n; j++) {
            T[j] = -T[j];
        }
    }
}

/* J[0]^T t_0: the direction in which the first CVT rolls forward. */
static void first_forward(const double *J, const double *t, int n, double *reference)
{
    int j;
    for (j = 0; j < n; j++) {
        reference[j] = J[j] * t[0] + J[n + j] * t[1];
    }
}

int cobot_task_tangent_from_couplings(const CobotKinematics *k, const double *tangents,
                                      const double *J, double *T, double *disagreement,
                                      double *margin, CobotMessage *m)
{
    double A[2 * COBOT_MAX_CVTS * COBOT_MAX_TASK];
    double sv[COBOT_MAX_JOINTS], Vt[COBOT_MAX_JOINTS * COBOT_MAX_JOINTS];
    const int rows = k->p, n = k->n;
    int i, j;
    if (rows < n - 1) {
        return cobot_fail(m, "%d CVT constraints cannot fix a direction in a %d-dimensional task "
                          "space", rows, n);
    }
    for (i = 0; i < rows; i++) {   /* constraint_matrix: rows (W t_i)^T J_i, eq. (29) */
        const double *Ji = J + 2 * n * i;
        for (j = 0; j < n; j++) {
            A[i * n + j] = -tangents[2 * i + 1] * Ji[j] + tangents[2 * i] * Ji[n + j];
        }
    }
    if (rows == 1 && n == 2) {
        const double l0 = A[1], l1 = -A[0];
        const double norm = sqrt(l0 * l0 + l1 * l1);
        if (!(norm > 0.0)) {
            return cobot_fail(m, "the CVT constraint is degenerate (W t_1)^T J_1 = 0: no allowed "
                              "direction");
        }
        T[0] = l0 / norm;
        T[1] = l1 / norm;
        *disagreement = 0.0;
        *margin = norm;
        return 0;
    }
    if (cobot_svd(A, rows, n, sv, Vt)) {
        return cobot_fail(m, "the singular value decomposition of the CVT constraints failed "
                          "(non-finite values?)");
    }
    if (rows >= n) {
        *disagreement = sv[n - 1];
        *margin = n >= 2 ? sv[n - 2] : INFINITY;
    } else {
        *disagreement = 0.0;
        *margin = sv[n - 2];
    }
    for (j = 0; j < n; j++) {
        T[j] = Vt[(n - 1) * n + j];
    }
    return 0;
}

static int task_tangent_generic(const CobotKinematics *k, const double *J, const CobotAngles *a,
                                const double *reference, CobotTangent *out, CobotMessage *m)
{
    double tangents[2 * COBOT_MAX_CVTS], first[COBOT_MAX_TASK];
    coupling_tangents_at(k, a, tangents);
    if (cobot_task_tangent_from_couplings(k, tangents, J, out->T, &out->disagreement,
                                          &out->margin, m)) {
        return 1;
    }
    if (reference == NULL) {
        first_forward(J, tangents, k->n, first);
        reference = first;
    }
    orient(out->T, reference, k->n);
    return 0;
}

static int singular_constraints(const CobotKinematics *k, const double *phi, CobotMessage *m)
{
    char text[COBOT_MESSAGE_SIZE / 2];
    cobot_format_vector(text, sizeof text, phi, k->p);
    return cobot_fail(m, "%s: the CVT constraints are dependent at steering angles %s: the "
                      "allowed direction is not unique (eq. 31)", cobot_arch_name, text);
}

/* kinematics._task_tangent_cofactor: n - 1 CVTs in n = 2 or 3 dimensions, in scalars. */
static int task_tangent_cofactor(const CobotKinematics *k, const double *J, const CobotAngles *a,
                                 const double *reference, CobotTangent *out, CobotMessage *m)
{
    const int n = k->n;
    double rows[2][3], lam[3], first_t[2] = {0.0, 0.0}, norm, sum = 0.0;
    int i, j;
    for (i = 0; i < k->p; i++) {
        const double *row_x = J + 2 * n * i, *row_y = row_x + n;
        const double length = a->norm[i];
        double t[2];
        t[0] = length != 1.0 ? a->raw[2 * i] / length : a->raw[2 * i];   /* x / 1.0 == x */
        t[1] = length != 1.0 ? a->raw[2 * i + 1] / length : a->raw[2 * i + 1];
        for (j = 0; j < n; j++) {
            rows[i][j] = t[0] * row_y[j] - t[1] * row_x[j];
        }
        if (i == 0) {
            first_t[0] = t[0];
            first_t[1] = t[1];
        }
    }
    if (n == 2) {
        lam[0] = rows[0][1];
        lam[1] = -rows[0][0];
        out->margin = hypot(rows[0][0], rows[0][1]);
    } else {
        const double a0 = rows[0][0], a1 = rows[0][1], a2 = rows[0][2];
        const double b0 = rows[1][0], b1 = rows[1][1], b2 = rows[1][2];
        const double aa = a0 * a0 + a1 * a1 + a2 * a2, bb = b0 * b0 + b1 * b1 + b2 * b2;
        const double ab = a0 * b0 + a1 * b1 + a2 * b2;
        const double small = 0.5 * (aa + bb - hypot(aa - bb, 2.0 * ab));
        lam[0] = a1 * b2 - a2 * b1;
        lam[1] = a2 * b0 - a0 * b2;
        lam[2] = a0 * b1 - a1 * b0;
        out->margin = sqrt(small < 0.0 ? 0.0 : small);
    }
    for (j = 0; j < n; j++) {
        sum += lam[j] * lam[j];
    }
    norm = sqrt(sum);
    if (!(norm > 1e-300)) {
        return singular_constraints(k, a->phi, m);
    }
    for (j = 0; j < n; j++) {
        out->T[j] = lam[j] / norm;
    }
    if (reference == NULL) {
        double first[3];
        for (j = 0; j < n; j++) {
            first[j] = first_t[0] * J[j] + first_t[1] * J[n + j];
        }
        orient(out->T, first, n);
    } else {
        orient(out->T, reference, n);
    }
    out->disagreement = 0.0;
    return 0;
}

static void cross3(const double *a, const double *b, double *c)
{
    c[0] = a[1] * b[2] - a[2] * b[1];
    c[1] = a[2] * b[0] - a[0] * b[2];
    c[2] = a[0] * b[1] - a[1] * b[0];
}

/* Power iteration on adj(S) from v; returns the last change (inf if not iterated). */
static double power_iteration(const double adj[3][3], const double *v, double *x)
{
    double change = INFINITY;
    int iteration, first = 1, i;
    x[0] = v[0];
    x[1] = v[1];
    x[2] = v[2];
    for (iteration = 0; iteration < 8; iteration++) {
        double y[3], norm;
        for (i = 0; i < 3; i++) {
            y[i] = adj[i][0] * x[0] + adj[i][1] * x[1] + adj[i][2] * x[2];
        }
        norm = sqrt(y[0] * y[0] + y[1] * y[1] + y[2] * y[2]);
        if (!(norm > 1e-300)) {
            break;
        }
        for (i = 0; i < 3; i++) {
            y[i] = y[i] / norm;
        }
        change = first ? INFINITY : fabs(y[0] - x[0]) + fabs(y[1] - x[1]) + fabs(y[2] - x[2]);
        first = 0;
        x[0] = y[0];
        x[1] = y[1];
        x[2] = y[2];
        if (change < 1e-15) {
            break;
        }
    }
    return change;
}

/* Rows a_i = (W t_i)^T J_i / |t_i| of the three constraints (Scooter). */
static void adjugate_rows(const double *J, const CobotAngles *a, double r[3][3])
{
    int i, j;
    for (i = 0; i < 3; i++) {
        const double *row_x = J + 6 * i, *row_y = row_x + 3, *t = a->raw + 2 * i;
        const double norm = a->norm[i];
        for (j = 0; j < 3; j++) {
            r[i][j] = t[0] * row_y[j] - t[1] * row_x[j];
        }
        if (norm != 1.0) {   /* x / 1.0 == x: skipped for the wheels */
            for (j = 0; j < 3; j++) {
                r[i][j] = r[i][j] / norm;
            }
        }
    }
}

/* v: the sum of the rows' pairwise cross products, each signed to agree with the largest. */
static void adjugate_start(const double r[3][3], double crosses[3][3], double *v)
{
    double best = -1.0;
    int i, j, largest = 0;
    cross3(r[0], r[1], crosses[0]);
    cross3(r[1], r[2], crosses[1]);
    cross3(r[2], r[0], crosses[2]);
    for (i = 0; i < 3; i++) {   /* Python's max: the first of the largest */
        const double *c = crosses[i];
        const double size = c[0] * c[0] + c[1] * c[1] + c[2] * c[2];
        if (size > best) {
            best = size;
            largest = i;
        }
    }
    v[0] = v[1] = v[2] = 0.0;
    for (i = 0; i < 3; i++) {
        const double *c = crosses[i], *l = crosses[largest];
        const double sign = c[0] * l[0] + c[1] * l[1] + c[2] * l[2] >= 0.0 ? 1.0 : -1.0;
        for (j = 0; j < 3; j++) {
            v[j] = v[j] + sign * c[j];
        }
    }
}

/* adj(A^T A) = adj(A) adj(A)^T = sum_i c_i c_i^T, the c_i (the columns of adj(A)) the
 * crosses of A's rows: algebraically the Python's adjugate of S = A^T A (to ulps; no
 * Gram matrix, no cancellation in its 2 x 2 minors). */
static void normal_adjugate(const double c[3][3], double adj[3][3])
{
    int i, j;
    for (i = 0; i < 3; i++) {
        for (j = i; j < 3; j++) {
            adj[i][j] = c[0][i] * c[0][j] + c[1][i] * c[1][j] + c[2][i] * c[2][j];
            adj[j][i] = adj[i][j];
        }
    }
}

/* kinematics._task_tangent_adjugate: three CVTs in a 3-D task space (Scooter): power
 * iteration on adj(A^T A) from v; the SVD where it does not converge. */
static int task_tangent_adjugate(const CobotKinematics *k, const double *J, const CobotAngles *a,
                                 const double *reference, int margins, CobotTangent *out,
                                 CobotMessage *m)
{
    double r[3][3], v[3], crosses[3][3], adj[3][3], x[3];
    double disagreement, trace, pairs, lam3, total, product, lam2, discriminant, sum = 0.0;
    int i, j;
    adjugate_rows(J, a, r);
    adjugate_start((const double (*)[3])r, crosses, v);
    normal_adjugate((const double (*)[3])crosses, adj);
    if (!(power_iteration((const double (*)[3])adj, v, x) < 1e-12)) {
        /* not converged: the SVD decides (task_tangent_from_couplings) */
        return task_tangent_generic(k, J, a, reference, out, m);
    }
    for (j = 0; j < 3; j++) {
        out->T[j] = x[j];
    }
    if (reference == NULL) {
        const double *t = a->raw;
        double first[3];
        for (j = 0; j < 3; j++) {
            first[j] = t[0] * J[j] + t[1] * J[3 + j];
        }
        orient(out->T, first, 3);
    } else {
        orient(out->T, reference, 3);
    }
    if (!margins) {
        out->disagreement = out->margin = 0.0;
        return 0;
    }
    for (i = 0; i < 3; i++) {
        const double residual = r[i][0] * x[0] + r[i][1] * x[1] + r[i][2] * x[2];
        sum += residual * residual;
    }
    disagreement = sqrt(sum);
    trace = 0.0;   /* trace(A^T A): the sum of the squares of A's entries */
    for (i = 0; i < 3; i++) {
        trace += r[i][0] * r[i][0] + r[i][1] * r[i][1] + r[i][2] * r[i][2];
    }
    pairs = adj[0][0] + adj[1][1] + adj[2][2];   /* l1 l2 + l1 l3 + l2 l3 */
    lam3 = disagreement * disagreement;
    total = trace - lam3;
    product = pairs - lam3 * (trace - lam3);
    discriminant = total * total - 4.0 * product;
    lam2 = 0.5 * (total - sqrt(discriminant < 0.0 ? 0.0 : discriminant));
    out->disagreement = disagreement;
    out->margin = sqrt(lam2 < 0.0 ? 0.0 : lam2);
    return 0;
}

static int task_tangent_at(const CobotKinematics *k, const double *J, const CobotAngles *a,
                           const double *reference, int margins, CobotTangent *out,
                           CobotMessage *m)
{
    if (k->fast_null_vector) {
        return task_tangent_cofactor(k, J, a, reference, out, m);
    }
    if (k->fast_redundant_3) {
        return task_tangent_adjugate(k, J, a, reference, margins, out, m);
    }
    return task_tangent_generic(k, J, a, reference, out, m);
}

int cobot_task_tangent_at(const CobotKinematics *k, const double *J, const CobotAngles *a,
                          const double *reference, CobotTangent *out, CobotMessage *m)
{
    return task_tangent_at(k, J, a, reference, 1, out, m);
}

int cobot_task_direction_at(const CobotKinematics *k, const double *J, const CobotAngles *a,
                            const double *reference, CobotTangent *out, CobotMessage *m)
{
    return task_tangent_at(k, J, a, reference, 0, out, m);
}

int cobot_task_tangent(const CobotKinematics *k, const double *R, const double *phi,
                       const double *reference, CobotTangent *out, CobotMessage *m)
{
    double J[2 * COBOT_MAX_CVTS * COBOT_MAX_TASK];
    CobotAngles a;
    cobot_arch_coupling_jacobians(R, k->parameters, J);
    cobot_angles(k, phi, &a);
    return cobot_task_tangent_at(k, J, &a, reference, out, m);
}

/* -- inverse transformations ------------------------------------------------------------ */

int cobot_steering_angles(const CobotKinematics *k, const double *R, const double *T,
                          const double *near, double *phi, CobotMessage *m)
{
    double J[2 * COBOT_MAX_CVTS * COBOT_MAX_TASK];
    const int n = k->n;
    int i, j;
    for (j = 0; j < n; j++) {
        if (!isfinite(T[j])) {
            return cobot_fail(m, "T must be finite");
        }
    }
    {
        const double norm = sqrt(cobot_dot(T, T, n));
        if (fabs(norm - 1.0) > 1e-6) {
            return cobot_fail(m, "T must be a unit vector (|T| = 1 within 1e-06), got |T| = %.9g",
                              norm);
        }
    }
    cobot_arch_coupling_jacobians(R, k->parameters, J);
    for (i = 0; i < k->p; i++) {
        const double *Ji = J + 2 * n * i;
        const double direction[2] = {cobot_dot(Ji, T, n), cobot_dot(Ji + n, T, n)};
        if (cobot_cvt_steering_angle(k, i, direction, near ? near + i : NULL, phi + i, m)) {
            return 1;
        }
    }
    return 0;
}

void cobot_coupling_speeds(const CobotKinematics *k, const double *R, const double *T,
                           double s_dot, const double *phi, double *u)
{
    double J[2 * COBOT_MAX_CVTS * COBOT_MAX_TASK];
    CobotAngles angles;
    cobot_arch_coupling_jacobians(R, k->parameters, J);
    cobot_angles(k, phi, &angles);
    cobot_coupling_speeds_at(k, J, &angles, T, s_dot, u);
}

void cobot_coupling_speeds_at(const CobotKinematics *k, const double *J, const CobotAngles *angles,
                              const double *T, double s_dot, double *u)
{
    double tangents[2 * COBOT_MAX_CVTS];
    const int n = COBOT_N(k);
    int i, a, j;
    coupling_tangents_at(k, angles, tangents);
    for (i = 0; i < COBOT_P(k); i++) {   /* einsum("ia,iaj,j->i") * s_dot */
        double sum = 0.0;
        for (a = 0; a < 2; a++) {
            for (j = 0; j < n; j++) {
                sum += tangents[2 * i + a] * J[2 * n * i + n * a + j] * T[j];
            }
        }
        u[i] = sum * s_dot;
    }
}

void cobot_steering_rates(const CobotKinematics *k, const double *R, const double *T,
                          const double *kN, double s_dot, const double *phi, double *rates)
{
    double J[2 * COBOT_MAX_CVTS * COBOT_MAX_TASK];
    CobotAngles a;
    cobot_arch_coupling_jacobians(R, k->parameters, J);
    cobot_angles(k, phi, &a);
    cobot_steering_rates_at(k, R, J, &a, T, kN, s_dot, rates, NULL);
}

void cobot_steering_rates_at(const CobotKinematics *k, const double *R, const double *J,
                             const CobotAngles *a, const double *T, const double *kN,
                             double s_dot, double *rates, double *projections)
{
    double H[2 * COBOT_MAX_CVTS];
    const double *phi = a->phi;
    const int n = COBOT_N(k);
    int i;
    cobot_arch_coupling_second_terms(R, T, k->parameters, H);
    for (i = 0; i < COBOT_P(k); i++) {
        const double *row_x = J + 2 * n * i, *row_y = row_x + n;
        /* r_i' = J_i T (eq. 17 numerator) and r_i'' = h_i + J_i kappa N (eq. 18 bracket) */
        const double r1x = cobot_dot(row_x, T, n), r1y = cobot_dot(row_y, T, n);
        const double r2x = H[2 * i] + cobot_dot(row_x, kN, n);
        const double r2y = H[2 * i + 1] + cobot_dot(row_y, kN, n);
        /* |J_i T| = d s_i / d s; sqrt of the sum of squares and ratio^3 as two products
         * (where Python calls math.hypot and ratio ** 3: the same to an ulp, at a tenth
         * of the cost; no overflow or underflow for |J_i T| within 1e-150..1e150) */
        const double ratio = sqrt(r1x * r1x + r1y * r1y);
        const double *t = a->raw + 2 * i;
        double kappa, sense, u;
        if (projections != NULL) {
            projections[3 * i] = r1x;
            projections[3 * i + 1] = r1y;
            projections[3 * i + 2] = ratio;
        }
        rates[i] = 0.0;
        if (ratio < 1e-12) {
            continue;
        }
        kappa = (r1x * r2y - r1y * r2x) / (ratio * ratio * ratio);   /* eqs. (18), (19) */
        sense = t[0] * r1x + t[1] * r1y >= 0.0 ? 1.0 : -1.0;
        u = sense * ratio * s_dot;                           /* signed coupling speed */
        rates[i] = u * (sense * kappa) / cobot_cvt_beta_rate(k, i, phi[i]);  /* eqs. (22), (26) */
    }
}
