/* model_controller.c - the path-following controller FMU's role model (model.h), the C
 * mirror of fmi/controller_slave.py ControllerSlave over components.SteeringComponent
 * (cobot_controller.h).
 *
 * From the measured steering angles phi and configuration R it forms the allowed
 * direction T (eqs. 27-31), the feedback-linearising command (eqs. 34-40) and the
 * steering rates (eqs. 17-19, 22, 26), and integrates s_p, s_p' itself (dynamic
 * extension). Parameters: the architecture's, the path (path_type, path_point,
 * path_direction, path_center, path_radius, path_rise_per_radian, path_axis1..3,
 * path_waypoints, path_closed), the poles, the initial state options, agreement_gain,
 * steering_rate_limit (0: none) and singularity_threshold; outer_loop "paper" or
 * "integral" (docs/integral.md: nu = -k_i z - k_p dR - k_d dR' with z' = dR, three poles,
 * the output z).
 *
 * Jacobi masters read the outputs after a step without setting inputs first; as the
 * Python slave, the outputs after a step are those of the cobot state predicted at t + h
 * (the plant's integrator from the held steering rates). As in the Python slave the
 * prediction is lazy: model_do_step leaves OUTPUTS_AFTER_STEP in mi->outputs_dirty and
 * the prediction is computed by the first get after the step (model_calculate_outputs),
 * or by the next step if nothing was read; a Gauss-Seidel master, which sets new inputs
 * before it reads, never pays for it. The prediction is kept aside ("pending") and
 * becomes the component's state only if the next step comes without new inputs; new
 * inputs discard it, exactly as the Python slave's lazy prediction does.
 *
 * Modes (cobot_walls.h): parameter mode "path" (the above), "free" (the
 * cobot moves as the free body M R'' = F - b R' under the input operator_force, with
 * operator_speed the plant's speed v) or "walls" (free, following a wall of the
 * parameter walls from contact until the operator pushes back into the free region);
 * parameters mass, rotational_inertia, damping, caster_speed, walls, wall_release_force;
 * outputs mode_active (0 path, 1 free, 2 contact), wall_distance (m; 0 without walls),
 * contact_count. In
 * the modes "free" and "walls" the path outputs are the wall law's in contact (s_p, s_p',
 * R_p, dR, path_distance = |d|, singularity_margin), else R_p = R, dR = 0, s_p = s_p' = 0,
 * path_distance 0, singularity_margin 1. The Jacobi prediction integrates the
 * force-driven cobot (cobot_force_plant.h) from the held rates and force.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "cobot_controller.h"
#include "cobot_force_plant.h"
#include "cobot_parse.h"
#include "cobot_paths.h"
#include "cobot_walls.h"
#include "model.h"

#ifndef COBOT_ROLE_CONTROLLER
#error "model_controller.c is the controller role: config.h must define COBOT_ROLE_CONTROLLER"
#endif

#define STRINGIFY2(x) #x
#define STRINGIFY(x) STRINGIFY2(x)
#define NAME STRINGIFY(MODEL_IDENTIFIER)

/* mi->outputs_dirty after a step: the outputs of the predicted state are owed (the
 * layer's own mark, "inputs set", is 1 and replaces this one when an input is set). */
#define OUTPUTS_AFTER_STEP 2

typedef struct ControllerModel {
    CobotKinematics kinematics;
    CobotPath *path;                     /* owned */
    CobotControllerComponent component;  /* its steering points at kinematics and path */
    int built;                           /* 0 until initialised (Python: component is None) */
    int was_limited;                     /* command_limited at the last step */
    int has_delivered;                   /* the steering rates a master last read: */
    double delivered[COBOT_MAX_CVTS];    /* the ones the cobot holds over the next step */
    int pending;                         /* outputs written for the predicted state ... */
    CobotControllerState pending_state;  /* ... which is this */
    int mode_driven;                     /* mode "free" or "walls": `mode` is the component */
    int wall_count;
    CobotWall walls[COBOT_MAX_WALLS];    /* owned paths */
    CobotModeComponent mode;             /* points at kinematics and walls */
    CobotModeState pending_mode_state;   /* the prediction's state (mode_driven) */
} ControllerModel;

/* Serialised state: a tag, then everything of ControllerModel but the pointers. */
typedef struct ControllerStateRecord {
    char tag[8];
    int built, was_limited, has_delivered, pending, mode_driven;
    double delivered[COBOT_MAX_CVTS];
    CobotControllerState state, pending_state;
    CobotModeState mode_state, pending_mode_state;
} ControllerStateRecord;

static const char STATE_TAG[8] = "cnctrl3";

static void release_path(ControllerModel *m)
{
    int j;
    cobot_path_free(m->path);
    m->path = NULL;
    for (j = 0; j < m->wall_count; j++) cobot_wall_clear(m->walls + j);
    m->wall_count = 0;
}

