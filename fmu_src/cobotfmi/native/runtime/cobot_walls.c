/* cobot_walls.c - see cobot_walls.h. Comments name the Python it mirrors. */
#include "cobot_walls.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cobot_controller.h"
#include "cobot_force_plant.h"
#include "cobot_parse.h"

/* -- free mode ----------------------------------------------------------------------- */

void cobot_turning_rates(const CobotKinematics *k, const double *R, const double *T,
                         const double *T_dot, double s_dot, const double *phi, double *rates)
{
    double J[2 * COBOT_MAX_CVTS * COBOT_MAX_TASK], H[2 * COBOT_MAX_CVTS];
    const int n = k->n;
    int i;
    cobot_arch_coupling_jacobians(R, k->parameters, J);
    cobot_arch_coupling_second_terms(R, T, k->parameters, H);
    for (i = 0; i < k->p; i++) {
        const double *row_x = J + 2 * n * i, *row_y = row_x + n;
        /* X = J_i T (coupling_velocity) and s_dot h_i + J_i T_dot (coupling_acceleration) */
        const double vx = cobot_dot(row_x, T, n), vy = cobot_dot(row_y, T, n);
        const double ratio = hypot(vx, vy);
        double tx, ty, heading_rate;
        rates[i] = 0.0;
        if (ratio < 1e-12) continue;
        tx = s_dot * H[2 * i] + cobot_dot(row_x, T_dot, n);
        ty = s_dot * H[2 * i + 1] + cobot_dot(row_y, T_dot, n);
        heading_rate = (vx * ty - vy * tx) / (ratio * ratio);
        rates[i] = heading_rate / cobot_cvt_beta_rate(k, i, phi[i]);
    }
}

void cobot_free_body_turn_rate(int n, const double *T, double v, const double *F, const double *M,
                               double b, double v0, double *T_dot, double *a)
{
    double a_perp[COBOT_MAX_TASK], Ta, divisor;
    int j;
    for (j = 0; j < n; j++) a[j] = (F[j] - (b * v) * T[j]) / M[j];
    Ta = cobot_dot(T, a, n);
    for (j = 0; j < n; j++) a_perp[j] = a[j] - T[j] * Ta;
    divisor = fabs(v) >= v0 ? v : (v >= 0.0 ? v0 : -v0);
    for (j = 0; j < n; j++) T_dot[j] = a_perp[j] / divisor;
}

/* -- the walls text (parameters.parse_walls) -------------------------------------------- */

#define WALLS_GRAMMAR WALLS_TEXT_GRAMMAR
#define MAX_TOKENS 4096
#define MAX_FIELDS 5

typedef struct {
    const char *name;
    const char *fields[MAX_FIELDS + 1];     /* in text order, NULL-terminated */
    const char *required[MAX_FIELDS + 1];
    const char *fields_text;                /* Python's repr of the field list */
} WallKind;

static const WallKind WALL_KINDS[3] = {
    {"line", {"point", "direction", "free", NULL}, {"point", "direction", "free", NULL},
     "['point', 'direction', 'free']"},
    {"circle", {"center", "radius", "axis1", "axis2", "free", NULL}, {"center", "radius", "free", NULL},
     "['center', 'radius', 'axis1', 'axis2', 'free']"},
    {"spline", {"waypoints", "closed", "free", NULL}, {"waypoints", "free", NULL},
     "['waypoints', 'closed', 'free']"},
};

void cobot_wall_specs_free(CobotWallSpec *walls, size_t count)
{
    size_t k;
    if (walls == NULL) return;
    for (k = 0; k < count; k++) free(walls[k].waypoints);
    free(walls);
}

static int is_space(char c)
{
    return c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == '\v' || c == '\f';
}

static int is_alpha_token(const char *token)
{
    const char *c;
    if (*token == '\0') return 0;
    for (c = token; *c; c++)
        if (!((*c >= 'a' && *c <= 'z') || (*c >= 'A' && *c <= 'Z'))) return 0;
    return 1;
}

static int field_index(const WallKind *kind, const char *token)
{
    int f;
    for (f = 0; kind->fields[f] != NULL; f++)
        if (strcmp(kind->fields[f], token) == 0) return f;
    return -1;
}

/* " ".join(tokens[first:last]) into a new string (NULL when out of memory). */
static char *joined(char **tokens, int first, int last)
{
    size_t size = 1;
    int t;
    char *text;
    for (t = first; t < last; t++) size += strlen(tokens[t]) + 1;
    text = (char *)malloc(size);
    if (text == NULL) return NULL;
    text[0] = '\0';
    for (t = first; t < last; t++) {
        if (t > first) strcat(text, " ");
        strcat(text, tokens[t]);
    }
    return text;
}

/* _wall_numbers: `count` finite numbers from the field's tokens into out. */
static int wall_numbers(char **tokens, int first, int last, const char *where, const char *name,
                        int count, double *out, char *message, size_t message_size)
{
    char *text = joined(tokens, first, last), what[256], quoted[512];
    double *values = NULL;
    size_t found = 0, k;
    int ok;
    if (text == NULL) {
        cobot_write_message(message, message_size, "%s: out of memory", where);
        return 1;
    }
    snprintf(what, sizeof what, "%s: %s", where, name);
    if (cobot_parse_numbers(text, what, &values, &found, message, message_size) != COBOT_PARSE_OK) {
        free(text);
        return 1;
    }
    ok = found == (size_t)count;
    for (k = 0; ok && k < found; k++) ok = isfinite(values[k]);
    if (ok) {
        memcpy(out, values, sizeof(double) * (size_t)count);
    } else {
        cobot_repr_string(quoted, sizeof quoted, text);
        cobot_write_message(message, message_size, "%s: %s needs %d finite number(s), got %s", where,
                            name, count, quoted);
    }
    free(values);
    free(text);
    return !ok;
}

