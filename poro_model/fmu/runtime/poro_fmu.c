/* poro_fmu.c - native run time of the track-ground co-simulation FMU (FMI 2.0 and FMI 3.0).
 *
 * Plain C99, libc and libm only. The same algorithm as the Python runtime (slave_template.py):
 * overlap-add of precomputed zero-order-hold step responses read from resources/kernels.bin
 * (format v2; the layout is documented in kernels.py, the Python reader of the same file).
 *
 *   rail / ballast: a force F_i held during step n adds F_i K[l][j][i] to the displacement of
 *       wheel j at the end of step n + l, for lags l < n_track (the kernels are zero beyond).
 *   soil: a wheel at xi = x_observer - x_wheel(t_mid) adds F_i S_j(xi, l) to observer j at the end
 *       of step n + l; S is interpolated linearly in xi (rows k, k + 1 of the stored grid, padded
 *       with a zero row on each side a tiny margin beyond the grid, exactly as the Python runtime)
 *       and each row is stored only on the lags where it is non-zero.
 * Rail and ballast are split at a block length B: the head (lags < B) is added at every step, the
 * tail (lags >= B) once per block of B steps by one FFT convolution of the block's forces with the
 * tail's precomputed spectra (its first entries are for the step after the block, so every output
 * is exact up to round-off); kernels of <= 128 lags are applied directly.
 * Outputs at the end of a step are the accumulators' current entries; rail_free_displacement is
 * the next entry before the next forces are added; rail_compliance = K[0].
 * The accumulators are sliding buffers of 2 W rows (W = n_mem + 1): contiguous adds; every W
 * steps the upper half is moved down. Nothing is allocated after instantiation.
 *
 * Variables (value reference = position in poro_model/fmu/variables.py's table, all Real /
 * Float64): speed, wheel_position[nw], observer_x[no], observer_y[no], wheel_force[nw],
 * rail_displacement[nw], ballast_displacement[nw], soil_displacement[no],
 * rail_free_displacement[nw], rail_compliance[nw*nw]; FMI 3.0 adds time (the independent
 * variable) after them. Two rails (header size 72, rails = 2; the format's two-rail extension):
 * nw counts the contacts, the left wheels then the right wheels (contact_side 0 ... 0 1 ... 1,
 * as many of each): the same groups over the contacts, named <group>_left_<i> / _right_<i> and
 * rail_compliance_<side><i>_<side><k>; a contact's soil rows are those of its side's kernel set.
 * Variable speed (format v3) on two rails (header size 112, rails = 2): the same contacts; a pair's
 * track rows are set 0 (same rail) or set 1 (across the rails), nq = 4 rows (rail, rail across,
 * ballast, ballast across) evaluated per distinct distance, each pair taking its set's.
 *
 * Refusals (wrong call order, a step that is not an integer multiple of dt, a non-finite input,
 * a parameter different from the build value, an unknown value reference) return fmi2Error /
 * fmi3Error with a logged reason naming the variable and value; the instance stays usable.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "poro_fmi.h"

#define KERNEL_FILE_NAME "kernels.bin"
#define TOKEN_FILE_NAME "token.txt"   /* the GUID / instantiation token of the modelDescription */
#define KERNEL_MAGIC "POROKRN"
#define KERNEL_FORMAT_VERSION 2u
#define HEADER_SIZE 64u
#define HEADER_SIZE_RAILS 72u /* the two-rail extension: rails, reserved */
#define MAX_COUNT (1u << 28)
#define VS_FORMAT_VERSION 3u
#define VS_HEADER_SIZE 104u
#define VS_HEADER_SIZE_RAILS 112u /* v3's two-rail extension: rails (= 2), reserved */
#define MAX_FORCE 1e9 /* [N] largest |wheel force| accepted (a wheel load is ~1e5 N), as the Python runtime */
#define STATE_MAGIC 0x504f524fu /* "PORO" */
#define STATE_VERSION 2u
#define M_PI_ 3.14159265358979323846

static const double SPEED_RTOL = 1e-9;    /* speed vs the build value */
static const double POSITION_RTOL = 1e-9; /* relative to max(1 m, |build value|) */
static const double STEP_RTOL = 1e-9;     /* communication step vs an integer multiple of dt */
static const double TIME_RTOL = 1e-3;     /* communication point vs the expected one, in dt */

typedef enum { MODE_INSTANTIATED, MODE_INIT, MODE_STEP, MODE_TERMINATED } Mode;

/* ----------------------------------------------------------------------------- kernels */
typedef struct {
    int nw, no, n_mem, n_track, n_xi;
    int rails;                        /* 1, or 2: contacts are the left wheels then the right wheels */
    int *side;                        /* [nw] kernel set of each contact (its rail side) */
    double dt, speed;
    double *wheel0, *obs_x0, *obs_y0; /* build values */
    double *xp;                       /* padded xi grid, n_xi + 2 points */
    double *track;                    /* track[i][l][q]: q < nw rail at wheel q, else ballast; l < n_track */
    int block, n_head;                /* B, and the lags applied at every step (min(B, n_track)) */
    int fft_len;                      /* L (power of 2 >= n_track - 1), 0: no tail */
    double *tail_spec;                /* [q][i][L] complex (re, im): FFT of track lags B.. */
    double *twiddle;                  /* [L/2] complex: exp(-2 pi i k / L) */
    int *bitrev;                      /* [L] */
    double *compliance;               /* [i][k] = rail[0][i][k] */
    float *soil;                      /* packed soil rows */
    int *row_start, *row_count;       /* [j][k] */
    size_t *row_offset;               /* [j][k] index into soil */
    /* format v3 (variable speed; vs = 1): the fixed-frame Green's function, see kernels.py */
    int vs, P, n_c, n_xs, nu;
    int nq;                           /* track rows: 2 (rail, ballast), two rails 4 (rail, rail across,
                                         ballast, ballast across) */
    double speed_min, speed_max, xi_step, soil_xi_step;
    double *res_speed;                /* [n_c] */
    double *window;                   /* [n_mem] */
    double *res[4];                   /* residual rail, ballast, precursor rail, ballast: [n_c][nw][nw] */
    int *track_lo, *track_count;      /* [n_track] */
    size_t *track_off;                /* [n_track] start of lag l in each (quantity, term) row */
    size_t n_band;                    /* values per (quantity, term) row */
    float *trk;                       /* [q][p][n_band] as stored, q < nq (freed once trk6 is made) */
    float *trk6;                      /* lag l: (count + 6) nodes (3 zero nodes each side) x [q][p] */
    size_t *off6;                     /* [n_track] start of lag l in trk6 */
    int *order6;                      /* [n_track] series terms of lag l that are not all zero */
    double *dist;                     /* [nu] distinct wheel distances d = x_j - x_i (rounded to 1e-9 m) */
    int *pair;                        /* [j][i] index into dist */
    int *pset;                        /* [j][i] track row set: 0 same rail, 1 across (two rails) */
} Kernels;

/* ----------------------------------------------------------------------------- instance */
typedef struct {
    /* everything an FMU state holds: plain data, copied bitwise */
    uint32_t magic, version;
    int32_t mode, params_ok, have_t0;
    int32_t p;     /* buffer row of the current step */
    int32_t b;     /* steps of the current block done */
    int64_t n;     /* steps done (variable speed: including the preload's history) */
    int64_t n_pre; /* of them, steps taken before the start (the preload's history) */
    double t0;     /* time of the first step */
    double time;   /* current time (FMI 3.0 'time') */
    double pos;    /* train position at the end of the last step [m] */
} Scalars;

typedef struct {
    int fmi;                 /* 2 or 3 */
    char *name;
    int logging_on;
    fmi2CallbackFunctions cb2; /* FMI 2.0 callbacks (copied) */
    fmi3InstanceEnvironment env3;
    fmi3LogMessageCallback log3;
    Kernels K;
    int W, n_vars;
    /* value reference offsets of the groups */
    int off_wheel, off_ox, off_oy, off_force, off_rail, off_ballast, off_soil, off_free, off_comp;
    /* state: one block of memory, [Scalars][values][track acc][soil acc] */
    size_t state_bytes;
    unsigned char *state;
    Scalars *s;
    double *values;   /* speed, wheel_position, observer_x, observer_y, forces, rail, ballast, soil, free,
                         then the preloads */
    double *acc;      /* track accumulator [2W][2 nw] */
    double *blockF;   /* forces of the current block [B][nw] */
    double *fwork;    /* FFT scratch: [nw][L] force spectra, [L] one output (not state) */
    double *sacc;     /* soil accumulator [no][2W] */
    double *xi_base;  /* [j][i] = observer_x_j - wheel_position_i, set at initialization */
    int off_pos;      /* train_position */
    int off_pre;      /* wheel_preload (value references; the values sit at values[off_comp + i]) */
    /* variable speed: pulse history (state) [n_mem] rows: forces [nw], mid-step position, speed */
    double *histF, *histX, *histc;
    /* the next step's prediction at speed pred_c after pred_n steps (not state; a cache) */
    int pred_valid;
    int64_t pred_n;
    double pred_c;
    double *pred;     /* free rail [nw], free ballast [nw], C rail [nw nw], C ballast [nw nw] */
    double *gwork;    /* [nq nu] */
} Instance;

/* ----------------------------------------------------------------------------- logging */
static void logf_(Instance *c, int error, const char *fmt, ...)
{
    char msg[1024];
    va_list ap;
    if (!error && !c->logging_on) return;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    for (char *q = msg; *q; q++)
        if (*q == '%') *q = '#'; /* the FMI 2.0 message is a format string */
    if (c->fmi == 2 && c->cb2.logger)
        c->cb2.logger(c->cb2.componentEnvironment, c->name, error ? fmi2Error : fmi2OK,
                      error ? "logStatusError" : "logAll", msg);
    else if (c->fmi == 3 && c->log3)
        c->log3(c->env3, error ? fmi3Error : fmi3OK, error ? "logStatusError" : "logAll", msg);
    else if (error)
        fprintf(stderr, "[%s] error: %s\n", c->name, msg);
}

/* The FMI status code of a result: 0 OK, 3 Error (the same numbers in FMI 2.0 and 3.0). */
enum { ST_OK = 0, ST_ERROR = 3 };

static void *mem_alloc(Instance *c, size_t n)
{
    void *p;
    if (c && c->fmi == 2 && c->cb2.allocateMemory) p = c->cb2.allocateMemory(n, 1);
    else p = calloc(n, 1);
    if (p) memset(p, 0, n);
    return p;
}

static void mem_free(Instance *c, void *p)
{
    if (!p) return;
    if (c && c->fmi == 2 && c->cb2.freeMemory) c->cb2.freeMemory(p);
    else free(p);
}

/* ----------------------------------------------------------------------------- kernel file */
static uint32_t rd_u32(const unsigned char *b) { return b[0] | b[1] << 8 | b[2] << 16 | (uint32_t)b[3] << 24; }
static double rd_f64(const unsigned char *b)
{
    uint64_t u = 0;
    double d;
    for (int i = 7; i >= 0; i--) u = u << 8 | b[i];
    memcpy(&d, &u, sizeof d);
    return d;
}

/* float32 value v of n_f stored as 4 byte planes at b */
static float plane_float(const unsigned char *b, size_t n_f, size_t v)
{
    uint32_t u = (uint32_t)b[v] | (uint32_t)b[n_f + v] << 8 | (uint32_t)b[2 * n_f + v] << 16
                 | (uint32_t)b[3 * n_f + v] << 24;
    float f;
    memcpy(&f, &u, sizeof f);
    return f;
}

