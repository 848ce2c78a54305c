/* native_paths_harness.c - test-only harness for native-paths' runtime files.
 *
 * Stands in for the generic FMI layer of the Operator role model: a ModelInstance with
 * the variable arrays of config.h, model_log into a per-instance buffer, setters and
 * getters for ctypes. With -DHARNESS_MAIN it is a program whose main exercises every
 * function of cobot_paths, cobot_parse, cobot_operator and model_operator (valid and
 * invalid input), for valgrind. */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cobot_operator.h"
#include "cobot_parse.h"
#include "cobot_paths.h"
#include "model.h"

typedef struct {
    char        message[2048];  /* the last logged message */
    ModelStatus status;         /* its status */
    int         count;          /* messages logged */
} HarnessLog;

void model_log(ModelInstance *mi, ModelStatus status, const char *format, ...)
{
    HarnessLog *log = (HarnessLog *)mi->fmi;
    va_list args;
    va_start(args, format);
    vsnprintf(log->message, sizeof log->message, format, args);
    va_end(args);
    log->status = status;
    log->count++;
}

static char *copy_text(const char *text)
{
    char *copy = (char *)malloc(strlen(text) + 1);
    if (copy != NULL) strcpy(copy, text);
    return copy;
}

void harness_instance_free(ModelInstance *mi)
{
    int k;
    if (mi == NULL) return;
    model_free(mi);
    if (mi->strings != NULL)
        for (k = 0; k < NUMBER_OF_STRINGS; k++) free(mi->strings[k]);
    free(mi->strings);
    free(mi->reals);
    free(mi->integers);
    free(mi->booleans);
    free(mi->fmi);
    free(mi);
}

/* A new instance with every string "" and every number 0 (set the start values). */
ModelInstance *harness_instance_new(void)
{
    ModelInstance *mi = (ModelInstance *)calloc(1, sizeof(ModelInstance));
    int k, failed = 0;
    if (mi == NULL) return NULL;
    mi->reals = (double *)calloc(NUMBER_OF_REALS + 1, sizeof(double));
    mi->integers = (int *)calloc(NUMBER_OF_INTEGERS + 1, sizeof(int));
    mi->booleans = (int *)calloc(NUMBER_OF_BOOLEANS + 1, sizeof(int));
    mi->strings = (char **)calloc(NUMBER_OF_STRINGS + 1, sizeof(char *));
    mi->fmi = calloc(1, sizeof(HarnessLog));
    failed = !mi->reals || !mi->integers || !mi->booleans || !mi->strings || !mi->fmi;
    for (k = 0; !failed && k < NUMBER_OF_STRINGS; k++) failed = (mi->strings[k] = copy_text("")) == NULL;
    if (!failed) failed = (mi->model = model_instantiate(mi)) == NULL;
    if (failed) {
        harness_instance_free(mi);
        return NULL;
    }
    return mi;
}

int harness_set_string(ModelInstance *mi, int index, const char *text)
{
    char *copy = copy_text(text);
    if (copy == NULL) return 1;
    free(mi->strings[index]);
    mi->strings[index] = copy;
    return 0;
}

void harness_set_real(ModelInstance *mi, int index, double value) { mi->reals[index] = value; }
double harness_get_real(const ModelInstance *mi, int index) { return mi->reals[index]; }
void harness_set_time(ModelInstance *mi, double time) { mi->time = time; }
const char *harness_message(const ModelInstance *mi) { return ((HarnessLog *)mi->fmi)->message; }
int harness_log_count(const ModelInstance *mi) { return ((HarnessLog *)mi->fmi)->count; }
int harness_log_status(const ModelInstance *mi) { return (int)((HarnessLog *)mi->fmi)->status; }

/* The operator's start values (OperatorSlave.__init__). */
int harness_operator_defaults(ModelInstance *mi)
{
    mi->reals[VI_speed] = 1.0;
    mi->reals[VI_ramp_low] = 0.5;
    mi->reals[VI_ramp_high] = 2.5;
    mi->reals[VI_ramp_peak_time] = 4.0;
    mi->reals[VI_ramp_end_time] = 8.0;
    mi->reals[VI_operator_speed] = 1.0;
    return harness_set_string(mi, VI_profile, "constant") || harness_set_string(mi, VI_table_times, "0")
           || harness_set_string(mi, VI_table_speeds, "1");
}