/* One wall's field (tokens first..last-1) into spec. */
static int wall_field(CobotWallSpec *spec, const char *name, char **tokens, int first, int last,
                      const char *where, int dimension, char *message, size_t message_size)
{
    char *text, quoted[512];
    if (strcmp(name, "free") == 0 || strcmp(name, "closed") == 0) {
        const int is_free = name[0] == 'f';
        const char *value = last - first == 1 ? tokens[first] : "";
        int good = last - first == 1;
        if (good && is_free) {
            good = strcmp(value, "left") == 0 || strcmp(value, "right") == 0;
            spec->sigma = strcmp(value, "left") == 0 ? 1.0 : -1.0;
        } else if (good) {
            good = strcmp(value, "0") == 0 || strcmp(value, "1") == 0 || strcmp(value, "false") == 0
                   || strcmp(value, "true") == 0;
            spec->closed = strcmp(value, "1") == 0 || strcmp(value, "true") == 0;
        }
        if (good) return 0;
        text = joined(tokens, first, last);
        cobot_repr_string(quoted, sizeof quoted, text ? text : "");
        free(text);
        if (is_free)
            cobot_write_message(message, message_size, "%s: free %s; expected 'free left' or 'free right'",
                                where, quoted);
        else
            cobot_write_message(message, message_size, "%s: closed %s; expected 'closed 0' or 'closed 1'",
                                where, quoted);
        return 1;
    }
    if (strcmp(name, "radius") == 0)
        return wall_numbers(tokens, first, last, where, name, 1, &spec->radius, message, message_size);
    if (strcmp(name, "waypoints") == 0) {
        char what[256];
        size_t k;
        text = joined(tokens, first, last);
        if (text == NULL) {
            cobot_write_message(message, message_size, "%s: out of memory", where);
            return 1;
        }
        snprintf(what, sizeof what, "%s: waypoints", where);
        if (cobot_parse_points(text, (size_t)dimension, what, &spec->waypoints, &spec->waypoint_count,
                               message, message_size) != COBOT_PARSE_OK) {
            free(text);
            return 1;
        }
        free(text);
        for (k = 0; k < spec->waypoint_count * (size_t)dimension; k++) {
            if (!isfinite(spec->waypoints[k])) {
                cobot_write_message(message, message_size, "%s: waypoints must be finite numbers", where);
                return 1;
            }
        }
        return 0;
    }
    {
        double values[COBOT_MAX_TASK];
        double *target = strcmp(name, "point") == 0 ? spec->point
                       : strcmp(name, "direction") == 0 ? spec->direction
                       : strcmp(name, "center") == 0 ? spec->center
                       : strcmp(name, "axis1") == 0 ? spec->axis1 : spec->axis2;
        if (dimension > COBOT_MAX_TASK) dimension = COBOT_MAX_TASK;
        if (wall_numbers(tokens, first, last, where, name, dimension, values, message, message_size))
            return 1;
        memcpy(target, values, sizeof(double) * (size_t)(dimension < 2 ? dimension : 2));
        if (strcmp(name, "axis1") == 0) spec->has_axis1 = 1;
        if (strcmp(name, "axis2") == 0) spec->has_axis2 = 1;
        return 0;
    }
}

/* _parse_wall: one wall of the text (part, modified in place). */
static int parse_wall(char *part, int index, int dimension, CobotWallSpec *spec, char *message,
                      size_t message_size)
{
    static char semicolon[] = ";";
    char *tokens[MAX_TOKENS], where[96], quoted[256];
    int count = 0, starts[MAX_FIELDS], ends[MAX_FIELDS], order[MAX_FIELDS], groups = 0, current = -1;
    int t, f;
    const WallKind *kind = NULL;
    char *c = part;
    memset(spec, 0, sizeof *spec);
    for (f = 0; f < MAX_FIELDS; f++) starts[f] = -1;
    /* text.replace(",", " ").replace(";", " ; ").split() */
    for (c = part; *c; c++)
        if (*c == ',') *c = ' ';
    c = part;
    while (*c) {
        while (is_space(*c)) c++;
        if (!*c) break;
        if (count == MAX_TOKENS) {
            cobot_write_message(message, message_size, "walls: wall %d has more than %d items", index,
                                MAX_TOKENS);
            return 1;
        }
        if (*c == ';') {
            tokens[count++] = semicolon;
            c++;
            continue;
        }
        tokens[count++] = c;
        while (*c && !is_space(*c) && *c != ';') c++;
        if (*c == ';') {   /* the token ends here; the ';' is its own token */
            *c = '\0';
            if (count == MAX_TOKENS) {
                cobot_write_message(message, message_size, "walls: wall %d has more than %d items", index,
                                    MAX_TOKENS);
                return 1;
            }
            tokens[count++] = semicolon;
            c++;
        } else if (*c) {
            *c++ = '\0';
        }
    }
    snprintf(where, sizeof where, "walls: wall %d", index);
    if (count == 0) {
        cobot_write_message(message, message_size, "%s is empty; expected %s", where, WALLS_GRAMMAR);
        return 1;
    }
    for (f = 0; f < 3; f++)
        if (strcmp(tokens[0], WALL_KINDS[f].name) == 0) kind = &WALL_KINDS[f];
    if (kind == NULL) {
        cobot_repr_string(quoted, sizeof quoted, tokens[0]);
        cobot_write_message(message, message_size, "%s: type %s; expected one of ['line', 'circle', "
                            "'spline']", where, quoted);
        return 1;
    }
    strcpy(spec->type, kind->name);
    snprintf(where, sizeof where, "walls: wall %d (%s)", index, kind->name);
    for (t = 1; t < count; t++) {
        const int field = field_index(kind, tokens[t]);
        if (field >= 0) {
            if (starts[field] >= 0) {
                cobot_repr_string(quoted, sizeof quoted, tokens[t]);
                cobot_write_message(message, message_size, "%s: field %s given twice", where, quoted);
                return 1;
            }
            if (current >= 0) ends[current] = t;
            starts[field] = t + 1;
            order[groups++] = field;
            current = field;
        } else if (current < 0 || (is_alpha_token(tokens[t]) && strcmp(tokens[t], "left") != 0
                                   && strcmp(tokens[t], "right") != 0 && strcmp(tokens[t], "inf") != 0
                                   && strcmp(tokens[t], "nan") != 0 && strcmp(tokens[t], "true") != 0
                                   && strcmp(tokens[t], "false") != 0)) {
            cobot_repr_string(quoted, sizeof quoted, tokens[t]);
            cobot_write_message(message, message_size, "%s: unexpected %s; expected one of the fields %s",
                                where, quoted, kind->fields_text);
            return 1;
        }
    }
    if (current >= 0) ends[current] = count;
    {
        char missing[256] = "";
        for (f = 0; kind->required[f] != NULL; f++) {
            if (starts[field_index(kind, kind->required[f])] < 0) {
                strcat(missing, missing[0] ? ", '" : "'");
                strcat(missing, kind->required[f]);
                strcat(missing, "'");
            }
        }
        if (missing[0]) {
            cobot_write_message(message, message_size, "%s: missing field(s) [%s]; expected %s", where,
                                missing, WALLS_GRAMMAR);
            return 1;
        }
    }
    for (f = 0; f < groups; f++) {
        const int field = order[f];
        if (wall_field(spec, kind->fields[field], tokens, starts[field], ends[field], where, dimension,
                       message, message_size)) {
            return 1;
        }
    }
    return 0;
}

