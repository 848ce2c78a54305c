/* model_plant.c - the cobot (plant) FMU's role model (model.h), the C mirror of
 * fmi/plant_slave.py CobotPlantSlave over components.CobotComponent (cobot_plant.h).
 *
 * The cobot in steering space (paper Fig. 7, right): phi(t) = phi + phi_dot (t - t0) and
 * R_dot = T(R, phi) s_dot (eq. 2) by fourth-order Runge-Kutta over each communication
 * step with the inputs held. Parameters: the architecture's (VI_ARCH_PARAMETERS), R_start,
 * phi_start (rad), substeps. Inputs: steering_rate (rad/s), operator_speed. Outputs: R,
 * phi, T, q, u (over the last step), wheel_disagreement, path_length (integral of
 * |s_dot| dt). No output depends directly on an input.
 *
 * Force drive (drive = "force"; cobot_force_plant.h): parameters mass (kg),
 * rotational_inertia (kg m^2), damping (N s/m), v_start (m/s); input operator_force[n]
 * (N, N m per angle coordinate) instead of operator_speed; the speed v along T is
 * integrated from the energy balance. Outputs v, R_dot = v T, kinetic_energy, work,
 * dissipation (J); path_length by the trapezoid of |v|. In speed drive v is the
 * operator_speed held over the last step, R_dot = v T and the energies are 0.
 *
 * Plant perturbations (cobot_perturbation.h, docs/perturbations.md): the
 * component runs on the realised steering angles phi + sideslip and the plant reports
 * phi; R_measured and phi_measured add the sensor noise of the communication step
 * (step_index, saved with the FMU state).
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "cobot_force_plant.h"
#include "cobot_parse.h"
#include "cobot_perturbation.h"
#include "cobot_plant.h"
#include "model.h"

#ifndef COBOT_ROLE_PLANT
#error "model_plant.c is the cobot (plant) role: config.h must define COBOT_ROLE_PLANT"
#endif

#define STRINGIFY2(x) #x
#define STRINGIFY(x) STRINGIFY2(x)
#define NAME STRINGIFY(MODEL_IDENTIFIER)

typedef struct PlantModel {
    CobotKinematics kinematics;
    CobotPlantComponent component;   /* component.kinematics points at kinematics above */
    int built;                       /* 0 until initialised (Python: component is None) */
    int force_driven;                /* drive "force": `force` is the component */
    CobotForcePlant force;           /* force.base.kinematics points at kinematics above */
    CobotPerturbation perturbation;  /* sideslip and sensor noise (PlantDisturbance) */
    uint64_t step_index;             /* communication steps done: the noise's step index */
} PlantModel;

/* Serialised state: a tag, then built, substeps and the component's CobotPlantState;
 * the force-driven component's state after them. */
typedef struct PlantStateRecord {
    char tag[8];
    int built, substeps, force_driven;
    CobotPlantState state;
    CobotForcePlantState force_state;
    uint64_t step_index;
} PlantStateRecord;

static const char STATE_TAG[8] = "cnplnt3";

/* force.check_positive (strict) and check_nonnegative: a finite value > 0 (>= 0). */
static int check_number(double value, const char *name, const char *unit, int strict, CobotMessage *message)
{
    char text[40];
    if (isfinite(value) && (strict ? value > 0.0 : value >= 0.0)) return 0;
    cobot_format_double(text, sizeof text, value);
    return cobot_fail(message, "%s must be finite and %s 0 %s, got %s", name, strict ? ">" : ">=", unit, text);
}

