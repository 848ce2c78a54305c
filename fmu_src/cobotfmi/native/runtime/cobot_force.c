/* cobot_force.c - the operator's force profiles and hand model, the C mirror of
 * core/operator.py (see cobot_force.h). */
#include "cobot_force.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cobot_parse.h"

/* Write the message and return the failure status. */
#define fail(message, size, ...) (cobot_write_message((message), (size), __VA_ARGS__), COBOT_FORCE_INVALID)

void cobot_force_clear(CobotForceProfile *profile)
{
    free(profile->times);
    free(profile->values);
    memset(profile, 0, sizeof *profile);
}

static CobotForceStatus check_dimension(int dimension, char *message, size_t message_size)
{
    if (dimension < 1 || dimension > COBOT_FORCE_MAX)
        return fail(message, message_size, "force dimension must be an integer in 1..%d, got %d",
                    COBOT_FORCE_MAX, dimension);
    return COBOT_FORCE_OK;
}

CobotForceStatus cobot_force_constant(CobotForceProfile *profile, int dimension, const double *force,
                                      char *message, size_t message_size)
{
    int j;
    cobot_force_clear(profile);
    if (check_dimension(dimension, message, message_size)) return COBOT_FORCE_INVALID;
    for (j = 0; j < dimension; j++) {
        if (!isfinite(force[j])) {
            char list[512];
            cobot_format_double_list(list, sizeof list, force, (size_t)dimension);
            return fail(message, message_size, "constant operator force must be finite (N or N m), got %s", list);
        }
    }
    profile->kind = COBOT_FORCE_CONSTANT;
    profile->dimension = dimension;
    memcpy(profile->force, force, sizeof(double) * (size_t)dimension);
    return COBOT_FORCE_OK;
}

/* Strictly increasing times (after the finiteness check): else the message. */
static CobotForceStatus check_increasing(const double *times, size_t count, const char *what,
                                         char *message, size_t message_size)
{
    size_t k;
    for (k = 0; k + 1 < count; k++) {
        if (times[k + 1] - times[k] <= 0.0) {
            char list[1024];
            cobot_format_double_list(list, sizeof list, times, count);
            return fail(message, message_size, "%s times must be strictly increasing, got %s", what, list);
        }
    }
    return COBOT_FORCE_OK;
}

/* numpy's shape of a list of `count` points of `dimension` coordinates: "(0,)" when empty. */
static void points_shape(char *text, size_t size, size_t count, int dimension)
{
    if (count == 0) snprintf(text, size, "(0,)");
    else snprintf(text, size, "(%lu, %d)", (unsigned long)count, dimension);
}

static int all_finite(const double *values, size_t count)
{
    size_t k;
    for (k = 0; k < count; k++)
        if (!isfinite(values[k])) return 0;
    return 1;
}

/* Copy the checked times and values into the profile. */
static CobotForceStatus copy_timed(CobotForceProfile *profile, int dimension, const double *times,
                                   size_t count, const double *values, const char *what,
                                   char *message, size_t message_size)
{
    const size_t size = count * (size_t)dimension;
    profile->times = (double *)malloc(count * sizeof(double));
    profile->values = (double *)malloc(size * sizeof(double));
    if (profile->times == NULL || profile->values == NULL) {
        cobot_force_clear(profile);
        cobot_write_message(message, message_size, "operator: out of memory for a %s of %lu entries",
                            what, (unsigned long)count);
        return COBOT_FORCE_NO_MEMORY;
    }
    memcpy(profile->times, times, count * sizeof(double));
    memcpy(profile->values, values, size * sizeof(double));
    profile->count = count;
    profile->dimension = dimension;
    return COBOT_FORCE_OK;
}

/* ForceTable.__init__ */
CobotForceStatus cobot_force_table(CobotForceProfile *profile, int dimension,
                                   const double *times, size_t time_count,
                                   const double *forces, size_t force_count,
                                   char *message, size_t message_size)
{
    CobotForceStatus status;
    cobot_force_clear(profile);
    if (check_dimension(dimension, message, message_size)) return COBOT_FORCE_INVALID;
    if (time_count < 1 || force_count != time_count)
    {
        char shape[48];
        points_shape(shape, sizeof shape, force_count, dimension);
        return fail(message, message_size, "force table needs k times and k force vectors, got times "
                    "of shape (%lu,) and forces of shape %s; expected shapes (k,) and (k, n)",
                    (unsigned long)time_count, shape);
    }
    if (!all_finite(times, time_count) || !all_finite(forces, force_count * (size_t)dimension))
        return fail(message, message_size, "force table times (s) and forces (N or N m) must be finite");
    if (check_increasing(times, time_count, "force table", message, message_size)) return COBOT_FORCE_INVALID;
    status = copy_timed(profile, dimension, times, time_count, forces, "force table", message, message_size);
    if (status == COBOT_FORCE_OK) profile->kind = COBOT_FORCE_TABLE;
    return status;
}