int cobot_parse_walls(const char *text, int dimension, CobotWallSpec **walls, size_t *count,
                      char *message, size_t message_size)
{
    char *copy, *part;
    size_t parts = 1, k = 0;
    const char *c;
    int blank = 1;
    *walls = NULL;
    *count = 0;
    for (c = text; *c; c++) {
        if (!is_space(*c)) blank = 0;
        if (*c == '|') parts++;
    }
    if (blank) return 0;
    if (parts > COBOT_MAX_WALLS) {
        cobot_write_message(message, message_size, "walls: %lu walls; at most %d are supported",
                            (unsigned long)parts, COBOT_MAX_WALLS);
        return 1;
    }
    copy = (char *)malloc(strlen(text) + 1);
    *walls = (CobotWallSpec *)calloc(parts, sizeof(CobotWallSpec));
    if (copy == NULL || *walls == NULL) {
        free(copy);
        free(*walls);
        *walls = NULL;
        cobot_write_message(message, message_size, "walls: out of memory");
        return 1;
    }
    strcpy(copy, text);
    part = copy;
    for (k = 0; k < parts; k++) {
        char *bar = strchr(part, '|');
        if (bar != NULL) *bar = '\0';
        if (parse_wall(part, (int)k + 1, dimension, *walls + k, message, message_size)) {
            cobot_wall_specs_free(*walls, k + 1);
            *walls = NULL;
            free(copy);
            return 1;
        }
        part = bar != NULL ? bar + 1 : part + strlen(part);
    }
    free(copy);
    *count = parts;
    return 0;
}

/* -- walls ------------------------------------------------------------------------------ */

int cobot_wall_init(CobotWall *wall, const CobotWallSpec *spec, char *message, size_t message_size)
{
    CobotPathSpec path;
    memset(wall, 0, sizeof *wall);
    memset(&path, 0, sizeof path);
    path.type = spec->type;
    path.dimension = 2;
    path.point = spec->point;
    path.direction = spec->direction;
    path.center = spec->center;
    path.radius = spec->radius;
    path.axis1 = spec->has_axis1 ? spec->axis1 : NULL;
    path.axis2 = spec->has_axis2 ? spec->axis2 : NULL;
    path.waypoints = spec->waypoints;
    path.waypoint_count = spec->waypoint_count;
    path.closed = spec->closed;
    if (cobot_path_create(&path, &wall->path, message, message_size) != COBOT_PATH_OK) {
        wall->path = NULL;
        return 1;
    }
    wall->sigma = spec->sigma;
    wall->free_left = spec->sigma > 0.0;
    strcpy(wall->type, spec->type);
    return 0;
}

void cobot_wall_clear(CobotWall *wall)
{
    cobot_path_free(wall->path);
    memset(wall, 0, sizeof *wall);
}

void cobot_wall_locate(const CobotWall *wall, const double *R, CobotWallPoint *out)
{
    double Rw[2], Tw[2], kNw[2], diff[2];
    const double s = cobot_path_closest(wall->path, R, NULL, NULL);
    cobot_path_point(wall->path, s, Rw, Tw, kNw);
    out->n_in[0] = wall->sigma * -Tw[1];
    out->n_in[1] = wall->sigma * Tw[0];
    diff[0] = R[0] - Rw[0];
    diff[1] = R[1] - Rw[1];
    out->distance = cobot_dot(out->n_in, diff, 2);
    out->s = s;
    out->point[0] = Rw[0];
    out->point[1] = Rw[1];
    out->curvature = cobot_dot(kNw, out->n_in, 2);
    out->tangent[0] = Tw[0];
    out->tangent[1] = Tw[1];
}

double cobot_approach_sine(const double *T, double v, const double *n_in)
{
    return -(v >= 0.0 ? 1.0 : -1.0) * cobot_dot(T, n_in, 2);
}

