/* cobot_parse.c - number and point lists in FMU string parameters, as core/parameters.py
 * parse_numbers / parse_points read them (see cobot_parse.h). */
#include "cobot_parse.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* -- small text helpers -------------------------------------------------------------- */

/* Append printf-style text to a bounded buffer; keeps it NUL-terminated. */
typedef struct {
    char  *text;
    size_t size;
    size_t used;  /* characters wanted so far (may exceed size - 1) */
} TextBuffer;

static void text_init(TextBuffer *b, char *text, size_t size)
{
    b->text = text;
    b->size = size;
    b->used = 0;
    if (size > 0) text[0] = '\0';
}

static void text_append(TextBuffer *b, const char *format, ...)
{
    va_list args;
    int wanted;
    char *at = NULL;
    size_t room = 0;
    if (b->used + 1 < b->size) {
        at = b->text + b->used;
        room = b->size - b->used;
    }
    va_start(args, format);
    wanted = vsnprintf(at, room, format, args);
    va_end(args);
    if (wanted > 0) b->used += (size_t)wanted;
}

/* Decode one UTF-8 code point at s (len bytes left); returns its length (1 for an
 * invalid byte, whose value is then the byte itself with *valid = 0). */
static size_t utf8_decode(const unsigned char *s, size_t len, unsigned long *cp, int *valid)
{
    size_t n, k;
    unsigned long v;
    *valid = 1;
    if (s[0] < 0x80) { *cp = s[0]; return 1; }
    if ((s[0] & 0xE0) == 0xC0) { n = 2; v = s[0] & 0x1F; }
    else if ((s[0] & 0xF0) == 0xE0) { n = 3; v = s[0] & 0x0F; }
    else if ((s[0] & 0xF8) == 0xF0) { n = 4; v = s[0] & 0x07; }
    else { *cp = s[0]; *valid = 0; return 1; }
    if (n > len) { *cp = s[0]; *valid = 0; return 1; }
    for (k = 1; k < n; k++) {
        if ((s[k] & 0xC0) != 0x80) { *cp = s[0]; *valid = 0; return 1; }
        v = (v << 6) | (s[k] & 0x3F);
    }
    *cp = v;
    return n;
}

/* Python's str.isspace() for one code point. */
static int is_python_space(unsigned long cp)
{
    return (cp >= 0x09 && cp <= 0x0D) || (cp >= 0x1C && cp <= 0x20) || cp == 0x85
           || cp == 0xA0 || cp == 0x1680 || (cp >= 0x2000 && cp <= 0x200A) || cp == 0x2028
           || cp == 0x2029 || cp == 0x202F || cp == 0x205F || cp == 0x3000;
}

/* Length of the separator (whitespace code point, or ',' when commas count) at s, or 0. */
static size_t separator_at(const char *s, size_t len, int commas)
{
    unsigned long cp;
    int valid;
    size_t n;
    if (commas && s[0] == ',') return 1;
    n = utf8_decode((const unsigned char *)s, len, &cp, &valid);
    return (valid && is_python_space(cp)) ? n : 0;
}

/* Python's repr() of the string s[0:len], approximately: the quote choice and the
 * escapes of ASCII and of the common non-printable code points are Python's. */
static void append_repr(TextBuffer *b, const char *s, size_t len)
{
    char quote = '\'';
    size_t i = 0;
    if (memchr(s, '\'', len) != NULL && memchr(s, '"', len) == NULL) quote = '"';
    text_append(b, "%c", quote);
    while (i < len) {
        unsigned long cp;
        int valid;
        size_t n = utf8_decode((const unsigned char *)s + i, len - i, &cp, &valid);
        if (!valid) text_append(b, "\\x%02lx", cp);
        else if (cp == '\\' || cp == (unsigned long)quote) text_append(b, "\\%c", (int)cp);
        else if (cp == '\t') text_append(b, "\\t");
        else if (cp == '\n') text_append(b, "\\n");
        else if (cp == '\r') text_append(b, "\\r");
        else if (cp < 0x20 || (cp >= 0x7F && cp <= 0xA0) || cp == 0xAD) text_append(b, "\\x%02lx", cp);
        else if ((cp >= 0x80 && is_python_space(cp)) || (cp >= 0x200B && cp <= 0x200F)
                 || (cp >= 0x2060 && cp <= 0x2064) || cp == 0xFEFF) text_append(b, "\\u%04lx", cp);
        else text_append(b, "%.*s", (int)n, s + i);
        i += n;
    }
    text_append(b, "%c", quote);
}