/* Format v3 (variable speed) from the file's bytes; on failure log the reason and return 0. */
static int load_vs_kernels(Instance *c, const unsigned char *buf, size_t size, const char *path)
{
    Kernels *K = &c->K;
    const unsigned char *b;
    uint32_t nw, no, n_mem, n_track, P, n_c, n_xs, n_band, n_soil, hsize, S = 1;
    size_t nr, n_f, expect, total = 0, nn, nq;
    hsize = size >= VS_HEADER_SIZE ? rd_u32(buf + 12) : 0;
    if (size < VS_HEADER_SIZE || (hsize != VS_HEADER_SIZE && hsize != VS_HEADER_SIZE_RAILS) || rd_u32(buf + 52) != 0
        || size < hsize) {
        logf_(c, 1, "kernel file %s: a format v3 file needs the %u-byte header (%u with the two-rail extension)",
              path, VS_HEADER_SIZE, VS_HEADER_SIZE_RAILS);
        return 0;
    }
    if (hsize == VS_HEADER_SIZE_RAILS) {
        S = rd_u32(buf + VS_HEADER_SIZE);
        if (S != 2 || rd_u32(buf + VS_HEADER_SIZE + 4) != 0) {
            logf_(c, 1, "kernel file %s: rails = %u must be 2 in the two-rail header (reserved field 0)", path, S);
            return 0;
        }
    }
    nw = rd_u32(buf + 16); no = rd_u32(buf + 20); n_mem = rd_u32(buf + 24); n_track = rd_u32(buf + 28);
    P = rd_u32(buf + 32); n_c = rd_u32(buf + 36); n_xs = rd_u32(buf + 40); n_band = rd_u32(buf + 44);
    n_soil = rd_u32(buf + 48);
    if (nw < 1 || nw > 4096 || no > 4096 || n_mem < 1 || n_mem > MAX_COUNT || n_track < 1 || n_track > n_mem
        || P < 1 || P > 3 || n_c < 2 || n_c > 4096 || n_xs < 2 || n_xs > MAX_COUNT || n_band > MAX_COUNT
        || n_soil > MAX_COUNT) {
        logf_(c, 1, "kernel file %s: header sizes out of range", path);
        return 0;
    }
    nn = (size_t)nw * nw;
    nq = 2 * (size_t)S;
    nr = (size_t)S * no * P * n_xs;
    n_f = nq * P * n_band + n_soil;
    expect = hsize + 8 * ((size_t)nw + 2 * (size_t)no + n_c + n_mem + 4 * (size_t)n_c * nn)
             + 4 * ((S == 2 ? (size_t)nw : 0) + 2 * (size_t)n_track + 2 * nr) + 4 * n_f;
    if (size != expect) {
        logf_(c, 1, "kernel file %s: size %lu bytes does not match its header (%lu bytes)", path,
              (unsigned long)size, (unsigned long)expect);
        return 0;
    }
    K->vs = 1; K->rails = (int)S; K->nq = (int)nq;
    K->nw = (int)nw; K->no = (int)no; K->n_mem = (int)n_mem; K->n_track = (int)n_track; K->P = (int)P;
    K->n_c = (int)n_c; K->n_xs = (int)n_xs; K->n_band = n_band; K->n_xi = 2;
    K->dt = rd_f64(buf + 56); K->speed_min = rd_f64(buf + 64); K->speed_max = rd_f64(buf + 72);
    K->xi_step = rd_f64(buf + 80); K->soil_xi_step = rd_f64(buf + 88);
    K->speed = K->speed_min;
    if (!(isfinite(K->dt) && K->dt > 0.0 && isfinite(K->speed_min) && K->speed_min >= 0.0 && isfinite(K->speed_max)
          && K->speed_max > K->speed_min && isfinite(K->xi_step) && K->xi_step > 0.0 && isfinite(K->soil_xi_step)
          && K->soil_xi_step > 0.0)) {
        logf_(c, 1, "kernel file %s: dt, speed range or xi steps out of range", path);
        return 0;
    }
    K->wheel0 = (double *)mem_alloc(c, sizeof(double) * nw);
    K->obs_x0 = (double *)mem_alloc(c, sizeof(double) * (no + 1));
    K->obs_y0 = (double *)mem_alloc(c, sizeof(double) * (no + 1));
    K->res_speed = (double *)mem_alloc(c, sizeof(double) * n_c);
    K->window = (double *)mem_alloc(c, sizeof(double) * n_mem);
    for (int k = 0; k < 4; k++) K->res[k] = (double *)mem_alloc(c, sizeof(double) * n_c * nn);
    K->track_lo = (int *)mem_alloc(c, sizeof(int) * n_track);
    K->track_count = (int *)mem_alloc(c, sizeof(int) * n_track);
    K->track_off = (size_t *)mem_alloc(c, sizeof(size_t) * n_track);
    K->trk = (float *)mem_alloc(c, sizeof(float) * (nq * P * n_band + 1));
    K->soil = (float *)mem_alloc(c, sizeof(float) * (n_soil + 1));
    K->row_start = (int *)mem_alloc(c, sizeof(int) * (nr + 1));
    K->row_count = (int *)mem_alloc(c, sizeof(int) * (nr + 1));
    K->row_offset = (size_t *)mem_alloc(c, sizeof(size_t) * (nr + 1));
    K->side = (int *)mem_alloc(c, sizeof(int) * nw);
    K->off6 = (size_t *)mem_alloc(c, sizeof(size_t) * n_track);
    K->order6 = (int *)mem_alloc(c, sizeof(int) * n_track);
    K->trk6 = (float *)mem_alloc(c, sizeof(float) * nq * P * (n_band + 6 * (size_t)n_track));
    if (!K->off6 || !K->trk6 || !K->order6) { logf_(c, 1, "kernel file %s: out of memory", path); return 0; }
    K->dist = (double *)mem_alloc(c, sizeof(double) * nn);
    K->pair = (int *)mem_alloc(c, sizeof(int) * nn);
    K->pset = (int *)mem_alloc(c, sizeof(int) * nn);
    K->compliance = (double *)mem_alloc(c, sizeof(double) * nn);
    if (!K->wheel0 || !K->obs_x0 || !K->obs_y0 || !K->res_speed || !K->window || !K->res[0] || !K->res[1]
        || !K->res[2] || !K->res[3] || !K->track_lo || !K->track_count || !K->track_off || !K->trk || !K->soil
        || !K->row_start || !K->row_count || !K->row_offset || !K->side || !K->dist || !K->pair || !K->pset || !K->compliance) {
        logf_(c, 1, "kernel file %s: out of memory", path);
        return 0;
    }
    b = buf + hsize;
    for (size_t i = 0; i < nw; i++, b += 8) K->wheel0[i] = rd_f64(b);
    for (size_t j = 0; j < no; j++, b += 8) K->obs_x0[j] = rd_f64(b);
    for (size_t j = 0; j < no; j++, b += 8) K->obs_y0[j] = rd_f64(b);
    for (size_t k = 0; k < n_c; k++, b += 8) K->res_speed[k] = rd_f64(b);
    for (size_t l = 0; l < n_mem; l++, b += 8) K->window[l] = rd_f64(b);
    for (int k = 0; k < 4; k++)
        for (size_t m = 0; m < n_c * nn; m++, b += 8) K->res[k][m] = rd_f64(b);
    for (size_t k = 0; k + 1 < n_c; k++)
        if (!(K->res_speed[k + 1] > K->res_speed[k])) {
            logf_(c, 1, "kernel file %s: residual_speed must be increasing", path);
            return 0;
        }
    for (size_t i = 0; i < nw; i++) K->side[i] = 0;
    if (S == 2)   /* contact_side: the left wheels then as many right wheels (the variable layout) */
        for (size_t i = 0; i < nw; i++, b += 4) {
            K->side[i] = (int)rd_u32(b);
            if (nw % 2 || K->side[i] != (i >= nw / 2)) {
                logf_(c, 1, "kernel file %s: contact_side must be the left wheels then as many right wheels "
                      "(0 ... 0 1 ... 1)", path);
                return 0;
            }
        }
    for (size_t l = 0; l < n_track; l++, b += 4) K->track_lo[l] = (int)rd_u32(b);
    for (size_t l = 0; l < n_track; l++, b += 4) {
        K->track_count[l] = (int)rd_u32(b);
        if (K->track_count[l] < 0 || total + (size_t)K->track_count[l] > n_band) {
            logf_(c, 1, "kernel file %s: track lag ranges out of range", path);
            return 0;
        }
        K->track_off[l] = total;
        total += (size_t)K->track_count[l];
    }
    if (total != n_band) { logf_(c, 1, "kernel file %s: track lag ranges do not hold n_band values", path); return 0; }
    for (size_t r = 0; r < nr; r++, b += 4) K->row_start[r] = (int)rd_u32(b);
    total = 0;
    for (size_t r = 0; r < nr; r++, b += 4) {
        K->row_count[r] = (int)rd_u32(b);
        if (K->row_start[r] < 0 || K->row_count[r] < 0 || K->row_start[r] + K->row_count[r] > (int)n_mem
            || total + (size_t)K->row_count[r] > n_soil) {
            logf_(c, 1, "kernel file %s: soil row %lu out of range", path, (unsigned long)r);
            return 0;
        }
        K->row_offset[r] = total;
        total += (size_t)K->row_count[r];
    }
    if (total != n_soil) { logf_(c, 1, "kernel file %s: soil rows do not hold n_soil values", path); return 0; }
    for (size_t v = 0; v < n_f; v++) {
        float f = plane_float(b, n_f, v);
        if (!isfinite(f)) { logf_(c, 1, "kernel file %s: non-finite kernel value", path); return 0; }
        if (v < nq * P * n_band) K->trk[v] = f;
        else K->soil[v - nq * P * n_band] = f;
    }
    /* the stepping's layout: each lag's nodes padded with 3 zero nodes on each side (a stencil
     * that touches the stored nodes lies inside), the nq P values of a node side by side */
    total = 0;
    for (size_t l = 0; l < n_track; l++) {
        const size_t m6 = nq * (size_t)P;
        K->off6[l] = total;
        K->order6[l] = 1;
        for (int q = 0; q < (int)nq; q++)
            for (size_t p = 0; p < P; p++)
                for (int k = 0; k < K->track_count[l]; k++) {
                    const float v = K->trk[((size_t)q * P + p) * n_band + K->track_off[l] + k];
                    K->trk6[total + (size_t)(k + 3) * m6 + q * P + p] = v;
                    if (v != 0.0f && (int)p + 1 > K->order6[l]) K->order6[l] = (int)p + 1;
                }
        total += (size_t)(K->track_count[l] + 6) * m6;
    }
    mem_free(c, K->trk);   /* only the stepping layout is kept */
    K->trk = NULL;
    /* distinct distances d = x_j - x_i rounded to 1e-9 m (as kernels.py: np.unique(np.round(d, 9))) */
    K->nu = 0;
    for (size_t j = 0; j < nw; j++)
        for (size_t i = 0; i < nw; i++) {
            double d = nearbyint((K->wheel0[j] - K->wheel0[i]) * 1e9) / 1e9;
            int u = 0;
            while (u < K->nu && K->dist[u] != d) u++;
            if (u == K->nu) K->dist[K->nu++] = d;
            K->pair[j * nw + i] = u;
            K->pset[j * nw + i] = K->side[j] != K->side[i];
        }
    return 1;
}

