/* fmu_host.c - a small FMI 2.0 / 3.0 co-simulation host for the tests and the step benchmark.
 *
 *   fmu_host FMI LIBRARY RESOURCE_DIR TOKEN NW NO run N        one line of outputs per step
 *   fmu_host FMI LIBRARY RESOURCE_DIR TOKEN NW NO checks        refusals, state, sub-steps
 *   fmu_host FMI LIBRARY RESOURCE_DIR TOKEN NW NO bench N SKIP  microseconds per step
 *
 * FMI is 2 or 3; LIBRARY the FMU's binary; RESOURCE_DIR its unzipped resources folder; NW, NO
 * the wheels and observers (value references follow poro_model/fmu/variables.py). Forces vary
 * deterministically: F_i(n) = 5e4 + 2e4 sin(0.013 (n + 1)(i + 1)) + 1e4 cos(0.0071 n). A step is
 * set(forces) + doStep + get(rail, ballast, soil, free rail displacements). Links only libdl.
 * A variable-speed FMU: FMU_HOST_SPEED=MIN:MAX in the environment; the speed input then follows
 * c(n) = MIN + (MAX - MIN) (1 - cos(0.004 n)) / 2 (set with the forces), the outputs add
 * train_position, and "checks" checks the speed's refusals instead of the fixed parameter's.
 * FMU_HOST_PRELOAD=F: every wheel_preload_<i> is set to F [N] in initialization mode (run, bench).
 * A two-rail FMU: NW counts the contacts (the left wheels then the right wheels, as the value
 * references); FMU_HOST_FORCE_NAME=wheel_force_left_1 is the first force's name "checks" expects.
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

typedef unsigned int vr_t;
typedef struct {
    void *(*alloc)(size_t, size_t);
    void (*free)(void *);
} Mem;

/* FMI 2.0 and 3.0 entry points the host uses (signatures of the standards) */
typedef struct {
    void (*logger)(void *, const char *, int, const char *, const char *, ...);
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(void *, int);
    void *env;
} Callbacks2;

static int fmi, nw, no, n_errors_logged;
static char last_log[2048];
static void *lib, *inst;
static char token[256], resdir[4096], uri[4200];

static void logger2(void *env, const char *name, int status, const char *cat, const char *msg, ...)
{
    (void)env; (void)name; (void)cat;
    if (status >= 3) n_errors_logged++;
    snprintf(last_log, sizeof last_log, "%s", msg);
    fprintf(stderr, "LOG %d %s\n", status, msg);
}
static void logger3(void *env, int status, const char *cat, const char *msg)
{
    (void)env; (void)cat;
    if (status >= 3) n_errors_logged++;
    snprintf(last_log, sizeof last_log, "%s", msg);
    fprintf(stderr, "LOG %d %s\n", status, msg);
}

static void *sym(const char *name)
{
    void *p = dlsym(lib, name);
    if (!p) { fprintf(stderr, "missing symbol %s\n", name); exit(2); }
    return p;
}

static Callbacks2 cb2 = {logger2, calloc, free, NULL, NULL};

