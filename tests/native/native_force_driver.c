/* native_force_driver.c - a program that runs the issue-11 parts of the C runtime
 * (cobot_force.c, cobot_walls.c with the mode-aware component, cobot_force_plant.c) on
 * valid and invalid input, for valgrind (test_native_force.py): every allocation is
 * released, no invalid read or write. Exit status 0 when every check holds. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "cobot_force.h"
#include "cobot_force_plant.h"
#include "cobot_walls.h"

static int failures = 0;

static void check(int condition, const char *what)
{
    if (!condition) {
        fprintf(stderr, "check failed: %s\n", what);
        failures++;
    }
}

static const char *const GOOD_WALLS[] = {
    "line point 1 0 direction 0 1 free left | circle center 0 0 radius 0.3 free right",
    "spline waypoints 0 0; 1 1; 2 0 closed 0 free left",
    "spline waypoints 2 0; 0 2; -2 0; 0 -2 closed 1 free right",
    "circle center 1, 2 radius 1e-1 axis1 0 1 axis2 -1 0 free left", "   ", ""};
static const char *const BAD_WALLS[] = {
    "wall", "line point 1 0", "line point 1 0 direction 0 1 free up", "line point a b direction 0 1 free left",
    "spline waypoints 0 0; 1 free left", "line point 1 0 direction 0 1 free left |",
    "circle center 0 0 radius inf free left", "spline waypoints 0 0; 1 1 closed 2 free left",
    "circle center 0 0 radius -1 free left", "spline waypoints 0 0; 0 0 free left"};

static void exercise_walls(void)
{
    char message[1024];
    size_t k, j, count;
    for (k = 0; k < sizeof GOOD_WALLS / sizeof *GOOD_WALLS; k++) {
        CobotWallSpec *specs = NULL;
        check(cobot_parse_walls(GOOD_WALLS[k], 2, &specs, &count, message, sizeof message) == 0, GOOD_WALLS[k]);
        for (j = 0; j < count; j++) {
            CobotWall wall;
            CobotWallPoint where;
            const double R[2] = {0.5, 0.25};
            check(cobot_wall_init(&wall, specs + j, message, sizeof message) == 0, message);
            cobot_wall_locate(&wall, R, &where);
            check(isfinite(where.distance), "finite distance");
            cobot_wall_clear(&wall);
        }
        cobot_wall_specs_free(specs, count);
    }
    for (k = 0; k < sizeof BAD_WALLS / sizeof *BAD_WALLS; k++) {
        CobotWallSpec *specs = NULL;
        int failed = cobot_parse_walls(BAD_WALLS[k], 2, &specs, &count, message, sizeof message);
        if (!failed) {   /* parses, but the path is invalid */
            CobotWall wall;
            check(count == 1 && cobot_wall_init(&wall, specs, message, sizeof message) != 0, BAD_WALLS[k]);
            cobot_wall_specs_free(specs, count);
        } else {
            check(specs == NULL && message[0] != '\0', BAD_WALLS[k]);
        }
    }
}

static void exercise_forces(void)
{
    const double times[3] = {0.0, 1.0, 2.0}, points[6] = {0, 0, 1, 1, 2, 0}, bad_times[3] = {0, 2, 1};
    const double R[2] = {0.1, 0.2}, R_dot[2] = {0.0, 0.5};
    double F[COBOT_FORCE_MAX];
    char message[512];
    CobotForceProfile profile;
    memset(&profile, 0, sizeof profile);
    check(cobot_force_hand(&profile, 2, times, 3, points, 3, 300.0, 30.0, 60.0, message, sizeof message) == 0,
          message);
    cobot_force_evaluate(&profile, 0.5, R, R_dot, F);
    check(hypot(F[0], F[1]) <= 60.0 * (1 + 1e-15), "saturated");
    check(cobot_force_table(&profile, 2, times, 3, points, 3, message, sizeof message) == 0, message);
    cobot_force_evaluate(&profile, 1.5, R, R_dot, F);
    check(cobot_force_hand(&profile, 2, bad_times, 3, points, 3, 1.0, 1.0, INFINITY, message, sizeof message) != 0,
          "decreasing times");
    check(cobot_force_hand(&profile, 2, times, 1, points, 1, 1.0, 1.0, INFINITY, message, sizeof message) != 0,
          "one waypoint");
    check(cobot_force_table(&profile, 2, times, 0, points, 0, message, sizeof message) != 0, "empty table");
    check(cobot_force_constant(&profile, 2, points + 2, message, sizeof message) == 0, message);
    cobot_force_clear(&profile);
}

static void exercise_modes(void)
{
    CobotKinematics k;
    CobotMessage m;
    CobotWallSpec *specs = NULL;
    CobotWall walls[2];
    CobotModeComponent c;
    const CobotModeOutput *out;
    const double M[2] = {50.0, 50.0}, re[2] = {-2.0, -2.0}, im[2] = {0.0, 0.0};
    double R[2] = {0.9, 0.0}, phi[1] = {0.0}, F[2] = {10.0, 0.0};
    size_t count = 0, j;
    int step;
    check(cobot_kinematics_init(&k, NULL, &m) == 0, m.text);
    check(cobot_parse_walls("line point 1 0 direction 0 1 free left | circle center 3 3 radius 0.5 free right",
                            2, &specs, &count, m.text, sizeof m.text) == 0, m.text);
    for (j = 0; j < count; j++) check(cobot_wall_init(walls + j, specs + j, m.text, sizeof m.text) == 0, m.text);
    cobot_wall_specs_free(specs, count);
    check(cobot_mode_component_init(&c, &k, 1, M, 5.0, 0.05, 10.0, 3.0, walls, (int)count, re, im, 0.05, 5.0,
                                    &m) == 0, m.text);
    check(cobot_mode_component_set_inputs(&c, R, phi, 0.5, F, &m) == 0, m.text);
    check(cobot_mode_component_initialize(&c, &m) == 0, m.text);
    for (step = 0; step < 50; step++) {
        check(cobot_mode_component_output(&c, &out, &m) == 0, m.text);
        check(cobot_mode_component_advance(&c, 0.01, NULL, &m) == 0, m.text);
        check(cobot_mode_component_predict_inputs(&c, &m) == 1, m.text);
    }
    check(c.state.walls.contact_count == 1, "one contact");
    R[0] = 2.0;   /* on the wrong side of the line */
    check(cobot_mode_component_set_inputs(&c, R, phi, 0.5, F, &m) == 0 && cobot_mode_component_initialize(&c, &m) != 0,
          "the start on the wrong side is refused");
    for (j = 0; j < count; j++) cobot_wall_clear(walls + j);
}

int main(void)
{
    exercise_walls();
    exercise_forces();
    exercise_modes();
    if (failures) fprintf(stderr, "%d checks failed\n", failures);
    return failures ? 1 : 0;
}