/* parameters.drive_settings: *force_driven from drive, and the checked M, damping, v_start. */
static int drive_settings(ModelInstance *mi, int *force_driven, double *M, double *damping,
                          double *v_start, CobotMessage *message)
{
    const char *drive = mi->strings[VI_drive];
    const double *r = mi->reals;
    if (strcmp(drive, "speed") != 0 && strcmp(drive, "force") != 0) {
        char quoted[COBOT_MESSAGE_SIZE / 2];
        cobot_repr_string(quoted, sizeof quoted, drive);
        return cobot_fail(message, "drive = %s; expected one of ['speed', 'force']", quoted);
    }
    *force_driven = strcmp(drive, "force") == 0;
    if (check_number(r[VI_mass], "mass", "kg", 1, message)
        || check_number(r[VI_rotational_inertia], "rotational_inertia", "kg m^2", 1, message)
        || check_number(r[VI_damping], "damping", "N s/m", 0, message)) {
        return 1;
    }
    if (!isfinite(r[VI_v_start])) {
        char text[40];
        cobot_format_double(text, sizeof text, r[VI_v_start]);
        return cobot_fail(message, "v_start must be finite (length unit/s), got %s", text);
    }
    cobot_task_inertia(COBOT_TASK_DIMENSION, COBOT_TASK_IS_ANGLE, r[VI_mass], r[VI_rotational_inertia], M);
    *damping = r[VI_damping];
    *v_start = r[VI_v_start];
    return 0;
}

/* CobotPlantSlave._kinematics: the architecture parameters as set. */
static int build_kinematics(ModelInstance *mi, PlantModel *m, CobotMessage *message)
{
    double parameters[COBOT_PARAMETER_COUNT + 1];
    model_gather(mi, VI_ARCH_PARAMETERS, COBOT_PARAMETER_COUNT, parameters);
    return cobot_kinematics_init(&m->kinematics, parameters, message);
}

/* CobotPlantSlave._disturbance: the perturbation parameters (core/parameters.py
 * plant_disturbance). */
static int build_perturbation(ModelInstance *mi, PlantModel *m, CobotMessage *message)
{
    double sideslip[COBOT_CVT_COUNT + 1], noise_R[COBOT_TASK_DIMENSION + 1];
    double noise_phi[COBOT_CVT_COUNT + 1];
    model_gather(mi, VI_sideslip, COBOT_CVT_COUNT, sideslip);
    model_gather(mi, VI_noise_R, COBOT_TASK_DIMENSION, noise_R);
    model_gather(mi, VI_noise_phi, COBOT_CVT_COUNT, noise_phi);
    return cobot_perturbation_init(&m->perturbation, COBOT_TASK_DIMENSION, COBOT_CVT_COUNT,
                                   sideslip, noise_R, noise_phi, mi->integers[VI_noise_seed],
                                   message);
}

/* The creep stiffnesses (core/parameters.py plant_disturbance, ForceCobotComponent):
 * checked, set on the force-driven plant; a speed-driven plant refuses non-zero ones. */
static int build_creep(ModelInstance *mi, PlantModel *m, int force_driven, CobotMessage *message)
{
    double creep[COBOT_CVT_COUNT + 1];
    int i, any = 0;
    model_gather(mi, VI_creep_stiffness, COBOT_CVT_COUNT, creep);
    for (i = 0; i < COBOT_CVT_COUNT; ++i) {
        if (!(isfinite(creep[i]) && creep[i] >= 0.0)) {
            return cobot_fail(message, "creep_stiffness[%d] = %g N/rad; expected a finite stiffness "
                              ">= 0 (0: a rigid CVT)", i + 1, creep[i]);
        }
        if (creep[i] > 0.0) any = 1;
    }
    if (!force_driven) {
        if (any) {
            return cobot_fail(message, "creep_stiffness needs the force-driven plant (drive = "
                              "\"force\"): the speed-driven plant carries no forces");
        }
        return 0;
    }
    return cobot_force_plant_set_creep(&m->force, creep, message);
}