static int instantiate(void)
{
    if (fmi == 2) {
        void *(*f)(const char *, int, const char *, const char *, const Callbacks2 *, int, int) = sym("fmi2Instantiate");
        inst = f("host", 1, token, uri, &cb2, 0, 1);
    } else {
        void *(*f)(const char *, const char *, const char *, bool, bool, bool, bool, const uint32_t *, size_t, void *,
                   void (*)(void *, int, const char *, const char *), void *) = sym("fmi3InstantiateCoSimulation");
        inst = f("host", token, resdir, false, true, false, false, NULL, 0, NULL, logger3, NULL);
    }
    return inst != NULL;
}
static int init_begin(void)
{
    if (fmi == 2) {
        int (*s)(void *, int, double, double, int, double) = sym("fmi2SetupExperiment");
        int (*e)(void *) = sym("fmi2EnterInitializationMode");
        int r = s(inst, 0, 0.0, 0.0, 0, 0.0);
        return r ? r : e(inst);
    } else {
        int (*e)(void *, bool, double, double, bool, double) = sym("fmi3EnterInitializationMode");
        return e(inst, false, 0.0, 0.0, false, 0.0);
    }
}
static int init_end(void)
{
    int (*x)(void *) = sym(fmi == 2 ? "fmi2ExitInitializationMode" : "fmi3ExitInitializationMode");
    return x(inst);
}
static int get(const vr_t *vr, size_t n, double *v)
{
    if (fmi == 2) { int (*g)(void *, const vr_t *, size_t, double *) = sym("fmi2GetReal"); return g(inst, vr, n, v); }
    { int (*g)(void *, const uint32_t *, size_t, double *, size_t) = sym("fmi3GetFloat64"); return g(inst, vr, n, v, n); }
}
static int set(const vr_t *vr, size_t n, const double *v)
{
    if (fmi == 2) { int (*s)(void *, const vr_t *, size_t, const double *) = sym("fmi2SetReal"); return s(inst, vr, n, v); }
    { int (*s)(void *, const uint32_t *, size_t, const double *, size_t) = sym("fmi3SetFloat64"); return s(inst, vr, n, v, n); }
}
static int step(double t, double h)
{
    if (fmi == 2) { int (*d)(void *, double, double, int) = sym("fmi2DoStep"); return d(inst, t, h, 1); }
    {
        bool a, b, c;
        double last;
        int (*d)(void *, double, double, bool, bool *, bool *, bool *, double *) = sym("fmi3DoStep");
        return d(inst, t, h, true, &a, &b, &c, &last);
    }
}
static int call1(const char *name2, const char *name3)
{
    int (*f)(void *) = sym(fmi == 2 ? name2 : name3);
    return f(inst);
}
static void free_instance(void)
{
    void (*f)(void *) = sym(fmi == 2 ? "fmi2FreeInstance" : "fmi3FreeInstance");
    f(inst);
}
static int get_state(void **s)
{
    int (*f)(void *, void **) = sym(fmi == 2 ? "fmi2GetFMUstate" : "fmi3GetFMUState");
    return f(inst, s);
}
static int set_state(void *s)
{
    int (*f)(void *, void *) = sym(fmi == 2 ? "fmi2SetFMUstate" : "fmi3SetFMUState");
    return f(inst, s);
}
static int free_state(void **s)
{
    int (*f)(void *, void **) = sym(fmi == 2 ? "fmi2FreeFMUstate" : "fmi3FreeFMUState");
    return f(inst, s);
}
static int state_size(void *s, size_t *n)
{
    int (*f)(void *, void *, size_t *) = sym(fmi == 2 ? "fmi2SerializedFMUstateSize" : "fmi3SerializedFMUStateSize");
    return f(inst, s, n);
}
static int serialize(void *s, unsigned char *b, size_t n)
{
    int (*f)(void *, void *, unsigned char *, size_t) = sym(fmi == 2 ? "fmi2SerializeFMUstate" : "fmi3SerializeFMUState");
    return f(inst, s, b, n);
}
static int deserialize(const unsigned char *b, size_t n, void **s)
{
    int (*f)(void *, const unsigned char *, size_t, void **) =
        sym(fmi == 2 ? "fmi2DeSerializeFMUstate" : "fmi3DeserializeFMUState");
    return f(inst, b, n, s);
}

/* value references */
static vr_t vr_force(int i) { return (vr_t)(1 + nw + 2 * no + i); }
static int vs_flag(void);
static int n_out(void) { return 3 * nw + no + vs_flag(); }
static void out_vrs(vr_t *vr)
{
    for (int k = 0; k < 3 * nw + no; k++) vr[k] = (vr_t)(1 + 2 * nw + 2 * no + k); /* rail, ballast, soil, free */
    if (vs_flag()) vr[3 * nw + no] = (vr_t)(1 + 5 * nw + 3 * no + nw * nw);  /* train_position */
}
static void forces(long n, double *F)
{
    for (int i = 0; i < nw; i++) F[i] = 5e4 + 2e4 * sin(0.013 * (n + 1) * (i + 1)) + 1e4 * cos(0.0071 * n);
}

static double dt;
static int vs;               /* variable-speed FMU: speed is an input in [c_lo, c_hi] */
static double c_lo, c_hi;
static double speed_at(long n) { return c_lo + (c_hi - c_lo) * 0.5 * (1.0 - cos(0.004 * n)); }
static vr_t vr_position(void) { return (vr_t)(1 + 5 * nw + 3 * no + nw * nw); }
static int one_step(long n, double *y)
{
    vr_t fv[64], ov[256];
    double F[64];
    int r;
    for (int i = 0; i < nw; i++) fv[i] = vr_force(i);
    out_vrs(ov);
    forces(n, F);
    if (vs) {
        vr_t sv = 0;
        double c = speed_at(n);
        if ((r = set(&sv, 1, &c))) return r;
    }
    if ((r = set(fv, (size_t)nw, F))) return r;
    if ((r = step(n * dt, dt))) return r;
    return get(ov, (size_t)n_out(), y);
}

static int fails;
static void check(int cond, const char *what)
{
    printf("%s %s\n", cond ? "ok" : "FAIL", what);
    if (!cond) fails++;
}
static int logged(const char *needle, int before)
{
    return n_errors_logged > before && strstr(last_log, needle) != NULL;
}