/* Read the kernel file into K; on failure log the reason and return 0. */
static int load_kernels(Instance *c, const char *path)
{
    Kernels *K = &c->K;
    FILE *fh = fopen(path, "rb");
    unsigned char *buf = NULL, *b;
    long size;
    uint32_t hsize, rails = 1;
    int ok = 0;
    if (!fh) { logf_(c, 1, "cannot open the kernel file %s", path); return 0; }
    if (fseek(fh, 0, SEEK_END) != 0 || (size = ftell(fh)) < (long)HEADER_SIZE || fseek(fh, 0, SEEK_SET) != 0) {
        logf_(c, 1, "kernel file %s: too short or unreadable", path);
        fclose(fh);
        return 0;
    }
    buf = (unsigned char *)malloc((size_t)size);
    if (!buf || fread(buf, 1, (size_t)size, fh) != (size_t)size) {
        logf_(c, 1, "kernel file %s: cannot read %ld bytes", path, size);
        goto done;
    }
    if (memcmp(buf, KERNEL_MAGIC, 8) != 0) {
        logf_(c, 1, "kernel file %s: not a poro-model kernel file (format v%u)", path, KERNEL_FORMAT_VERSION);
        goto done;
    }
    hsize = rd_u32(buf + 12);
    if (rd_u32(buf + 8) == VS_FORMAT_VERSION) {
        ok = load_vs_kernels(c, buf, (size_t)size, path);
        goto done;
    }
    if (rd_u32(buf + 8) != KERNEL_FORMAT_VERSION) {
        logf_(c, 1, "kernel file %s: format_version %u is not supported (this runtime reads %u and %u)", path,
              rd_u32(buf + 8), KERNEL_FORMAT_VERSION, VS_FORMAT_VERSION);
        goto done;
    }
    if (hsize != HEADER_SIZE && hsize != HEADER_SIZE_RAILS) {
        logf_(c, 1, "kernel file %s: header size %u is not supported (this runtime reads %u, or %u with the "
              "two-rail extension)", path, hsize, HEADER_SIZE, HEADER_SIZE_RAILS);
        goto done;
    }
    if (hsize == HEADER_SIZE_RAILS) {
        if (size < (long)HEADER_SIZE_RAILS) { logf_(c, 1, "kernel file %s: too short", path); goto done; }
        rails = rd_u32(buf + 64);
        if ((rails != 1 && rails != 2) || rd_u32(buf + 68) != 0) {
            logf_(c, 1, "kernel file %s: rails = %u must be 1 or 2 (reserved field 0)", path, rails);
            goto done;
        }
    }
    {
        uint32_t nw = rd_u32(buf + 16), no = rd_u32(buf + 20), n_mem = rd_u32(buf + 24), n_track = rd_u32(buf + 28);
        uint32_t n_xi = rd_u32(buf + 32), n_soil = rd_u32(buf + 36);
        size_t n_f, expect, nr, m, total = 0, n_side = 0;
        if (nw < 1 || nw > 4096 || no > 4096 || n_mem < 1 || n_mem > MAX_COUNT || n_track < 1 || n_track > n_mem
            || n_xi < 2 || n_xi > MAX_COUNT || n_soil > MAX_COUNT) {
            logf_(c, 1, "kernel file %s: header sizes out of range", path);
            goto done;
        }
        n_side = hsize == HEADER_SIZE_RAILS ? nw : 0;
        nr = (size_t)rails * no * n_xi;
        m = (size_t)n_track * nw * nw;
        n_f = 2 * m + n_soil;
        expect = hsize + 8 * ((size_t)nw + 2 * (size_t)no + n_xi) + 4 * n_side + 8 * nr + 4 * n_f;
        if ((size_t)size != expect) {
            logf_(c, 1, "kernel file %s: size %ld bytes does not match its header (%lu bytes)", path, size,
                  (unsigned long)expect);
            goto done;
        }
        K->nw = (int)nw; K->no = (int)no; K->n_mem = (int)n_mem; K->n_track = (int)n_track; K->n_xi = (int)n_xi;
        K->rails = (int)rails;
        K->dt = rd_f64(buf + 40);
        K->speed = rd_f64(buf + 48);
        if (!(isfinite(K->dt) && K->dt > 0.0 && isfinite(K->speed) && K->speed >= 0.0)) {
            logf_(c, 1, "kernel file %s: dt = %g s or speed = %g m/s out of range", path, K->dt, K->speed);
            goto done;
        }
        K->wheel0 = (double *)mem_alloc(c, sizeof(double) * nw);
        K->obs_x0 = (double *)mem_alloc(c, sizeof(double) * (no + 1));
        K->obs_y0 = (double *)mem_alloc(c, sizeof(double) * (no + 1));
        K->xp = (double *)mem_alloc(c, sizeof(double) * (n_xi + 2));
        K->track = (double *)mem_alloc(c, sizeof(double) * 2 * m);
        K->compliance = (double *)mem_alloc(c, sizeof(double) * nw * nw);
        K->soil = (float *)mem_alloc(c, sizeof(float) * (n_soil + 1));
        K->row_start = (int *)mem_alloc(c, sizeof(int) * (nr + 1));
        K->row_count = (int *)mem_alloc(c, sizeof(int) * (nr + 1));
        K->row_offset = (size_t *)mem_alloc(c, sizeof(size_t) * (nr + 1));
        K->side = (int *)mem_alloc(c, sizeof(int) * nw);
        if (!K->side || !K->wheel0 || !K->obs_x0 || !K->obs_y0 || !K->xp || !K->track || !K->compliance || !K->soil
            || !K->row_start || !K->row_count || !K->row_offset) {
            logf_(c, 1, "kernel file %s: out of memory", path);
            goto done;
        }
        b = buf + hsize;
        for (size_t i = 0; i < nw; i++, b += 8) K->wheel0[i] = rd_f64(b);
        for (size_t j = 0; j < no; j++, b += 8) K->obs_x0[j] = rd_f64(b);
        for (size_t j = 0; j < no; j++, b += 8) K->obs_y0[j] = rd_f64(b);
        for (size_t k = 0; k < n_xi; k++, b += 8) K->xp[k + 1] = rd_f64(b);
        for (size_t i = 0; i < nw; i++) K->side[i] = 0;
        for (size_t i = 0; i < n_side; i++, b += 4) K->side[i] = (int)rd_u32(b);
        for (size_t i = 0; i < nw; i++) {
            /* the variable layout: one rail, or the left wheels then as many right wheels */
            int want = rails == 2 ? (nw % 2 == 0 && i >= nw / 2) : 0;
            if (K->side[i] != want || (rails == 2 && nw % 2)) {
                logf_(c, 1, "kernel file %s: contact_side must be %s", path,
                      rails == 2 ? "the left wheels then as many right wheels (0 ... 0 1 ... 1)" : "all 0");
                goto done;
            }
        }
        for (size_t r = 0; r < nr; r++, b += 4) K->row_start[r] = (int)rd_u32(b);
        for (size_t r = 0; r < nr; r++, b += 4) K->row_count[r] = (int)rd_u32(b);
        for (size_t r = 0; r < nr; r++) {
            if (K->row_start[r] < 0 || K->row_count[r] < 0 || K->row_start[r] + K->row_count[r] > (int)n_mem) {
                logf_(c, 1, "kernel file %s: soil row %lu out of range", path, (unsigned long)r);
                goto done;
            }
            K->row_offset[r] = total;
            total += (size_t)K->row_count[r];
        }
        if (total != n_soil) {
            logf_(c, 1, "kernel file %s: soil rows hold %lu values, header says %u", path, (unsigned long)total, n_soil);
            goto done;
        }
        for (size_t k = 1; k < n_xi; k++)
            if (!(K->xp[k + 1] > K->xp[k])) { logf_(c, 1, "kernel file %s: soil_xi must be strictly increasing", path); goto done; }
        /* float32 values from their 4 byte planes; rail/ballast to track[i][l][q] */
        for (size_t v = 0; v < n_f; v++) {
            uint32_t u = (uint32_t)b[v] | (uint32_t)b[n_f + v] << 8 | (uint32_t)b[2 * n_f + v] << 16
                         | (uint32_t)b[3 * n_f + v] << 24;
            float f;
            memcpy(&f, &u, sizeof f);
            if (!isfinite(f)) { logf_(c, 1, "kernel file %s: non-finite kernel value", path); goto done; }
            if (v < 2 * m) { /* v = ((quantity * n_track + l) * nw + j) * nw + i */
                size_t i = v % nw, j = (v / nw) % nw, l = (v / (nw * nw)) % n_track, qty = v / m;
                K->track[(i * n_track + l) * 2 * nw + qty * nw + j] = f;
                if (qty == 0 && l == 0) K->compliance[j * nw + i] = f;
            } else {
                K->soil[v - 2 * m] = f;
            }
        }
        /* the padded xi grid: a zero row a tiny margin beyond each end (as kernels.py) */
        {
            double dmin = INFINITY, margin;
            for (size_t k = 1; k < n_xi; k++) dmin = fmin(dmin, K->xp[k + 1] - K->xp[k]);
            margin = 1e-6 * dmin;
            if (!(K->xp[1] - margin < K->xp[1] && K->xp[n_xi] + margin > K->xp[n_xi])) margin = 1e-3 * dmin;
            K->xp[0] = K->xp[1] - margin;
            K->xp[n_xi + 1] = K->xp[n_xi] + margin;
        }
        ok = 1;
    }
done:
    free(buf);
    fclose(fh);
    return ok;
}

/* In-place radix-2 FFT of x[L] (complex, interleaved re/im); sign -1 forward, +1 inverse (unscaled). */
static void fft(const Kernels *K, double *x, int sign)
{
    const int L = K->fft_len;
    for (int k = 0; k < L; k++) {
        int r = K->bitrev[k];
        if (r > k) {
            double t0 = x[2 * k], t1 = x[2 * k + 1];
            x[2 * k] = x[2 * r]; x[2 * k + 1] = x[2 * r + 1];
            x[2 * r] = t0; x[2 * r + 1] = t1;
        }
    }
    for (int half = 1; half < L; half *= 2) {
        const int stride = L / (2 * half);
        for (int start = 0; start < L; start += 2 * half) {
            for (int k = 0; k < half; k++) {
                const double wr = K->twiddle[2 * k * stride], wi = sign * K->twiddle[2 * k * stride + 1];
                double *a = x + 2 * (start + k), *b = x + 2 * (start + k + half);
                const double tr = wr * b[0] - wi * b[1], ti = wr * b[1] + wi * b[0];
                b[0] = a[0] - tr; b[1] = a[1] - ti;
                a[0] += tr; a[1] += ti;
            }
        }
    }
}

/* Block length, FFT length and the tail spectra; returns 0 when out of memory. */
static int setup_tail(Instance *c)
{
    Kernels *K = &c->K;
    const int nw = K->nw, n = K->n_track, q2 = 2 * nw;
    int L = 1, bits = 0;
    if (K->vs) { K->block = 1; K->fft_len = 0; return 1; }
    K->block = n <= 128 ? n : 128;   /* head 2 nw^2 B per step vs ~(3 nw FFTs + 2 nw^2 L) / B */
    K->n_head = K->block < n ? K->block : n;
    if (n <= K->block) { K->fft_len = 0; return 1; }
    while (L < n - 1) { L *= 2; bits++; }
    K->fft_len = L;
    K->tail_spec = (double *)mem_alloc(c, sizeof(double) * 2 * (size_t)L * q2 * nw);
    K->twiddle = (double *)mem_alloc(c, sizeof(double) * L);
    K->bitrev = (int *)mem_alloc(c, sizeof(int) * L);
    if (!K->tail_spec || !K->twiddle || !K->bitrev) return 0;
    for (int k = 0; k < L / 2; k++) {
        K->twiddle[2 * k] = cos(2.0 * M_PI_ * k / L);
        K->twiddle[2 * k + 1] = -sin(2.0 * M_PI_ * k / L);
    }
    for (int k = 0; k < L; k++) {
        int r = 0;
        for (int bit = 0; bit < bits; bit++) r |= ((k >> bit) & 1) << (bits - 1 - bit);
        K->bitrev[k] = r;
    }
    for (int q = 0; q < q2; q++)
        for (int i = 0; i < nw; i++) {
            double *x = K->tail_spec + 2 * (size_t)L * (q * nw + i);
            for (int l = K->block; l < n; l++) x[2 * (l - K->block)] = K->track[((size_t)i * n + l) * q2 + q];
            fft(K, x, -1);
        }
    return 1;
}

static void free_kernels(Instance *c)
{
    Kernels *K = &c->K;
    mem_free(c, K->wheel0); mem_free(c, K->obs_x0); mem_free(c, K->obs_y0); mem_free(c, K->xp);
    mem_free(c, K->track); mem_free(c, K->compliance); mem_free(c, K->soil);
    mem_free(c, K->row_start); mem_free(c, K->row_count); mem_free(c, K->row_offset); mem_free(c, K->side);
    mem_free(c, K->tail_spec); mem_free(c, K->twiddle); mem_free(c, K->bitrev);
    mem_free(c, K->res_speed); mem_free(c, K->window);
    for (int k = 0; k < 4; k++) mem_free(c, K->res[k]);
    mem_free(c, K->track_lo); mem_free(c, K->track_count); mem_free(c, K->track_off); mem_free(c, K->trk);
    mem_free(c, K->trk6); mem_free(c, K->off6); mem_free(c, K->order6);
    mem_free(c, K->dist); mem_free(c, K->pair); mem_free(c, K->pset);
}

/* ----------------------------------------------------------------------------- instance set-up */
/* values[] layout follows the variable table up to rail_free_displacement (value ref = index). */
static void reset_state(Instance *c)
{
    Kernels *K = &c->K;
    memset(c->state, 0, c->state_bytes);
    c->s->magic = STATE_MAGIC;
    c->s->version = STATE_VERSION;
    c->s->mode = MODE_INSTANTIATED;
    c->s->params_ok = 1;
    c->values[0] = K->speed;
    memcpy(c->values + c->off_wheel, K->wheel0, sizeof(double) * K->nw);
    memcpy(c->values + c->off_ox, K->obs_x0, sizeof(double) * K->no);
    memcpy(c->values + c->off_oy, K->obs_y0, sizeof(double) * K->no);
    c->pred_valid = 0;
}

/* 1 if ``token`` (the GUID / instantiation token the host read from the modelDescription)
   is the one this FMU's resources were built with (resources/token.txt); else 0, logged:
   a host must not run these kernels under another FMU's description */
static int token_matches(Instance *c, const char *resource_dir, const char *token)
{
    char path[4096], stored[256];
    size_t L = strlen(resource_dir), n;
    FILE *f;
    int sep = L > 0 && (resource_dir[L - 1] == '/' || resource_dir[L - 1] == '\\');
    if (!token) { logf_(c, 1, "instantiate: no GUID / instantiation token given"); return 0; }
    snprintf(path, sizeof path, "%s%s%s", resource_dir, sep ? "" : "/", TOKEN_FILE_NAME);
    f = fopen(path, "rb");
    if (!f) { logf_(c, 1, "instantiate: cannot read %s", path); return 0; }
    n = fread(stored, 1, sizeof stored - 1, f);
    fclose(f);
    stored[n] = '\0';
    while (n > 0 && (stored[n - 1] == '\n' || stored[n - 1] == '\r')) stored[--n] = '\0';
    if (strcmp(stored, token) != 0) {
        logf_(c, 1, "instantiate: the GUID / instantiation token %s is not this FMU's (%s): "
              "the modelDescription belongs to another build", token, stored);
        return 0;
    }
    return 1;
}