/* CobotComponent._disturb: the reported phi and the measured outputs. */
static void publish_perturbed(ModelInstance *mi, const PlantModel *m, const CobotPlantState *s)
{
    double phi[COBOT_CVT_COUNT + 1], R_measured[COBOT_TASK_DIMENSION + 1];
    double phi_measured[COBOT_CVT_COUNT + 1];
    cobot_perturbation_report(&m->perturbation, s->phi, phi);
    cobot_perturbation_measure(&m->perturbation, s->R, phi, m->step_index, R_measured, phi_measured);
    model_scatter(mi, VI_phi, COBOT_CVT_COUNT, phi);
    model_scatter(mi, VI_R_measured, COBOT_TASK_DIMENSION, R_measured);
    model_scatter(mi, VI_phi_measured, COBOT_CVT_COUNT, phi_measured);
}

/* CobotPlantSlave._publish, of the plant state s */
static void publish_state(ModelInstance *mi, const PlantModel *m, const CobotPlantState *s)
{
    double R_dot[COBOT_TASK_DIMENSION + 1];
    int j;
    model_scatter(mi, VI_R, COBOT_TASK_DIMENSION, s->R);
    model_scatter(mi, VI_phi, COBOT_CVT_COUNT, s->phi);
    model_scatter(mi, VI_R_measured, COBOT_TASK_DIMENSION, s->R);
    model_scatter(mi, VI_phi_measured, COBOT_CVT_COUNT, s->phi);
    if (m->perturbation.has_sideslip || m->perturbation.has_noise) publish_perturbed(mi, m, s);
    model_scatter(mi, VI_T, COBOT_TASK_DIMENSION, s->T);
    model_scatter(mi, VI_q, COBOT_JOINT_DIMENSION, s->q);
    model_scatter(mi, VI_u, COBOT_CVT_COUNT, s->u);
    mi->reals[VI_wheel_disagreement] = s->disagreement;
    if (m->force_driven) {
        const CobotForcePlantState *f = &m->force.state;
        mi->reals[VI_v] = f->v;
        mi->reals[VI_kinetic_energy] = f->kinetic_energy;
        mi->reals[VI_work] = f->W;
        mi->reals[VI_dissipation] = f->D;
    } else {   /* the speed held over the last step; no energy bookkeeping */
        mi->reals[VI_v] = s->s_dot;
    }
    for (j = 0; j < COBOT_TASK_DIMENSION; j++) R_dot[j] = mi->reals[VI_v] * s->T[j];
    model_scatter(mi, VI_R_dot, COBOT_TASK_DIMENSION, R_dot);
#ifdef COBOT_MODEL_EXCHANGE
    /* the derivatives of the other states: der(phi[i]), der(path_length) */
    for (j = 0; j < COBOT_CVT_COUNT; j++)
        mi->reals[COBOT_ME_DERIVATIVES[COBOT_TASK_DIMENSION + j]] = s->steering_rates[j];
    mi->reals[COBOT_ME_DERIVATIVES[COBOT_TASK_DIMENSION + COBOT_CVT_COUNT]] = fabs(mi->reals[VI_v]);
#endif
}

/* CobotPlantSlave._publish */
static void publish(ModelInstance *mi, const PlantModel *m)
{
    publish_state(mi, m, m->force_driven ? &m->force.state.base : &m->component.state);
}

#ifdef COBOT_MODEL_EXCHANGE
static ModelStatus me_outputs(ModelInstance *mi, PlantModel *m);
static int me_check_setup(ModelInstance *mi, PlantModel *m, CobotMessage *message);
#endif

