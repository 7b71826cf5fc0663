/* trivial_fmu.c - the floor of the step benchmark (benchmarks/fmu_step.py): an FMI 2.0
 * co-simulation binary with the track-ground FMU's variables (one array of doubles, the same
 * value references) and an empty doStep. Only the functions the benchmark host calls. */
#include <stdlib.h>
#include <string.h>

#define EXPORT __attribute__((visibility("default")))
typedef struct { double v[1024]; } Trivial;

EXPORT void *fmi2Instantiate(const char *n, int t, const char *g, const char *r, const void *cb, int vis, int log)
{
    (void)n; (void)t; (void)g; (void)r; (void)cb; (void)vis; (void)log;
    return calloc(1, sizeof(Trivial));
}
EXPORT void fmi2FreeInstance(void *c) { free(c); }
EXPORT int fmi2SetupExperiment(void *c, int a, double b, double d, int e, double f)
{
    (void)c; (void)a; (void)b; (void)d; (void)e; (void)f;
    return 0;
}
EXPORT int fmi2EnterInitializationMode(void *c) { (void)c; return 0; }
EXPORT int fmi2ExitInitializationMode(void *c) { (void)c; return 0; }
EXPORT int fmi2Terminate(void *c) { (void)c; return 0; }
EXPORT int fmi2DoStep(void *c, double t, double h, int x) { (void)c; (void)t; (void)h; (void)x; return 0; }
EXPORT int fmi2GetReal(void *c, const unsigned *vr, size_t n, double *v)
{
    for (size_t k = 0; k < n; k++) {
        if (vr[k] >= 1024) return 3;
        v[k] = ((Trivial *)c)->v[vr[k]];
    }
    return 0;
}
EXPORT int fmi2SetReal(void *c, const unsigned *vr, size_t n, const double *v)
{
    for (size_t k = 0; k < n; k++) {
        if (vr[k] >= 1024) return 3;
        ((Trivial *)c)->v[vr[k]] = v[k];
    }
    return 0;
}