static Instance *instantiate(int fmi, const char *name, const char *resource_dir, int logging_on,
                             const fmi2CallbackFunctions *cb2, fmi3InstanceEnvironment env3,
                             fmi3LogMessageCallback log3, const char *token)
{
    Instance tmp, *c;
    char path[4096];
    size_t n_values, n_acc, n_sacc;
    memset(&tmp, 0, sizeof tmp);
    tmp.fmi = fmi;
    tmp.name = (char *)(name ? name : "poro");
    tmp.logging_on = logging_on;
    if (cb2) tmp.cb2 = *cb2;
    tmp.env3 = env3;
    tmp.log3 = log3;
    if (!resource_dir) { logf_(&tmp, 1, "instantiate: no resource location given"); return NULL; }
    if (strlen(resource_dir) + sizeof KERNEL_FILE_NAME + 2 > sizeof path) {
        logf_(&tmp, 1, "instantiate: resource path too long");
        return NULL;
    }
    if (!token_matches(&tmp, resource_dir, token)) return NULL;
    c = (Instance *)mem_alloc(&tmp, sizeof *c);
    if (!c) { logf_(&tmp, 1, "instantiate: out of memory"); return NULL; }
    *c = tmp;
    c->name = (char *)mem_alloc(&tmp, strlen(tmp.name) + 1);
    if (!c->name) { mem_free(&tmp, c); return NULL; }
    strcpy(c->name, tmp.name);
    {
        size_t L = strlen(resource_dir);
        int sep = L > 0 && (resource_dir[L - 1] == '/' || resource_dir[L - 1] == '\\');
        snprintf(path, sizeof path, "%s%s%s", resource_dir, sep ? "" : "/", KERNEL_FILE_NAME);
    }
    if (!load_kernels(c, path)) goto fail;
    if (!setup_tail(c)) { logf_(c, 1, "instantiate: out of memory"); goto fail; }
    {
        Kernels *K = &c->K;
        int nw = K->nw, no = K->no;
        c->off_wheel = 1;
        c->off_ox = 1 + nw;
        c->off_oy = 1 + nw + no;
        c->off_force = 1 + nw + 2 * no;
        c->off_rail = 1 + 2 * nw + 2 * no;
        c->off_ballast = 1 + 3 * nw + 2 * no;
        c->off_soil = 1 + 4 * nw + 2 * no;
        c->off_free = 1 + 4 * nw + 3 * no;
        c->off_comp = 1 + 5 * nw + 3 * no;
        c->off_pos = c->off_comp + nw * nw;
        c->off_pre = c->off_pos + 1;
        c->n_vars = c->off_pre + nw;
        c->W = K->vs ? K->n_mem : K->n_mem + 1;
        n_values = (size_t)c->off_comp + nw;
        /* variable speed: the "track accumulator" holds the pulse history, (nw + 2) n_mem values */
        n_acc = K->vs ? (size_t)K->n_mem * (nw + 2) : (size_t)2 * c->W * 2 * nw;
        n_sacc = (size_t)no * 2 * c->W;
        c->state_bytes = sizeof(Scalars) + sizeof(double) * (n_values + n_acc + n_sacc + (size_t)K->block * nw);
        c->pred = (double *)mem_alloc(c, sizeof(double) * (2 * nw + 2 * nw * nw));
        c->gwork = (double *)mem_alloc(c, sizeof(double) * (4 * nw * nw + 2));   /* nq nu <= 4 nw^2 */
        if (!c->pred || !c->gwork) { logf_(c, 1, "instantiate: out of memory"); goto fail; }
        c->fwork = (double *)mem_alloc(c, sizeof(double) * 2 * ((size_t)K->fft_len * (nw + 1) + 1));
        c->state = (unsigned char *)mem_alloc(c, c->state_bytes);
        c->xi_base = (double *)mem_alloc(c, sizeof(double) * (no * nw + 1));
        if (!c->state || !c->xi_base || !c->fwork) { logf_(c, 1, "instantiate: out of memory"); goto fail; }
        c->s = (Scalars *)c->state;
        c->values = (double *)(c->state + sizeof(Scalars));
        c->acc = c->values + n_values;
        c->sacc = c->acc + n_acc;
        c->blockF = c->sacc + n_sacc;
        c->histF = c->acc;
        c->histX = c->acc + (size_t)K->n_mem * nw;
        c->histc = c->histX + K->n_mem;
        reset_state(c);
    }
    {   /* the wheels as the modelDescription counts them: nw contacts = rails x wheels per rail */
        char wheels[64];
        if (c->K.rails == 2)
            snprintf(wheels, sizeof wheels, "two rails, %d wheel(s) on each", c->K.nw / 2);
        else
            snprintf(wheels, sizeof wheels, "%d wheel(s)", c->K.nw);
        if (c->K.vs)
            logf_(c, 0, "instantiated: %s, %d observer(s), n_mem %d, dt %g s, speed input in [%g, %g] m/s",
                  wheels, c->K.no, c->K.n_mem, c->K.dt, c->K.speed_min, c->K.speed_max);
        else
            logf_(c, 0, "instantiated: %s, %d observer(s), n_mem %d, dt %g s, speed %g m/s", wheels, c->K.no,
                  c->K.n_mem, c->K.dt, c->K.speed);
    }
    return c;
fail:
    mem_free(c, c->pred);
    mem_free(c, c->gwork);
    free_kernels(c);
    mem_free(c, c->state);
    mem_free(c, c->xi_base);
    mem_free(c, c->fwork);
    mem_free(c, c->name);
    mem_free(&tmp, c);
    return NULL;
}

static void free_instance(Instance *c)
{
    Instance tmp;
    if (!c) return;
    free_kernels(c);
    mem_free(c, c->state);
    mem_free(c, c->xi_base);
    mem_free(c, c->fwork);
    mem_free(c, c->pred);
    mem_free(c, c->gwork);
    mem_free(c, c->name);
    tmp = *c;
    mem_free(&tmp, c);
}

static const char *mode_name(int mode)
{
    static const char *names[] = {"instantiated", "initialization mode", "step mode", "terminated"};
    return names[mode];
}

static int require_mode(Instance *c, const char *call, int allowed_mask)
{
    if (allowed_mask & (1 << c->s->mode)) return 1;
    logf_(c, 1, "%s refused: not allowed in %s (the FMI state machine)", call, mode_name(c->s->mode));
    return 0;
}
#define M(mode) (1 << (mode))

/* ----------------------------------------------------------------------------- the model */
static int check_parameters(Instance *c)
{
    Kernels *K = &c->K;
    int ok = 1;
    double v = c->values[0];
    if (!K->vs && !(v == K->speed || (isfinite(v) && fabs(v - K->speed) <= SPEED_RTOL * fabs(K->speed)))) {
        logf_(c, 1, "invalid parameter: speed = %.17g m/s differs from the build value %.17g m/s; this FMU's "
              "responses were computed for that speed only (rebuild the FMU for another speed)", v, K->speed);
        ok = 0;
    }
    for (int g = 0; g < 3; g++) {
        const char *name = g == 0 ? "wheel_position" : g == 1 ? "observer_x" : "observer_y";
        const double *build = g == 0 ? K->wheel0 : g == 1 ? K->obs_x0 : K->obs_y0;
        const double *val = c->values + (g == 0 ? c->off_wheel : g == 1 ? c->off_ox : c->off_oy);
        int n = g == 0 ? K->nw : K->no;
        for (int i = 0; i < n; i++) {
            if (!(isfinite(val[i]) && fabs(val[i] - build[i]) <= POSITION_RTOL * fmax(1.0, fabs(build[i])))) {
                logf_(c, 1, "invalid parameter: %s_%d = %.17g m differs from the build value %.17g m; this FMU's "
                      "responses were computed for the build geometry only (rebuild the FMU for another one)",
                      name, i + 1, val[i], build[i]);
                ok = 0;
            }
        }
    }
    return ok;
}

static void setup_geometry(Instance *c)
{
    for (int j = 0; j < c->K.no; j++)
        for (int i = 0; i < c->K.nw; i++)
            c->xi_base[j * c->K.nw + i] = c->values[c->off_ox + j] - c->values[c->off_wheel + i];
}

/* ----------------------------------------------------------------------------- variable speed */
static int speed_ok(const Kernels *K, double v)
{
    return v >= K->speed_min * (1.0 - 1e-12) && v <= K->speed_max * (1.0 + 1e-12);   /* false for NaN */
}

/* residual / precursor table k at speed v: out[nw nw] = (1 - f) T[i] + f T[i + 1] (linear in v) */
static void table_at(const Kernels *K, int k, double v, double *out)
{
    const double *cs = K->res_speed;
    const int n = K->n_c, nn = K->nw * K->nw;
    int i = 0;
    double f;
    if (v <= cs[0]) { i = 0; f = 0.0; }
    else if (v >= cs[n - 1]) { i = n - 2; f = 1.0; }
    else {
        while (i < n - 2 && v >= cs[i + 1]) i++;
        f = (v - cs[i]) / (cs[i + 1] - cs[i]);
    }
    for (int m = 0; m < nn; m++) out[m] = (1.0 - f) * K->res[k][(size_t)i * nn + m] + f * K->res[k][(size_t)(i + 1) * nn + m];
}

/* g_c(xi, l) of the track rows g[q], q < nq (rail, ballast; two rails rail, rail across, ballast,
 * ballast across): Catmull-Rom over lag l's stored nodes (zero outside them), series in the
 * pulse's speed cl: sum_p cl^p sum_t w_t g_p(node_t, l) */
static void track_value(const Kernels *K, double xi, int l, double cl, double *g)
{
    const int P = K->P, nq = K->nq, m6 = nq * P;
    const double u = xi / K->xi_step, fl = floor(u), s = u - fl;
    const long col0 = (long)fl - 1 - K->track_lo[l];
    double s2, s3, w[4], acc[12] = {0.0};
    const float *r;
    for (int q = 0; q < nq; q++) g[q] = 0.0;
    if (col0 < -3 || col0 > (long)K->track_count[l] - 1) return;   /* every tap outside the stored nodes */
    s2 = s * s; s3 = s2 * s;
    w[0] = (-s3 + 2 * s2 - s) * 0.5; w[1] = (3 * s3 - 5 * s2 + 2) * 0.5; w[2] = (-3 * s3 + 4 * s2 + s) * 0.5;
    w[3] = (s3 - s2) * 0.5;
    r = K->trk6 + K->off6[l] + (size_t)(col0 + 3) * m6;
    if (K->order6[l] == P) {
        for (int t = 0; t < 4; t++, r += m6)
            for (int m = 0; m < m6; m++) acc[m] += w[t] * (double)r[m];
    } else {   /* the terms beyond order6[l] are zero at this lag: skipped (the same sums) */
        const int n = K->order6[l];
        for (int t = 0; t < 4; t++, r += m6)
            for (int q = 0; q < nq; q++)
                for (int p = 0; p < n; p++) acc[q * P + p] += w[t] * (double)r[q * P + p];
    }
    for (int q = 0; q < nq; q++) {
        const double *a = acc + q * P;
        double out = a[0];
        if (P > 1) out += cl * a[1];
        if (P > 2) out += (cl * cl) * a[2];
        g[q] = out;
    }
}

/* The next step's free displacements and compliances at speed v (c->pred; kernels.py's format v3) */
static const double *vs_predict(Instance *c, double v)
{
    const Kernels *K = &c->K;
    const int nw = K->nw, nn = nw * nw, n_mem = K->n_mem, nq = K->nq, S = K->rails;
    const int64_t n = c->s->n;
    double *fr = c->pred, *fb = c->pred + nw, *Cr = c->pred + 2 * nw, *Cb = Cr + nn;
    double *g = c->gwork, *R = c->gwork;
    int k, kt;
    if (c->pred_valid && c->pred_n == n && c->pred_c == v) return c->pred;
    for (int j = 0; j < 2 * nw; j++) fr[j] = 0.0;
    k = n < n_mem - 1 ? (int)n : n_mem - 1;
    kt = k < K->n_track - 1 ? k : K->n_track - 1;
    {
        const double s_end = c->s->pos + v * K->dt;
        for (int l = 1; l <= kt; l++) {
            const int idx = (int)((n - l) % n_mem);
            const double delta = s_end - c->histX[idx], cl = c->histc[idx];
            const double *F = c->histF + (size_t)idx * nw;
            for (int u = 0; u < K->nu; u++) track_value(K, K->dist[u] + delta, l, cl, g + nq * u);
            for (int j = 0; j < nw; j++) {
                double ar = 0.0, ab = 0.0;
                for (int i = 0; i < nw; i++) {   /* the pair's rows: rail g[set], ballast g[S + set] */
                    const double *gu = g + nq * K->pair[j * nw + i] + K->pset[j * nw + i];
                    ar += gu[0] * F[i];
                    ab += gu[S] * F[i];
                }
                fr[j] += ar;
                fb[j] += ab;
            }
        }
    }
    /* the memory tail's static residual at each old pulse's speed, on the window's lags */
    for (int l = 1; l <= k; l++) {
        const double w = K->window[l];
        const int idx = (int)((n - l) % n_mem);
        const double *F = c->histF + (size_t)idx * nw;
        if (w == 0.0) continue;
        for (int q = 0; q < 2; q++) {
            double *f = q ? fb : fr;
            table_at(K, q, c->histc[idx], R);
            for (int j = 0; j < nw; j++) {
                double a = 0.0;
                for (int i = 0; i < nw; i++) a += w * R[j * nw + i] * F[i];
                f[j] += a;
            }
        }
    }
    /* compliances: lag 0 at d + v dt / 2, the precursor fold and the window's lag-0 share */
    for (int u = 0; u < K->nu; u++) track_value(K, K->dist[u] + 0.5 * v * K->dt, 0, v, g + nq * u);
    for (int m = 0; m < nn; m++) {
        const double *gu = g + nq * K->pair[m] + K->pset[m];
        Cr[m] = gu[0];
        Cb[m] = gu[S];
    }
    for (int q = 0; q < 2; q++) {
        double *C = q ? Cb : Cr;
        table_at(K, 2 + q, v, R);
        for (int m = 0; m < nn; m++) C[m] += R[m];
        table_at(K, q, v, R);
        for (int m = 0; m < nn; m++) C[m] += K->window[0] * R[m];
    }
    c->pred_valid = 1;
    c->pred_n = n;
    c->pred_c = v;
    return c->pred;
}