/* CobotPlantSlave._build: a CobotComponent from the parameters; publishes its outputs. */
static int build(ModelInstance *mi, PlantModel *m, CobotMessage *message)
{
    double R0[COBOT_TASK_DIMENSION + 1], phi0[COBOT_CVT_COUNT + 1];
    double M[COBOT_TASK_DIMENSION + 1], damping, v_start;
    int force_driven;
    m->built = 0;
    if (drive_settings(mi, &force_driven, M, &damping, &v_start, message)) return 1;
    if (build_kinematics(mi, m, message)) return 1;
    model_gather(mi, VI_R_start, COBOT_TASK_DIMENSION, R0);
    model_gather(mi, VI_phi_start, COBOT_CVT_COUNT, phi0);
    if (cobot_check_configuration(&m->kinematics, R0, message)) {
        return cobot_fail_prefix(message, "R_start: ");
    }
    if (build_perturbation(mi, m, message)) return 1;
    m->step_index = 0;
    cobot_perturbation_realise(&m->perturbation, phi0);
    if (force_driven ? cobot_force_plant_init(&m->force, &m->kinematics, R0, phi0, M, damping, v_start,
                                              mi->integers[VI_substeps], message)
                     : cobot_plant_component_init(&m->component, &m->kinematics, R0, phi0,
                                                  mi->integers[VI_substeps], message)) {
        return cobot_fail_prefix(message, "R_start, phi_start, substeps: ");
    }
    if (build_creep(mi, m, force_driven, message)) return 1;
    if (force_driven) cobot_force_plant_update_outputs(&m->force);
    m->force_driven = force_driven;
    m->built = 1;
    publish(mi, m);
    return 0;
}

void *model_instantiate(ModelInstance *mi)
{
    (void)mi;
    return calloc(1, sizeof(PlantModel));
}

void model_free(ModelInstance *mi)
{
    free(mi->model);
    mi->model = NULL;
}

void model_reset(ModelInstance *mi)
{
    PlantModel *m = (PlantModel *)mi->model;
    if (m != NULL) {
        memset(m, 0, sizeof *m);
    }
}

ModelStatus model_exit_initialization(ModelInstance *mi)
{
    PlantModel *m = (PlantModel *)mi->model;
    CobotMessage message;
    mi->reals[VI_path_length] = 0.0;
    if (build(mi, m, &message)) {
        model_log(mi, MODEL_ERROR, "%s: %s", NAME, message.text);
        return MODEL_ERROR;
    }
#ifdef COBOT_MODEL_EXCHANGE
    if (mi->model_exchange && me_check_setup(mi, m, &message)) {
        model_log(mi, MODEL_ERROR, "%s: %s", NAME, message.text);
        return MODEL_ERROR;
    }
#endif
    return MODEL_OK;
}

ModelStatus model_calculate_outputs(ModelInstance *mi)
{
    PlantModel *m = (PlantModel *)mi->model;
    if (!m->built) {
        /* initialisation mode: the outputs of the start values, as the Python slave
           publishes them on entering it; a bad set-up is reported on leaving it */
        CobotMessage message;
        if (build(mi, m, &message)) {
            m->built = 0;
        }
        return MODEL_OK;
    }
#ifdef COBOT_MODEL_EXCHANGE
    if (mi->model_exchange) return me_outputs(mi, m);   /* of the states at mi->time */
#endif
    return MODEL_OK;   /* no output depends directly on an input */
}

void model_real_read(ModelInstance *mi, int index)
{
    (void)mi;
    (void)index;  /* reading an output changes nothing here */
}