/* Timing loops for benchmarks/bench_native_paths.py: `count` calls in C, one ctypes call.
 * Return a checksum so that the calls cannot be optimised away. */
double harness_repeat_points(const CobotPath *path, double s0, double ds, long count)
{
    double R[16], T[16], kN[16], sum = 0.0;
    long k;
    if (cobot_path_dimension(path) > 16) return NAN;
    for (k = 0; k < count; k++) {
        cobot_path_point(path, s0 + ds * (double)k, R, T, kN);
        sum += R[0] + T[0] + kN[0];
    }
    return sum;
}

double harness_repeat_closest(CobotPath *path, const double *R, long count, int with_guess)
{
    double sum = 0.0, distance, guess = 0.0;
    long k;
    for (k = 0; k < count; k++) {
        double s = cobot_path_closest(path, R, with_guess ? &guess : NULL, &distance);
        sum += s + distance;
        guess = s;
    }
    return sum;
}

#if defined(HARNESS_MAIN) || defined(HARNESS_FAILING_ALLOC)

static int failures = 0;

static void check(int condition, const char *what)
{
    if (!condition) {
        printf("FAILED: %s\n", what);
        failures++;
    }
}

/* Every path type, valid and invalid; points everywhere; closest with and without guess. */
static void exercise_paths(void)
{
    static const double point3[3] = {1, 2, 3}, dir3[3] = {1, -1, 0.5}, zero3[3] = {0, 0, 0};
    static const double e1[3] = {1, 0.2, 0}, e2[3] = {0.1, 1, 0}, e3[3] = {0, 0.3, 1};
    static const double way[12] = {0, 0, 0, 2, 0, 1, 2, 2, 0, 0, 2, 1};
    static const double same[9] = {0, 0, 0, 0, 0, 0, 1, 1, 1};
    const char *types[6] = {"line", "circle", "helix", "spline", "spline", "nonsense"};
    char message[512];
    int k, j;
    for (k = 0; k < 6; k++) {
        CobotPathSpec spec;
        CobotPath *path = NULL;
        double R[3], T[3], kN[3], Rq[3] = {0.5, 1.5, 0.7}, d, guess = 0.3;
        memset(&spec, 0, sizeof spec);
        spec.type = types[k];
        spec.dimension = 3;
        spec.point = point3; spec.direction = dir3; spec.center = point3; spec.radius = 1.5;
        spec.rise_per_radian = 0.2; spec.axis1 = e1; spec.axis2 = e2; spec.axis3 = e3;
        spec.waypoints = way; spec.waypoint_count = 4; spec.closed = (k == 4);
        if (cobot_path_create(&spec, &path, message, sizeof message) != COBOT_PATH_OK) {
            check(k == 5 && path == NULL && strstr(message, "nonsense") != NULL, message);
            continue;
        }
        for (j = -40; j <= 40; j++) {
            cobot_path_point(path, 0.25 * j, R, T, kN);
            check(isfinite(R[0] + T[1] + kN[2]), "finite path point");
        }
        cobot_path_closest(path, Rq, NULL, &d);
        cobot_path_closest(path, Rq, &guess, &d);
        check(cobot_path_dimension(path) == 3 && d >= 0.0, "closest distance");
        cobot_path_free(path);
    }
    {   /* failures free what they allocated */
        CobotPathSpec spec;
        CobotPath *path = NULL;
        memset(&spec, 0, sizeof spec);
        spec.dimension = 3;
        spec.type = "line"; spec.point = point3; spec.direction = zero3;
        check(cobot_path_create(&spec, &path, message, sizeof message) == COBOT_PATH_INVALID, "zero direction");
        spec.type = "helix"; spec.center = point3; spec.radius = 1.0; spec.axis1 = e1; spec.axis2 = e2;
        spec.axis3 = e1;
        check(cobot_path_create(&spec, &path, message, sizeof message) == COBOT_PATH_INVALID, "helix e3");
        spec.type = "spline"; spec.waypoints = same; spec.waypoint_count = 3;
        check(cobot_path_create(&spec, &path, message, sizeof message) == COBOT_PATH_INVALID, "repeated");
        check(cobot_path_create(&spec, &path, NULL, 0) == COBOT_PATH_INVALID, "no message buffer");
        cobot_path_free(NULL);
    }
}