/* -- numbers ------------------------------------------------------------------------- */

static int is_digit(char c) { return c >= '0' && c <= '9'; }

static int equals_ignoring_case(const char *s, size_t len, const char *word)
{
    size_t k;
    if (strlen(word) != len) return 0;
    for (k = 0; k < len; k++) {
        char c = s[k];
        if (c >= 'A' && c <= 'Z') c = (char)(c - 'A' + 'a');
        if (c != word[k]) return 0;
    }
    return 1;
}

/* Scan digits with single underscores between digits, starting at s[*i]; copies the
 * digits to out (if not NULL). Returns the number of digits (0: none or malformed). */
static size_t scan_digits(const char *s, size_t len, size_t *i, char *out, size_t *out_used,
                          int *malformed)
{
    size_t count = 0;
    while (*i < len) {
        if (is_digit(s[*i])) {
            if (out != NULL) out[(*out_used)++] = s[*i];
            count++;
            (*i)++;
        } else if (s[*i] == '_' && count > 0 && *i + 1 < len && is_digit(s[*i + 1])) {
            (*i)++;
        } else {
            break;
        }
    }
    if (*i < len && s[*i] == '_') *malformed = 1;
    return count;
}

/* Python's float() of the item s[0:len] (no surrounding whitespace). The decimal point
 * is removed before strtod (digits and an integer exponent only), so the conversion is
 * correctly rounded and does not depend on the locale's decimal point. Returns 1 when
 * the item is a number, 0 otherwise; work has room for len + 32 characters. */
static int parse_item(const char *s, size_t len, double *value, char *work)
{
    size_t i = 0, used = 0, int_digits, frac_digits = 0;
    int negative = 0, malformed = 0;
    long exponent = 0;
    if (i < len && (s[i] == '+' || s[i] == '-')) negative = (s[i++] == '-');
    if (equals_ignoring_case(s + i, len - i, "inf") || equals_ignoring_case(s + i, len - i, "infinity")) {
        *value = negative ? -HUGE_VAL : HUGE_VAL;
        return 1;
    }
    if (equals_ignoring_case(s + i, len - i, "nan")) {
        *value = negative ? -NAN : NAN;
        return 1;
    }
    int_digits = scan_digits(s, len, &i, work, &used, &malformed);
    if (malformed) return 0;
    if (i < len && s[i] == '.') {
        i++;
        if (i < len && s[i] == '_') return 0;
        frac_digits = scan_digits(s, len, &i, work, &used, &malformed);
        if (malformed) return 0;
    }
    if (int_digits + frac_digits == 0) return 0;
    if (i < len && (s[i] == 'e' || s[i] == 'E')) {
        int exp_negative = 0;
        size_t start;
        i++;
        if (i < len && (s[i] == '+' || s[i] == '-')) exp_negative = (s[i++] == '-');
        start = i;
        if (scan_digits(s, len, &i, NULL, NULL, &malformed) == 0 || malformed) return 0;
        for (; start < i; start++) {
            if (s[start] == '_') continue;
            if (exponent < 100000000L) exponent = exponent * 10 + (s[start] - '0');
        }
        if (exp_negative) exponent = -exponent;
    }
    if (i != len) return 0;
    exponent -= (long)(frac_digits < 100000000UL ? frac_digits : 100000000UL);
    sprintf(work + used, "e%ld", exponent);
    *value = strtod(work, NULL);
    if (negative) *value = -*value;
    return 1;
}

/* Parse s[0:len] into a growing array; on a bad item writes the message. */
static CobotParseStatus parse_span(const char *s, size_t len, const char *what, double **values,
                                   size_t *count, size_t *capacity, char *work,
                                   TextBuffer *message)
{
    size_t i = 0;
    while (i < len) {
        size_t sep = separator_at(s + i, len - i, 1), start;
        double value;
        if (sep > 0) { i += sep; continue; }
        start = i;
        while (i < len && separator_at(s + i, len - i, 1) == 0) i++;
        if (!parse_item(s + start, i - start, &value, work)) {
            text_append(message, "%s must be numbers separated by spaces or commas, got ", what);
            append_repr(message, s, len);
            return COBOT_PARSE_INVALID;
        }
        if (*count == *capacity) {
            size_t grown = *capacity ? 2 * *capacity : 8;
            double *bigger = (double *)realloc(*values, grown * sizeof(double));
            if (bigger == NULL) {
                text_append(message, "%s: out of memory while parsing", what);
                return COBOT_PARSE_NO_MEMORY;
            }
            *values = bigger;
            *capacity = grown;
        }
        (*values)[(*count)++] = value;
    }
    return COBOT_PARSE_OK;
}