/* force.check_positive (strict) and check_nonnegative: a finite value > 0 (>= 0). */
static int check_number(double value, const char *name, const char *unit, int strict, CobotMessage *message)
{
    char text[40];
    if (isfinite(value) && (strict ? value > 0.0 : value >= 0.0)) return 0;
    cobot_format_double(text, sizeof text, value);
    return cobot_fail(message, "%s must be finite and %s 0 %s, got %s", name, strict ? ">" : ">=", unit, text);
}

/* parameters.mode_settings: the mode (0 path, 1 free, 2 walls) and its checked parameters;
 * the walls parsed into *specs (*count of them). */
static int mode_settings(ModelInstance *mi, int *mode, CobotWallSpec **specs, size_t *count,
                         CobotMessage *message)
{
    const char *name = mi->strings[VI_mode];
    const double *r = mi->reals;
    *specs = NULL;
    *count = 0;
    *mode = strcmp(name, "path") == 0 ? 0 : strcmp(name, "free") == 0 ? 1 : strcmp(name, "walls") == 0 ? 2 : -1;
    if (*mode < 0) {
        char quoted[COBOT_MESSAGE_SIZE / 2];
        cobot_repr_string(quoted, sizeof quoted, name);
        return cobot_fail(message, "mode = %s; expected one of ['path', 'free', 'walls']", quoted);
    }
    if (check_number(r[VI_mass], "mass", "kg", 1, message)
        || check_number(r[VI_rotational_inertia], "rotational_inertia", "kg m^2", 1, message)
        || check_number(r[VI_damping], "damping", "N s/m", 0, message)
        || check_number(r[VI_caster_speed], "caster_speed", "length unit/s", 1, message)
        || check_number(r[VI_wall_release_force], "wall_release_force", "N", 1, message)) {
        return 1;
    }
    {
        const char *c = mi->strings[VI_walls];
        while (*c == ' ' || *c == '\t' || *c == '\n' || *c == '\r' || *c == '\v' || *c == '\f') c++;
        if (*c != '\0' && COBOT_TASK_DIMENSION != 2) {
            return cobot_fail(message, "walls: virtual walls need a two-dimensional task space; this "
                              "cobot's has dimension %d", COBOT_TASK_DIMENSION);
        }
    }
    if (cobot_parse_walls(mi->strings[VI_walls], COBOT_TASK_DIMENSION, specs, count, message->text,
                          sizeof message->text)) {
        return 1;
    }
    if (*count > 0 && *mode != 2) {
        cobot_wall_specs_free(*specs, *count);
        *specs = NULL;
        *count = 0;
        return cobot_fail(message, "walls are given but mode = '%s'; walls need mode 'walls'", name);
    }
    if (*count == 0 && *mode == 2) {
        return cobot_fail(message, "walls: mode 'walls' needs at least one wall, got an empty walls text; "
                          "expected " WALLS_TEXT_GRAMMAR);
    }
    return 0;
}

/* parameters.mode_steering: the walls (make_walls) and the mode-aware component. */
static int build_mode(ModelInstance *mi, ControllerModel *m, int mode, const CobotWallSpec *specs,
                      size_t count, CobotMessage *message)
{
    double M[COBOT_TASK_DIMENSION + 1], re[2], im[2];
    const double *r = mi->reals;
    const double limit = r[VI_steering_rate_limit];
    size_t j;
    cobot_task_inertia(COBOT_TASK_DIMENSION, COBOT_TASK_IS_ANGLE, r[VI_mass], r[VI_rotational_inertia], M);
    for (j = 0; j < count; j++) {   /* make_walls */
        char text[COBOT_MESSAGE_SIZE];
        if (COBOT_TASK_DIMENSION != 2) {
            return cobot_fail(message, "wall %lu: virtual walls need a two-dimensional task space; this "
                              "cobot's has dimension %d", (unsigned long)j + 1, COBOT_TASK_DIMENSION);
        }
        if (cobot_wall_init(m->walls + j, specs + j, text, sizeof text)) {
            return cobot_fail(message, "wall %lu: %s", (unsigned long)j + 1, text);
        }
        m->wall_count = (int)j + 1;
    }
    re[0] = r[VI_pole_1_real];
    im[0] = r[VI_pole_1_imag];
    re[1] = r[VI_pole_2_real];
    im[1] = r[VI_pole_2_imag];
    return cobot_mode_component_init(&m->mode, &m->kinematics, mode == 2, M, r[VI_damping],
                                     r[VI_caster_speed], r[VI_agreement_gain],
                                     limit > 0.0 ? limit : INFINITY, m->walls, m->wall_count, re, im,
                                     r[VI_singularity_threshold], r[VI_wall_release_force], message);
}