ModelStatus model_do_step(ModelInstance *mi, double t, double h)
{
    PlantModel *m = (PlantModel *)mi->model;
    double rates[COBOT_CVT_COUNT + 1];
    const double s_dot = mi->reals[VI_operator_speed];
    CobotMessage message;
    if (!m->built) {
        model_log(mi, MODEL_ERROR, "%s: not initialised", NAME);
        return MODEL_ERROR;
    }
    model_gather(mi, VI_steering_rate, COBOT_CVT_COUNT, rates);
    if (m->force_driven) {
        double F[COBOT_TASK_DIMENSION + 1];
        const double v_before = m->force.state.v;
        model_gather(mi, VI_operator_force, COBOT_TASK_DIMENSION, F);
        if (cobot_force_plant_set_inputs(&m->force, rates, F, &message)
            || cobot_force_plant_advance(&m->force, h, &message)) {
            model_log(mi, MODEL_ERROR, "%s at t = %.6g s: %s", NAME, t, message.text);
            return MODEL_ERROR;
        }
        /* the trapezoid of |v| (exact while v keeps its sign over the step) */
        mi->reals[VI_path_length] += 0.5 * (fabs(v_before) + fabs(m->force.state.v)) * h;
        m->step_index += 1;
        publish(mi, m);
        return MODEL_OK;
    }
    if (cobot_plant_component_set_inputs(&m->component, rates, s_dot, &message)
        || cobot_plant_component_advance(&m->component, h, &message)) {
        model_log(mi, MODEL_ERROR, "%s at t = %.6g s: %s", NAME, t, message.text);
        return MODEL_ERROR;
    }
    mi->reals[VI_path_length] += fabs(s_dot) * h;
    m->step_index += 1;
    publish(mi, m);
    return MODEL_OK;
}

size_t model_state_size(const ModelInstance *mi)
{
    (void)mi;
    return sizeof(PlantStateRecord);
}

void model_state_write(const ModelInstance *mi, void *buffer)
{
    const PlantModel *m = (const PlantModel *)mi->model;
    PlantStateRecord record;
    memset(&record, 0, sizeof record);
    memcpy(record.tag, STATE_TAG, sizeof record.tag);
    record.built = m->built;
    record.force_driven = m->force_driven;
    record.substeps = m->force_driven ? m->force.base.substeps : m->component.substeps;
    record.state = m->component.state;
    record.force_state = m->force.state;
    record.step_index = m->step_index;
    memcpy(buffer, &record, sizeof record);
}

ModelStatus model_state_read(ModelInstance *mi, const void *buffer, size_t size)
{
    PlantModel *m = (PlantModel *)mi->model;
    PlantStateRecord record;
    CobotMessage message;
    if (!model_state_fits(mi, NAME, size, sizeof record)) return MODEL_ERROR;
    memcpy(&record, buffer, sizeof record);
    if (memcmp(record.tag, STATE_TAG, sizeof record.tag) != 0 || (record.built != 0 && record.built != 1)
        || record.substeps < 0 || (record.force_driven != 0 && record.force_driven != 1)) {
        model_log(mi, MODEL_ERROR, "%s: the FMU state is not a state of this cobot model", NAME);
        return MODEL_ERROR;
    }
    if (!record.built) {
        memset(m, 0, sizeof *m);
        return MODEL_OK;
    }
    /* rebuild from the restored parameter values, then restore the dynamic state */
    if (build_kinematics(mi, m, &message) || build_perturbation(mi, m, &message)) {
        model_log(mi, MODEL_ERROR, "%s: cannot restore the FMU state: %s", NAME, message.text);
        return MODEL_ERROR;
    }
    m->step_index = record.step_index;
    m->component.kinematics = &m->kinematics;
    m->component.substeps = record.substeps >= 1 ? record.substeps : 1;
    m->component.state = record.state;
    m->force_driven = record.force_driven;
    if (record.force_driven) {   /* M and damping from the restored parameters */
        double v_start;
        int force_driven;
        if (drive_settings(mi, &force_driven, m->force.M, &m->force.damping, &v_start, &message)) {
            model_log(mi, MODEL_ERROR, "%s: cannot restore the FMU state: %s", NAME, message.text);
            return MODEL_ERROR;
        }
        m->force.base = m->component;
        if (build_creep(mi, m, 1, &message)) {
            model_log(mi, MODEL_ERROR, "%s: cannot restore the FMU state: %s", NAME, message.text);
            return MODEL_ERROR;
        }
        m->force.state = record.force_state;
    }
    m->built = 1;
    publish(mi, m);
    return MODEL_OK;
}