static CobotParseStatus parse_numbers_span(const char *text, size_t len, const char *what,
                                           double **values, size_t *count, TextBuffer *message)
{
    size_t capacity = 0;
    CobotParseStatus status;
    char *work = (char *)malloc(len + 32);
    *values = NULL;
    *count = 0;
    if (work == NULL) {
        text_append(message, "%s: out of memory while parsing", what);
        return COBOT_PARSE_NO_MEMORY;
    }
    status = parse_span(text, len, what, values, count, &capacity, work, message);
    free(work);
    if (status != COBOT_PARSE_OK || *count == 0) {
        free(*values);
        *values = NULL;
        if (status != COBOT_PARSE_OK) *count = 0;
    }
    return status;
}

CobotParseStatus cobot_parse_numbers(const char *text, const char *what,
                                     double **values, size_t *count,
                                     char *message, size_t message_size)
{
    TextBuffer b;
    text_init(&b, message, message_size);
    return parse_numbers_span(text, strlen(text), what, values, count, &b);
}

/* -- points -------------------------------------------------------------------------- */

/* Is s[0:len] empty after Python's str.strip()? */
static int blank(const char *s, size_t len)
{
    size_t i = 0;
    while (i < len) {
        size_t sep = separator_at(s + i, len - i, 0);
        if (sep == 0) return 0;
        i += sep;
    }
    return 1;
}

static CobotParseStatus append_point(double **values, size_t *count, size_t *capacity,
                                     const double *point, size_t dimension)
{
    if (*count == *capacity) {
        size_t grown = *capacity ? 2 * *capacity : 8;
        double *bigger = (double *)realloc(*values, grown * (dimension ? dimension : 1) * sizeof(double));
        if (bigger == NULL) return COBOT_PARSE_NO_MEMORY;
        *values = bigger;
        *capacity = grown;
    }
    if (dimension > 0) memcpy(*values + *count * dimension, point, dimension * sizeof(double));
    (*count)++;
    return COBOT_PARSE_OK;
}

/* Report the points with the wrong number of coordinates, as Python does. */
static void bad_points_message(TextBuffer *b, const char *what, const size_t *sizes,
                               size_t points, size_t dimension)
{
    size_t k;
    int first = 1;
    text_append(b, "%s: point(s) [", what);
    for (k = 0; k < points; k++) {
        if (sizes[k] == dimension) continue;
        text_append(b, first ? "%lu" : ", %lu", (unsigned long)(k + 1));
        first = 0;
    }
    text_append(b, "] do not have %lu coordinates; expected 'x y; x y; ...' with %lu numbers "
                   "per point", (unsigned long)dimension, (unsigned long)dimension);
}

CobotParseStatus cobot_parse_points(const char *text, size_t dimension, const char *what,
                                    double **values, size_t *count,
                                    char *message, size_t message_size)
{
    TextBuffer b;
    size_t len = strlen(text), start = 0, capacity = 0, points = 0, size_capacity = 0;
    size_t *sizes = NULL;
    int bad = 0;
    CobotParseStatus status = COBOT_PARSE_OK;
    text_init(&b, message, message_size);
    *values = NULL;
    *count = 0;
    while (start <= len && status == COBOT_PARSE_OK) {
        const char *end = memchr(text + start, ';', len - start);
        size_t part = end ? (size_t)(end - (text + start)) : len - start;
        if (!blank(text + start, part)) {
            double *numbers;
            size_t found;
            status = parse_numbers_span(text + start, part, what, &numbers, &found, &b);
            if (status == COBOT_PARSE_OK && points == size_capacity) {
                size_t grown = size_capacity ? 2 * size_capacity : 8;
                size_t *bigger = (size_t *)realloc(sizes, grown * sizeof(size_t));
                if (bigger == NULL) status = COBOT_PARSE_NO_MEMORY;
                else { sizes = bigger; size_capacity = grown; }
            }
            if (status == COBOT_PARSE_OK) {
                sizes[points++] = found;
                if (found != dimension) bad = 1;
                else status = append_point(values, count, &capacity, numbers, dimension);
            }
            free(numbers);
            if (status == COBOT_PARSE_NO_MEMORY && b.used == 0)
                text_append(&b, "%s: out of memory while parsing", what);
        }
        start += part + 1;
    }
    if (status == COBOT_PARSE_OK && bad) {
        bad_points_message(&b, what, sizes, points, dimension);
        status = COBOT_PARSE_INVALID;
    }
    free(sizes);
    if (status != COBOT_PARSE_OK || *count == 0) {
        free(*values);
        *values = NULL;
        *count = 0;
    }
    return status;
}