static void exercise_parse(void)
{
    const char *good[4] = {"0, 3, 6", " 1_0 .5e1,-inf", "", "2 0; 1 1.5; -1 1.5;"};
    const char *bad[3] = {"1 x", "0x10", "1;2 3"};
    char message[512];
    double *values = NULL;
    size_t count = 0;
    int k;
    for (k = 0; k < 3; k++) {
        check(cobot_parse_numbers(good[k], "numbers", &values, &count, message, sizeof message) == COBOT_PARSE_OK,
              good[k]);
        free(values);
    }
    check(cobot_parse_points(good[3], 2, "points", &values, &count, message, sizeof message) == COBOT_PARSE_OK
          && count == 3, good[3]);
    free(values);
    for (k = 0; k < 2; k++)
        check(cobot_parse_numbers(bad[k], "numbers", &values, &count, message, 8) == COBOT_PARSE_INVALID
              && values == NULL, bad[k]);
    check(cobot_parse_points(bad[2], 2, "points", &values, &count, message, sizeof message) == COBOT_PARSE_INVALID
          && values == NULL, bad[2]);
    cobot_format_double(message, 3, 1.0 / 3.0);
    cobot_format_double_list(message, sizeof message, (const double *)&count, 0);
}

static void exercise_operator(void)
{
    const char *profiles[4] = {"constant", "ramp", "table", "bogus"};
    int k;
    for (k = 0; k < 4; k++) {
        ModelInstance *mi = harness_instance_new(), *other = harness_instance_new();
        unsigned char state[64];
        size_t size;
        check(mi != NULL && other != NULL && !harness_operator_defaults(mi) && !harness_operator_defaults(other),
              "instance");
        harness_set_string(mi, VI_profile, profiles[k]);
        harness_set_string(mi, VI_table_times, "0 1 2");
        harness_set_string(mi, VI_table_speeds, "1, 2, 0.5");
        check((model_calculate_outputs(mi) == MODEL_OK) == (k != 3), "outputs in initialization mode");
        if (model_exit_initialization(mi) == MODEL_OK) {
            check(model_do_step(mi, 0.0, 0.5) == MODEL_OK, "step");
            size = model_state_size(mi);
            check(size <= sizeof state, "state size");
            model_state_write(mi, state);
            harness_set_string(other, VI_profile, profiles[k]);
            harness_set_string(other, VI_table_times, "0 1 2");
            harness_set_string(other, VI_table_speeds, "1, 2, 0.5");
            check(model_state_read(other, state, size) == MODEL_OK, "state read");
            check(model_state_read(other, state, size - 1) == MODEL_ERROR, "short state");
            model_reset(mi);
        } else {
            check(k == 3 && model_do_step(mi, 0.0, 0.5) == MODEL_ERROR, "bad profile");
        }
        harness_instance_free(mi);
        harness_instance_free(other);
    }
}

#endif

#ifdef HARNESS_MAIN
int main(void)
{
    exercise_paths();
    exercise_parse();
    exercise_operator();
    printf("%s (%d failures)\n", failures ? "FAILED" : "OK", failures);
    return failures ? 1 : 0;
}
#endif

#ifdef HARNESS_FAILING_ALLOC
/* The runtime files are compiled with -Dmalloc=harness_malloc (calloc, realloc alike):
 * every allocation after the first `allocations_left` fails, so that each failure path
 * is taken once. The scenario must then report COBOT_*_NO_MEMORY / MODEL_ERROR with a
 * message, never crash or leak (valgrind). */
static long allocations_left = -1;  /* -1: no limit */