/* The new pulse of wheel i (force f, mid-step train position X, speed v) at observer j: adds
 * g_v(x_j - x_i0 - X, l) f to the end of step n + l (soil rows (o, p, k), lags stored per row) */
static void vs_soil_pulse(Instance *c, int j, int i, double f, double X, double v, double *sacc)
{
    const Kernels *K = &c->K;
    const double xi = c->xi_base[j * K->nw + i] - X, u = fabs(xi) / K->soil_xi_step;
    int i0;
    double s, s2, s3, w[4], cp = f;
    if (!(u <= K->n_xs - 1) || f == 0.0) return;
    i0 = (int)u;
    if (i0 > K->n_xs - 2) i0 = K->n_xs - 2;
    s = u - i0; s2 = s * s; s3 = s2 * s;
    w[0] = (-s3 + 2 * s2 - s) * 0.5; w[1] = (3 * s3 - 5 * s2 + 2) * 0.5; w[2] = (-3 * s3 + 4 * s2 + s) * 0.5;
    w[3] = (s3 - s2) * 0.5;
    for (int p = 0; p < K->P; p++) {
        const double par = p % 2 ? -1.0 : 1.0, outer = xi < 0 ? par : 1.0;
        for (int t = 0; t < 4; t++) {
            const int jj = i0 - 1 + t, k = jj < 0 ? -jj : jj;
            size_t r;
            double a;
            const float *row;
            if (jj > K->n_xs - 1) continue;
            r = (((size_t)K->side[i] * K->no + j) * K->P + p) * K->n_xs + k;   /* kernel set = contact side */
            a = cp * w[t] * outer * (jj < 0 ? par : 1.0);
            row = K->soil + K->row_offset[r] - K->row_start[r];
            for (int l = K->row_start[r]; l < K->row_start[r] + K->row_count[r]; l++) sacc[l] += a * (double)row[l];
        }
        cp *= v;
    }
}

/* One kernel step at the current speed input with the current forces (format v3). */
/* The soil accumulators' slide after W steps: each observer's future half becomes its present half */
static void slide_soil(Instance *c)
{
    const int W = c->W;
    for (int j = 0; j < c->K.no; j++) {
        double *sa = c->sacc + (size_t)j * 2 * W;
        memcpy(sa, sa + W, sizeof(double) * W);
        memset(sa + W, 0, sizeof(double) * W);
    }
}

static void vs_step(Instance *c)
{
    const Kernels *K = &c->K;
    const int nw = K->nw, no = K->no, nn = nw * nw, W = c->W;
    const double v = c->values[0], *F = c->values + c->off_force;
    const double *P = vs_predict(c, v);
    Scalars *s = c->s;
    const int m = (int)(s->n % K->n_mem);
    const double X = s->pos + 0.5 * v * K->dt;
    int p = s->p;
    double *y = c->values;
    for (int j = 0; j < nw; j++) {
        double r = 0.0, b = 0.0;
        for (int i = 0; i < nw; i++) {
            r += P[2 * nw + j * nw + i] * F[i];
            b += P[2 * nw + nn + j * nw + i] * F[i];
        }
        y[c->off_rail + j] = P[j] + r;
        y[c->off_ballast + j] = P[nw + j] + b;
    }
    memcpy(c->histF + (size_t)m * nw, F, sizeof(double) * nw);
    c->histX[m] = X;
    c->histc[m] = v;
    for (int j = 0; j < no; j++) {
        double *sacc = c->sacc + (size_t)j * 2 * W + p;
        for (int i = 0; i < nw; i++) vs_soil_pulse(c, j, i, F[i], X, v, sacc);
        y[c->off_soil + j] = sacc[0];
    }
    s->pos += v * K->dt;
    s->n += 1;
    c->pred_valid = 0;
    p += 1;
    if (p == W) {
        slide_soil(c);
        p = 0;
    }
    s->p = p;
}

/* acc[l] += a * row_r[l] for the lags l in [lo, hi) of soil row r (r = (s no + j) n_xi + k) */
static void add_soil_range(const Kernels *K, double *acc, int r, double a, int lo, int hi)
{
    const float *row = K->soil + K->row_offset[r] - K->row_start[r];
    for (int l = lo; l < hi; l++) acc[l] += a * (double)row[l];
}

/* acc += a * row_r + b * row_(r+1) (either may be absent: r < 0, or r + 1 past the grid), in one
 * pass over the lags the two rows share */
static void add_soil_pair(const Kernels *K, double *acc, int r, int has_a, int has_b, double a, double b)
{
    const int s1 = has_a ? K->row_start[r] : 0, e1 = has_a ? s1 + K->row_count[r] : 0;
    const int s2 = has_b ? K->row_start[r + 1] : 0, e2 = has_b ? s2 + K->row_count[r + 1] : 0;
    const int lo = s1 > s2 ? s1 : s2, hi = e1 < e2 ? e1 : e2;
    if (!has_a || !has_b || lo >= hi) {
        if (has_a) add_soil_range(K, acc, r, a, s1, e1);
        if (has_b) add_soil_range(K, acc, r + 1, b, s2, e2);
        return;
    }
    add_soil_range(K, acc, r, a, s1, lo);
    add_soil_range(K, acc, r + 1, b, s2, lo);
    {
        const float *ra = K->soil + K->row_offset[r] - s1, *rb = K->soil + K->row_offset[r + 1] - s2;
        for (int l = lo; l < hi; l++) acc[l] += a * (double)ra[l] + b * (double)rb[l];
    }
    add_soil_range(K, acc, r, a, hi, e1);
    add_soil_range(K, acc, r + 1, b, hi, e2);
}

/* Tail (lags >= B): collect the block's forces; when it is complete, convolve them with the tail
 * kernels by FFT and add the result to the accumulator rows from the next step on. */
static void add_tail(Instance *c, const double *F, double *acc)
{
    const Kernels *K = &c->K;
    const int nw = K->nw, q2 = 2 * nw, L = K->fft_len, B = K->block, n_out = K->n_track - 1;
    double *Fh = c->fwork, *y = c->fwork + 2 * (size_t)L * nw;
    memcpy(c->blockF + (size_t)c->s->b * nw, F, sizeof(double) * nw);
    if (++c->s->b < B) return;
    c->s->b = 0;
    for (int i = 0; i < nw; i++) {   /* spectra of the block's forces */
        double *x = Fh + 2 * (size_t)L * i;
        memset(x, 0, sizeof(double) * 2 * L);
        for (int m = 0; m < B; m++) x[2 * m] = c->blockF[(size_t)m * nw + i];
        fft(K, x, -1);
    }
    for (int q = 0; q < q2; q++) {
        memset(y, 0, sizeof(double) * 2 * L);
        for (int i = 0; i < nw; i++) {
            const double *T = K->tail_spec + 2 * (size_t)L * (q * nw + i), *X = Fh + 2 * (size_t)L * i;
            for (int k = 0; k < L; k++) {
                y[2 * k] += T[2 * k] * X[2 * k] - T[2 * k + 1] * X[2 * k + 1];
                y[2 * k + 1] += T[2 * k] * X[2 * k + 1] + T[2 * k + 1] * X[2 * k];
            }
        }
        fft(K, y, +1);
        for (int r = 0; r < n_out; r++) acc[(size_t)(r + 1) * q2 + q] += y[2 * r] / L;
    }
}

/* One kernel step dt starting at time t with the current forces. */
static void kernel_step(Instance *c, double t)
{
    const Kernels *K = &c->K;
    const int nw = K->nw, no = K->no, q2 = 2 * nw, W = c->W;
    const double *F = c->values + c->off_force;
    Scalars *s = c->s;
    int p = s->p;
    double *acc = c->acc + (size_t)p * q2;
    /* rail and ballast, head (lags < B): per wheel one contiguous axpy over (lag, output) */
    for (int i = 0; i < nw; i++) {
        const double f = F[i];
        const double *k = K->track + (size_t)i * K->n_track * q2;
        const int n = K->n_head * q2;
        if (f == 0.0) continue;
        for (int m = 0; m < n; m++) acc[m] += f * k[m];
    }
    if (K->fft_len) add_tail(c, F, acc);
    /* soil: the rows of each observer-wheel pair within the xi range */
    if (no > 0) {
        const double xi_shift = K->speed * (t + 0.5 * K->dt);
        const double lo = K->xp[0], hi = K->xp[K->n_xi + 1];
        for (int j = 0; j < no; j++) {
            double *sacc = c->sacc + (size_t)j * 2 * W + p;
            for (int i = 0; i < nw; i++) {
                double xi = c->xi_base[j * nw + i] - xi_shift, w;
                int a = 0, b = K->n_xi + 1;
                if (!(xi > lo && xi < hi) || F[i] == 0.0) continue;
                while (b - a > 1) { /* xp[a] <= xi < xp[b] */
                    int mid = (a + b) / 2;
                    if (K->xp[mid] <= xi) a = mid; else b = mid;
                }
                w = (xi - K->xp[a]) / (K->xp[a + 1] - K->xp[a]);
                /* padded row a is data row a - 1 (rows 0 and n_xi + 1 are zero) */
                /* row (s, j, k) of kernel set s = the contact's side: (s no + j) n_xi + k */
                add_soil_pair(K, sacc, (K->side[i] * no + j) * K->n_xi + a - 1, a >= 1 && a <= K->n_xi, a + 1 <= K->n_xi,
                              F[i] * (1.0 - w), F[i] * w);
            }
        }
    }
    /* outputs */
    {
        double *y = c->values;
        for (int q = 0; q < nw; q++) {
            y[c->off_rail + q] = acc[q];
            y[c->off_ballast + q] = acc[nw + q];
            y[c->off_free + q] = acc[q2 + q];
        }
        for (int j = 0; j < no; j++) y[c->off_soil + j] = c->sacc[(size_t)j * 2 * W + p];
    }
    p += 1;
    if (p == W) { /* slide: the future half becomes the present half */
        memcpy(c->acc, c->acc + (size_t)W * q2, sizeof(double) * (size_t)W * q2);
        memset(c->acc + (size_t)W * q2, 0, sizeof(double) * (size_t)W * q2);
        slide_soil(c);
        p = 0;
    }
    s->p = p;
    s->n += 1;
    s->pos = K->speed * ((double)s->n * K->dt);
}

static int do_step(Instance *c, double t, double h)
{
    const Kernels *K = &c->K;
    Scalars *s = c->s;
    double n_sub_d;
    long n_sub;
    if (!require_mode(c, "doStep", M(MODE_STEP))) return ST_ERROR;
    if (!s->params_ok) { logf_(c, 1, "doStep refused: the parameters are invalid (see the initialization error)"); return ST_ERROR; }
    n_sub_d = floor(h / K->dt + 0.5);
    if (!(isfinite(h) && n_sub_d >= 1.0 && n_sub_d < 1e9 && fabs(h - n_sub_d * K->dt) <= STEP_RTOL * n_sub_d * K->dt)) {
        logf_(c, 1, "doStep refused: communication step size %.17g s is not an integer multiple of the FMU's fixed "
              "step %.17g s (the responses were computed for that step)", h, K->dt);
        return ST_ERROR;
    }
    if (!isfinite(t)) { logf_(c, 1, "doStep refused: current communication point %g s is not finite", t); return ST_ERROR; }
    if (s->have_t0 && fabs(t - (s->t0 + (double)(s->n - s->n_pre) * K->dt)) > TIME_RTOL * K->dt) {
        logf_(c, 1, "doStep refused: current communication point %.17g s is not the end of the previous step "
              "(%.17g s); to go back in time use the FMU state functions", t,
              s->t0 + (double)(s->n - s->n_pre) * K->dt);
        return ST_ERROR;
    }
    if (!s->have_t0) { s->t0 = t; s->have_t0 = 1; }
    n_sub = (long)n_sub_d;
    if (K->vs && !speed_ok(K, c->values[0])) {
        logf_(c, 1, "doStep refused: speed = %.17g m/s is outside this FMU's speed range [%g, %g] m/s", c->values[0],
              K->speed_min, K->speed_max);
        return ST_ERROR;
    }
    for (long m = 0; m < n_sub; m++) {
        if (K->vs) vs_step(c);
        else kernel_step(c, t + (double)m * K->dt);
    }
    s->time = t + h;
    return ST_OK;
}

/* The state as if the wheel_preload forces had acted over the whole memory before the start: the
 * n_mem steps before it are taken with those forces (the wheels behind their positions at t = 0, at
 * the build speed or the speed input's value); the train position starts from zero again, and the
 * variable-speed pulse history keeps its ring count (the steps before the start in n_pre). Older
 * pulses are beyond the kernels' memory, whose static residual holds their share of the track's
 * deflection. Nothing happens when every preload is zero. */