/* parameters.controller_settings: the outer loop, 0 "paper" or 1 "integral". */
static int outer_loop_setting(ModelInstance *mi, int *integral, CobotMessage *message)
{
    const char *name = mi->strings[VI_outer_loop];
    *integral = strcmp(name, "integral") == 0;
    if (!*integral && strcmp(name, "paper") != 0) {
        char quoted[COBOT_MESSAGE_SIZE / 2];
        cobot_repr_string(quoted, sizeof quoted, name);
        return cobot_fail(message, "outer_loop = %s; expected one of ['paper', 'integral']", quoted);
    }
    return 0;
}

/* ControllerSlave._path_spec + make_path: the path from its parameters. */
static int build_path(ModelInstance *mi, ControllerModel *m, CobotMessage *message)
{
    enum { n = COBOT_TASK_DIMENSION };
    double point[n], direction[n], center[n], axis1[n], axis2[n], axis3[n];
    double *waypoints = NULL;
    size_t count = 0;
    CobotPathSpec spec;
    int status;
    memset(&spec, 0, sizeof spec);
    model_gather(mi, VI_path_point, n, point);
    model_gather(mi, VI_path_direction, n, direction);
    model_gather(mi, VI_path_center, n, center);
    model_gather(mi, VI_path_axis1, n, axis1);
    model_gather(mi, VI_path_axis2, n, axis2);
    spec.type = mi->strings[VI_path_type];
    spec.dimension = n;
    spec.point = point;
    spec.direction = direction;
    spec.center = center;
    spec.radius = mi->reals[VI_path_radius];
    spec.rise_per_radian = mi->reals[VI_path_rise_per_radian];
    spec.axis1 = axis1;
    spec.axis2 = axis2;
#ifdef VI_path_axis3_1
    model_gather(mi, VI_path_axis3, n, axis3);
    spec.axis3 = axis3;
#else
    (void)axis3;
    spec.axis3 = NULL;
#endif
    spec.closed = mi->booleans[VI_path_closed] != 0;
    if (strcmp(spec.type, "spline") == 0) {
        if (cobot_parse_points(mi->strings[VI_path_waypoints], n, "path_waypoints", &waypoints,
                               &count, message->text, sizeof message->text) != COBOT_PARSE_OK) {
            return 1;
        }
        spec.waypoints = waypoints;
        spec.waypoint_count = count;
    }
    status = cobot_path_create(&spec, &m->path, message->text, sizeof message->text);
    free(waypoints);
    return status != COBOT_PATH_OK;
}

/* ControllerSlave._build: kinematics, path, gains, steering controller and component,
 * initialised from the current inputs. */
static int build(ModelInstance *mi, ControllerModel *m, CobotMessage *message)
{
    double parameters[COBOT_PARAMETER_COUNT + 1], re[3], im[3], k_p, k_d;
    double R[COBOT_TASK_DIMENSION + 1], phi[COBOT_CVT_COUNT + 1];
    const double s_p_start = mi->reals[VI_s_p_start];
    const double s_p_prime_start = mi->reals[VI_s_p_prime_start];
    const double limit = mi->reals[VI_steering_rate_limit];
    CobotPathController controller;
    CobotSteering steering;
    CobotWallSpec *specs = NULL;
    size_t count = 0;
    int mode;
    int integral;
    m->built = 0;
    release_path(m);
    if (outer_loop_setting(mi, &integral, message)) return 1;
    if (mode_settings(mi, &mode, &specs, &count, message)) return 1;
    if (integral && mode != 0) {
        cobot_wall_specs_free(specs, count);
        return cobot_fail(message, "outer_loop = 'integral' is for mode 'path'; mode '%s' needs "
                          "outer_loop = 'paper'", mi->strings[VI_mode]);
    }
    model_gather(mi, VI_ARCH_PARAMETERS, COBOT_PARAMETER_COUNT, parameters);
    if (cobot_kinematics_init(&m->kinematics, parameters, message)) {
        cobot_wall_specs_free(specs, count);
        return 1;
    }
    m->mode_driven = mode != 0;
    if (m->mode_driven) {
        double F[COBOT_TASK_DIMENSION + 1];
        const int failed = build_mode(mi, m, mode, specs, count, message);
        cobot_wall_specs_free(specs, count);
        if (failed) return 1;
        model_gather(mi, VI_R, COBOT_TASK_DIMENSION, R);
        model_gather(mi, VI_phi, COBOT_CVT_COUNT, phi);
        model_gather(mi, VI_operator_force, COBOT_TASK_DIMENSION, F);
        if (cobot_mode_component_set_inputs(&m->mode, R, phi, mi->reals[VI_operator_speed], F, message)
            || cobot_mode_component_initialize(&m->mode, message)) {
            return 1;
        }
        m->built = 1;
        return 0;
    }
    cobot_wall_specs_free(specs, count);
    if (build_path(mi, m, message)) {
        return cobot_fail_prefix(message, "path parameters: ");
    }
    re[0] = mi->reals[VI_pole_1_real];
    im[0] = mi->reals[VI_pole_1_imag];
    re[1] = mi->reals[VI_pole_2_real];
    im[1] = mi->reals[VI_pole_2_imag];
    re[2] = mi->reals[VI_pole_3_real];
    im[2] = mi->reals[VI_pole_3_imag];
    if (integral) {
        double k_i;
        if (cobot_integral_gains_from_poles(re, im, &k_i, &k_p, &k_d, message)) {
            return 1;
        }
        if (cobot_path_controller_init_integral(&controller, m->path, k_i, k_p, k_d,
                                                mi->reals[VI_singularity_threshold], message)) {
            return 1;
        }
    } else {
        if (cobot_gains_from_poles(re, im, &k_p, &k_d, message)) {
            return cobot_fail_prefix(message, "pole_1_real, pole_1_imag, pole_2_real, pole_2_imag: ");
        }
        if (cobot_path_controller_init(&controller, m->path, k_p, k_d,
                                       mi->reals[VI_singularity_threshold], message)) {
            return 1;
        }
    }
    if (cobot_steering_init(&steering, &m->kinematics, &controller, mi->reals[VI_agreement_gain],
                               limit > 0.0 ? limit : INFINITY, message)) {
        return 1;
    }
    cobot_controller_component_init(&m->component, &steering,
                                    strcmp(mi->strings[VI_path_type], "helix") == 0,
                                    mi->booleans[VI_s_p_start_closest] ? NULL : &s_p_start,
                                    mi->booleans[VI_s_p_prime_start_from_tangent] ? NULL
                                                                                  : &s_p_prime_start);
    model_gather(mi, VI_R, COBOT_TASK_DIMENSION, R);
    model_gather(mi, VI_phi, COBOT_CVT_COUNT, phi);
    if (cobot_controller_component_set_inputs(&m->component, R, phi, mi->reals[VI_operator_speed],
                                              message)
        || cobot_controller_component_initialize(&m->component, message)) {
        return cobot_fail_prefix(message, "inputs R, phi at initialisation: ");
    }
    m->built = 1;
    return 0;
}