static int allocation_allowed(void)
{
    if (allocations_left == 0) return 0;
    if (allocations_left > 0) allocations_left--;
    return 1;
}

void *harness_malloc(size_t size) { return allocation_allowed() ? malloc(size) : NULL; }
void *harness_calloc(size_t count, size_t size) { return allocation_allowed() ? calloc(count, size) : NULL; }
void *harness_realloc(void *block, size_t size) { return allocation_allowed() ? realloc(block, size) : NULL; }

/* Returns the number of operations that ran out of memory. */
static int scenario_under_memory_limit(void)
{
    static const double point2[2] = {1, 2}, dir2[2] = {1, -1}, e1[3] = {1, 0.2, 0}, e2[3] = {0.1, 1, 0};
    static const double e3[3] = {0, 0.3, 1}, center3[3] = {0, 0, 0};
    const char *types[5] = {"line", "circle", "helix", "spline", "spline"};
    const char *long_list = "1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20 21 22 23 24 25";
    const char *points = "0 0; 2 0.3; 2.5 2; 0 2.2; -1 1; -1.5 0.4; -1 -1; 0 -1.5; 0.5 -1; 1 -0.2";
    char message[256];
    double *values = NULL, R[3] = {0.3, 0.2, 0.1}, T[3], kN[3], d;
    size_t count = 0;
    int k, out = 0;
    CobotParseStatus parsed = cobot_parse_points(points, 2, "path_waypoints", &values, &count, message,
                                                 sizeof message);
    if (parsed == COBOT_PARSE_NO_MEMORY) { out++; check(values == NULL && message[0] != '\0', "parse oom"); }
    for (k = 0; k < 5 && parsed == COBOT_PARSE_OK; k++) {
        CobotPathSpec spec;
        CobotPath *path = NULL;
        CobotPathStatus status;
        memset(&spec, 0, sizeof spec);
        spec.type = types[k];
        spec.dimension = k == 2 ? 3 : 2;
        spec.point = point2; spec.direction = dir2; spec.center = k == 2 ? center3 : point2; spec.radius = 1.0;
        spec.rise_per_radian = 0.1;
        if (k == 2) { spec.axis1 = e1; spec.axis2 = e2; spec.axis3 = e3; }
        spec.waypoints = values; spec.waypoint_count = count; spec.closed = k == 4;
        message[0] = '\0';
        status = cobot_path_create(&spec, &path, message, sizeof message);
        if (status == COBOT_PATH_NO_MEMORY) {
            out++;
            check(path == NULL && strstr(message, "out of memory") != NULL, message);
            continue;
        }
        check(status == COBOT_PATH_OK, message);
        cobot_path_point(path, 0.5, R, T, kN);
        cobot_path_closest(path, R, NULL, &d);
        cobot_path_free(path);
    }
    free(values);
    if (cobot_parse_numbers(long_list, "table_times", &values, &count, message, sizeof message)
        == COBOT_PARSE_NO_MEMORY) {
        out++;
        check(values == NULL && strstr(message, "table_times") != NULL, message);
    }
    free(values);
    {
        ModelInstance *mi = harness_instance_new();
        if (mi == NULL) return out + 1;
        harness_operator_defaults(mi);
        harness_set_string(mi, VI_profile, "table");
        harness_set_string(mi, VI_table_times, long_list);
        harness_set_string(mi, VI_table_speeds, long_list);
        if (model_exit_initialization(mi) != MODEL_OK) {
            out++;
            check(strstr(harness_message(mi), "out of memory") != NULL, harness_message(mi));
        }
        harness_instance_free(mi);
    }
    return out;
}

int main(void)
{
    long budget;
    for (budget = 0; budget < 10000; budget++) {
        int out;
        allocations_left = budget;
        out = scenario_under_memory_limit();
        if (out == 0) break;
    }
    allocations_left = -1;  /* and everything once more without a limit */
    exercise_paths();
    exercise_parse();
    exercise_operator();
    printf("%s (%d failures, %ld allocation limits tried)\n", failures ? "FAILED" : "OK", failures, budget + 1);
    return failures || budget == 10000 ? 1 : 0;
}
#endif