static int run_checks(void)
{
    double y[256], a[50][256], b[256], v, F[64];
    vr_t fv = vr_force(0), speed_vr = 0, ov[256];
    int e;
    void *s = NULL, *s2 = NULL;
    size_t n_state;
    unsigned char *buf;
    out_vrs(ov);
    check(instantiate(), "instantiate");
    e = n_errors_logged;
    check(step(0.0, dt) == 3 && logged("doStep", e), "doStep before initialization -> Error, logged");
    check(init_begin() == 0, "enter initialization");
    get(&speed_vr, 1, &v);
    if (vs) {
        double bad = c_hi * 1.01, nan_c = NAN, before, after;
        e = n_errors_logged;
        check(set(&speed_vr, 1, &bad) == 3 && logged("speed range", e), "speed above the range -> Error naming the range");
        bad = c_lo * 0.99 - 1e-3;
        e = n_errors_logged;
        check(set(&speed_vr, 1, &bad) == 3 && logged("speed", e), "speed below the range -> Error, logged");
        get(&speed_vr, 1, &before);
        e = n_errors_logged;
        check(set(&speed_vr, 1, &nan_c) == 3 && logged("speed", e), "NaN speed -> Error, logged");
        get(&speed_vr, 1, &after);
        check(memcmp(&before, &after, sizeof before) == 0, "refused speed: the input is untouched");
    } else {
        double bad = v + 1.0;
        set(&speed_vr, 1, &bad);
        e = n_errors_logged;
        check(init_end() == 3 && n_errors_logged > e, "speed != build value -> exitInitializationMode Error, logged");
        set(&speed_vr, 1, &v);
    }
    check(init_end() == 0, "exitInitializationMode with the build values");
    for (long n = 0; n < 10; n++) one_step(n, y);
    {
        double nan_f = NAN, before, after;
        get(&fv, 1, &before);
        e = n_errors_logged;
        const char *force_name = getenv("FMU_HOST_FORCE_NAME") ? getenv("FMU_HOST_FORCE_NAME") : "wheel_force_1";
        check(set(&fv, 1, &nan_f) == 3 && logged(force_name, e), "NaN force -> Error naming the variable");
        get(&fv, 1, &after);
        check(memcmp(&before, &after, sizeof before) == 0, "NaN force: the input is untouched");
        double huge = 1e300;
        e = n_errors_logged;
        check(set(&fv, 1, &huge) == 3 && logged("exceeds", e), "1e300 N force -> Error, logged");
        get(&fv, 1, &after);
        check(memcmp(&before, &after, sizeof before) == 0, "1e300 N force: the input is untouched");
        e = n_errors_logged;
        if (vs) {
            double c = 0.5 * (c_lo + c_hi), bad = c_hi * 2.0 + 1.0, pos[2];
            vr_t pv = vr_position();
            check(set(&speed_vr, 1, &c) == 0, "speed input set in step mode");
            check(set(&speed_vr, 1, &bad) == 3 && logged("speed range", e), "speed out of range in step mode -> Error");
            void *s0 = NULL;
            get(&pv, 1, pos);
            get_state(&s0);
            one_step(10, y);
            get(&pv, 1, pos + 1);
            check(fabs(pos[1] - pos[0] - speed_at(10) * dt) <= 1e-12 * fabs(pos[1]), "train_position += speed dt");
            check(set_state(s0) == 0, "setFMUstate back (speed history included)");
            free_state(&s0);
        } else {
            check(set(&speed_vr, 1, &v) == 3 && logged("speed", e), "setting a fixed parameter after init -> Error");
        }
        e = n_errors_logged;
        check(set(ov, 1, &v) == 3 && logged("output", e), "setting an output -> Error");
    }
    e = n_errors_logged;
    check(step(10 * dt, 1.5 * dt) == 3 && logged("step size", e), "step 1.5 dt -> Error, logged");
    e = n_errors_logged;
    check(step(7 * dt, dt) == 3 && logged("communication point", e), "wrong communication point -> Error, logged");
    /* sub-steps: one step of 2 dt = two steps of dt with the forces held */
    forces(10, F);
    {
        vr_t fvs[64];
        for (int i = 0; i < nw; i++) fvs[i] = vr_force(i);
        set(fvs, (size_t)nw, F);
    }
    check(get_state(&s) == 0, "getFMUstate");
    check(step(10 * dt, 2 * dt) == 0, "step 2 dt accepted");
    get(ov, (size_t)n_out(), b);
    check(set_state(s) == 0, "setFMUstate");
    step(10 * dt, dt);
    step(11 * dt, dt);
    get(ov, (size_t)n_out(), y);
    check(memcmp(b, y, sizeof(double) * n_out()) == 0, "2 dt sub-stepped == two steps of dt (bitwise)");
    /* state round trips, bitwise */
    check(get_state(&s) == 0, "getFMUstate into the same state");
    for (long n = 0; n < 50; n++) one_step(12 + n, a[n]);
    check(set_state(s) == 0, "setFMUstate back");
    {
        int same = 1;
        for (long n = 0; n < 50; n++) { one_step(12 + n, y); same &= memcmp(y, a[n], sizeof(double) * n_out()) == 0; }
        check(same, "get/set FMU state: 50 steps repeat bitwise");
    }
    check(state_size(s, &n_state) == 0 && n_state > 0, "serialized size");
    buf = (unsigned char *)malloc(n_state);
    check(serialize(s, buf, n_state) == 0, "serialize");
    check(deserialize(buf, n_state, &s2) == 0 && set_state(s2) == 0, "deserialize and set");
    {
        int same = 1;
        for (long n = 0; n < 50; n++) { one_step(12 + n, y); same &= memcmp(y, a[n], sizeof(double) * n_out()) == 0; }
        check(same, "serialized FMU state: 50 steps repeat bitwise");
    }
    buf[0] ^= 0xff;
    e = n_errors_logged;
    check(deserialize(buf, n_state, &s2) == 3 && n_errors_logged > e, "a corrupt serialized state -> Error");
    check(deserialize(buf, n_state / 2, &s2) == 3, "a truncated serialized state -> Error");
    free(buf);
    free_state(&s);
    free_state(&s2);
    check(call1("fmi2Terminate", "fmi3Terminate") == 0, "terminate");
    e = n_errors_logged;
    check(step(62 * dt, dt) == 3 && logged("doStep", e), "doStep after terminate -> Error, logged");
    check(call1("fmi2Reset", "fmi3Reset") == 0 && init_begin() == 0 && init_end() == 0, "reset and initialize again");
    check(one_step(0, y) == 0, "step after reset");
    free_instance();
    printf("%d failure(s)\n", fails);
    return fails ? 1 : 0;
}

