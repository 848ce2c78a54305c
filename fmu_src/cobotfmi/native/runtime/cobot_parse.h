/* cobot_parse.h - number lists and point lists in FMU string parameters; the C mirror
 * of core/parameters.py parse_numbers / parse_points, plus Python-style formatting of
 * numbers for messages.
 *
 * Accepted syntax is that of Python's float() on each item after the text is split:
 *   numbers: items separated by commas and/or whitespace, e.g. "0, 3, 6";
 *   points:  groups separated by ';' (empty groups skipped), e.g. "2 0; 1 1.5; -1 1.5".
 * An item is [+-] then digits with optional single '_' between digits, an optional '.',
 * an optional exponent e/E[+-]digits, or "inf", "infinity", "nan" in any case.
 * Conversion is correctly rounded and independent of the C locale. Like Python, "nan"
 * and "inf" are returned as values, not rejected here: every consumer rejects
 * non-finite values with its own message (paths: "spline waypoints must be finite",
 * operator: "speed table entries must be finite"), as the Python core does.
 * Known difference: Python also accepts non-ASCII decimal digits (e.g. fullwidth);
 * these are rejected here. Unicode whitespace separates items as in Python.
 */
#ifndef COBOT_PARSE_H
#define COBOT_PARSE_H

#include <stddef.h>

typedef enum {
    COBOT_PARSE_OK = 0,        /* success */
    COBOT_PARSE_INVALID = 1,   /* malformed text; the message names the parameter */
    COBOT_PARSE_NO_MEMORY = 2  /* an allocation failed */
} CobotParseStatus;

/* Parse `text` as numbers separated by spaces or commas. `what` names the parameter in
 * the message: "<what> must be numbers separated by spaces or commas, got '<text>'".
 * On success *values is a malloc'ed array of *count doubles (NULL when *count is 0;
 * release it with free()). On failure *values is NULL, *count 0, and `message`
 * (message_size bytes, may be 0) holds the NUL-terminated text. */
CobotParseStatus cobot_parse_numbers(const char *text, const char *what,
                                     double **values, size_t *count,
                                     char *message, size_t message_size);

/* Parse `text` as points of `dimension` coordinates separated by ';'. On success
 * *values is a malloc'ed row-major array of *count x dimension doubles (NULL when
 * *count is 0; free() it). A point with another number of coordinates gives
 * "<what>: point(s) [2, 4] do not have 2 coordinates; expected 'x y; x y; ...' with 2
 * numbers per point". */
CobotParseStatus cobot_parse_points(const char *text, size_t dimension, const char *what,
                                    double **values, size_t *count,
                                    char *message, size_t message_size);

/* Python's repr(float(x)) into buffer ("0.1", "1.0", "1e+16", "-inf", "nan"): the
 * shortest text that reads back as x. Returns the length it needs (without the NUL),
 * as snprintf does; the text is truncated to fit size (size 0 writes nothing). */
int cobot_format_double(char *buffer, size_t size, double x);

/* Python's repr() of a UTF-8 string ("'circle'", "\"it's\"", "'a\\tb'"), same return
 * convention; used to quote parameter values in messages. */
int cobot_repr_string(char *buffer, size_t size, const char *text);

/* Python's repr of a list of floats, "[1.0, -2.5]", same return convention. */
int cobot_format_double_list(char *buffer, size_t size, const double *x, size_t count);

/* A printf-style message into message[size] (nothing when size is 0): how the paths
 * and operator profiles report what was wrong before returning their failure status. */
void cobot_write_message(char *message, size_t size, const char *format, ...);

#endif