/* -- Python-style number formatting -------------------------------------------------- */

/* The shortest decimal digits d1 d2 ... dp and exponent e with x = 0.d1d2...dp x 10^e
 * reading back as |x| (x finite, non-zero): the correctly rounded p-digit value for the
 * smallest p that round-trips, which is Python's repr digits. */
static int shortest_digits(double x, char *digits, int *decimal_point)
{
    int p;
    char text[64], number[64];
    for (p = 1; p <= 17; p++) {
        int k = 0, used = 0, exponent;
        char *e;
        snprintf(text, sizeof text, "%.*e", p - 1, fabs(x));
        e = strchr(text, 'e');
        if (e == NULL) return 0;
        for (k = 0; text + k < e; k++)
            if (is_digit(text[k])) digits[used++] = text[k];
        digits[used] = '\0';
        exponent = atoi(e + 1);
        snprintf(number, sizeof number, "%se%d", digits, exponent - (used - 1));
        if (strtod(number, NULL) == fabs(x) || p == 17) {
            *decimal_point = exponent + 1;
            return used;
        }
    }
    return 0;
}

int cobot_format_double(char *buffer, size_t size, double x)
{
    TextBuffer b;
    char digits[32];
    int count, point, k;
    text_init(&b, buffer, size);
    if (isnan(x)) text_append(&b, "nan");
    else if (isinf(x)) text_append(&b, x < 0 ? "-inf" : "inf");
    else if (x == 0.0) text_append(&b, signbit(x) ? "-0.0" : "0.0");
    else {
        count = shortest_digits(x, digits, &point);
        if (x < 0) text_append(&b, "-");
        if (point <= -4 || point > 16) {  /* d.ddde+XX */
            text_append(&b, "%c", digits[0]);
            if (count > 1) text_append(&b, ".%s", digits + 1);
            text_append(&b, "e%c%02d", point - 1 < 0 ? '-' : '+', abs(point - 1));
        } else if (point <= 0) {          /* 0.000ddd */
            text_append(&b, "0.");
            for (k = 0; k < -point; k++) text_append(&b, "0");
            text_append(&b, "%s", digits);
        } else if (point >= count) {      /* ddd000.0 */
            text_append(&b, "%s", digits);
            for (k = count; k < point; k++) text_append(&b, "0");
            text_append(&b, ".0");
        } else {                          /* ddd.ddd */
            text_append(&b, "%.*s.%s", point, digits, digits + point);
        }
    }
    return (int)b.used;
}

int cobot_format_double_list(char *buffer, size_t size, const double *x, size_t count)
{
    TextBuffer b;
    size_t k;
    char number[40];
    text_init(&b, buffer, size);
    text_append(&b, "[");
    for (k = 0; k < count; k++) {
        cobot_format_double(number, sizeof number, x[k]);
        text_append(&b, k ? ", %s" : "%s", number);
    }
    text_append(&b, "]");
    return (int)b.used;
}

int cobot_repr_string(char *buffer, size_t size, const char *text)
{
    TextBuffer b;
    text_init(&b, buffer, size);
    append_repr(&b, text, strlen(text));
    return (int)b.used;
}

void cobot_write_message(char *message, size_t size, const char *format, ...)
{
    va_list args;
    if (size == 0) return;
    va_start(args, format);
    vsnprintf(message, size, format, args);
    va_end(args);
}