void cobot_turn_direction(const double *T, const double *n_in, double *N)
{
    const double Tn = cobot_dot(T, n_in, 2);
    double norm;
    N[0] = n_in[0] - T[0] * Tn;
    N[1] = n_in[1] - T[1] * Tn;
    norm = hypot(N[0], N[1]);
    if (norm < 1e-12) {
        N[0] = -T[1];
        N[1] = T[0];
        return;
    }
    N[0] = N[0] / norm;
    N[1] = N[1] / norm;
}

double cobot_largest_curvature(const CobotKinematics *k, const double *R, const double *T,
                               const double *phi, double v, const double *n_in, double limit)
{
    double N[2];
    if (!(limit < INFINITY)) return INFINITY;
    cobot_turn_direction(T, n_in, N);
    return cobot_largest_curvature_towards(k, R, T, phi, v, N, limit);
}

double cobot_largest_curvature_towards(const CobotKinematics *k, const double *R, const double *T,
                                       const double *phi, double v, const double *N, double limit)
{
    double r0[COBOT_MAX_CVTS], r1[COBOT_MAX_CVTS], T_dot[2];
    const double zero[2] = {0.0, 0.0};
    double upper = INFINITY, lower = 0.0;
    int i;
    if (!(limit < INFINITY)) return INFINITY;
    cobot_turning_rates(k, R, T, zero, v, phi, r0);
    T_dot[0] = v * N[0];
    T_dot[1] = v * N[1];
    cobot_turning_rates(k, R, T, T_dot, v, phi, r1);
    for (i = 0; i < k->p; i++) {
        const double a = r0[i], b = r1[i] - r0[i];
        double k1, k2;
        if (b == 0.0) {
            if (fabs(a) > limit) return 0.0;
            continue;
        }
        k1 = (-limit - a) / b;
        k2 = (limit - a) / b;
        lower = fmax(lower, fmin(k1, k2));
        upper = fmin(upper, fmax(k1, k2));
    }
    if (upper < lower) return 0.0;
    return upper;
}

double cobot_turn_distance(double a_s, double kappa_max)
{
    double c;
    a_s = fmin(fmax(a_s, 0.0), 1.0);
    if (kappa_max == INFINITY || a_s == 0.0) return 0.0;
    if (!(kappa_max > 0.0)) return INFINITY;
    c = sqrt(fmax(0.0, 1.0 - a_s * a_s));
    return a_s * a_s / ((1.0 + c) * kappa_max);   /* 1 - c = a_s^2 / (1 + c), no cancellation */
}

double cobot_trigger_distance(double a_s, double kappa_max, double p_fast, double v, double h_last)
{
    a_s = fmin(fmax(a_s, 0.0), 1.0);
    return fmax(a_s / fabs(p_fast), cobot_turn_distance(a_s, kappa_max)) + fabs(v) * h_last * a_s;
}

double cobot_wall_normal_curvature(double distance, double slope, double kappa_in)
{
    return -kappa_in * (1.0 - slope * slope) / fmax(1.0 - kappa_in * distance, 1e-9);
}

void cobot_turn_side(const double *T, const double *primary, const double *secondary, double threshold,
                     double *N)
{
    const double Tp = cobot_dot(T, primary, 2);
    const double n0 = primary[0] - T[0] * Tp, n1 = primary[1] - T[1] * Tp;
    const double norm = hypot(n0, n1);
    if (norm >= threshold || secondary == NULL) {
        if (norm > 1e-12) {
            N[0] = n0 / norm;
            N[1] = n1 / norm;
            return;
        }
    } else {
        const double Ts = cobot_dot(T, secondary, 2);
        const double s0 = secondary[0] - T[0] * Ts, s1 = secondary[1] - T[1] * Ts;
        const double norm2 = hypot(s0, s1);
        if (norm2 > 1e-12) {
            N[0] = s0 / norm2;
            N[1] = s1 / norm2;
            return;
        }
        if (norm > 1e-12) {
            N[0] = n0 / norm;
            N[1] = n1 / norm;
            return;
        }
    }
    N[0] = -T[1];
    N[1] = T[0];
}

void cobot_contact_turn(const CobotWallPoint *where, const double *T, double v, double k_p, double k_d,
                        double threshold, const double *N, double *T_dot, double *margin, int *limited)
{
    const double sigma = v >= 0.0 ? 1.0 : -1.0;
    const double *g = where->n_in;
    const double gT = cobot_dot(T, g, 2);
    const double slope = sigma * gT;
    const double eps = hypot(g[0] - T[0] * gT, g[1] - T[1] * gT);
    const double target = -k_p * where->distance - k_d * slope
                          - cobot_wall_normal_curvature(where->distance, slope, where->curvature);
    double beta;
    *limited = !(eps >= threshold);
    beta = target / (*limited ? threshold : eps);
    T_dot[0] = (v * beta) * N[0];
    T_dot[1] = (v * beta) * N[1];
    *margin = eps;
}

void cobot_corner_turn(const double *T, double v, const double *n_j, const double *n_k, double gain,
                       double *T_dot)
{
    const double sigma = v >= 0.0 ? 1.0 : -1.0;
    double b[2], m[2], norm, mb;
    b[0] = -(n_j[0] + n_k[0]);
    b[1] = -(n_j[1] + n_k[1]);
    norm = hypot(b[0], b[1]);
    T_dot[0] = T_dot[1] = 0.0;
    if (!(norm > 1e-12)) return;
    b[0] = b[0] / norm;
    b[1] = b[1] / norm;
    m[0] = sigma * T[0];
    m[1] = sigma * T[1];
    if (cobot_dot(m, b, 2) < 0.0) {
        b[0] = -b[0];
        b[1] = -b[1];
    }
    mb = cobot_dot(m, b, 2);
    T_dot[0] = (v * gain) * (b[0] - m[0] * mb);
    T_dot[1] = (v * gain) * (b[1] - m[1] * mb);
}