static int vs_flag(void) { return vs; }

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

int main(int argc, char **argv)
{
    const char *mode;
    double y[256];
    vr_t dvr = 0;
    if (argc < 8) {
        fprintf(stderr, "usage: fmu_host FMI LIBRARY RESOURCE_DIR TOKEN NW NO run N | checks | bench N SKIP\n");
        return 2;
    }
    fmi = atoi(argv[1]);
    lib = dlopen(argv[2], RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "dlopen: %s\n", dlerror()); return 2; }
    snprintf(resdir, sizeof resdir, "%s", argv[3]);
    snprintf(uri, sizeof uri, "file://%s", argv[3]);
    snprintf(token, sizeof token, "%s", argv[4]);
    nw = atoi(argv[5]);
    no = atoi(argv[6]);
    mode = argv[7];
    if (nw < 1 || nw > 16 || no < 0 || no > 16) { fprintf(stderr, "NW, NO out of range\n"); return 2; }
    /* dt: the FMU's step, from the environment of the test (argv[8] or 1e-3) */
    dt = getenv("FMU_HOST_DT") ? atof(getenv("FMU_HOST_DT")) : 1e-3;
    if (getenv("FMU_HOST_SPEED") && sscanf(getenv("FMU_HOST_SPEED"), "%lf:%lf", &c_lo, &c_hi) == 2) vs = 1;
    (void)dvr;
    if (strcmp(mode, "checks") == 0) return run_checks();
    if (!instantiate() || init_begin()) { fprintf(stderr, "initialization failed\n"); return 1; }
    if (getenv("FMU_HOST_PRELOAD")) {   /* wheel_preload_<i>: the value references after train_position */
        double pre[16];
        vr_t pvr[16];
        for (int i = 0; i < nw; i++) { pvr[i] = vr_position() + 1 + (vr_t)i; pre[i] = atof(getenv("FMU_HOST_PRELOAD")); }
        if (set(pvr, (size_t)nw, pre)) { fprintf(stderr, "setting wheel_preload failed\n"); return 1; }
    }
    if (init_end()) { fprintf(stderr, "initialization failed\n"); return 1; }
    if (strcmp(mode, "run") == 0 && argc >= 9) {
        long N = atol(argv[8]);
        for (long n = 0; n < N; n++) {
            if (one_step(n, y)) { fprintf(stderr, "step %ld failed\n", n); return 1; }
            for (int k = 0; k < n_out(); k++) printf(k ? " %.17g" : "%.17g", y[k]);
            printf("\n");
        }
    } else if (strcmp(mode, "bench") == 0 && argc >= 10) {
        long N = atol(argv[8]), skip = atol(argv[9]);
        double t0;
        for (long n = 0; n < skip; n++) one_step(n, y);
        t0 = now();
        for (long n = skip; n < skip + N; n++) one_step(n, y);
        printf("us_per_step %.4f\n", (now() - t0) / N * 1e6);
    } else {
        fprintf(stderr, "unknown mode %s\n", mode);
        return 2;
    }
    call1("fmi2Terminate", "fmi3Terminate");
    free_instance();
    return 0;
}
