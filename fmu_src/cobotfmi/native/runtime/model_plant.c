/* model_plant.c - the cobot (plant) FMU's role model (model.h), the C mirror of
 * fmi/slaves.py CobotPlantSlave over components.PlantComponent (cobot_plant.h).
 *
 * The cobot in steering space (paper Fig. 7, right): phi(t) = phi + phi_dot (t - t0) and
 * R_dot = T(R, phi) s_dot (eq. 2) by fourth-order Runge-Kutta over each communication
 * step with the inputs held. Parameters: the architecture's (VI_ARCH_PARAMETERS), R_start,
 * phi_start (rad), substeps. Inputs: steering_rate (rad/s), operator_speed. Outputs: R,
 * phi, T, q, u (over the last step), wheel_disagreement, path_length (integral of
 * |s_dot| dt). No output depends directly on an input.
 *
 * Force drive (issue 11, drive = "force"; cobot_force_plant.h): parameters mass (kg),
 * rotational_inertia (kg m^2), damping (N s/m), v_start (m/s); input operator_force[n]
 * (N, N m per angle coordinate) instead of operator_speed; the speed v along T is
 * integrated from the energy balance. Outputs v, R_dot = v T, kinetic_energy, work,
 * dissipation (J); path_length by the trapezoid of |v|. In speed drive v is the
 * operator_speed held over the last step, R_dot = v T and the energies are 0.
 *
 * Plant perturbations (issue 12, cobot_perturbation.h, docs/perturbations.md): the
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
static void publish_perturbed(ModelInstance *mi, const PlantModel *m)
{
    const CobotPlantState *s = m->force_driven ? &m->force.state.base : &m->component.state;
    double phi[COBOT_CVT_COUNT + 1], R_measured[COBOT_TASK_DIMENSION + 1];
    double phi_measured[COBOT_CVT_COUNT + 1];
    cobot_perturbation_report(&m->perturbation, s->phi, phi);
    cobot_perturbation_measure(&m->perturbation, s->R, phi, m->step_index, R_measured, phi_measured);
    model_scatter(mi, VI_phi, COBOT_CVT_COUNT, phi);
    model_scatter(mi, VI_R_measured, COBOT_TASK_DIMENSION, R_measured);
    model_scatter(mi, VI_phi_measured, COBOT_CVT_COUNT, phi_measured);
}

/* CobotPlantSlave._publish */
static void publish(ModelInstance *mi, const PlantModel *m)
{
    const CobotPlantState *s = m->force_driven ? &m->force.state.base : &m->component.state;
    double R_dot[COBOT_TASK_DIMENSION + 1];
    int j;
    model_scatter(mi, VI_R, COBOT_TASK_DIMENSION, s->R);
    model_scatter(mi, VI_phi, COBOT_CVT_COUNT, s->phi);
    model_scatter(mi, VI_R_measured, COBOT_TASK_DIMENSION, s->R);
    model_scatter(mi, VI_phi_measured, COBOT_CVT_COUNT, s->phi);
    if (m->perturbation.has_sideslip || m->perturbation.has_noise) publish_perturbed(mi, m);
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
}

/* CobotPlantSlave._build: a PlantComponent from the parameters; publishes its outputs. */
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
    }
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