int cobot_fastest_real_pole(const double re[2], const double im[2], double *p_fast, CobotMessage *m)
{
    double r[2], i[2];
    char text[160];
    if (cobot_check_pole_pair(re, im, r, i, m)) return 1;
    if (i[0] != 0.0) {
        snprintf(text, sizeof text, "[%.6g%+.6gj, %.6g%+.6gj]", r[0], i[0], r[1], i[1]);
        return cobot_fail(m, "virtual walls need two real outer-loop poles (a complex pair overshoots "
                          "into the wall), got %s", text);
    }
    *p_fast = fmin(r[0], r[1]);
    return 0;
}

/* -- the mode-aware steering component -------------------------------------------------- */

int cobot_mode_component_init(CobotModeComponent *c, const CobotKinematics *k, int walls_mode,
                              const double *M, double damping, double caster_speed,
                              double agreement_gain, double steering_rate_limit,
                              CobotWall *walls, int wall_count, const double re[2],
                              const double im[2], double singularity_threshold,
                              double release_force, CobotMessage *m)
{
    int j;
    memset(c, 0, sizeof *c);
    c->kinematics = k;
    c->walls_mode = walls_mode;
    for (j = 0; j < k->n; j++) {   /* FreeModeLaw */
        if (!(M[j] > 0.0 && isfinite(M[j]))) {
            char text[COBOT_MESSAGE_SIZE / 2];
            cobot_format_vector(text, sizeof text, M, k->n);
            return cobot_fail(m, "task inertia M must be > 0, got %s", text);
        }
    }
    if (!(isfinite(damping) && damping >= 0.0))
        return cobot_fail(m, "damping must be finite and >= 0 N s/m, got %.17g", damping);
    if (!(isfinite(caster_speed) && caster_speed > 0.0))
        return cobot_fail(m, "caster_speed must be finite and > 0 m/s, got %.17g", caster_speed);
    if (!(isfinite(agreement_gain) && agreement_gain >= 0.0))
        return cobot_fail(m, "agreement_gain must be finite and >= 0 1/m, got %.17g", agreement_gain);
    if (!(steering_rate_limit > 0.0))
        return cobot_fail(m, "steering_rate_limit must be > 0 rad/s, got %.17g", steering_rate_limit);
    memcpy(c->M, M, sizeof(double) * k->n);
    c->damping = damping;
    c->caster_speed = caster_speed;
    c->finish.kinematics = k;
    c->finish.agreement_gain = agreement_gain;
    c->finish.steering_rate_limit = steering_rate_limit;
    c->state.walls.mode = COBOT_MODE_FREE;
    c->state.walls.wall = -1;
    if (!walls_mode) return 0;
    if (k->n != 2) {   /* WallModes */
        return cobot_fail(m, "virtual walls need a two-dimensional task space; the %s task space has "
                          "dimension %d", cobot_arch_name, k->n);
    }
    if (wall_count > COBOT_MAX_WALLS) return cobot_fail(m, "at most %d walls, got %d", COBOT_MAX_WALLS, wall_count);
    if (cobot_fastest_real_pole(re, im, &c->p_fast, m)) return 1;
    if (!(isfinite(release_force) && release_force > 0.0))
        return cobot_fail(m, "wall_release_force must be finite and > 0 N, got %.17g", release_force);
    c->release_force = release_force;
    c->steering_rate_limit = steering_rate_limit;
    c->walls = walls;
    c->wall_count = wall_count;
    if (wall_count < 1) return cobot_fail(m, "mode 'walls' needs at least one wall, got none");
    if (cobot_gains_from_poles(re, im, &c->k_p, &c->k_d, m)) return 1;
    if (!(singularity_threshold > 0.0 && singularity_threshold < 1.0)) {
        return cobot_fail(m, "singularity_threshold must lie in (0, 1), got %.17g", singularity_threshold);
    }
    c->singularity_threshold = singularity_threshold;
    c->clearance_rate = 2.0 * fabs(c->p_fast);
    return 0;
}

int cobot_mode_component_set_inputs(CobotModeComponent *c, const double *R, const double *phi,
                                    double s_dot, const double *force, CobotMessage *m)
{
    const CobotKinematics *k = c->kinematics;
    char text[COBOT_MESSAGE_SIZE / 2];
    int j;
    for (j = 0; j < k->n; j++) {
        if (!isfinite(R[j])) {
            cobot_format_vector(text, sizeof text, R, k->n);
            return cobot_fail(m, "controller input R must be finite, got %s", text);
        }
    }
    for (j = 0; j < k->p; j++) {
        if (!isfinite(phi[j])) {
            cobot_format_vector(text, sizeof text, phi, k->p);
            return cobot_fail(m, "controller input phi must be finite, got %s", text);
        }
    }
    if (!isfinite(s_dot)) return cobot_fail(m, "controller input operator_speed must be finite, got %g", s_dot);
    for (j = 0; j < k->n; j++) {
        if (!isfinite(force[j])) {
            cobot_format_vector(text, sizeof text, force, k->n);
            return cobot_fail(m, "controller input operator_force (N, or N m per angle coordinate) must be "
                              "finite, got %s", text);
        }
    }
    memmove(c->state.R, R, sizeof(double) * k->n);
    memmove(c->state.phi, phi, sizeof(double) * k->p);
    c->state.s_dot = s_dot;
    memmove(c->state.force, force, sizeof(double) * k->n);
    c->state.has_output = 0;
    c->state.has_prediction = 0;
    return 0;
}