/* Every output from the component's output and state (the slave's getters). */
static void write_outputs(ModelInstance *mi, CobotControllerComponent *c, const CobotSteeringOutput *out)
{
    model_scatter(mi, VI_steering_rate, COBOT_CVT_COUNT, out->steering_rates);
    model_scatter(mi, VI_R_p, COBOT_TASK_DIMENSION, out->command.R_p);
    model_scatter(mi, VI_dR, COBOT_TASK_DIMENSION, out->command.dR);
    model_scatter(mi, VI_T, COBOT_TASK_DIMENSION, out->T);
    mi->reals[VI_s_p] = c->state.s_p;
    mi->reals[VI_s_p_prime] = c->state.s_p_prime;
#ifdef COBOT_MODEL_EXCHANGE
    mi->reals[COBOT_ME_DERIVATIVES[0]] = out->s_p_rate;   /* der(s_p), der(s_p_prime) */
    mi->reals[COBOT_ME_DERIVATIVES[1]] = out->s_p_prime_rate;
#endif
    mi->reals[VI_path_distance] = cobot_controller_component_path_distance(c);
    mi->reals[VI_singularity_margin] = out->command.margin;
    mi->booleans[VI_command_limited] = out->command.limited || out->rate_limited;
    mi->integers[VI_mode_active] = COBOT_MODE_PATH;
    mi->reals[VI_wall_distance] = 0.0;   /* no wall */
    mi->integers[VI_contact_count] = 0;
    model_scatter(mi, VI_z, COBOT_TASK_DIMENSION, c->state.z);
}

/* The outputs of the modes "free" and "walls" (the slave's getters with mode_driven). */
static void write_mode_outputs(ModelInstance *mi, const CobotModeComponent *c, const CobotModeOutput *out)
{
    double zero[COBOT_TASK_DIMENSION + 1];
    const CobotWallModesState *committed = &c->state.walls;
    const int contact = committed->mode == COBOT_MODE_CONTACT;
    int j;
    for (j = 0; j < COBOT_TASK_DIMENSION; j++) zero[j] = 0.0;
    model_scatter(mi, VI_steering_rate, COBOT_CVT_COUNT, out->steering_rates);
    if (out->has_command) {
        model_scatter(mi, VI_R_p, COBOT_TASK_DIMENSION, out->command.R_p);
        model_scatter(mi, VI_dR, COBOT_TASK_DIMENSION, out->command.dR);
    } else {   /* the slave's stand-in: R_p = R (the input), dR = 0 */
        double R[COBOT_TASK_DIMENSION + 1];
        model_gather(mi, VI_R, COBOT_TASK_DIMENSION, R);
        model_scatter(mi, VI_R_p, COBOT_TASK_DIMENSION, R);
        model_scatter(mi, VI_dR, COBOT_TASK_DIMENSION, zero);
    }
    model_scatter(mi, VI_T, COBOT_TASK_DIMENSION, out->T);
    mi->reals[VI_s_p] = contact ? committed->s_p : 0.0;
    mi->reals[VI_s_p_prime] = contact ? committed->progress_ratio : 0.0;
    mi->reals[VI_path_distance] = out->mode_active == COBOT_MODE_CONTACT ? fabs(out->contact_distance) : 0.0;
    mi->reals[VI_singularity_margin] = out->has_command ? out->command.margin : 1.0;
    mi->booleans[VI_command_limited] = (out->has_command && out->command.limited) || out->rate_limited;
    mi->integers[VI_mode_active] = out->mode_active;
    /* ControllerSlave._wall_distance: 0 without walls (the runtime's INFINITY is no output) */
    mi->reals[VI_wall_distance] = isfinite(out->wall_distance) ? out->wall_distance : 0.0;
    mi->integers[VI_contact_count] = out->contact_count;
    model_scatter(mi, VI_z, COBOT_TASK_DIMENSION, zero);   /* no integral loop in these modes */
}

