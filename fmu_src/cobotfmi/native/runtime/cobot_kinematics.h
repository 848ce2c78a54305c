/* cobot_kinematics.h - a cobot at run time: the generated maps (cobot_arch.h) plus its CVTs.
 *
 * Mirrors the Python core operation for operation: core/kinematics.py (CobotKinematics),
 * core/transforms.py (task_tangent_from_couplings, orient) and core/cvt.py (Wheel,
 * TetrahedralCVT, TangentMapCVT). Every function that can fail returns 0 on success and 1
 * with a message in *m (which may be NULL) otherwise.
 */
#ifndef COBOT_KINEMATICS_H
#define COBOT_KINEMATICS_H

#include "cobot_arch.h"
#include "cobot_linalg.h"

/* Domain margins at or below this value count as outside the domain. */
#define COBOT_DOMAIN_TOLERANCE 1e-12

typedef struct CobotKinematics {
    int n;                 /* task dimension */
    int N;                 /* joint dimension */
    int p;                 /* number of CVTs */
    int parameter_count;
    double parameters[COBOT_MAX_PARAMETERS + 1];
    int kinds[COBOT_MAX_CVTS];   /* COBOT_CVT_* */
    int redundant;               /* p >= n */
    int unit_tangent_maps;       /* every CVT a Wheel */
    int fast_null_vector;        /* p == n - 1 and n in (2, 3) */
    int fast_redundant_3;        /* p == n == 3 */
} CobotKinematics;

/* COBOT_N(k), COBOT_P(k): the task dimension n and the CVT count p, as compile-time
 * constants where the FMU's generated config.h is next to the sources (every FMU build,
 * also a rebuild from sources/ with fmpy or by hand), so that the per-step loops over them
 * unroll (6 % fewer instructions per step for the Scooter, bit-identical results);
 * elsewhere (the test harnesses) k->n and k->p. cobot_kinematics_init checks that they
 * agree with the architecture's. */
#if defined(__has_include)
#if __has_include("config.h")
#include "config.h"
#endif
#endif
#if defined(COBOT_TASK_DIMENSION) && defined(COBOT_CVT_COUNT)
#define COBOT_N(k) ((void)(k), COBOT_TASK_DIMENSION)
#define COBOT_P(k) ((void)(k), COBOT_CVT_COUNT)
#else
#define COBOT_N(k) ((k)->n)
#define COBOT_P(k) ((k)->p)
#endif

/* The allowed direction T from the steering angles (kinematics.AllowedDirection). */
typedef struct CobotTangent {
    double T[COBOT_MAX_TASK];
    double disagreement;
    double margin;
} CobotTangent;

/* Set up for parameter values (parameter_count of them, declaration order; NULL: the
 * defaults). Checks finiteness, [min, max] and the parameter conditions. */
int cobot_kinematics_init(CobotKinematics *k, const double *parameters, CobotMessage *m);

/* The coupling tangents at one set of steering angles, computed once and shared by every
 * map evaluated at those angles (a wheel costs one cos and one sin per set, however many
 * maps use it). raw[2 i], raw[2 i + 1]: cobot_cvt_raw_tangent(phi_i); norm[i]: its hypot.
 * Every *_at function below gives bit for bit what its plain counterpart gives. */
typedef struct CobotAngles {
    const double *phi;                 /* not owned: the angles themselves, p of them */
    double raw[2 * COBOT_MAX_CVTS];
    double norm[COBOT_MAX_CVTS];
} CobotAngles;

void cobot_angles(const CobotKinematics *k, const double *phi, CobotAngles *a);
/* The tangents of phi from those of `near` (angles close to phi): a wheel's (cos, sin) of
 * phi_i = near_i + d_i by the angle-addition formulas, d_i = phi_i - near_i, cos d_i and
 * sin d_i by their Taylor series when |d_i| <= 1/64 (to an ulp); otherwise, and for the
 * other CVTs, as cobot_angles. Equal to cobot_angles to a few ulps (not bit for bit). */
void cobot_angles_near(const CobotKinematics *k, const CobotAngles *near, const double *phi,
                       CobotAngles *a);

/* R finite and inside the domain of the maps (SingularConfigurationError otherwise). */
int cobot_check_configuration(const CobotKinematics *k, const double *R, CobotMessage *m);