/* HandModel.__init__ */
CobotForceStatus cobot_force_hand(CobotForceProfile *profile, int dimension,
                                  const double *times, size_t time_count,
                                  const double *waypoints, size_t waypoint_count,
                                  double stiffness, double damping, double force_limit,
                                  char *message, size_t message_size)
{
    CobotForceStatus status;
    char text[40];
    cobot_force_clear(profile);
    if (check_dimension(dimension, message, message_size)) return COBOT_FORCE_INVALID;
    if (waypoint_count < 2)
    {
        char shape[48];
        points_shape(shape, sizeof shape, waypoint_count, dimension);
        return fail(message, message_size, "hand model needs at least 2 waypoints (task units) with "
                    "their times, got waypoints of shape %s; expected shape (k, n) with k >= 2", shape);
    }
    if (time_count != waypoint_count)
        return fail(message, message_size, "hand model needs one time per waypoint: %lu waypoints but "
                    "times of shape (%lu,)", (unsigned long)waypoint_count, (unsigned long)time_count);
    if (!all_finite(times, time_count) || !all_finite(waypoints, waypoint_count * (size_t)dimension))
        return fail(message, message_size, "hand model times (s) and waypoints (task units) must be finite");
    if (check_increasing(times, time_count, "hand model", message, message_size)) return COBOT_FORCE_INVALID;
    if (!(isfinite(stiffness) && stiffness >= 0.0)) {
        cobot_format_double(text, sizeof text, stiffness);
        return fail(message, message_size, "hand model stiffness K_h must be finite and >= 0, got %s", text);
    }
    if (!(isfinite(damping) && damping >= 0.0)) {
        cobot_format_double(text, sizeof text, damping);
        return fail(message, message_size, "hand model damping B_h must be finite and >= 0, got %s", text);
    }
    if (!(force_limit > 0.0)) {
        cobot_format_double(text, sizeof text, force_limit);
        return fail(message, message_size, "hand model force_limit F_max must be > 0 N (inf for none), "
                    "got %s", text);
    }
    status = copy_timed(profile, dimension, times, time_count, waypoints, "hand model", message, message_size);
    if (status != COBOT_FORCE_OK) return status;
    profile->kind = COBOT_FORCE_HAND;
    profile->stiffness = stiffness;
    profile->damping = damping;
    profile->force_limit = force_limit;
    return COBOT_FORCE_OK;
}

/* The interval k with times[k] <= t < times[k + 1] (bisect.bisect_right(times, t) - 1),
 * for times[0] < t < times[count - 1]. */
static size_t interval(const double *times, size_t count, double t)
{
    size_t lo = 0, hi = count;
    while (lo < hi) {
        size_t mid = lo + (hi - lo) / 2;
        if (t < times[mid]) hi = mid;
        else lo = mid + 1;
    }
    return lo - 1;
}

void cobot_force_hand_target(const CobotForceProfile *profile, double t, double *x, double *x_dot)
{
    const int n = profile->dimension;
    const double *times = profile->times, *points = profile->values;
    const size_t last = profile->count - 1;
    double tau, span, t2, blend, rate;
    size_t k;
    int j;
    if (t <= times[0] || t >= times[last]) {
        const double *held = points + (t <= times[0] ? 0 : last) * (size_t)n;
        for (j = 0; j < n; j++) {
            x[j] = held[j];
            x_dot[j] = 0.0;
        }
        return;
    }
    k = interval(times, profile->count, t);
    span = times[k + 1] - times[k];
    tau = (t - times[k]) / span;
    t2 = tau * tau;                                           /* operator.minimum_jerk */
    blend = t2 * tau * (10.0 - 15.0 * tau + 6.0 * tau * tau); /* 10 tau^3 - 15 tau^4 + 6 tau^5 */
    rate = t2 * (30.0 - 60.0 * tau + 30.0 * t2);              /* its derivative d/d tau */
    for (j = 0; j < n; j++) {
        const double a = points[k * (size_t)n + (size_t)j], b = points[(k + 1) * (size_t)n + (size_t)j];
        const double delta = b - a;
        x[j] = a + delta * blend;
        x_dot[j] = delta * (rate / span);
    }
}

void cobot_force_evaluate(const CobotForceProfile *profile, double t, const double *R,
                          const double *R_dot, double *force)
{
    const int n = profile->dimension;
    int j;
    if (profile->kind == COBOT_FORCE_CONSTANT) {
        memcpy(force, profile->force, sizeof(double) * (size_t)n);
    } else if (profile->kind == COBOT_FORCE_TABLE) {
        const double *times = profile->times, *forces = profile->values;
        const size_t last = profile->count - 1;
        if (t <= times[0] || t >= times[last]) {
            memcpy(force, forces + (t <= times[0] ? 0 : last) * (size_t)n, sizeof(double) * (size_t)n);
        } else {
            const size_t k = interval(times, profile->count, t);
            const double w = (t - times[k]) / (times[k + 1] - times[k]);
            for (j = 0; j < n; j++) {
                const double a = forces[k * (size_t)n + (size_t)j];
                force[j] = a + w * (forces[(k + 1) * (size_t)n + (size_t)j] - a);
            }
        }
    } else {
        double x[COBOT_FORCE_MAX], x_dot[COBOT_FORCE_MAX], squares = 0.0, size;
        cobot_force_hand_target(profile, t, x, x_dot);
        for (j = 0; j < n; j++) {
            force[j] = profile->stiffness * (x[j] - R[j]) + profile->damping * (x_dot[j] - R_dot[j]);
            squares += force[j] * force[j];
        }
        size = sqrt(squares);
        if (size > profile->force_limit) {
            const double scale = profile->force_limit / size;
            for (j = 0; j < n; j++) force[j] = force[j] * scale;
        }
    }
}

int cobot_force_reads_motion(const CobotForceProfile *profile)
{
    return profile->kind == COBOT_FORCE_HAND;
}