/* ControllerSlave._rate: a read of any steering_rate[i] hands the cobot the whole vector
 * of steering rates now in the outputs; the next step advances with them. */
void model_real_read(ModelInstance *mi, int index)
{
    ControllerModel *m = (ControllerModel *)mi->model;
    int i;
    for (i = 0; i < COBOT_CVT_COUNT; i++) {
        if (VI_steering_rate[i] == index) {
            model_gather(mi, VI_steering_rate, COBOT_CVT_COUNT, m->delivered);
            m->has_delivered = 1;
            return;
        }
    }
}

/* The outputs for the inputs as set (the slave's _out() with fresh inputs). */
static int outputs_for_inputs(ModelInstance *mi, ControllerModel *m, CobotMessage *message)
{
    double R[COBOT_TASK_DIMENSION + 1], phi[COBOT_CVT_COUNT + 1];
    const CobotSteeringOutput *out;
    m->pending = 0;
    model_gather(mi, VI_R, COBOT_TASK_DIMENSION, R);
    model_gather(mi, VI_phi, COBOT_CVT_COUNT, phi);
    if (m->mode_driven) {
        double F[COBOT_TASK_DIMENSION + 1];
        const CobotModeOutput *mode_out;
        model_gather(mi, VI_operator_force, COBOT_TASK_DIMENSION, F);
        if (cobot_mode_component_set_inputs(&m->mode, R, phi, mi->reals[VI_operator_speed], F, message)
            || cobot_mode_component_output(&m->mode, &mode_out, message)) {
            return 1;
        }
        write_mode_outputs(mi, &m->mode, mode_out);
        return 0;
    }
    if (cobot_controller_component_set_inputs(&m->component, R, phi, mi->reals[VI_operator_speed],
                                              message)
        || cobot_controller_component_output(&m->component, &out, message)) {
        return 1;
    }
    write_outputs(mi, &m->component, out);
    return 0;
}

void *model_instantiate(ModelInstance *mi)
{
    (void)mi;
    return calloc(1, sizeof(ControllerModel));
}

void model_free(ModelInstance *mi)
{
    ControllerModel *m = (ControllerModel *)mi->model;
    if (m != NULL) {
        release_path(m);
        free(m);
    }
    mi->model = NULL;
}

void model_reset(ModelInstance *mi)
{
    ControllerModel *m = (ControllerModel *)mi->model;
    if (m != NULL) {
        release_path(m);
        memset(m, 0, sizeof *m);
    }
}

ModelStatus model_exit_initialization(ModelInstance *mi)
{
    ControllerModel *m = (ControllerModel *)mi->model;
    CobotMessage message;
    if (build(mi, m, &message)) {
        model_log(mi, MODEL_ERROR, "%s: invalid set-up: %s", NAME, message.text);
        return MODEL_ERROR;
    }
#ifdef COBOT_MODEL_EXCHANGE
    if (mi->model_exchange && m->mode_driven) {
        model_log(mi, MODEL_ERROR, "%s: invalid set-up: mode = '%s' is available in co-simulation "
                  "only; as a model-exchange FMU this controller follows its path (mode = 'path')",
                  NAME, mi->strings[VI_mode]);
        return MODEL_ERROR;
    }
#endif
    m->was_limited = 0;
    m->has_delivered = 0;
    if (outputs_for_inputs(mi, m, &message)) {
        model_log(mi, MODEL_ERROR, "%s: %s", NAME, message.text);
        return MODEL_ERROR;
    }
    return MODEL_OK;
}

/* After a step: the outputs for the predicted state, kept aside in m->pending_state. */
static int predicted_outputs(ModelInstance *mi, ControllerModel *m, CobotMessage *message)
{
    CobotControllerComponent predicted = m->component;
    const CobotSteeringOutput *out;
    if (m->mode_driven) {
        CobotModeComponent mode_predicted = m->mode;
        const CobotModeOutput *mode_out;
        if (cobot_mode_component_predict_inputs(&mode_predicted, message) < 0
            || cobot_mode_component_output(&mode_predicted, &mode_out, message)) {
            return 1;
        }
        write_mode_outputs(mi, &mode_predicted, mode_out);
        m->pending_mode_state = mode_predicted.state;
        m->pending = 1;
        return 0;
    }
    if (cobot_controller_component_predict_inputs(&predicted, message) < 0
        || cobot_controller_component_output(&predicted, &out, message)) {
        return 1;
    }
    write_outputs(mi, &predicted, out);
    m->pending_state = predicted.state;
    m->pending = 1;
    return 0;
}