/* CVT i: the unnormalised tangent map t(phi) (TangentMapCVT._tangent), the unit tangent
 * (TangentMapCVT.tangent; a Wheel's (cos, sin) as is), d beta / d phi, and the steering
 * angle with t(phi) parallel to +direction (near: within pi of *near if not NULL). */
void   cobot_cvt_raw_tangent(const CobotKinematics *k, int i, double phi, double *t);
void   cobot_cvt_tangent(const CobotKinematics *k, int i, double phi, double *t);
double cobot_cvt_beta_rate(const CobotKinematics *k, int i, double phi);
/* The angle (rad) that turns a wheel's unit tangent t = (cos phi, sin phi) into the
 * direction d (finite, t . d >= 0): atan2(t x d, t . d) in [-pi/2, pi/2], equal to
 * steering_angle(d, near=phi) - phi of cvt.py (to the ulps of phi that the Python's
 * difference rounds to), by atan's series when |t x d| <= (t . d) / 64. */
double cobot_wheel_turn(const double *t, const double *direction);
int    cobot_cvt_steering_angle(const CobotKinematics *k, int i, const double *direction,
                                const double *near, double *phi, CobotMessage *m);

/* Python's wrap_angle: (angle + pi) % 2 pi - pi with Python's float modulo. */
double cobot_wrap_angle(double angle);

/* Unit tangents of every CVT (CobotKinematics.coupling_tangents), tangents[p][2]. */
void cobot_coupling_tangents(const CobotKinematics *k, const double *phi, double *tangents);

/* CobotKinematics.task_tangent: T from R and phi, oriented along reference (NULL: so
 * that the first CVT rolls forward). */
int cobot_task_tangent(const CobotKinematics *k, const double *R, const double *phi,
                       const double *reference, CobotTangent *out, CobotMessage *m);

/* transforms.task_tangent_from_couplings for given tangents[p][2] and J[p][2][n]:
 * a unit null vector T (sign arbitrary), the disagreement and the margin. */
/* cobot_task_tangent with the coupling Jacobians J at R (cobot_arch_coupling_jacobians)
 * and the angles' tangents given. */
int cobot_task_tangent_at(const CobotKinematics *k, const double *J, const CobotAngles *a,
                          const double *reference, CobotTangent *out, CobotMessage *m);

/* The same T, for a caller that needs T alone (a Runge-Kutta stage): for three CVTs in
 * three dimensions the disagreement and rank margin may be left 0 instead of computed. */
int cobot_task_direction_at(const CobotKinematics *k, const double *J, const CobotAngles *a,
                            const double *reference, CobotTangent *out, CobotMessage *m);

int cobot_task_tangent_from_couplings(const CobotKinematics *k, const double *tangents,
                                      const double *J, double *T, double *disagreement,
                                      double *margin, CobotMessage *m);

/* CobotKinematics.steering_angles: phi[p] whose CVTs all roll forward along the unit T. */
int cobot_steering_angles(const CobotKinematics *k, const double *R, const double *T,
                          const double *near, double *phi, CobotMessage *m);

/* CobotKinematics.coupling_speeds: u[p] = t_i(phi_i)^T J_i T s_dot. */
void cobot_coupling_speeds(const CobotKinematics *k, const double *R, const double *T,
                           double s_dot, const double *phi, double *u);

/* CobotKinematics.steering_rates: rates[p] realising the curvature kN (eqs. 17-19, 22, 26). */
void cobot_steering_rates(const CobotKinematics *k, const double *R, const double *T,
                          const double *kN, double s_dot, const double *phi, double *rates);

/* The same two with J at R and the angles' tangents given. */
void cobot_coupling_speeds_at(const CobotKinematics *k, const double *J, const CobotAngles *a,
                              const double *T, double s_dot, double *u);
/* projections (3 p values, or NULL): J_i T (two) and |J_i T| per CVT, for the wheel
 * agreement at the same R and T (cobot_agreement_errors). */
void cobot_steering_rates_at(const CobotKinematics *k, const double *R, const double *J,
                             const CobotAngles *a, const double *T, const double *kN,
                             double s_dot, double *rates, double *projections);

#endif