/* WallModes.check_start: R strictly on the free side of every wall. */
static int check_start(const CobotModeComponent *c, const double *R, CobotMessage *m)
{
    int j;
    for (j = 0; j < c->wall_count; j++) {
        CobotWallPoint where;
        cobot_wall_locate(c->walls + j, R, &where);
        if (!(where.distance > 0.0)) {
            char text[COBOT_MESSAGE_SIZE / 4];
            cobot_format_double_list(text, sizeof text, R, 2);   /* R.tolist() */
            return cobot_fail(m, "the start configuration R = %s is on the wrong side of wall %d (%s wall, "
                              "free on its %s): signed distance %.6g m; expected > 0 (in the free "
                              "region)", text, j + 1, c->walls[j].type, c->walls[j].free_left ? "left" : "right",
                              where.distance);
        }
    }
    return 0;
}

int cobot_mode_component_initialize(CobotModeComponent *c, CobotMessage *m)
{
    const CobotKinematics *k = c->kinematics;
    CobotModeState *s = &c->state;
    CobotTangent estimate;
    if (cobot_check_configuration(k, s->R, m)) return 1;
    if (c->walls_mode && check_start(c, s->R, m)) return 1;
    if (cobot_task_tangent(k, s->R, s->phi, NULL, &estimate, m)) return 1;
    memcpy(s->T_reference, estimate.T, sizeof(double) * k->n);
    s->has_T_reference = 1;
    s->has_output = 0;
    return 0;
}

/* FreeModeLaw.evaluate into out (rates, T, rate_limited, disagreement). */
static int free_evaluate(const CobotModeComponent *c, const double *R, const double *phi, double v,
                         const double *F, const double *T_reference, CobotModeOutput *out, CobotMessage *m)
{
    const CobotKinematics *k = c->kinematics;
    CobotTangent estimate;
    double T_dot[COBOT_MAX_TASK], a[COBOT_MAX_TASK];
    if (cobot_task_tangent(k, R, phi, T_reference, &estimate, m)) return 1;
    memcpy(out->T, estimate.T, sizeof(double) * k->n);
    cobot_free_body_turn_rate(k->n, out->T, v, F, c->M, c->damping, c->caster_speed, T_dot, a);
    cobot_turning_rates(k, R, out->T, T_dot, v, phi, out->steering_rates);
    if (cobot_finish_steering_rates(&c->finish, R, out->T, phi, v, out->steering_rates,
                                    &out->rate_limited, m)) {
        return 1;
    }
    out->disagreement = estimate.disagreement;
    out->has_command = 0;
    return 0;
}

/* WallModes.triggers (tie rule: d = d_trig triggers) */
static int wall_triggers(const CobotModeComponent *c, double distance, double trigger, double approach,
                         double inward)
{
    return distance <= trigger && approach > 0.0 && inward < 0.5 * c->release_force;
}

/* The checks of every wall at one instant (WallModes.check for each j). */
typedef struct WallChecks {
    CobotWallPoint where[COBOT_MAX_WALLS];
    double approach[COBOT_MAX_WALLS], trigger[COBOT_MAX_WALLS], inward[COBOT_MAX_WALLS];
} WallChecks;

static void wall_checks(const CobotModeComponent *c, const double *R, const double *T, const double *phi,
                        double v, const double *F, double h_last, WallChecks *w)
{
    int j;
    for (j = 0; j < c->wall_count; j++) {
        double kappa;
        cobot_wall_locate(c->walls + j, R, &w->where[j]);
        w->approach[j] = cobot_approach_sine(T, v, w->where[j].n_in);
        kappa = cobot_largest_curvature(c->kinematics, R, T, phi, v, w->where[j].n_in, c->steering_rate_limit);
        w->trigger[j] = cobot_trigger_distance(w->approach[j], kappa, c->p_fast, v, h_last);
        w->inward[j] = cobot_dot(w->where[j].n_in, F, 2);
    }
}

/* WallModes._nearest_trigger: the most urgent wall that triggers (smallest d - d_trig, the
 * first of equal ones) other than skip, and with skip >= 0 strictly more urgent than it. */
static int nearest_trigger(const CobotModeComponent *c, const WallChecks *w, int skip)
{
    int j, chosen = -1;
    double bound = INFINITY;
    if (skip >= 0) bound = w->where[skip].distance - w->trigger[skip];
    for (j = 0; j < c->wall_count; j++) {
        const double urgency = w->where[j].distance - w->trigger[j];
        if (j != skip && wall_triggers(c, w->where[j].distance, w->trigger[j], w->approach[j], w->inward[j])
            && urgency < bound) {
            chosen = j;
            bound = urgency;
        }
    }
    return chosen;
}

/* WallModes._nearest_other: the inward normal of the nearest wall other than j, NULL if none. */
static const double *nearest_other(const CobotModeComponent *c, const WallChecks *w, int j)
{
    int k, chosen = -1;
    for (k = 0; k < c->wall_count; k++)
        if (k != j && (chosen < 0 || w->where[k].distance < w->where[chosen].distance)) chosen = k;
    return chosen < 0 ? NULL : w->where[chosen].n_in;
}

