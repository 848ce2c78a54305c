/* cobot_operator.h - models of the human operator: the path speed s_dot(t) along the
 * allowed direction (eq. 2, R_dot = T s_dot), in length units per second; the C mirror
 * of core/operator.py (ConstantSpeed, PiecewiseLinearSpeed, PaperRamp) and
 * components.OperatorComponent.
 *
 * C99, libc and libm only, no global state.
 */
#ifndef COBOT_OPERATOR_H
#define COBOT_OPERATOR_H

#include <stddef.h>

typedef enum {
    COBOT_OPERATOR_OK = 0,        /* success */
    COBOT_OPERATOR_INVALID = 1,   /* bad profile; the message says what was expected */
    COBOT_OPERATOR_NO_MEMORY = 2  /* an allocation failed */
} CobotOperatorStatus;

/* A speed profile s_dot(t). Either constant (count == 0) or piecewise linear in the
 * table (times[k], speeds[k]), k < count, held constant beyond its ends. Initialise
 * with one of the cobot_operator_* constructors; release with cobot_operator_clear. */
typedef struct {
    double  speed;   /* constant profile: s_dot (length unit/s) */
    size_t  count;   /* table entries; 0 for a constant profile */
    double *times;   /* strictly increasing times (s), count of them (owned) */
    double *speeds;  /* speeds at those times (length unit/s), count of them (owned) */
} CobotSpeedProfile;

/* ConstantSpeed: s_dot(t) = speed; "operator speed must be finite, got nan" otherwise. */
CobotOperatorStatus cobot_operator_constant(CobotSpeedProfile *profile, double speed,
                                            char *message, size_t message_size);

/* PiecewiseLinearSpeed: copies the table. Rejects (as Python) tables of unequal or zero
 * length, non-finite entries, times not strictly increasing. */
CobotOperatorStatus cobot_operator_table(CobotSpeedProfile *profile,
                                         const double *times, size_t time_count,
                                         const double *speeds, size_t speed_count,
                                         char *message, size_t message_size);

/* PaperRamp (Fig. 8): the table (0, low), (peak_time, high), (end_time, low). */
CobotOperatorStatus cobot_operator_ramp(CobotSpeedProfile *profile, double low, double high,
                                        double peak_time, double end_time,
                                        char *message, size_t message_size);

/* Release the table (the profile becomes the constant 0); safe on a zeroed profile. */
void cobot_operator_clear(CobotSpeedProfile *profile);

/* s_dot(t) in length unit/s. */
double cobot_operator_speed(const CobotSpeedProfile *profile, double t);

#endif
