/* cobot_walls.c - see cobot_walls.h. Comments name the Python it mirrors. */
#include "cobot_walls.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cobot_controller.h"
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

#define WALLS_GRAMMAR "walls separated by '|', each 'line point X Y direction X Y free left|right', " \
    "'circle center X Y radius R [axis1 X Y] [axis2 X Y] free left|right' or " \
    "'spline waypoints X Y; X Y; ... [closed 0|1] free left|right'"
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
    double r0[COBOT_MAX_CVTS], r1[COBOT_MAX_CVTS], N[2], T_dot[2];
    const double zero[2] = {0.0, 0.0};
    double upper = INFINITY, lower = 0.0;
    int i;
    if (!(limit < INFINITY)) return INFINITY;
    cobot_turning_rates(k, R, T, zero, v, phi, r0);
    cobot_turn_direction(T, n_in, N);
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

double cobot_trigger_distance(double a_s, double kappa_max, double p_fast, double v, double h_last)
{
    double c, turn, approach;
    a_s = fmin(fmax(a_s, 0.0), 1.0);
    c = sqrt(fmax(0.0, 1.0 - a_s * a_s));
    if (kappa_max == INFINITY) turn = 0.0;
    else if (kappa_max > 0.0) turn = (1.0 - c) / kappa_max;
    else turn = a_s > 0.0 ? INFINITY : 0.0;
    approach = a_s / fabs(p_fast);
    return fmax(approach, turn) + fabs(v) * h_last * a_s;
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
