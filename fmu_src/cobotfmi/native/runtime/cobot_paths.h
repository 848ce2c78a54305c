/* cobot_paths.h - pre-planned paths S_P parameterised by their arc length s_p
 * (paper section III); the C mirror of core/paths.py.
 *
 * Every path gives, at a path length s_p, the reference point R_p, its unit tangent
 * T_p = dR_p/ds_p (eq. 2) and its curvature vector kappa_p N_p = dT_p/ds_p (eq. 3) in a
 * task space of dimension n. Closed paths (circle, closed spline) wrap s_p modulo their
 * length. Types: "line", "circle", "helix" (n >= 3) and "spline" (a C2 cubic spline
 * through waypoints, open or closed, re-parameterised by true arc length).
 *
 * C99, libc and libm only, no global state: one CobotPath per controller instance.
 * A path is immutable after creation except for its private scratch space, which
 * cobot_path_closest uses; do not share one path between threads.
 */
#ifndef COBOT_PATHS_H
#define COBOT_PATHS_H

#include <stddef.h>

typedef enum {
    COBOT_PATH_OK = 0,        /* success */
    COBOT_PATH_INVALID = 1,   /* bad definition; the message says what and what was expected */
    COBOT_PATH_NO_MEMORY = 2  /* an allocation failed; the message says so */
} CobotPathStatus;

/* The controller FMU's path parameters, as they are after parsing (the same set as
 * core/parameters.py path_spec builds). Vectors have `dimension` elements;
 * a NULL axis means the default e_1, e_2, e_3. Fields a type does not use are ignored
 * (they may be NULL). */
typedef struct {
    const char   *type;            /* "line", "circle", "helix" or "spline" (path_type) */
    int           dimension;       /* task-space dimension n >= 1 */
    const double *point;           /* line: a point on the line (path_point) */
    const double *direction;       /* line: its direction, non-zero (path_direction) */
    const double *center;          /* circle, helix: the centre (path_center) */
    double        radius;          /* circle, helix: a > 0 (path_radius) */
    double        rise_per_radian; /* helix: b, rise along e3 per radian (path_rise_per_radian) */
    const double *axis1;           /* circle, helix: e1 (path_axis1) */
    const double *axis2;           /* circle, helix: e2 (path_axis2) */
    const double *axis3;           /* helix: e3 (path_axis3) */
    const double *waypoints;       /* spline: waypoint_count x dimension, row-major (path_waypoints) */
    size_t        waypoint_count;  /* spline: number of waypoints m */
    int           closed;          /* spline: non-zero for a closed loop (path_closed) */
} CobotPathSpec;

typedef struct CobotPath CobotPath;

/* Build a path from its parameters, checking them as core/paths.py make_path does
 * (same checks, same messages, e.g. "line direction must be non-zero",
 * "a closed spline needs at least 3 distinct waypoints, got 2").
 * On success *path is a new path (free it with cobot_path_free). On failure *path is
 * NULL and `message` (message_size bytes, may be 0) holds a NUL-terminated text. */
CobotPathStatus cobot_path_create(const CobotPathSpec *spec, CobotPath **path,
                                  char *message, size_t message_size);

/* Release a path (NULL is allowed). */
void cobot_path_free(CobotPath *path);

/* Task-space dimension n. */
int cobot_path_dimension(const CobotPath *path);

/* Non-zero for closed paths (circle, closed spline): s_p is taken modulo the length. */
int cobot_path_is_closed(const CobotPath *path);

/* The length of the path (its period for a closed one); INFINITY for a line and a helix. */
double cobot_path_length(const CobotPath *path);

/* R_p(s), T_p(s) and kappa_p N_p(s) (eqs. 2, 3) at path length s, into three arrays of
 * n doubles (none may be NULL, none may alias another). Any finite s is allowed: closed
 * paths wrap it, an open spline continues beyond its ends along its end tangents. */
void cobot_path_point(const CobotPath *path, double s, double *R, double *T, double *kN);

/* The path length s of the point of S_P closest to R (n doubles), by the same search as
 * Path.closest in core/paths.py (Newton refinement from s_guess, or from the method's
 * own starting points when s_guess is NULL). Returns s (wrapped into [0, length] for
 * closed paths); *distance (if not NULL) gets |R_p(s) - R|. Uses the path's scratch. */
double cobot_path_closest(CobotPath *path, const double *R, const double *s_guess,
                          double *distance);

#endif