ModelStatus model_calculate_outputs(ModelInstance *mi)
{
    ControllerModel *m = (ControllerModel *)mi->model;
    CobotMessage message;
    if (!m->built) {   /* before initialisation: the start values (Python: zeros, no wall) */
        mi->reals[VI_wall_distance] = 0.0;
        return MODEL_OK;
    }
    if (mi->outputs_dirty == OUTPUTS_AFTER_STEP ? predicted_outputs(mi, m, &message)
                                                : outputs_for_inputs(mi, m, &message)) {
        model_log(mi, MODEL_ERROR, "%s: %s", NAME, message.text);
        return MODEL_ERROR;
    }
    return MODEL_OK;
}

/* model_do_step of the modes "free" and "walls" (after the prediction, if one was owed). */
static ModelStatus mode_step(ModelInstance *mi, ControllerModel *m, double t, double h)
{
    const CobotModeOutput *out;
    CobotMessage message;
    ModelStatus status = MODEL_OK;    /* MODEL_WARNING on the step that bounds the command */
    if (mi->outputs_dirty == 1) {     /* inputs set since the outputs were written */
        double R[COBOT_TASK_DIMENSION + 1], phi[COBOT_CVT_COUNT + 1], F[COBOT_TASK_DIMENSION + 1];
        m->pending = 0;
        model_gather(mi, VI_R, COBOT_TASK_DIMENSION, R);
        model_gather(mi, VI_phi, COBOT_CVT_COUNT, phi);
        model_gather(mi, VI_operator_force, COBOT_TASK_DIMENSION, F);
        if (cobot_mode_component_set_inputs(&m->mode, R, phi, mi->reals[VI_operator_speed], F, &message)) {
            model_log(mi, MODEL_ERROR, "%s at t = %.6g s: %s", NAME, t, message.text);
            return MODEL_ERROR;
        }
    } else if (m->pending) {          /* the outputs read were the prediction's */
        m->mode.state = m->pending_mode_state;
        m->pending = 0;
    }
    if (cobot_mode_component_output(&m->mode, &out, &message)) {
        model_log(mi, MODEL_ERROR, "%s at t = %.6g s: %s", NAME, t, message.text);
        return MODEL_ERROR;
    }
    if (out->has_command && out->command.limited != m->was_limited) {
        m->was_limited = out->command.limited;
        if (out->command.limited) {
            model_log(mi, MODEL_WARNING, "t = %.6g s: T . T_p = %.3g is below the singularity "
                      "threshold %g; the command is bounded", t, out->command.margin,
                      mi->reals[VI_singularity_threshold]);
            status = MODEL_WARNING;
        } else {
            model_log(mi, MODEL_OK, "t = %.6g s: the singularity margin has recovered", t);
        }
    } else if (!out->has_command && m->was_limited) {
        m->was_limited = 0;
        model_log(mi, MODEL_OK, "t = %.6g s: the singularity margin has recovered", t);
    }
    if (out->entered) {
        model_log(mi, MODEL_OK, "t = %.6g s: contact %d with wall %d at d = %.4g %s (trigger distance %.4g)",
                  t, out->contact_count, out->wall + 1, out->contact_distance, cobot_arch_length_unit,
                  out->contact_trigger);
    } else if (out->released) {
        model_log(mi, MODEL_OK, "t = %.6g s: released from the wall (n_in.F above wall_release_force = "
                  "%g N)", t, mi->reals[VI_wall_release_force]);
    }
    if (cobot_mode_component_advance(&m->mode, h, m->has_delivered ? m->delivered : NULL, &message)) {
        model_log(mi, MODEL_ERROR, "%s at t = %.6g s: %s", NAME, t + h, message.text);
        return MODEL_ERROR;
    }
    mi->outputs_dirty = OUTPUTS_AFTER_STEP;   /* the prediction, when a get needs it */
    return status;
}