static void preloaded_history(Instance *c)
{
    const Kernels *K = &c->K;
    Scalars *s = c->s;
    double *F = c->values + c->off_force, *P = c->values + c->off_comp;
    int any = 0;
    for (int i = 0; i < K->nw; i++) any |= P[i] != 0.0;
    if (!any) return;
    for (int i = 0; i < K->nw; i++) { double f = F[i]; F[i] = P[i]; P[i] = f; }   /* forces <-> preloads */
    if (K->vs) {
        s->pos = -c->values[0] * (double)K->n_mem * K->dt;
        for (int m = 0; m < K->n_mem; m++) vs_step(c);
        s->n_pre = s->n;
    } else {
        for (int m = 0; m < K->n_mem; m++) kernel_step(c, s->time - (double)(K->n_mem - m) * K->dt);
        s->n = 0;
    }
    for (int i = 0; i < K->nw; i++) { double f = F[i]; F[i] = P[i]; P[i] = f; }
    s->pos = 0.0;
    c->pred_valid = 0;
}

static int enter_init(Instance *c, double start)
{
    if (!require_mode(c, "enterInitializationMode", M(MODE_INSTANTIATED))) return ST_ERROR;
    c->s->mode = MODE_INIT;
    c->s->time = start;
    return ST_OK;
}

static int exit_init(Instance *c)
{
    if (!require_mode(c, "exitInitializationMode", M(MODE_INIT))) return ST_ERROR;
    if (!check_parameters(c)) {
        c->s->params_ok = 0;
        logf_(c, 1, "exitInitializationMode refused: invalid parameter(s) (logged above); set the build values "
              "and call it again");
        return ST_ERROR;
    }
    c->s->params_ok = 1;
    setup_geometry(c);
    preloaded_history(c);
    c->s->mode = MODE_STEP;
    return ST_OK;
}

static int terminate(Instance *c)
{
    if (!require_mode(c, "terminate", M(MODE_INIT) | M(MODE_STEP))) return ST_ERROR;
    c->s->mode = MODE_TERMINATED;
    return ST_OK;
}

static int reset(Instance *c)
{
    reset_state(c);
    return ST_OK;
}

/* ----------------------------------------------------------------------------- variables */
static int get_real(Instance *c, const uint32_t vr[], size_t nvr, double value[])
{
    for (size_t k = 0; k < nvr; k++) {
        uint32_t v = vr[k];
        if (c->K.vs && v >= (uint32_t)c->off_free && v < (uint32_t)c->off_pos) {
            /* direct feedthrough: the next step's free displacement / compliance at the speed input */
            const double *P;
            if (!speed_ok(&c->K, c->values[0])) {
                logf_(c, 1, "get refused: speed = %.17g m/s is outside this FMU's speed range [%g, %g] m/s",
                      c->values[0], c->K.speed_min, c->K.speed_max);
                return ST_ERROR;
            }
            P = vs_predict(c, c->values[0]);
            value[k] = v < (uint32_t)c->off_comp ? P[v - c->off_free] : P[2 * c->K.nw + (v - c->off_comp)];
        }
        else if (v < (uint32_t)c->off_comp) value[k] = c->values[v];
        else if (v < (uint32_t)c->off_pos) value[k] = c->K.compliance[v - c->off_comp];
        else if (v == (uint32_t)c->off_pos) value[k] = c->s->pos;
        else if (v < (uint32_t)c->n_vars) value[k] = c->values[c->off_comp + (v - c->off_pre)];
        else if (c->fmi == 3 && v == (uint32_t)c->n_vars) value[k] = c->s->time;
        else { logf_(c, 1, "get refused: unknown value reference %u", v); return ST_ERROR; }
    }
    return ST_OK;
}

static void var_name(Instance *c, uint32_t v, char *out, size_t n)
{
    static const char *groups[] = {"wheel_position", "observer_x", "observer_y", "wheel_force", "rail_displacement",
                                   "ballast_displacement", "soil_displacement", "rail_free_displacement"};
    const int off[] = {c->off_wheel, c->off_ox, c->off_oy, c->off_force, c->off_rail, c->off_ballast, c->off_soil,
                       c->off_free, c->off_comp};
    const int half = c->K.nw / 2;
    if (v == 0) { snprintf(out, n, "speed"); return; }
    if (v == (uint32_t)c->off_pos) { snprintf(out, n, "train_position"); return; }
    if (v >= (uint32_t)c->off_pre) {
        int i = (int)v - c->off_pre;
        if (c->K.rails == 2) snprintf(out, n, "wheel_preload_%s_%d", i < half ? "left" : "right", i % half + 1);
        else snprintf(out, n, "wheel_preload_%d", i + 1);
        return;
    }
    if (v >= (uint32_t)c->off_comp) {
        int r = (int)v - c->off_comp, i = r / c->K.nw, k = r % c->K.nw;
        if (c->K.rails == 2)   /* rail_compliance_<side><i>_<side><k> */
            snprintf(out, n, "rail_compliance_%s%d_%s%d", i < half ? "left" : "right", i % half + 1,
                     k < half ? "left" : "right", k % half + 1);
        else
            snprintf(out, n, "rail_compliance_%d_%d", i + 1, k + 1);
        return;
    }
    for (int g = 7; g >= 0; g--)
        if ((int)v >= off[g]) {
            int i = (int)v - off[g];
            int per_contact = g == 0 || (g >= 3 && g != 6);   /* not observer_x / _y / soil */
            if (c->K.rails == 2 && per_contact)
                snprintf(out, n, "%s_%s_%d", groups[g], i < half ? "left" : "right", i % half + 1);
            else
                snprintf(out, n, "%s_%d", groups[g], i + 1);
            return;
        }
}

static int set_real(Instance *c, const uint32_t vr[], size_t nvr, const double value[])
{
    char name[64];
    /* check everything first: a refused call changes nothing */
    for (size_t k = 0; k < nvr; k++) {
        uint32_t v = vr[k];
        if (v >= (uint32_t)c->n_vars) {
            logf_(c, 1, "set refused: unknown value reference %u (got %g)", v, value[k]);
            return ST_ERROR;
        }
        const int pre = v >= (uint32_t)c->off_pre;
        var_name(c, v, name, sizeof name);
        if (!pre && v >= (uint32_t)c->off_rail) {
            logf_(c, 1, "set refused: %s is an output: it cannot be set (got %.17g)", name, value[k]);
            return ST_ERROR;
        }
        if (v == 0 && c->K.vs && !speed_ok(&c->K, value[k])) {
            logf_(c, 1, "set refused: speed = %.17g m/s is outside this FMU's speed range [%g, %g] m/s (or not "
                  "finite)", value[k], c->K.speed_min, c->K.speed_max);
            return ST_ERROR;
        }
        if (!isfinite(value[k])) {
            logf_(c, 1, "set refused: %s = %g is not finite", name, value[k]);
            return ST_ERROR;
        }
        if (v >= (uint32_t)c->off_force && fabs(value[k]) > MAX_FORCE) {
            logf_(c, 1, "set refused: %s = %g N exceeds the largest wheel force %g N in magnitude", name, value[k],
                  MAX_FORCE);
            return ST_ERROR;
        }
        if ((v < (uint32_t)c->off_force && !(v == 0 && c->K.vs)) || pre) {
            if (!require_mode(c, "setting a parameter", M(MODE_INSTANTIATED) | M(MODE_INIT))) {
                logf_(c, 1, "set refused: parameter %s has variability 'fixed': it cannot be changed after "
                      "initialization (got %.17g)", name, value[k]);
                return ST_ERROR;
            }
        } else if (!require_mode(c, "setting an input", M(MODE_INSTANTIATED) | M(MODE_INIT) | M(MODE_STEP))) {
            logf_(c, 1, "set refused: %s = %.17g", name, value[k]);
            return ST_ERROR;
        }
    }
    for (size_t k = 0; k < nvr; k++)
        c->values[vr[k] >= (uint32_t)c->off_pre ? c->off_comp + (vr[k] - c->off_pre) : vr[k]] = value[k];
    return ST_OK;
}

static int no_such_type(Instance *c, const char *type, size_t nvr)
{
    if (nvr == 0) return ST_OK;
    logf_(c, 1, "this FMU has no %s variables (%lu value reference(s) given)", type, (unsigned long)nvr);
    return ST_ERROR;
}

static int unsupported(Instance *c, const char *call)
{
    logf_(c, 1, "%s is not supported by this co-simulation FMU", call);
    return ST_ERROR;
}

/* ----------------------------------------------------------------------------- FMU state */
static int get_state(Instance *c, void **state)
{
    if (!state) { logf_(c, 1, "getFMUstate: no state pointer"); return ST_ERROR; }
    if (!*state) {
        *state = mem_alloc(c, c->state_bytes);
        if (!*state) { logf_(c, 1, "getFMUstate: out of memory"); return ST_ERROR; }
    }
    memcpy(*state, c->state, c->state_bytes);
    return ST_OK;
}

static int state_fits(Instance *c, const void *state, size_t size, const char *call)
{
    Scalars sc;
    if (!state || size != c->state_bytes) {
        logf_(c, 1, "%s: cannot restore this state: its size does not fit this FMU", call);
        return 0;
    }
    memcpy(&sc, state, sizeof sc);
    if (sc.magic != STATE_MAGIC || sc.version != STATE_VERSION || sc.mode < MODE_INSTANTIATED
        || sc.mode > MODE_TERMINATED || sc.p < 0 || sc.p >= c->W || sc.b < 0 || sc.b >= c->K.block) {
        logf_(c, 1, "%s: cannot restore this state: it was not made by this FMU", call);
        return 0;
    }
    return 1;
}

static int set_state(Instance *c, const void *state)
{
    if (!state_fits(c, state, c->state_bytes, "setFMUstate")) return ST_ERROR;
    memcpy(c->state, state, c->state_bytes);
    c->pred_valid = 0;
    setup_geometry(c);
    return ST_OK;
}

static int free_state(Instance *c, void **state)
{
    if (state && *state) { mem_free(c, *state); *state = NULL; }
    return ST_OK;
}

static int serialize(Instance *c, const void *state, void *bytes, size_t size, const char *fn)
{
    if (!state || size < c->state_bytes) { logf_(c, 1, "%s: buffer too small", fn); return ST_ERROR; }
    memcpy(bytes, state, c->state_bytes);
    return ST_OK;
}

static int deserialize(Instance *c, const void *bytes, size_t size, void **state)
{
    if (!state_fits(c, bytes, size, "deserializeFMUstate")) return ST_ERROR;
    if (!*state) {
        *state = mem_alloc(c, c->state_bytes);
        if (!*state) { logf_(c, 1, "deserializeFMUstate: out of memory"); return ST_ERROR; }
    }
    memcpy(*state, bytes, size);
    return ST_OK;
}

/* ----------------------------------------------------------------------------- resource URI */
/* file:///C:/a%20b/ -> C:/a b/ ; file:///home/x/ -> /home/x/ ; a plain path is kept. */
static int uri_to_path(const char *uri, char *out, size_t n)
{
    const char *s = uri;
    size_t k = 0;
    if (strncmp(s, "file://", 7) == 0) {
        s += 7;
        if (strncmp(s, "localhost/", 10) == 0) s += 9;
    } else if (strncmp(s, "file:", 5) == 0) {
        s += 5;
    }
    if (s[0] == '/' && s[1] && s[2] == ':') s++; /* /C:/... */
    for (; *s && k + 1 < n; s++) {
        if (*s == '%' && s[1] && s[2]) {
            char hex[3] = {s[1], s[2], 0};
            out[k++] = (char)strtol(hex, NULL, 16);
            s += 2;
        } else {
            out[k++] = *s;
        }
    }
    out[k] = 0;
    return *s == 0;
}

/* ============================================================================= FMI 2.0 */
#define C2 ((Instance *)c)
#define ST2(x) ((fmi2Status)(x))

PORO_EXPORT const char *FMI2_NAME(fmi2GetTypesPlatform)(void) { return "default"; }
PORO_EXPORT const char *FMI2_NAME(fmi2GetVersion)(void) { return "2.0"; }

PORO_EXPORT fmi2Status FMI2_NAME(fmi2SetDebugLogging)(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[])
{
    (void)n; (void)cat;
    if (!c) return fmi2Error;
    C2->logging_on = on != 0;
    return fmi2OK;
}

PORO_EXPORT fmi2Component FMI2_NAME(fmi2Instantiate)(fmi2String name, fmi2Type type, fmi2String guid,
                                                    fmi2String resources, const fmi2CallbackFunctions *cb,
                                                    fmi2Boolean visible, fmi2Boolean loggingOn)
{
    char path[4096];
    Instance tmp;
    (void)visible;
    memset(&tmp, 0, sizeof tmp);
    tmp.fmi = 2;
    tmp.name = (char *)(name ? name : "poro");
    if (cb) tmp.cb2 = *cb;
    if (type != fmi2CoSimulation) { logf_(&tmp, 1, "fmi2Instantiate: this FMU supports co-simulation only"); return NULL; }
    if (!resources || !uri_to_path(resources, path, sizeof path)) {
        logf_(&tmp, 1, "fmi2Instantiate: no usable fmuResourceLocation");
        return NULL;
    }
    return instantiate(2, name, path, loggingOn, cb, NULL, NULL, guid);
}