#ifdef COBOT_MODEL_EXCHANGE
/* ---------------------------------------------------------------------------------- */
/* Model exchange: the same plant, integrated by the importer's solver                 */
/* ---------------------------------------------------------------------------------- */
/* Continuous states x = (R[1..n], phi[1..p] as reported, path_length); derivatives
 * (R_dot = T(R, phi) s_dot, phi_dot = steering_rate, |s_dot|) from cobot_motion_rates,
 * the right-hand side the co-simulation plant's Runge-Kutta stages evaluate. T is
 * oriented along the T of the last accepted point (an accepted integrator step or an
 * event), kept in the component's state as the co-simulation plant keeps the T of the
 * step's start. Event indicators: the architecture's domain margins less
 * COBOT_DOMAIN_TOLERANCE (the jib's r^2 - 1e-12 for its boom axis) and their rates near
 * the edge (model_me_event_indicators): a margin reaching the edge is a state event,
 * where the plant stops with the co-simulation plant's error. */

#define ME_N COBOT_TASK_DIMENSION
#define ME_P COBOT_CVT_COUNT

#if COBOT_NUMBER_OF_STATES != COBOT_TASK_DIMENSION + COBOT_CVT_COUNT + 1
#error "the plant's model-exchange states are R, phi and path_length"
#endif

/* What co-simulation offers and model exchange does not (yet): said on leaving
 * initialisation. */
static int me_check_setup(ModelInstance *mi, PlantModel *m, CobotMessage *message)
{
    (void)mi;
    if (m->force_driven)
        return cobot_fail(message, "drive = 'force' is available in co-simulation only; as a "
                          "model-exchange FMU this plant is speed-driven (drive = 'speed')");
    if (m->perturbation.has_noise)
        return cobot_fail(message, "noise_R, noise_phi: the sensor noise is drawn per "
                          "communication step, which model exchange does not have; expected 0 "
                          "(or instantiate the FMU for co-simulation)");
    return 0;
}

void model_me_get_states(ModelInstance *mi, double *x)
{
    const PlantModel *m = (const PlantModel *)mi->model;
    const CobotPlantState *s = &m->component.state;
    memcpy(x, s->R, sizeof(double) * ME_N);
    cobot_perturbation_report(&m->perturbation, s->phi, x + ME_N);
    x[ME_N + ME_P] = mi->reals[VI_path_length];
}

void model_me_set_states(ModelInstance *mi, const double *x)
{
    PlantModel *m = (PlantModel *)mi->model;
    CobotPlantState *s = &m->component.state;
    memcpy(s->R, x, sizeof(double) * ME_N);
    memcpy(s->phi, x + ME_N, sizeof(double) * ME_P);
    cobot_perturbation_realise(&m->perturbation, s->phi);
    mi->reals[VI_path_length] = x[ME_N + ME_P];
}

void model_me_nominals(ModelInstance *mi, double *nominals)
{
    int i;
    (void)mi;
    for (i = 0; i < COBOT_NUMBER_OF_STATES; i++) nominals[i] = 1.0;
}

/* The rates at the current state and inputs, and the tangent estimate there. */
static int me_rates(ModelInstance *mi, PlantModel *m, double *dx, CobotTangent *tangent,
                    CobotMessage *message)
{
    const CobotPlantState *s = &m->component.state;
    double rates[ME_P + 1];
    const double s_dot = mi->reals[VI_operator_speed];
    model_gather(mi, VI_steering_rate, ME_P, rates);
    if (cobot_motion_rates(&m->kinematics, s->R, s->phi, s->T, rates, s_dot, dx, dx + ME_N, tangent,
                           message))
        return 1;
    dx[ME_N + ME_P] = fabs(s_dot);
    return 0;
}

static ModelStatus me_failed(ModelInstance *mi, const CobotMessage *message)
{
    model_log(mi, MODEL_ERROR, "%s at t = %.9g s: %s", NAME, mi->time, message->text);
    return MODEL_ERROR;
}