/* WallModes.corner_of: in contact with wall j, the other wall k of a corner no turn can round. */
static int corner_of(const CobotModeComponent *c, int j, const double *R, const double *T, const double *phi,
                     double v, const WallChecks *w)
{
    const double limit = c->steering_rate_limit;
    double urgency = INFINITY, left[2], N[2];
    int i, k = -1, side;
    for (i = 0; i < c->wall_count; i++) {
        if (i != j && wall_triggers(c, w->where[i].distance, w->trigger[i], w->approach[i], w->inward[i])
            && w->where[i].distance - w->trigger[i] < urgency) {
            k = i;
            urgency = w->where[i].distance - w->trigger[i];
        }
    }
    if (k < 0) return -1;
    cobot_turn_side(T, w->where[k].n_in, w->where[j].n_in, c->singularity_threshold, N);
    if (cobot_dot(N, w->where[j].n_in, 2) < 0.0) return k;   /* a wedge: away from k is into j */
    if (!(limit < INFINITY)) return -1;
    left[0] = -T[1];
    left[1] = T[0];
    for (side = 0; side < 2; side++) {
        double kappa;
        N[0] = side == 0 ? left[0] : -left[0];
        N[1] = side == 0 ? left[1] : -left[1];
        kappa = cobot_largest_curvature_towards(c->kinematics, R, T, phi, v, N, limit);
        if (kappa == INFINITY) return -1;
        if (kappa > 0.0) {
            const double rho = 1.0 / kappa;
            double C[2];
            CobotWallPoint at_j, at_k;
            C[0] = R[0] + rho * N[0];
            C[1] = R[1] + rho * N[1];
            cobot_wall_locate(c->walls + j, C, &at_j);
            cobot_wall_locate(c->walls + k, C, &at_k);
            if (fmin(at_j.distance, at_k.distance) >= rho) return -1;
        }
    }
    return k;
}

/* WallModes.clearance_filter: T_dot with its turn towards N raised to
 * beta >= kappa_max (1 - gamma h_k / a_k) for every wall k with a_k > 0; 1 if it was. */
static int clearance_filter(const CobotModeComponent *c, const double *R, const double *T, const double *phi,
                            double v, double *T_dot, const double *N)
{
    const double limit = c->steering_rate_limit;
    double kappa, rho, C[2], m[2], lower = -INFINITY, beta;
    const double sigma = v >= 0.0 ? 1.0 : -1.0;
    int k;
    if (!(limit < INFINITY) || v == 0.0) return 0;
    kappa = cobot_largest_curvature_towards(c->kinematics, R, T, phi, v, N, limit);
    if (!(0.0 < kappa && kappa < INFINITY)) return 0;
    rho = 1.0 / kappa;
    C[0] = R[0] + rho * N[0];
    C[1] = R[1] + rho * N[1];
    m[0] = sigma * T[0];
    m[1] = sigma * T[1];
    for (k = 0; k < c->wall_count; k++) {
        CobotWallPoint at;
        double a_c;
        cobot_wall_locate(c->walls + k, C, &at);
        a_c = -cobot_dot(m, at.n_in, 2);
        if (a_c > 0.0) {
            const double clearance = at.distance - rho + COBOT_CLEARANCE_TOLERANCE;
            lower = fmax(lower, kappa * (1.0 - c->clearance_rate * clearance / a_c));
        }
    }
    beta = cobot_dot(T_dot, N, 2) / v;
    if (!(beta < lower)) return 0;
    T_dot[0] = T_dot[0] + (v * (lower - beta)) * N[0];
    T_dot[1] = T_dot[1] + (v * (lower - beta)) * N[1];
    return 1;
}

/* ModeSteeringComponent._evaluate for "free" and "walls" (WallModes.decide and WallModes.steering). */
static int mode_evaluate(CobotModeComponent *c, CobotModeOutput *out, CobotMessage *m)
{
    const CobotKinematics *k = c->kinematics;
    CobotModeState *s = &c->state;
    const double *R = s->R, *phi = s->phi, *F = s->force, v = s->s_dot;
    const double *T_reference = s->has_T_reference ? s->T_reference : NULL;
    const CobotWallModesState *committed = &s->walls;
    const double threshold = c->singularity_threshold;
    CobotTangent estimate;
    WallChecks w;
    double T_dot[2], a[2], N[2];
    int j, chosen = -1, has_side = 0, clip_limited;
    memset(out, 0, sizeof *out);
    out->wall = -1;
    out->corner = -1;
    out->wall_distance = INFINITY;
    out->mode_active = COBOT_MODE_FREE;
    out->contact_count = committed->contact_count;
    if (!c->walls_mode) return free_evaluate(c, R, phi, v, F, T_reference, out, m);
    if (cobot_task_tangent(k, R, phi, T_reference, &estimate, m)) return 1;
    wall_checks(c, R, estimate.T, phi, v, F, committed->h_last, &w);
    for (j = 0; j < c->wall_count; j++)   /* min(...) */
        if (w.where[j].distance < out->wall_distance) out->wall_distance = w.where[j].distance;
    out->has_decision = 1;
    /* WallModes.decide */
    if (committed->mode == COBOT_MODE_CONTACT) {
        const int in_contact = committed->wall;
        if (w.inward[in_contact] > c->release_force) {
            out->released = 1;
        } else {
            out->corner = corner_of(c, in_contact, R, estimate.T, phi, v, &w);
            chosen = out->corner >= 0 ? -1 : nearest_trigger(c, &w, in_contact);
            if (chosen < 0) {
                out->mode_active = COBOT_MODE_CONTACT;
                out->wall = in_contact;
            }
        }
    } else {
        chosen = nearest_trigger(c, &w, -1);
        if (chosen >= 0) out->corner = corner_of(c, chosen, R, estimate.T, phi, v, &w);
    }
    if (chosen >= 0) {
        out->mode_active = COBOT_MODE_CONTACT;
        out->wall = chosen;
        out->entered = 1;
        out->contact_count = committed->contact_count + 1;
    }
    /* WallModes.steering */
    memcpy(out->T, estimate.T, sizeof(double) * k->n);
    out->disagreement = estimate.disagreement;
    if (out->mode_active == COBOT_MODE_CONTACT) {
        const CobotWallPoint *where = &w.where[out->wall];
        const double speed = fabs(v);
        CobotCommand *command = &out->command;
        out->s_p = where->s;
        out->progress_ratio = cobot_dot(estimate.T, where->tangent, 2);
        out->contact_distance = where->distance;
        out->contact_trigger = w.trigger[out->wall];
        if (out->corner >= 0) {
            cobot_corner_turn(estimate.T, v, where->n_in, w.where[out->corner].n_in, fabs(c->p_fast), T_dot);
            command->margin = 0.0;
            command->limited = 1;
        } else {
            cobot_turn_side(estimate.T, where->n_in, nearest_other(c, &w, out->wall), threshold, N);
            has_side = 1;
            cobot_contact_turn(where, estimate.T, v, c->k_p, c->k_d, threshold, N, T_dot, &command->margin,
                               &command->limited);
        }
        for (j = 0; j < 2; j++) {
            command->kN[j] = speed > 0.0 ? T_dot[j] / (v * speed) : 0.0;
            command->R_p[j] = where->point[j];
            command->T_p[j] = where->tangent[j];
            command->kN_p[j] = 0.0;
            command->dR[j] = R[j] - where->point[j];
            command->dR_prime[j] = 0.0;
        }
        command->s_p_ddot = 0.0;
        out->has_command = 1;
    } else {
        double urgency = INFINITY;
        cobot_free_body_turn_rate(k->n, estimate.T, v, F, c->M, c->damping, c->caster_speed, T_dot, a);
        chosen = -1;
        for (j = 0; j < c->wall_count; j++) {   /* the most urgent approaching wall (the first) */
            if (w.approach[j] > 0.0 && w.where[j].distance - w.trigger[j] < urgency) {
                chosen = j;
                urgency = w.where[j].distance - w.trigger[j];
            }
        }
        if (chosen >= 0) {
            cobot_turn_side(estimate.T, w.where[chosen].n_in, nearest_other(c, &w, chosen), threshold, N);
            has_side = 1;
        }
    }
    if (has_side) out->guarded = clearance_filter(c, R, estimate.T, phi, v, T_dot, N);
    cobot_turning_rates(k, R, estimate.T, T_dot, v, phi, out->steering_rates);
    if (cobot_finish_steering_rates(&c->finish, R, estimate.T, phi, v, out->steering_rates, &clip_limited, m))
        return 1;
    out->rate_limited = clip_limited || out->guarded;
    return 0;
}