ModelStatus model_do_step(ModelInstance *mi, double t, double h)
{
    ControllerModel *m = (ControllerModel *)mi->model;
    const CobotSteeringOutput *out;
    CobotMessage message;
    ModelStatus status = MODEL_OK;    /* MODEL_WARNING on the step that bounds the command */
    if (!m->built) {
        model_log(mi, MODEL_ERROR, "%s: not initialised", NAME);
        return MODEL_ERROR;
    }
    if (mi->outputs_dirty == OUTPUTS_AFTER_STEP && predicted_outputs(mi, m, &message)) {
        model_log(mi, MODEL_ERROR, "%s at t = %.6g s: %s", NAME, t, message.text);
        return MODEL_ERROR;           /* stepped again, nothing set or read: predict now */
    }
    if (m->mode_driven) return mode_step(mi, m, t, h);
    if (mi->outputs_dirty == 1) {     /* inputs set since the outputs were written */
        double R[COBOT_TASK_DIMENSION + 1], phi[COBOT_CVT_COUNT + 1];
        m->pending = 0;
        model_gather(mi, VI_R, COBOT_TASK_DIMENSION, R);
        model_gather(mi, VI_phi, COBOT_CVT_COUNT, phi);
        if (cobot_controller_component_set_inputs(&m->component, R, phi,
                                                  mi->reals[VI_operator_speed], &message)) {
            model_log(mi, MODEL_ERROR, "%s at t = %.6g s: %s", NAME, t, message.text);
            return MODEL_ERROR;
        }
    } else if (m->pending) {          /* the outputs read were the prediction's */
        m->component.state = m->pending_state;
        m->pending = 0;
    }
    if (cobot_controller_component_output(&m->component, &out, &message)) {
        model_log(mi, MODEL_ERROR, "%s at t = %.6g s: %s", NAME, t, message.text);
        return MODEL_ERROR;
    }
    if (out->command.limited != m->was_limited) {
        m->was_limited = out->command.limited;
        if (out->command.limited) {
            model_log(mi, MODEL_WARNING, "t = %.6g s: T . T_p = %.3g is below the singularity "
                      "threshold %g; the command is bounded", t, out->command.margin,
                      m->component.steering.controller.singularity_threshold);
            status = MODEL_WARNING;
        } else {
            model_log(mi, MODEL_OK, "t = %.6g s: the singularity margin has recovered", t);
        }
    }
    if (cobot_controller_component_advance(&m->component, h,
                                           m->has_delivered ? m->delivered : NULL, &message)) {
        model_log(mi, MODEL_ERROR, "%s at t = %.6g s: %s", NAME, t + h, message.text);
        return MODEL_ERROR;
    }
    mi->outputs_dirty = OUTPUTS_AFTER_STEP;   /* the prediction, when a get needs it */
    return status;
}

size_t model_state_size(const ModelInstance *mi)
{
    (void)mi;
    return sizeof(ControllerStateRecord);
}

void model_state_write(const ModelInstance *mi, void *buffer)
{
    const ControllerModel *m = (const ControllerModel *)mi->model;
    ControllerStateRecord record;
    memset(&record, 0, sizeof record);
    memcpy(record.tag, STATE_TAG, sizeof record.tag);
    record.built = m->built;
    record.was_limited = m->was_limited;
    record.has_delivered = m->has_delivered;
    record.pending = m->pending;
    memcpy(record.delivered, m->delivered, sizeof record.delivered);
    record.state = m->component.state;
    record.pending_state = m->pending_state;
    record.mode_driven = m->mode_driven;
    record.mode_state = m->mode.state;
    record.pending_mode_state = m->pending_mode_state;
    memcpy(buffer, &record, sizeof record);
}

ModelStatus model_state_read(ModelInstance *mi, const void *buffer, size_t size)
{
    ControllerModel *m = (ControllerModel *)mi->model;
    ControllerStateRecord record;
    CobotMessage message;
    if (!model_state_fits(mi, NAME, size, sizeof record)) return MODEL_ERROR;
    memcpy(&record, buffer, sizeof record);
    if (memcmp(record.tag, STATE_TAG, sizeof record.tag) != 0 || (record.built != 0 && record.built != 1)) {
        model_log(mi, MODEL_ERROR, "%s: the FMU state is not a state of this controller", NAME);
        return MODEL_ERROR;
    }
    if (!record.built) {
        release_path(m);
        memset(m, 0, sizeof *m);
        return MODEL_OK;
    }
    /* from the restored parameters: path, gains and kinematics may differ */
    if (build(mi, m, &message)) {
        model_log(mi, MODEL_ERROR, "%s: cannot restore the FMU state: %s", NAME, message.text);
        return MODEL_ERROR;
    }
    if (m->mode_driven != record.mode_driven) {
        model_log(mi, MODEL_ERROR, "%s: cannot restore the FMU state: it was saved in another mode", NAME);
        return MODEL_ERROR;
    }
    m->component.state = record.state;
    m->mode.state = record.mode_state;
    m->pending_mode_state = record.pending_mode_state;
    m->was_limited = record.was_limited;
    m->has_delivered = record.has_delivered;
    m->pending = record.pending;
    memcpy(m->delivered, record.delivered, sizeof m->delivered);
    m->pending_state = record.pending_state;
    return MODEL_OK;
}