ModelStatus model_me_derivatives(ModelInstance *mi, double *dx)
{
    PlantModel *m = (PlantModel *)mi->model;
    CobotTangent tangent;
    CobotMessage message;
    if (!m->built) {
        model_log(mi, MODEL_ERROR, "%s: not initialised", NAME);
        return MODEL_ERROR;
    }
    if (me_rates(mi, m, dx, &tangent, &message)) return me_failed(mi, &message);
    return MODEL_OK;
}

/* Every output at the current states, time and inputs (the state's T, the reference,
 * unchanged: only an accepted point moves it). */
static ModelStatus me_outputs(ModelInstance *mi, PlantModel *m)
{
    CobotPlantComponent now = m->component;
    CobotTangent tangent;
    CobotMessage message;
    double dx[COBOT_NUMBER_OF_STATES + 1];
    if (me_rates(mi, m, dx, &tangent, &message)) return me_failed(mi, &message);
    memcpy(now.state.T, tangent.T, sizeof(double) * ME_N);
    now.state.disagreement = tangent.disagreement;
    now.state.s_dot = mi->reals[VI_operator_speed];
    model_gather(mi, VI_steering_rate, ME_P, now.state.steering_rates);
    cobot_plant_component_update_outputs(&now, now.state.s_dot);
    publish_state(mi, m, &now.state);
    return MODEL_OK;
}

/* Event indicators, two per domain margin m (COBOT_NUMBER_OF_EVENT_INDICATORS =
 * 2 cobot_arch_domain_count): m - COBOT_DOMAIN_TOLERANCE, which changes sign where the
 * motion crosses the edge, and, near the edge (m < ME_NEAR_MARGIN), the rate dm/dt =
 * (dm/dR . T) s_dot by a central difference along T, which changes sign at the margin's
 * least value along the motion: a motion that only touches the edge (the jib's r^2 as
 * the cart passes through the boom axis, where m - tolerance is positive on both sides
 * of a step) is caught there too, as the co-simulation plant's chord check looks for
 * the least margin along each substep. Away from the edge the second one is 1. */
#define ME_NEAR_MARGIN 1e-6
#define ME_MARGIN_DIFFERENCE 1e-7   /* length units along T */

ModelStatus model_me_event_indicators(ModelInstance *mi, double *z)
{
    PlantModel *m = (PlantModel *)mi->model;
    const CobotPlantState *s = &m->component.state;
    const int count = COBOT_NUMBER_OF_EVENT_INDICATORS / 2;
    double margins[COBOT_NUMBER_OF_EVENT_INDICATORS + 1], ahead[COBOT_NUMBER_OF_EVENT_INDICATORS + 1];
    double behind[COBOT_NUMBER_OF_EVENT_INDICATORS + 1], point[ME_N + 1];
    int i, j, near = 0;
    cobot_arch_domain_margins(s->R, m->kinematics.parameters, margins);
    for (i = 0; i < count; i++) near |= margins[i] < ME_NEAR_MARGIN;
    if (near) {
        CobotTangent tangent;
        CobotMessage message;
        double dx[COBOT_NUMBER_OF_STATES + 1];
        if (me_rates(mi, m, dx, &tangent, &message)) return me_failed(mi, &message);
        for (j = 0; j < ME_N; j++) point[j] = s->R[j] + ME_MARGIN_DIFFERENCE * tangent.T[j];
        cobot_arch_domain_margins(point, m->kinematics.parameters, ahead);
        for (j = 0; j < ME_N; j++) point[j] = s->R[j] - ME_MARGIN_DIFFERENCE * tangent.T[j];
        cobot_arch_domain_margins(point, m->kinematics.parameters, behind);
        for (i = 0; i < count; i++) {
            z[count + i] = margins[i] < ME_NEAR_MARGIN
                ? (ahead[i] - behind[i]) / (2.0 * ME_MARGIN_DIFFERENCE) * mi->reals[VI_operator_speed]
                : 1.0;
        }
    } else {
        for (i = 0; i < count; i++) z[count + i] = 1.0;
    }
    for (i = 0; i < count; i++) z[i] = margins[i] - COBOT_DOMAIN_TOLERANCE;
    return MODEL_OK;
}

