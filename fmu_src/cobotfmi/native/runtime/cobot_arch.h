/* cobot_arch.h - the generated kinematic maps of ONE architecture (arch_maps.c, printed
 * by cobotfmi.native.codegen from the sympy derivation of cobotfmi.architecture).
 *
 * Dimensions: n task coordinates R, N joint coordinates q (N = n without joints), pc CVTs,
 * np parameters (p, in declaration order). Arrays are the row-major flattening of the
 * generated Python module's tuples:
 *   joint_map                 q[N]                   q = L(R), eq. (5)
 *   joint_jacobian            J[N][n]                eq. (6)
 *   joint_jacobian_derivative dJ[N][n][n]            [i][j][k] = d J_ij / d R_k, eq. (10)
 *   transmission              D[pc][2][N]            D_i = dM_i/dq, eq. (14) (argument q)
 *   transmission_derivative   dD[pc][2][N][N]        (argument q)
 *   coupling_map              r[pc][2]               eq. (12)
 *   coupling_jacobians        Ji[pc][2][n]           J_i = D_i J, eq. (16)
 *   coupling_hessians         H[pc][2][n][n]
 *   coupling_second_terms     h[pc][2]               T^T (dJ_i/dR) T, eqs. (10), (18)
 *   domain_margins            m[domain_count]        must be > 1e-12
 *   parameter_margins         m[condition_count]     must be > 1e-12
 *   cvt_tangent(i, phi)       t[2]  unnormalised tangent map of a COBOT_CVT_TANGENT_MAP
 *   cvt_tangent_derivative    dt[2] its derivative d t / d phi (zeros for other kinds)
 * Every table has one trailing entry (-1, 0 or NULL) so that none is empty.
 */
#ifndef COBOT_ARCH_H
#define COBOT_ARCH_H

/* C99's restrict for the generated maps' outputs. MSVC's C mode knows it only as
 * __restrict (restrict needs /std:c11); a compiler before C99 not at all. */
#if defined(_MSC_VER) && !defined(__clang__)
#define COBOT_RESTRICT __restrict
#elif defined(__STDC_VERSION__) && __STDC_VERSION__ >= 199901L
#define COBOT_RESTRICT restrict
#else
#define COBOT_RESTRICT
#endif

enum { COBOT_CVT_WHEEL = 0, COBOT_CVT_TETRAHEDRAL = 1, COBOT_CVT_TANGENT_MAP = 2 };

extern const char cobot_arch_name[];
extern const char cobot_arch_length_unit[];
extern const int cobot_arch_task_dimension;
extern const int cobot_arch_joint_dimension;
extern const int cobot_arch_cvt_count;
extern const int cobot_arch_parameter_count;
extern const int cobot_arch_domain_count;
extern const int cobot_arch_parameter_condition_count;
extern const int cobot_arch_cvt_kinds[];
extern const char *const cobot_arch_cvt_names[];
extern const char *const cobot_arch_cvt_coupling_units[];
extern const char *const cobot_arch_parameter_names[];
extern const char *const cobot_arch_parameter_units[];
extern const double cobot_arch_parameter_defaults[];
extern const int cobot_arch_parameter_has_minimum[];
extern const double cobot_arch_parameter_minimum[];
extern const int cobot_arch_parameter_has_maximum[];
extern const double cobot_arch_parameter_maximum[];
extern const char *const cobot_arch_domain_messages[];
extern const char *const cobot_arch_parameter_condition_messages[];

void cobot_arch_joint_map(const double *R, const double *p, double *out);
void cobot_arch_joint_jacobian(const double *R, const double *p, double *out);
void cobot_arch_joint_jacobian_derivative(const double *R, const double *p, double *out);
void cobot_arch_transmission(const double *q, const double *p, double *out);
void cobot_arch_transmission_derivative(const double *q, const double *p, double *out);
void cobot_arch_coupling_map(const double *R, const double *p, double *out);
void cobot_arch_coupling_jacobians(const double *R, const double *p, double *out);
void cobot_arch_coupling_hessians(const double *R, const double *p, double *out);
void cobot_arch_coupling_second_terms(const double *R, const double *T, const double *p, double *out);
/* joint_map and coupling_jacobians at one R in one call, each bit for bit as on its own:
 * the compiler evaluates the functions of R the two share (sin, cos of an angle) once
 * (-fno-math-errno makes libm calls pure). */
void cobot_arch_joint_map_and_coupling_jacobians(const double *R, const double *p, double *q,
                                                 double *Ji);
void cobot_arch_domain_margins(const double *R, const double *p, double *out);
void cobot_arch_parameter_margins(const double *p, double *out);
void cobot_arch_cvt_tangent(int i, double phi, const double *p, double *out);
void cobot_arch_cvt_tangent_derivative(int i, double phi, const double *p, double *out);

#endif
