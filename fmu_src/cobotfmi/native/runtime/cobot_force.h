/* cobot_force.h - the operator's force on the cobot: constant, a piecewise-linear table
 * in time, or the hand model (an impedance pulling towards a hand target that moves
 * through waypoints with minimum-jerk timing); the C mirror of the force profiles of
 * core/operator.py (the operator's forces on force-driven cobots).
 *
 * The force F has `dimension` (1..COBOT_FORCE_MAX) components, one per task coordinate:
 * N for a length coordinate, N m for an angle coordinate.
 *
 *   constant:   F(t) = force
 *   table:      F(t) linear between (t_k, F_k) and (t_k+1, F_k+1), held beyond the ends
 *   hand:       x_h(t) through the waypoints (t_k, x_k), held before the first and after
 *               the last; between k and k + 1, tau = (t - t_k) / (t_k+1 - t_k),
 *                 x_h  = x_k + (x_k+1 - x_k) (10 tau^3 - 15 tau^4 + 6 tau^5)
 *                 x_h' = (x_k+1 - x_k) (30 tau^2 - 60 tau^3 + 30 tau^4) / (t_k+1 - t_k)
 *               F = K_h (x_h - R) + B_h (x_h' - R'), scaled by F_max / |F| if |F| > F_max.
 *
 * C99, libc and libm only, no global state. Constructors return COBOT_FORCE_OK or a
 * failure status with a message saying what was wrong and what was expected.
 */
#ifndef COBOT_FORCE_H
#define COBOT_FORCE_H

#include <stddef.h>

#define COBOT_FORCE_MAX 6   /* components of the Operator FMU's force vector */

typedef enum {
    COBOT_FORCE_OK = 0,        /* success */
    COBOT_FORCE_INVALID = 1,   /* bad profile; the message says what was expected */
    COBOT_FORCE_NO_MEMORY = 2  /* an allocation failed */
} CobotForceStatus;

typedef enum {
    COBOT_FORCE_CONSTANT = 0,
    COBOT_FORCE_TABLE = 1,
    COBOT_FORCE_HAND = 2
} CobotForceKind;

/* A force profile. Initialise with a cobot_force_* constructor (on a zeroed struct);
 * release with cobot_force_clear. */
typedef struct {
    int     kind;                    /* CobotForceKind */
    int     dimension;               /* components of F (1..COBOT_FORCE_MAX) */
    double  force[COBOT_FORCE_MAX];  /* constant: F (N or N m) */
    size_t  count;                   /* table entries or hand waypoints */
    double *times;                   /* strictly increasing times (s), count of them (owned) */
    double *values;                  /* count x dimension, row-major (owned): F_k or x_k */
    double  stiffness;               /* hand: K_h (N/m) */
    double  damping;                 /* hand: B_h (N s/m) */
    double  force_limit;             /* hand: F_max (N), may be +inf */
} CobotForceProfile;

/* force[dimension] finite. */
CobotForceStatus cobot_force_constant(CobotForceProfile *profile, int dimension, const double *force,
                                      char *message, size_t message_size);

/* times[time_count] strictly increasing, at least one; forces[force_count][dimension]
 * with force_count == time_count; every entry finite. Copies the table. */
CobotForceStatus cobot_force_table(CobotForceProfile *profile, int dimension,
                                   const double *times, size_t time_count,
                                   const double *forces, size_t force_count,
                                   char *message, size_t message_size);

/* times[time_count] strictly increasing, at least two; waypoints[waypoint_count][dimension]
 * with waypoint_count == time_count; every entry finite; K_h, B_h finite and >= 0,
 * F_max > 0 (inf: no limit). Copies the waypoints. */
CobotForceStatus cobot_force_hand(CobotForceProfile *profile, int dimension,
                                  const double *times, size_t time_count,
                                  const double *waypoints, size_t waypoint_count,
                                  double stiffness, double damping, double force_limit,
                                  char *message, size_t message_size);

/* Release the tables (the profile becomes the constant 0); safe on a zeroed profile. */
void cobot_force_clear(CobotForceProfile *profile);

/* The hand target x_h(t) and its rate x_h'(t) (dimension values each). Hand profiles only. */
void cobot_force_hand_target(const CobotForceProfile *profile, double t, double *x, double *x_dot);

/* F(t) into force[dimension]; R and R_dot (dimension values each, the cobot's
 * configuration and velocity) are read by the hand model only (may be NULL otherwise). */
void cobot_force_evaluate(const CobotForceProfile *profile, double t, const double *R,
                          const double *R_dot, double *force);

/* 1 when F depends on R and R_dot (the hand model). */
int cobot_force_reads_motion(const CobotForceProfile *profile);

#endif