/* An accepted point: its T the new orientation reference. The edge of the domain is
 * the event indicators' business (model_me_event_update), so that the root the importer
 * locates, a hair beyond the tolerance, ends the run as a state event; here only a
 * configuration that is not finite or really outside (a margin <= 0, an importer that
 * ignores the events) is refused. */
static ModelStatus me_accept(ModelInstance *mi, PlantModel *m)
{
    CobotPlantState *s = &m->component.state;
    CobotTangent tangent;
    CobotMessage message;
    double dx[COBOT_NUMBER_OF_STATES + 1], margins[COBOT_NUMBER_OF_EVENT_INDICATORS + 1];
    int i;
    if (!m->built) {
        model_log(mi, MODEL_ERROR, "%s: not initialised", NAME);
        return MODEL_ERROR;
    }
    cobot_arch_domain_margins(s->R, m->kinematics.parameters, margins);
    for (i = 0; i < COBOT_NUMBER_OF_EVENT_INDICATORS / 2; i++) {
        if (!(margins[i] > 0.0) && cobot_check_configuration(&m->kinematics, s->R, &message))
            return me_failed(mi, &message);
    }
    for (i = 0; i < ME_N; i++) {
        if (!isfinite(s->R[i]) && cobot_check_configuration(&m->kinematics, s->R, &message))
            return me_failed(mi, &message);
    }
    if (me_rates(mi, m, dx, &tangent, &message)) return me_failed(mi, &message);
    memcpy(s->T, tangent.T, sizeof(double) * ME_N);
    s->disagreement = tangent.disagreement;
    return MODEL_OK;
}

ModelStatus model_me_completed_step(ModelInstance *mi, int *enter_event_mode)
{
    *enter_event_mode = 0;
    return me_accept(mi, (PlantModel *)mi->model);
}

/* The state event of a domain margin: the importer's root finder stops where the margin
 * is COBOT_DOMAIN_TOLERANCE to within its time tolerance times the margin's rate (far
 * below the tolerance itself), so a margin within twice the tolerance is the edge. */
#define ME_EDGE_MARGIN (2.0 * COBOT_DOMAIN_TOLERANCE)

ModelStatus model_me_event_update(ModelInstance *mi, ModelEventInfo *info)
{
    PlantModel *m = (PlantModel *)mi->model;
    double margins[COBOT_NUMBER_OF_EVENT_INDICATORS + 1];
    int i;
    info->values_of_states_changed = 0;
    info->next_event_time_defined = 0;
    info->terminate = 0;
    if (!m->built) {
        model_log(mi, MODEL_ERROR, "%s: not initialised", NAME);
        return MODEL_ERROR;
    }
    /* no discrete states and no time events: the plant's only events are its domain
       margins reaching the edge, where it stops as the co-simulation plant does */
    cobot_arch_domain_margins(m->component.state.R, m->kinematics.parameters, margins);
    for (i = 0; i < COBOT_NUMBER_OF_EVENT_INDICATORS / 2; i++) {
        if (!(margins[i] > ME_EDGE_MARGIN)) {
            char text[COBOT_MESSAGE_SIZE / 2];
            cobot_format_vector(text, sizeof text, m->component.state.R, ME_N);
            model_log(mi, MODEL_ERROR, "%s at t = %.9g s: %s: the motion reached the edge of the "
                      "domain at R = %s (margin %.3g): %s", NAME, mi->time, cobot_arch_name, text,
                      margins[i], cobot_arch_domain_messages[i]);
            return MODEL_ERROR;
        }
    }
    return me_accept(mi, m);
}
#endif