#ifdef COBOT_MODEL_EXCHANGE
/* ---------------------------------------------------------------------------------- */
/* Model exchange: the dynamic extension integrated by the importer's solver           */
/* ---------------------------------------------------------------------------------- */
/* Continuous states x = (s_p, s_p'), the extension of components.ControllerComponent,
 * with d s_p/dt = s_p' s_dot and d s_p'/dt = s_p'' s_dot (eq. 36), the rates the
 * steering law computes (cobot_steering_evaluate: s_p_rate, s_p_prime_rate) and the
 * co-simulation component integrates over a step with s_p'' held. The steering rates
 * are the law at the inputs and states of the moment: continuous, with no hold and no
 * Jacobi prediction. The orientation reference of T is the T of the last accepted point,
 * as the co-simulation component keeps the T of the last step. Path mode only: no
 * event indicators, no time events. */

#if COBOT_NUMBER_OF_STATES != 2
#error "the controller's model-exchange states are s_p and s_p_prime"
#endif

void model_me_get_states(ModelInstance *mi, double *x)
{
    ControllerModel *m = (ControllerModel *)mi->model;
    if (!m->built) {   /* initialisation mode: the start state of the values set so far */
        CobotMessage message;
        if (build(mi, m, &message)) m->built = 0;
        if (!m->built) {
            x[0] = x[1] = 0.0;
            return;
        }
        m->built = 0;   /* built for real on leaving initialisation mode */
    }
    x[0] = m->component.state.s_p;
    x[1] = m->component.state.s_p_prime;
}

void model_me_set_states(ModelInstance *mi, const double *x)
{
    ControllerModel *m = (ControllerModel *)mi->model;
    m->component.state.s_p = x[0];
    m->component.state.s_p_prime = x[1];
    m->component.state.has_output = 0;
}

void model_me_nominals(ModelInstance *mi, double *nominals)
{
    (void)mi;
    nominals[0] = 1.0;
    nominals[1] = 1.0;
}

/* The steering law's output at the inputs, time and states of the moment (also writes
 * every output). */
static ModelStatus me_output(ModelInstance *mi, ControllerModel *m, const CobotSteeringOutput **out)
{
    CobotMessage message;
    if (!m->built) {
        model_log(mi, MODEL_ERROR, "%s: not initialised", NAME);
        return MODEL_ERROR;
    }
    if (mi->outputs_dirty && outputs_for_inputs(mi, m, &message)) {
        model_log(mi, MODEL_ERROR, "%s at t = %.9g s: %s", NAME, mi->time, message.text);
        return MODEL_ERROR;
    }
    mi->outputs_dirty = 0;
    if (cobot_controller_component_output(&m->component, out, &message)) {
        model_log(mi, MODEL_ERROR, "%s at t = %.9g s: %s", NAME, mi->time, message.text);
        return MODEL_ERROR;
    }
    return MODEL_OK;
}

ModelStatus model_me_derivatives(ModelInstance *mi, double *dx)
{
    ControllerModel *m = (ControllerModel *)mi->model;
    const CobotSteeringOutput *out;
    const ModelStatus status = me_output(mi, m, &out);
    if (status != MODEL_OK) return status;
    dx[0] = out->s_p_rate;
    dx[1] = out->s_p_prime_rate;
    mi->reals[COBOT_ME_DERIVATIVES[0]] = dx[0];
    mi->reals[COBOT_ME_DERIVATIVES[1]] = dx[1];
    return MODEL_OK;
}

ModelStatus model_me_event_indicators(ModelInstance *mi, double *z)
{
    (void)mi;
    (void)z;   /* none */
    return MODEL_OK;
}

/* An accepted point: T the new orientation reference; the singularity bound's
 * warning as model_do_step gives it. */
static ModelStatus me_accept(ModelInstance *mi, ControllerModel *m)
{
    const CobotSteeringOutput *out;
    const ModelStatus status = me_output(mi, m, &out);
    if (status != MODEL_OK) return status;
    if (out->command.limited != m->was_limited) {
        m->was_limited = out->command.limited;
        if (out->command.limited) {
            model_log(mi, MODEL_WARNING, "t = %.6g s: T . T_p = %.3g is below the singularity "
                      "threshold %g; the command is bounded", mi->time, out->command.margin,
                      m->component.steering.controller.singularity_threshold);
        } else {
            model_log(mi, MODEL_OK, "t = %.6g s: the singularity margin has recovered", mi->time);
        }
    }
    memcpy(m->component.state.T_reference, out->T, sizeof(double) * COBOT_TASK_DIMENSION);
    m->component.state.has_T_reference = 1;
    return MODEL_OK;
}

ModelStatus model_me_completed_step(ModelInstance *mi, int *enter_event_mode)
{
    *enter_event_mode = 0;
    return me_accept(mi, (ControllerModel *)mi->model);
}

ModelStatus model_me_event_update(ModelInstance *mi, ModelEventInfo *info)
{
    info->values_of_states_changed = 0;
    info->next_event_time_defined = 0;
    info->terminate = 0;
    return me_accept(mi, (ControllerModel *)mi->model);
}
#endif