PORO_EXPORT void FMI2_NAME(fmi2FreeInstance)(fmi2Component c) { free_instance(C2); }

PORO_EXPORT fmi2Status FMI2_NAME(fmi2SetupExperiment)(fmi2Component c, fmi2Boolean tolDefined, fmi2Real tol,
                                                    fmi2Real start, fmi2Boolean stopDefined, fmi2Real stop)
{
    (void)tolDefined; (void)tol; (void)stopDefined; (void)stop;
    if (!c) return fmi2Error;
    if (!require_mode(C2, "fmi2SetupExperiment", M(MODE_INSTANTIATED))) return fmi2Error;
    C2->s->time = start;
    return fmi2OK;
}

PORO_EXPORT fmi2Status FMI2_NAME(fmi2EnterInitializationMode)(fmi2Component c)
{
    return c ? ST2(enter_init(C2, C2->s->time)) : fmi2Error;
}
PORO_EXPORT fmi2Status FMI2_NAME(fmi2ExitInitializationMode)(fmi2Component c) { return c ? ST2(exit_init(C2)) : fmi2Error; }
PORO_EXPORT fmi2Status FMI2_NAME(fmi2Terminate)(fmi2Component c) { return c ? ST2(terminate(C2)) : fmi2Error; }
PORO_EXPORT fmi2Status FMI2_NAME(fmi2Reset)(fmi2Component c) { return c ? ST2(reset(C2)) : fmi2Error; }

PORO_EXPORT fmi2Status FMI2_NAME(fmi2GetReal)(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real v[])
{
    return c ? ST2(get_real(C2, vr, nvr, v)) : fmi2Error;
}
PORO_EXPORT fmi2Status FMI2_NAME(fmi2SetReal)(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real v[])
{
    return c ? ST2(set_real(C2, vr, nvr, v)) : fmi2Error;
}
PORO_EXPORT fmi2Status FMI2_NAME(fmi2GetInteger)(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer v[])
{
    (void)vr; (void)v;
    return c ? ST2(no_such_type(C2, "Integer", nvr)) : fmi2Error;
}
PORO_EXPORT fmi2Status FMI2_NAME(fmi2SetInteger)(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer v[])
{
    (void)vr; (void)v;
    return c ? ST2(no_such_type(C2, "Integer", nvr)) : fmi2Error;
}
PORO_EXPORT fmi2Status FMI2_NAME(fmi2GetBoolean)(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean v[])
{
    (void)vr; (void)v;
    return c ? ST2(no_such_type(C2, "Boolean", nvr)) : fmi2Error;
}
PORO_EXPORT fmi2Status FMI2_NAME(fmi2SetBoolean)(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean v[])
{
    (void)vr; (void)v;
    return c ? ST2(no_such_type(C2, "Boolean", nvr)) : fmi2Error;
}
PORO_EXPORT fmi2Status FMI2_NAME(fmi2GetString)(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String v[])
{
    (void)vr; (void)v;
    return c ? ST2(no_such_type(C2, "String", nvr)) : fmi2Error;
}
PORO_EXPORT fmi2Status FMI2_NAME(fmi2SetString)(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String v[])
{
    (void)vr; (void)v;
    return c ? ST2(no_such_type(C2, "String", nvr)) : fmi2Error;
}

