/* cobot_perturbation.h - plant-side perturbations the controller does not know about:
 * sideslip per CVT and seeded sensor noise. The C mirror of
 * core/perturbation.py (splitmix64, counter_bits, open_uniform, standard_normal,
 * PlantDisturbance) and core/parameters.py plant_disturbance, operation for operation,
 * so that the native plant's noise equals the pythonfmu plant's bit for bit (the same
 * integer arithmetic; log, sqrt and cos of the same C library). Geometry error needs
 * nothing here: the plant is built with its own architecture parameters.
 */
#ifndef COBOT_PERTURBATION_H
#define COBOT_PERTURBATION_H

#include <stdint.h>

#include "cobot_linalg.h"

/* core/perturbation.py SIDESLIP_LIMIT (pi/2, rad) */
#define COBOT_SIDESLIP_LIMIT 1.5707963267948966

uint64_t cobot_splitmix64(uint64_t x);
/* splitmix64(splitmix64(splitmix64(seed) ^ step) ^ (2 channel + draw)) */
uint64_t cobot_counter_bits(uint64_t seed, uint64_t step, uint64_t channel, int draw);
/* ((bits >> 12) + 1/2) 2^-52, in (0, 1) */
double cobot_open_uniform(uint64_t bits);
/* sqrt(-2 ln u1) cos(2 pi u2), Box-Muller */
double cobot_standard_normal(uint64_t seed, uint64_t step, uint64_t channel);

/* PlantDisturbance: has_sideslip / has_noise are 0 when all entries are zero (Python's
 * None), so that an unperturbed plant takes exactly the nominal code path. */
typedef struct CobotPerturbation {
    int n, p;
    int has_sideslip;
    double sideslip[COBOT_MAX_CVTS];                          /* delta_i (rad) */
    int has_noise;
    double noise_R[COBOT_MAX_TASK], noise_phi[COBOT_MAX_CVTS]; /* standard deviations */
    uint64_t seed;
} CobotPerturbation;

/* plant_disturbance: check and keep the Cobot FMU's perturbation parameters. */
int cobot_perturbation_init(CobotPerturbation *d, int n, int p, const double *sideslip,
                            const double *noise_R, const double *noise_phi, int seed,
                            CobotMessage *m);
/* PlantDisturbance.realised, in place: phi + delta */
void cobot_perturbation_realise(const CobotPerturbation *d, double *phi);
/* PlantDisturbance.reported: realised - delta */
void cobot_perturbation_report(const CobotPerturbation *d, const double *realised, double *phi);
/* PlantDisturbance.measure at communication step `step` */
void cobot_perturbation_measure(const CobotPerturbation *d, const double *R, const double *phi,
                                uint64_t step, double *R_measured, double *phi_measured);

#endif