int cobot_mode_component_output(CobotModeComponent *c, const CobotModeOutput **out, CobotMessage *m)
{
    CobotModeState *s = &c->state;
    if (!s->has_output) {
        if (!s->has_T_reference) return cobot_fail(m, "the controller is not initialised");
        if (cobot_check_configuration(c->kinematics, s->R, m)) return 1;
        if (mode_evaluate(c, &s->output, m)) return 1;
        s->has_output = 1;
    }
    *out = &s->output;
    return 0;
}

int cobot_mode_component_advance(CobotModeComponent *c, double h, const double *applied_rates,
                                 CobotMessage *m)
{
    const CobotKinematics *k = c->kinematics;
    CobotModeState *s = &c->state;
    const CobotModeOutput *out;
    if (cobot_mode_component_output(c, &out, m)) return 1;
    if (c->walls_mode) {   /* WallModes.commit: the wall law has no state to integrate */
        CobotWallModesState *w = &s->walls;
        w->mode = out->mode_active;
        w->wall = out->wall;
        w->contact_count = out->contact_count;
        w->s_p = out->s_p;
        w->progress_ratio = out->progress_ratio;
        w->h_last = h;
    }
    memcpy(s->T_reference, out->T, sizeof(double) * k->n);
    s->has_T_reference = 1;
    memcpy(s->prediction_R, s->R, sizeof(double) * k->n);
    memcpy(s->prediction_phi, s->phi, sizeof(double) * k->p);
    memcpy(s->prediction_T, out->T, sizeof(double) * k->n);
    memmove(s->prediction_rates, applied_rates ? applied_rates : out->steering_rates, sizeof(double) * k->p);
    s->prediction_s_dot = s->s_dot;
    memcpy(s->prediction_force, s->force, sizeof(double) * k->n);
    s->prediction_h = h;
    s->has_prediction = 1;
    s->has_output = 0;
    return 0;
}

int cobot_mode_component_predict_inputs(CobotModeComponent *c, CobotMessage *m)
{
    const CobotKinematics *k = c->kinematics;
    CobotModeState *s = &c->state;
    CobotTangent estimate;
    double R[COBOT_MAX_TASK], phi[COBOT_MAX_CVTS], MT[COBOT_MAX_TASK], w, W = 0.0, D = 0.0;
    int substeps, j;
    if (!s->has_prediction) return 0;
    for (j = 0; j < k->n; j++) MT[j] = c->M[j] * s->prediction_T[j];
    w = sqrt(cobot_dot(s->prediction_T, MT, k->n)) * s->prediction_s_dot;   /* energy_state */
    substeps = cobot_force_substeps_for(s->prediction_h, s->prediction_rates, k->p, s->prediction_s_dot,
                                        s->prediction_force, c->M, k->n, 1, m);
    if (substeps == 0) return -1;
    if (cobot_integrate_force_motion(k, s->prediction_R, s->prediction_phi, s->prediction_T,
                                     s->prediction_rates, s->prediction_force, c->M, c->damping, &w, &W,
                                     &D, s->prediction_h, substeps, R, phi, &estimate, m)) {
        return -1;
    }
    memcpy(s->R, R, sizeof(double) * k->n);
    memcpy(s->phi, phi, sizeof(double) * k->p);
    memcpy(s->T_reference, estimate.T, sizeof(double) * k->n);
    s->has_T_reference = 1;
    for (j = 0; j < k->n; j++) MT[j] = c->M[j] * estimate.T[j];
    s->s_dot = w / sqrt(cobot_dot(estimate.T, MT, k->n));   /* speed_from_energy_state */
    s->has_prediction = 0;
    s->has_output = 0;
    return 1;
}
