/* cobot_perturbation.c - see cobot_perturbation.h. Comments name the Python it mirrors. */
#include "cobot_perturbation.h"

#include <math.h>

/* core/perturbation.py _TWO_PI */
#define TWO_PI 6.283185307179586

/* core/perturbation.py splitmix64 (uint64_t arithmetic wraps modulo 2^64) */
uint64_t cobot_splitmix64(uint64_t x)
{
    uint64_t z = x + UINT64_C(0x9E3779B97F4A7C15);
    z = (z ^ (z >> 30)) * UINT64_C(0xBF58476D1CE4E5B9);
    z = (z ^ (z >> 27)) * UINT64_C(0x94D049BB133111EB);
    return z ^ (z >> 31);
}

/* core/perturbation.py counter_bits */
uint64_t cobot_counter_bits(uint64_t seed, uint64_t step, uint64_t channel, int draw)
{
    uint64_t h = cobot_splitmix64(seed);
    h = cobot_splitmix64(h ^ step);
    return cobot_splitmix64(h ^ (2u * channel + (uint64_t)draw));
}

/* core/perturbation.py open_uniform: exact (at most 52 bits plus a half) */
double cobot_open_uniform(uint64_t bits)
{
    return ((double)(bits >> 12) + 0.5) * 2.220446049250313e-16;
}

/* core/perturbation.py standard_normal */
double cobot_standard_normal(uint64_t seed, uint64_t step, uint64_t channel)
{
    const double u1 = cobot_open_uniform(cobot_counter_bits(seed, step, channel, 0));
    const double u2 = cobot_open_uniform(cobot_counter_bits(seed, step, channel, 1));
    return sqrt(-2.0 * log(u1)) * cos(TWO_PI * u2);
}

/* core/parameters.py plant_disturbance */
int cobot_perturbation_init(CobotPerturbation *d, int n, int p, const double *sideslip,
                            const double *noise_R, const double *noise_phi, int seed,
                            CobotMessage *m)
{
    int i, any_noise = 0;
    d->n = n;
    d->p = p;
    d->has_sideslip = 0;
    d->has_noise = 0;
    for (i = 0; i < p; i++) {
        if (!(fabs(sideslip[i]) < COBOT_SIDESLIP_LIMIT)) {
            return cobot_fail(m, "sideslip[%d] = %g rad; expected a finite angle with "
                              "|sideslip| < pi/2", i + 1, sideslip[i]);
        }
        d->sideslip[i] = sideslip[i];
        if (sideslip[i] != 0.0) d->has_sideslip = 1;
    }
    for (i = 0; i < n; i++) {
        if (!(noise_R[i] >= 0.0 && isfinite(noise_R[i]))) {
            return cobot_fail(m, "noise_R[%d] = %g; expected a finite standard deviation >= 0",
                              i + 1, noise_R[i]);
        }
        d->noise_R[i] = noise_R[i];
        if (noise_R[i] != 0.0) any_noise = 1;
    }
    for (i = 0; i < p; i++) {
        if (!(noise_phi[i] >= 0.0 && isfinite(noise_phi[i]))) {
            return cobot_fail(m, "noise_phi[%d] = %g; expected a finite standard deviation >= 0",
                              i + 1, noise_phi[i]);
        }
        d->noise_phi[i] = noise_phi[i];
        if (noise_phi[i] != 0.0) any_noise = 1;
    }
    if (any_noise) {
        if (seed < 0) return cobot_fail(m, "noise_seed = %d; expected an integer >= 0", seed);
        d->has_noise = 1;
    }
    d->seed = (uint64_t)(seed < 0 ? 0 : seed);
    return 0;
}

void cobot_perturbation_realise(const CobotPerturbation *d, double *phi)
{
    int i;
    if (!d->has_sideslip) return;
    for (i = 0; i < d->p; i++) phi[i] = phi[i] + d->sideslip[i];
}

void cobot_perturbation_report(const CobotPerturbation *d, const double *realised, double *phi)
{
    int i;
    for (i = 0; i < d->p; i++) phi[i] = d->has_sideslip ? realised[i] - d->sideslip[i] : realised[i];
}

/* core/perturbation.py SensorNoise.measure: channel k < n is R[k+1], n + i is phi[i+1] */
void cobot_perturbation_measure(const CobotPerturbation *d, const double *R, const double *phi,
                                uint64_t step, double *R_measured, double *phi_measured)
{
    int k;
    for (k = 0; k < d->n; k++) {
        R_measured[k] = R[k];
        if (d->has_noise && d->noise_R[k] != 0.0) {
            R_measured[k] += d->noise_R[k] * cobot_standard_normal(d->seed, step, (uint64_t)k);
        }
    }
    for (k = 0; k < d->p; k++) {
        phi_measured[k] = phi[k];
        if (d->has_noise && d->noise_phi[k] != 0.0) {
            phi_measured[k] += d->noise_phi[k]
                * cobot_standard_normal(d->seed, step, (uint64_t)(d->n + k));
        }
    }
}
