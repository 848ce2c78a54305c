/* cobot_operator.c - operator speed profiles s_dot(t), the C mirror of core/operator.py
 * (see cobot_operator.h). */
#include "cobot_operator.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cobot_parse.h"

/* Write the message and return the failure status. */
#define fail(message, size, ...) (cobot_write_message((message), (size), __VA_ARGS__), COBOT_OPERATOR_INVALID)

void cobot_operator_clear(CobotSpeedProfile *profile)
{
    free(profile->times);
    free(profile->speeds);
    profile->times = profile->speeds = NULL;
    profile->count = 0;
    profile->speed = 0.0;
}

CobotOperatorStatus cobot_operator_constant(CobotSpeedProfile *profile, double speed,
                                            char *message, size_t message_size)
{
    char text[40];
    cobot_operator_clear(profile);
    if (!isfinite(speed)) {
        cobot_format_double(text, sizeof text, speed);
        return fail(message, message_size, "operator speed must be finite, got %s", text);
    }
    profile->speed = speed;
    return COBOT_OPERATOR_OK;
}

/* "(2,)": the shape numpy prints for a 1-D array of `count` entries. */
static void shape_text(char *text, size_t size, size_t count)
{
    snprintf(text, size, "(%lu,)", (unsigned long)count);
}

CobotOperatorStatus cobot_operator_table(CobotSpeedProfile *profile,
                                         const double *times, size_t time_count,
                                         const double *speeds, size_t speed_count,
                                         char *message, size_t message_size)
{
    size_t k;
    cobot_operator_clear(profile);
    if (time_count != speed_count || time_count < 1) {
        char a[32], b[32];
        shape_text(a, sizeof a, time_count);
        shape_text(b, sizeof b, speed_count);
        return fail(message, message_size, "speed table needs equally long 1-D times and speeds, got "
                    "shapes %s and %s", a, b);
    }
    for (k = 0; k < time_count; k++)
        if (!isfinite(times[k]) || !isfinite(speeds[k]))
            return fail(message, message_size, "speed table entries must be finite");
    for (k = 0; k + 1 < time_count; k++) {
        if (times[k + 1] - times[k] <= 0.0) {
            char list[1024];
            cobot_format_double_list(list, sizeof list, times, time_count);
            return fail(message, message_size, "speed table times must be strictly increasing, got %s", list);
        }
    }
    profile->times = (double *)malloc(time_count * sizeof(double));
    profile->speeds = (double *)malloc(time_count * sizeof(double));
    if (profile->times == NULL || profile->speeds == NULL) {
        cobot_operator_clear(profile);
        cobot_write_message(message, message_size, "operator: out of memory for a speed table of %lu entries",
             (unsigned long)time_count);
        return COBOT_OPERATOR_NO_MEMORY;
    }
    memcpy(profile->times, times, time_count * sizeof(double));
    memcpy(profile->speeds, speeds, time_count * sizeof(double));
    profile->count = time_count;
    return COBOT_OPERATOR_OK;
}

CobotOperatorStatus cobot_operator_ramp(CobotSpeedProfile *profile, double low, double high,
                                        double peak_time, double end_time,
                                        char *message, size_t message_size)
{
    const double times[3] = {0.0, peak_time, end_time};
    const double speeds[3] = {low, high, low};
    return cobot_operator_table(profile, times, 3, speeds, 3, message, message_size);
}

/* PiecewiseLinearSpeed.__call__: held beyond the ends, linear in between. */
double cobot_operator_speed(const CobotSpeedProfile *profile, double t)
{
    const double *times = profile->times, *speeds = profile->speeds;
    size_t lo = 0, hi = profile->count, k;
    double w;
    if (profile->count == 0) return profile->speed;
    if (t <= times[0]) return speeds[0];
    if (t >= times[profile->count - 1]) return speeds[profile->count - 1];
    while (lo < hi) {  /* bisect.bisect_right(times, t) */
        size_t mid = lo + (hi - lo) / 2;
        if (t < times[mid]) hi = mid;
        else lo = mid + 1;
    }
    k = lo - 1;
    w = (t - times[k]) / (times[k + 1] - times[k]);
    return speeds[k] + w * (speeds[k + 1] - speeds[k]);
}