PORO_EXPORT fmi2Status FMI2_NAME(fmi2GetFMUstate)(fmi2Component c, fmi2FMUstate *state)
{
    return c ? ST2(get_state(C2, state)) : fmi2Error;
}
PORO_EXPORT fmi2Status FMI2_NAME(fmi2SetFMUstate)(fmi2Component c, fmi2FMUstate state)
{
    return c ? ST2(set_state(C2, state)) : fmi2Error;
}
PORO_EXPORT fmi2Status FMI2_NAME(fmi2FreeFMUstate)(fmi2Component c, fmi2FMUstate *state)
{
    return c ? ST2(free_state(C2, state)) : fmi2Error;
}
PORO_EXPORT fmi2Status FMI2_NAME(fmi2SerializedFMUstateSize)(fmi2Component c, fmi2FMUstate state, size_t *size)
{
    (void)state;
    if (!c || !size) return fmi2Error;
    *size = C2->state_bytes;
    return fmi2OK;
}
PORO_EXPORT fmi2Status FMI2_NAME(fmi2SerializeFMUstate)(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size)
{
    return c ? ST2(serialize(C2, state, bytes, size, "fmi2SerializeFMUstate")) : fmi2Error;
}
PORO_EXPORT fmi2Status FMI2_NAME(fmi2DeSerializeFMUstate)(fmi2Component c, const fmi2Byte bytes[], size_t size,
                                                        fmi2FMUstate *state)
{
    return c && state ? ST2(deserialize(C2, bytes, size, state)) : fmi2Error;
}
PORO_EXPORT fmi2Status FMI2_NAME(fmi2GetDirectionalDerivative)(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                                             const fmi2ValueReference z[], size_t nz,
                                                             const fmi2Real dv[], fmi2Real dz[])
{
    (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz;
    return c ? ST2(unsupported(C2, "fmi2GetDirectionalDerivative")) : fmi2Error;
}
PORO_EXPORT fmi2Status FMI2_NAME(fmi2SetRealInputDerivatives)(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                                            const fmi2Integer order[], const fmi2Real v[])
{
    (void)vr; (void)nvr; (void)order; (void)v;
    return c ? ST2(unsupported(C2, "fmi2SetRealInputDerivatives")) : fmi2Error;
}
PORO_EXPORT fmi2Status FMI2_NAME(fmi2GetRealOutputDerivatives)(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                                             const fmi2Integer order[], fmi2Real v[])
{
    (void)vr; (void)nvr; (void)order; (void)v;
    return c ? ST2(unsupported(C2, "fmi2GetRealOutputDerivatives")) : fmi2Error;
}
PORO_EXPORT fmi2Status FMI2_NAME(fmi2DoStep)(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior)
{
    (void)noSetPrior;
    return c ? ST2(do_step(C2, t, h)) : fmi2Error;
}
PORO_EXPORT fmi2Status FMI2_NAME(fmi2CancelStep)(fmi2Component c)
{
    return c ? ST2(unsupported(C2, "fmi2CancelStep (doStep never returns fmi2Pending)")) : fmi2Error;
}
PORO_EXPORT fmi2Status FMI2_NAME(fmi2GetStatus)(fmi2Component c, const fmi2StatusKind s, fmi2Status *v)
{
    (void)s; (void)v;
    return c ? ST2(unsupported(C2, "fmi2GetStatus")) : fmi2Error;
}
PORO_EXPORT fmi2Status FMI2_NAME(fmi2GetRealStatus)(fmi2Component c, const fmi2StatusKind s, fmi2Real *v)
{
    if (!c) return fmi2Error;
    if (s == fmi2LastSuccessfulTime && v) { *v = C2->s->time; return fmi2OK; }
    return ST2(unsupported(C2, "fmi2GetRealStatus of this kind"));
}
PORO_EXPORT fmi2Status FMI2_NAME(fmi2GetIntegerStatus)(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v)
{
    (void)s; (void)v;
    return c ? ST2(unsupported(C2, "fmi2GetIntegerStatus")) : fmi2Error;
}
PORO_EXPORT fmi2Status FMI2_NAME(fmi2GetBooleanStatus)(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v)
{
    if (!c) return fmi2Error;
    if (s == fmi2Terminated && v) { *v = fmi2False; return fmi2OK; }
    return ST2(unsupported(C2, "fmi2GetBooleanStatus of this kind"));
}
PORO_EXPORT fmi2Status FMI2_NAME(fmi2GetStringStatus)(fmi2Component c, const fmi2StatusKind s, fmi2String *v)
{
    (void)s; (void)v;
    return c ? ST2(unsupported(C2, "fmi2GetStringStatus")) : fmi2Error;
}

/* ============================================================================= FMI 3.0 */
#define C3 ((Instance *)c)
#define ST3(x) ((fmi3Status)(x))
#define NOT3(call) return c ? ST3(unsupported(C3, call)) : fmi3Error

PORO_EXPORT const char *FMI3_NAME(fmi3GetVersion)(void) { return "3.0"; }

PORO_EXPORT fmi3Status FMI3_NAME(fmi3SetDebugLogging)(fmi3Instance c, fmi3Boolean on, size_t n, const fmi3String cat[])
{
    (void)n; (void)cat;
    if (!c) return fmi3Error;
    C3->logging_on = on;
    return fmi3OK;
}

PORO_EXPORT fmi3Instance FMI3_NAME(fmi3InstantiateModelExchange)(fmi3String name, fmi3String token, fmi3String res,
                                                                fmi3Boolean visible, fmi3Boolean loggingOn,
                                                                fmi3InstanceEnvironment env, fmi3LogMessageCallback log)
{
    (void)name; (void)token; (void)res; (void)visible; (void)loggingOn;
    if (log) log(env, fmi3Error, "logStatusError", "this FMU supports co-simulation only");
    return NULL;
}

PORO_EXPORT fmi3Instance FMI3_NAME(fmi3InstantiateCoSimulation)(
    fmi3String name, fmi3String token, fmi3String res, fmi3Boolean visible, fmi3Boolean loggingOn,
    fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed, const fmi3ValueReference required[], size_t nRequired,
    fmi3InstanceEnvironment env, fmi3LogMessageCallback log, fmi3IntermediateUpdateCallback update)
{
    char path[4096];
    (void)visible; (void)earlyReturnAllowed; (void)required; (void)nRequired; (void)update;
    if (eventModeUsed) {
        if (log) log(env, fmi3Error, "logStatusError", "fmi3InstantiateCoSimulation: event mode is not supported");
        return NULL;
    }
    if (!res || !uri_to_path(res, path, sizeof path)) {
        if (log) log(env, fmi3Error, "logStatusError", "fmi3InstantiateCoSimulation: no usable resourcePath");
        return NULL;
    }
    return instantiate(3, name, path, loggingOn, NULL, env, log, token);
}

PORO_EXPORT fmi3Instance FMI3_NAME(fmi3InstantiateScheduledExecution)(
    fmi3String name, fmi3String token, fmi3String res, fmi3Boolean visible, fmi3Boolean loggingOn,
    fmi3InstanceEnvironment env, fmi3LogMessageCallback log, fmi3ClockUpdateCallback clock,
    fmi3LockPreemptionCallback lock, fmi3UnlockPreemptionCallback unlock)
{
    (void)name; (void)token; (void)res; (void)visible; (void)loggingOn; (void)clock; (void)lock; (void)unlock;
    if (log) log(env, fmi3Error, "logStatusError", "this FMU supports co-simulation only");
    return NULL;
}

PORO_EXPORT void FMI3_NAME(fmi3FreeInstance)(fmi3Instance c) { free_instance(C3); }

PORO_EXPORT fmi3Status FMI3_NAME(fmi3EnterInitializationMode)(fmi3Instance c, fmi3Boolean tolDefined, fmi3Float64 tol,
                                                            fmi3Float64 start, fmi3Boolean stopDefined, fmi3Float64 stop)
{
    (void)tolDefined; (void)tol; (void)stopDefined; (void)stop;
    return c ? ST3(enter_init(C3, start)) : fmi3Error;
}
PORO_EXPORT fmi3Status FMI3_NAME(fmi3ExitInitializationMode)(fmi3Instance c) { return c ? ST3(exit_init(C3)) : fmi3Error; }
PORO_EXPORT fmi3Status FMI3_NAME(fmi3EnterEventMode)(fmi3Instance c) { NOT3("fmi3EnterEventMode"); }
PORO_EXPORT fmi3Status FMI3_NAME(fmi3Terminate)(fmi3Instance c) { return c ? ST3(terminate(C3)) : fmi3Error; }
PORO_EXPORT fmi3Status FMI3_NAME(fmi3Reset)(fmi3Instance c) { return c ? ST3(reset(C3)) : fmi3Error; }

PORO_EXPORT fmi3Status FMI3_NAME(fmi3GetFloat64)(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                               fmi3Float64 v[], size_t nv)
{
    if (!c) return fmi3Error;
    if (nv < nvr) { logf_(C3, 1, "fmi3GetFloat64: nValues %lu < nValueReferences %lu", (unsigned long)nv, (unsigned long)nvr); return fmi3Error; }
    return ST3(get_real(C3, vr, nvr, v));
}
PORO_EXPORT fmi3Status FMI3_NAME(fmi3SetFloat64)(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                               const fmi3Float64 v[], size_t nv)
{
    if (!c) return fmi3Error;
    if (nv != nvr) { logf_(C3, 1, "fmi3SetFloat64: nValues %lu != nValueReferences %lu", (unsigned long)nv, (unsigned long)nvr); return fmi3Error; }
    for (size_t k = 0; k < nvr; k++)
        if (vr[k] == (fmi3ValueReference)C3->n_vars) { logf_(C3, 1, "set refused: time is the independent variable"); return fmi3Error; }
    return ST3(set_real(C3, vr, nvr, v));
}

#define NO_TYPE3(fn, T, tname)                                                                                 \
    PORO_EXPORT fmi3Status FMI3_NAME(fmi3Get##fn)(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, \
                                                 T v[], size_t nv)                                             \
    {                                                                                                          \
        (void)vr; (void)v; (void)nv;                                                                           \
        return c ? ST3(no_such_type(C3, tname, nvr)) : fmi3Error;                                              \
    }                                                                                                          \
    PORO_EXPORT fmi3Status FMI3_NAME(fmi3Set##fn)(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, \
                                                 const T v[], size_t nv)                                       \
    {                                                                                                          \
        (void)vr; (void)v; (void)nv;                                                                           \
        return c ? ST3(no_such_type(C3, tname, nvr)) : fmi3Error;                                              \
    }
NO_TYPE3(Float32, fmi3Float32, "Float32")
NO_TYPE3(Int8, fmi3Int8, "Int8")
NO_TYPE3(UInt8, fmi3UInt8, "UInt8")
NO_TYPE3(Int16, fmi3Int16, "Int16")
NO_TYPE3(UInt16, fmi3UInt16, "UInt16")
NO_TYPE3(Int32, fmi3Int32, "Int32")
NO_TYPE3(UInt32, fmi3UInt32, "UInt32")
NO_TYPE3(Int64, fmi3Int64, "Int64")
NO_TYPE3(UInt64, fmi3UInt64, "UInt64")
NO_TYPE3(Boolean, fmi3Boolean, "Boolean")
NO_TYPE3(String, fmi3String, "String")

PORO_EXPORT fmi3Status FMI3_NAME(fmi3GetBinary)(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                              size_t sizes[], fmi3Binary v[], size_t nv)
{
    (void)vr; (void)sizes; (void)v; (void)nv;
    return c ? ST3(no_such_type(C3, "Binary", nvr)) : fmi3Error;
}
PORO_EXPORT fmi3Status FMI3_NAME(fmi3SetBinary)(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                              const size_t sizes[], const fmi3Binary v[], size_t nv)
{
    (void)vr; (void)sizes; (void)v; (void)nv;
    return c ? ST3(no_such_type(C3, "Binary", nvr)) : fmi3Error;
}
PORO_EXPORT fmi3Status FMI3_NAME(fmi3GetClock)(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Clock v[])
{
    (void)vr; (void)v;
    return c ? ST3(no_such_type(C3, "Clock", nvr)) : fmi3Error;
}
PORO_EXPORT fmi3Status FMI3_NAME(fmi3SetClock)(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock v[])
{
    (void)vr; (void)v;
    return c ? ST3(no_such_type(C3, "Clock", nvr)) : fmi3Error;
}

PORO_EXPORT fmi3Status FMI3_NAME(fmi3GetNumberOfVariableDependencies)(fmi3Instance c, fmi3ValueReference vr, size_t *n)
{
    (void)vr; (void)n;
    NOT3("fmi3GetNumberOfVariableDependencies");
}
PORO_EXPORT fmi3Status FMI3_NAME(fmi3GetVariableDependencies)(fmi3Instance c, fmi3ValueReference dep, size_t ei[],
                                                            fmi3ValueReference ind[], size_t eii[],
                                                            fmi3DependencyKind kinds[], size_t n)
{
    (void)dep; (void)ei; (void)ind; (void)eii; (void)kinds; (void)n;
    NOT3("fmi3GetVariableDependencies");
}

PORO_EXPORT fmi3Status FMI3_NAME(fmi3GetFMUState)(fmi3Instance c, fmi3FMUState *state)
{
    return c ? ST3(get_state(C3, state)) : fmi3Error;
}
PORO_EXPORT fmi3Status FMI3_NAME(fmi3SetFMUState)(fmi3Instance c, fmi3FMUState state)
{
    return c ? ST3(set_state(C3, state)) : fmi3Error;
}
PORO_EXPORT fmi3Status FMI3_NAME(fmi3FreeFMUState)(fmi3Instance c, fmi3FMUState *state)
{
    return c ? ST3(free_state(C3, state)) : fmi3Error;
}
PORO_EXPORT fmi3Status FMI3_NAME(fmi3SerializedFMUStateSize)(fmi3Instance c, fmi3FMUState state, size_t *size)
{
    (void)state;
    if (!c || !size) return fmi3Error;
    *size = C3->state_bytes;
    return fmi3OK;
}
PORO_EXPORT fmi3Status FMI3_NAME(fmi3SerializeFMUState)(fmi3Instance c, fmi3FMUState state, fmi3Byte bytes[], size_t size)
{
    return c ? ST3(serialize(C3, state, bytes, size, "fmi3SerializeFMUState")) : fmi3Error;
}
PORO_EXPORT fmi3Status FMI3_NAME(fmi3DeserializeFMUState)(fmi3Instance c, const fmi3Byte bytes[], size_t size,
                                                        fmi3FMUState *state)
{
    return c && state ? ST3(deserialize(C3, bytes, size, state)) : fmi3Error;
}

PORO_EXPORT fmi3Status FMI3_NAME(fmi3GetDirectionalDerivative)(fmi3Instance c, const fmi3ValueReference u[], size_t nu,
                                                             const fmi3ValueReference k[], size_t nk,
                                                             const fmi3Float64 seed[], size_t ns,
                                                             fmi3Float64 sens[], size_t nsens)
{
    (void)u; (void)nu; (void)k; (void)nk; (void)seed; (void)ns; (void)sens; (void)nsens;
    NOT3("fmi3GetDirectionalDerivative");
}
PORO_EXPORT fmi3Status FMI3_NAME(fmi3GetAdjointDerivative)(fmi3Instance c, const fmi3ValueReference u[], size_t nu,
                                                         const fmi3ValueReference k[], size_t nk,
                                                         const fmi3Float64 seed[], size_t ns,
                                                         fmi3Float64 sens[], size_t nsens)
{
    (void)u; (void)nu; (void)k; (void)nk; (void)seed; (void)ns; (void)sens; (void)nsens;
    NOT3("fmi3GetAdjointDerivative");
}
PORO_EXPORT fmi3Status FMI3_NAME(fmi3EnterConfigurationMode)(fmi3Instance c) { NOT3("fmi3EnterConfigurationMode"); }
PORO_EXPORT fmi3Status FMI3_NAME(fmi3ExitConfigurationMode)(fmi3Instance c) { NOT3("fmi3ExitConfigurationMode"); }

PORO_EXPORT fmi3Status FMI3_NAME(fmi3GetIntervalDecimal)(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                                       fmi3Float64 iv[], fmi3IntervalQualifier q[])
{
    (void)vr; (void)nvr; (void)iv; (void)q;
    NOT3("fmi3GetIntervalDecimal");
}
PORO_EXPORT fmi3Status FMI3_NAME(fmi3GetIntervalFraction)(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                                        fmi3UInt64 cnt[], fmi3UInt64 res[], fmi3IntervalQualifier q[])
{
    (void)vr; (void)nvr; (void)cnt; (void)res; (void)q;
    NOT3("fmi3GetIntervalFraction");
}
PORO_EXPORT fmi3Status FMI3_NAME(fmi3GetShiftDecimal)(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                                    fmi3Float64 sh[])
{
    (void)vr; (void)nvr; (void)sh;
    NOT3("fmi3GetShiftDecimal");
}
PORO_EXPORT fmi3Status FMI3_NAME(fmi3GetShiftFraction)(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                                     fmi3UInt64 cnt[], fmi3UInt64 res[])
{
    (void)vr; (void)nvr; (void)cnt; (void)res;
    NOT3("fmi3GetShiftFraction");
}
PORO_EXPORT fmi3Status FMI3_NAME(fmi3SetIntervalDecimal)(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                                       const fmi3Float64 iv[])
{
    (void)vr; (void)nvr; (void)iv;
    NOT3("fmi3SetIntervalDecimal");
}
PORO_EXPORT fmi3Status FMI3_NAME(fmi3SetIntervalFraction)(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                                        const fmi3UInt64 cnt[], const fmi3UInt64 res[])
{
    (void)vr; (void)nvr; (void)cnt; (void)res;
    NOT3("fmi3SetIntervalFraction");
}
PORO_EXPORT fmi3Status FMI3_NAME(fmi3SetShiftDecimal)(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                                    const fmi3Float64 sh[])
{
    (void)vr; (void)nvr; (void)sh;
    NOT3("fmi3SetShiftDecimal");
}
PORO_EXPORT fmi3Status FMI3_NAME(fmi3SetShiftFraction)(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                                     const fmi3UInt64 cnt[], const fmi3UInt64 res[])
{
    (void)vr; (void)nvr; (void)cnt; (void)res;
    NOT3("fmi3SetShiftFraction");
}
PORO_EXPORT fmi3Status FMI3_NAME(fmi3EvaluateDiscreteStates)(fmi3Instance c) { NOT3("fmi3EvaluateDiscreteStates"); }
PORO_EXPORT fmi3Status FMI3_NAME(fmi3UpdateDiscreteStates)(fmi3Instance c, fmi3Boolean *a, fmi3Boolean *b,
                                                         fmi3Boolean *d, fmi3Boolean *e, fmi3Boolean *f,
                                                         fmi3Float64 *g)
{
    (void)a; (void)b; (void)d; (void)e; (void)f; (void)g;
    NOT3("fmi3UpdateDiscreteStates");
}
PORO_EXPORT fmi3Status FMI3_NAME(fmi3EnterContinuousTimeMode)(fmi3Instance c) { NOT3("fmi3EnterContinuousTimeMode"); }
PORO_EXPORT fmi3Status FMI3_NAME(fmi3CompletedIntegratorStep)(fmi3Instance c, fmi3Boolean noSet, fmi3Boolean *a,
                                                            fmi3Boolean *b)
{
    (void)noSet; (void)a; (void)b;
    NOT3("fmi3CompletedIntegratorStep");
}
PORO_EXPORT fmi3Status FMI3_NAME(fmi3SetTime)(fmi3Instance c, fmi3Float64 t) { (void)t; NOT3("fmi3SetTime"); }
PORO_EXPORT fmi3Status FMI3_NAME(fmi3SetContinuousStates)(fmi3Instance c, const fmi3Float64 x[], size_t n)
{
    (void)x; (void)n;
    NOT3("fmi3SetContinuousStates");
}
PORO_EXPORT fmi3Status FMI3_NAME(fmi3GetContinuousStateDerivatives)(fmi3Instance c, fmi3Float64 d[], size_t n)
{
    (void)d; (void)n;
    NOT3("fmi3GetContinuousStateDerivatives");
}
PORO_EXPORT fmi3Status FMI3_NAME(fmi3GetEventIndicators)(fmi3Instance c, fmi3Float64 e[], size_t n)
{
    (void)e; (void)n;
    NOT3("fmi3GetEventIndicators");
}
PORO_EXPORT fmi3Status FMI3_NAME(fmi3GetContinuousStates)(fmi3Instance c, fmi3Float64 x[], size_t n)
{
    (void)x; (void)n;
    NOT3("fmi3GetContinuousStates");
}
PORO_EXPORT fmi3Status FMI3_NAME(fmi3GetNominalsOfContinuousStates)(fmi3Instance c, fmi3Float64 x[], size_t n)
{
    (void)x; (void)n;
    NOT3("fmi3GetNominalsOfContinuousStates");
}
PORO_EXPORT fmi3Status FMI3_NAME(fmi3GetNumberOfEventIndicators)(fmi3Instance c, size_t *n)
{
    if (!c || !n) return fmi3Error;
    *n = 0;
    return fmi3OK;
}
PORO_EXPORT fmi3Status FMI3_NAME(fmi3GetNumberOfContinuousStates)(fmi3Instance c, size_t *n)
{
    if (!c || !n) return fmi3Error;
    *n = 0;
    return fmi3OK;
}
PORO_EXPORT fmi3Status FMI3_NAME(fmi3EnterStepMode)(fmi3Instance c) { NOT3("fmi3EnterStepMode (event mode is not used)"); }
PORO_EXPORT fmi3Status FMI3_NAME(fmi3GetOutputDerivatives)(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                                         const fmi3Int32 order[], fmi3Float64 v[], size_t nv)
{
    (void)vr; (void)nvr; (void)order; (void)v; (void)nv;
    NOT3("fmi3GetOutputDerivatives");
}
PORO_EXPORT fmi3Status FMI3_NAME(fmi3DoStep)(fmi3Instance c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSetPrior,
                                           fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                                           fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime)
{
    int st;
    (void)noSetPrior;
    if (!c) return fmi3Error;
    st = do_step(C3, t, h);
    if (eventHandlingNeeded) *eventHandlingNeeded = false;
    if (terminateSimulation) *terminateSimulation = false;
    if (earlyReturn) *earlyReturn = false;
    if (lastSuccessfulTime) *lastSuccessfulTime = st == ST_OK ? t + h : t;
    return ST3(st);
}
PORO_EXPORT fmi3Status FMI3_NAME(fmi3ActivateModelPartition)(fmi3Instance c, fmi3ValueReference clock, fmi3Float64 t)
{
    (void)clock; (void)t;
    NOT3("fmi3ActivateModelPartition");
}
