/* Full-batch Rprop fit of a sigmoid MLP (course_lib.nfq.QFunction.fit), fused and blocked.

   The patterns are processed in blocks of P: forward pass, error and back-propagation of a
   block run one after another, so every intermediate stays in the first-level cache; products
   are register-blocked, the gradient is summed lane-wise over the epoch in sums of S = 16 lanes.
   Vector width and blocking follow the build's target (the compiler's -march): with AVX-512
   (32 registers) 64-byte vectors, products in blocks of 4 rows x 4 vectors and gradient sums
   in blocks of 4 x 4 pairs of units; with AVX2 (16 registers) 32-byte vectors, 4 x 2 and
   3 x 4 (the AVX-512 blocks would need 32 registers: GCC split every vector operation in two
   and spilled, 0.07 of sgemm); 16-byte vectors otherwise. Every product and sum adds the
   same terms in the same order at any width (a 16-lane sum is 1, 2 or 4 vectors, each of which
   takes the patterns it always took), so the AVX-512 and the AVX2 build of one compiler give the
   same bits; only the time differs.
   Unit counts are padded to multiples of 4 with zero weights; the products skip the padded
   rows and columns (the output layer's one unit, the inputs past a multiple of 4), which
   changes no bit of the fit, only the time (a 14k-pattern fit: 0.27 -> 0.25 s).
   Rprop acts on the gradient's sign only, so the kernel back-propagates 2^64 times the error
   (exact: a power of two): on saturated sigmoids the deltas then stay normal floats instead
   of subnormal ones, each of which costs a microcode assist (a 14k-pattern fit on random
   targets: 1.07 -> 0.39 s). Flushing subnormals to zero instead would change the fit: a tiny
   gradient's sign counts (measured: the 1-D reach test's seeds 0 and 3 fell from 1.0 to 0.6).
   The sigmoid is written out in vectors (sigmoid_rows), inline, instead of a call to libm's
   vector expf and a division per vector. Saturated units whose activation is a subnormal
   float (z < -87) still cost an assist in each vector product they enter; clamping them to
   the smallest normal float would avoid that but changes the inputs of the gradient sums, as
   flush-to-zero does.
   The optimiser is torch.optim.Rprop's step (iRprop-). Built and loaded by fused_rprop.py;
   tests/test_nfq.py checks it against autograd and torch.optim.Rprop, that every thread
   count gives the same bits, and that the AVX2 and AVX-512 builds do. */
#include <math.h>
#include <pthread.h>
#include <sched.h>
#include <stdatomic.h>
#if defined(__AVX512F__) || defined(__AVX2__)
#include <immintrin.h>
#endif
#include <stdlib.h>
#include <string.h>
#include <time.h>

#if defined(__AVX512F__)
#define VB 64                /* bytes per vector */
#define FC 4                 /* a product block: 4 rows x FC vectors */
#define GR 4                 /* a gradient block: GR x GC pairs of units */
#define GC 4
#define TARGET "avx512f: 64-byte vectors, blocks 4x4 (products), 4x4 (gradient)"
#elif defined(__AVX2__)
#define VB 32
#define FC 2
#define GR 3
#define GC 4
#define TARGET "avx2: 32-byte vectors, blocks 4x2 (products), 3x4 (gradient)"
#else
#define VB 16
#define FC 2
#define GR 3
#define GC 4
#define TARGET "generic: 16-byte vectors, blocks 4x2 (products), 3x4 (gradient)"
#endif
#define P 64                 /* patterns per block */
#define V (VB / 4)           /* floats per vector */
#define NV (P / V)           /* vectors per block row */
#define S 16                 /* lanes of a gradient sum, at every width */
#define H (S / V)            /* vectors per gradient sum */
#define MAXL 8               /* layers at most */
typedef float vf __attribute__((vector_size(VB)));
typedef int vi __attribute__((vector_size(VB)));
typedef struct { vf h[H]; } Sum;   /* 16 lanes: lane i of vector h is lane h * V + i */

#if defined(__clang__)
#define COMPILER "clang " __clang_version__
#elif defined(__GNUC__)
#define COMPILER "gcc " __VERSION__
#else
#define COMPILER "an unknown compiler"
#endif
#ifndef NFQ_FLAGS
#define NFQ_FLAGS "(not recorded)"   /* fused_rprop.py passes the flags it compiles with */
#endif

/* how this library was built (fused_rprop.py records it in every artifact's provenance) */
const char *nfq_target(void) { return TARGET; }
const char *nfq_compiler(void) { return COMPILER; }
const char *nfq_flags(void) { return NFQ_FLAGS; }

static inline int pad4(int n) { return (n + 3) & ~3; }

static inline vf pick(vi mask, vf a, vf b) { return (vf)(((vi)a & mask) | ((vi)b & ~mask)); }

/* lo <= t <= hi, NaN kept (pick's rule); vminps/vmaxps return their second operand for a NaN */
static inline vf clamp(vf t, vf lo, vf hi) {
#if defined(__AVX512F__)
    return (vf)_mm512_max_ps((__m512)lo, _mm512_min_ps((__m512)hi, (__m512)t));
#elif defined(__AVX2__)
    return (vf)_mm256_max_ps((__m256)lo, _mm256_min_ps((__m256)hi, (__m256)t));
#else
    t = pick(t > hi, hi, t);
    return pick(t < lo, lo, t);
#endif
}

/* 1 / (1 + e^t), t = -z, in vectors: e^t as Cephes' expf, t = n ln2 + r, e^r by its
   polynomial on |r| <= ln2/2, 2^n written into the exponent bits: within 2 ulp of the
   double-precision sigmoid for z in [-88, 110], as libm's expf and a division (-ffast-math,
   which the build does not use, would reassociate the reduction: 6 ulp).
   t <= 88 keeps e^t finite; t >= -17 changes nothing (1 + e^-17 rounds to 1) and keeps e^t
   normal, so no subnormal intermediate costs a microcode assist. */
static void sigmoid_rows(float *restrict z, int count) {
    const vf hi = (vf){} + 88.0f, lo = (vf){} - 17.0f;
    for (int i = 0; i < count; i += V) {
        vf t = -*(vf *)(z + i);
        t = clamp(t, lo, hi);
        vi biased = __builtin_convertvector(t * 1.44269504088896341f + 127.5f, vi); /* n + 127 */
        vf n = __builtin_convertvector(biased - 127, vf);
        vf r = t - n * 0.693359375f;
        r = r - n * -2.12194440e-4f;
        vf p = r * 1.9875691500e-4f + 1.3981999507e-3f;
        p = p * r + 8.3334519073e-3f;
        p = p * r + 4.1665795894e-2f;
        p = p * r + 1.6666665459e-1f;
        p = p * r + 5.0000001201e-1f;
        vf e = (p * r * r + r + 1.0f) * (vf)(biased << 23);
        *(vf *)(z + i) = 1.0f / (1.0f + e);
    }
}

#define INLINE static inline __attribute__((always_inline))

/* R rows (R <= 4) of out = W . in + b, vectors c0 .. c0 + C - 1 of each row */
INLINE void forward_block(int R, int C, int in_real, int inp, const float *restrict W,
                          const float *restrict b, const float *restrict in, float *restrict o,
                          int c0) {
    vf acc[4][NV];
    for (int r = 0; r < R; r++)
        for (int c = 0; c < C; c++) acc[r][c] = (vf){} + b[r];
    for (int k = 0; k < in_real; k++) {
        const vf *a = (const vf *)(in + k * P) + c0;
        for (int c = 0; c < C; c++) {
            vf x = a[c];
            for (int r = 0; r < R; r++) acc[r][c] += W[r * inp + k] * x;
        }
    }
    for (int r = 0; r < R; r++)
        for (int c = 0; c < C; c++) ((vf *)(o + r * P))[c0 + c] = acc[r][c];
}

/* out rows (out x P) = W (outp x inp) . in rows (in_real x P) + b: 4 output rows at a time,
   then the rows left over one by one (the output layer's single unit) */
static void forward(int in_real, int inp, int out, const float *restrict W,
                    const float *restrict b, const float *restrict in, float *restrict o) {
    int j = 0;
    for (; j + 4 <= out; j += 4)
        for (int c0 = 0; c0 < NV; c0 += FC)
            forward_block(4, FC, in_real, inp, W + j * inp, b + j, in, o + j * P, c0);
    for (; j < out; j++) forward_block(1, NV, in_real, inp, W + j * inp, b + j, in, o + j * P, 0);
}

/* vectors c0 .. c0 + FC - 1 of rows k .. k + 3 of below = W^T . D (out x P), times a(1 - a) */
INLINE void delta_block(int inp, int out, const float *restrict W, const float *restrict D,
                        const float *restrict a, float *restrict below, int k, int c0) {
    vf acc[4][FC] = {};
    for (int j = 0; j < out; j++) {
        const vf *d = (const vf *)(D + j * P) + c0;
        const float *w = W + j * inp + k;
        for (int c = 0; c < FC; c++) {
            vf x = d[c];
            for (int r = 0; r < 4; r++) acc[r][c] += w[r] * x;
        }
    }
    for (int r = 0; r < 4; r++) {
        const vf *ar = (const vf *)(a + (k + r) * P) + c0;
        vf *o = (vf *)(below + (k + r) * P) + c0;
        for (int c = 0; c < FC; c++) o[c] = acc[r][c] * ar[c] * (1.0f - ar[c]);
    }
}

/* below rows (inp x P) = W^T . D (out x P), the real rows of D only, then times a(1 - a)
   of the input rows */
static void backward_delta(int inp, int out, const float *restrict W, const float *restrict D,
                           const float *restrict a, float *restrict below) {
    for (int k = 0; k < inp; k += 4)
        for (int c0 = 0; c0 < NV; c0 += FC) delta_block(inp, out, W, D, a, below, k, c0);
}

/* the 16-lane sums G[j + r][k + c] += D_{j+r} * a_{k+c} of an R x C block (R, C <= 4),
   one vector of each sum at a time: vector h of a sum takes vectors h, h + H, ... of a row */
INLINE void grad_block(int R, int C, int inp, const float *restrict D, const float *restrict a,
                       Sum *restrict G, int j, int k) {
    for (int h = 0; h < H; h++) {
        vf g[4][4];
        for (int r = 0; r < R; r++)
            for (int c = 0; c < C; c++) g[r][c] = G[(j + r) * inp + k + c].h[h];
        for (int v = h; v < NV; v += H) {
            vf d[4];
            for (int r = 0; r < R; r++) d[r] = ((const vf *)(D + (j + r) * P))[v];
            for (int c = 0; c < C; c++) {
                vf x = ((const vf *)(a + (k + c) * P))[v];
                for (int r = 0; r < R; r++) g[r][c] += d[r] * x;
            }
        }
        for (int r = 0; r < R; r++)
            for (int c = 0; c < C; c++) G[(j + r) * inp + k + c].h[h] = g[r][c];
    }
}

/* lane-wise gradient sums over the real units: G[j][k] += D_j * a_k, Gb[j] += D_j; GR x GC
   pairs at a time, the pairs at the edges (the output unit; the inputs past a multiple of GC)
   in thinner blocks */
static void backward_grad(int in, int inp, int out, const float *restrict D,
                          const float *restrict a, Sum *restrict G, Sum *restrict Gb) {
    for (int j = 0; j < out; j++) {
        const vf *d = (const vf *)(D + j * P);
        for (int h = 0; h < H; h++) {
            vf s = Gb[j].h[h];
            for (int v = h; v < NV; v += H) s += d[v];
            Gb[j].h[h] = s;
        }
    }
    int j = 0;
    for (; j + GR <= out; j += GR) {
        int k = 0;
        for (; k + GC <= in; k += GC) grad_block(GR, GC, inp, D, a, G, j, k);
        for (; k < in; k++) grad_block(GR, 1, inp, D, a, G, j, k);
    }
    for (; j < out; j++) {
        int k = 0;
        for (; k + 4 <= in; k += 4) grad_block(1, 4, inp, D, a, G, j, k);
        for (; k < in; k++) grad_block(1, 1, inp, D, a, G, j, k);
    }
}

/* a 16-lane sum's lanes added in order */
static float hsum(const Sum *x) {
    const float *lane = (const float *)x;
    float s = 0.0f;
    for (int i = 0; i < S; i++) s += lane[i];
    return s;
}

/* torch.optim.Rprop's step (iRprop-), elementwise */
static void rprop(int count, float *p, const float *g_in, float *prev, float *step,
                  float etaminus, float etaplus, float smin, float smax) {
    for (int i = 0; i < count; i++) {
        float g = g_in[i];
        float s = g * prev[i];
        float f = s > 0.0f ? etaplus : (s < 0.0f ? etaminus : 1.0f);
        float st = step[i] * f;
        st = st < smin ? smin : (st > smax ? smax : st);
        step[i] = st;
        if (f == etaminus) g = 0.0f;
        float sg = g > 0.0f ? 1.0f : (g < 0.0f ? -1.0f : 0.0f);
        p[i] -= sg * st;
        prev[i] = g;
    }
}

/* ---- the fit, on one thread or several ---------------------------------------------------

   Stage A of a block of patterns is its forward pass, its error and its back-propagated deltas;
   stage B adds blocks, in order, to the sums of one "unit": a layer's lane-wise gradient sums,
   or the squared error. On one thread B follows A block by block, in the first-level cache. On
   T threads an epoch runs in chunks of K blocks: the threads take the blocks of chunk c's stage
   A and the units of chunk c-1's stage B as they come free (A writes the other half of a double
   buffer), then meet at a barrier. A unit is a whole layer, so that a thread reads each block's
   rows of that layer once; the other thread's blocks come from its cache. Whichever thread
   computes what, every sum adds the same terms in the same order: the fit is bit for bit the
   one-thread fit at any thread count. Each thread gets 2 chunks an epoch at least (fewer
   threads on fewer patterns). A 14k-pattern fit on 2 cores: 0.26 s on one thread, 0.19 s on
   two (the chunk buffers live in the second-level cache, and half of each chunk's blocks come
   from the other core's); two such fits at once on the 2 cores take 0.29 s each. */

#define K 16                 /* blocks per chunk with more than one thread (a power of two) */
#define SPIN_MAX_NS 200000L  /* the longest spin at a barrier, and the shortest */
#define SPIN_MIN_NS 2000L

typedef struct {
    atomic_int count, gen;
    int n;
    pthread_mutex_t lock;
    pthread_cond_t wake;
} Barrier;

static inline void cpu_relax(void) {
#if defined(__x86_64__) || defined(__i386__)
    __builtin_ia32_pause();
#endif
}

/* every thread waits here until all n have arrived. A thread spins for up to *spin ns, then
   sleeps; *spin doubles after a wait that the spinning ended and shrinks 4x after one that
   slept. The threads of a chunk arrive within microseconds of one another on cores of their
   own; where the cores run other work too, the threads soon sleep instead of spinning. */
static void barrier_wait(Barrier *b, long *spin) {
    const int gen = atomic_load_explicit(&b->gen, memory_order_acquire);
    if (atomic_fetch_add_explicit(&b->count, 1, memory_order_acq_rel) == b->n - 1) {
        atomic_store_explicit(&b->count, 0, memory_order_relaxed);
        pthread_mutex_lock(&b->lock);
        atomic_fetch_add_explicit(&b->gen, 1, memory_order_release);
        pthread_cond_broadcast(&b->wake);
        pthread_mutex_unlock(&b->lock);
        return;
    }
    struct timespec t0, t;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    for (int spins = 1;; spins++) {
        if (atomic_load_explicit(&b->gen, memory_order_acquire) != gen) {
            *spin = *spin * 2 < SPIN_MAX_NS ? *spin * 2 : SPIN_MAX_NS;
            return;
        }
        cpu_relax();
        if (spins % 64 == 0) {
            clock_gettime(CLOCK_MONOTONIC, &t);
            if ((t.tv_sec - t0.tv_sec) * 1000000000L + (t.tv_nsec - t0.tv_nsec) > *spin) break;
        }
    }
    *spin = *spin / 4 > SPIN_MIN_NS ? *spin / 4 : SPIN_MIN_NS;
    pthread_mutex_lock(&b->lock);
    while (atomic_load_explicit(&b->gen, memory_order_acquire) == gen)
        pthread_cond_wait(&b->wake, &b->lock);
    pthread_mutex_unlock(&b->lock);
}

typedef struct {
    int layers, threads, sigmoid_out, epochs, count, wpad, rows, nchunks, chunk, buf;
    const int *dims;
    int dp[MAXL + 1];
    long woff[MAXL], roff[MAXL + 1], n, nblocks;
    const float *xt, *y;
    float *params, *history, *wp, *grad, *prev, *step, *act, *del, *err;
    float scale, etaminus, etaplus, smin, smax;
    Sum *G;
    double sse;
    atomic_int *nextA, *nextB;   /* per chunk: the next block of stage A, the next unit of B */
    atomic_int go;               /* 0 wait, 1 run, -1 exit (the helpers could not all start) */
    Barrier barrier;
} Fit;

/* block b's place in the buffer: two halves of K blocks (one block on one thread); buf is a
   power of two */
static float *block_act(const Fit *f, long b) { return f->act + (b & (f->buf - 1)) * f->rows * P; }
static float *block_del(const Fit *f, long b) { return f->del + (b & (f->buf - 1)) * f->rows * P; }
static float *block_err(const Fit *f, long b) { return f->err + (b & (f->buf - 1)) * P; }

/* stage A of block b: inputs, forward pass, error (times 2^64, see above), deltas below it */
static void stage_a(const Fit *f, long b) {
    const int *dims = f->dims, L = f->layers;
    const long start = b * P, n = f->n;
    const int valid = (int)(n - start < P ? n - start : P);
    float *act = block_act(f, b), *del = block_del(f, b), *err = block_err(f, b);
    for (int k = 0; k < dims[0]; k++) {
        float *dst = act + k * P;
        memcpy(dst, f->xt + k * n + start, sizeof(float) * valid);
        for (int i = valid; i < P; i++) dst[i] = 0.0f;
    }
    for (int l = 0; l < L; l++) {
        const float *W = f->wp + f->woff[l];
        float *out = act + f->roff[l + 1] * P;
        forward(dims[l], f->dp[l], dims[l + 1], W, W + f->dp[l + 1] * f->dp[l], act + f->roff[l] * P, out);
        if (l < L - 1 || f->sigmoid_out) sigmoid_rows(out, dims[l + 1] * P);
    }
    const float *o = act + f->roff[L] * P;   /* output unit 0 */
    float *d = del + f->roff[L] * P;
    for (int i = 0; i < P; i++) {
        float e = i < valid ? o[i] - f->y[start + i] : 0.0f;
        err[i] = e;
        float dd = e * f->scale;
        d[i] = f->sigmoid_out ? dd * o[i] * (1.0f - o[i]) : dd;
    }
    for (int l = L - 1; l > 0; l--) {
        const float *W = f->wp + f->woff[l];
        backward_delta(f->dp[l], dims[l + 1], W, del + f->roff[l + 1] * P, act + f->roff[l] * P,
                       del + f->roff[l] * P);
    }
}

/* stage B of unit u (layer u's gradient sums; u = layers: the squared error), blocks b0..b1-1 */
static void stage_b(Fit *f, int u, long b0, long b1) {
    if (u == f->layers) {                     /* pattern by pattern */
        for (long b = b0; b < b1; b++) {
            const float *err = block_err(f, b);
            for (int i = 0; i < P; i++) f->sse += (double)err[i] * err[i];
        }
        return;
    }
    Sum *G = f->G + f->woff[u], *Gb = G + f->dp[u + 1] * f->dp[u];
    for (long b = b0; b < b1; b++)
        backward_grad(f->dims[u], f->dp[u], f->dims[u + 1], block_del(f, b) + f->roff[u + 1] * P,
                      block_act(f, b) + f->roff[u] * P, G, Gb);
}

static long chunk_end(const Fit *f, long c) {
    long e = (c + 1) * f->chunk;
    return e < f->nblocks ? e : f->nblocks;
}

/* real -> padded weights; zero sums and counters (one thread, between barriers) */
static void epoch_begin(Fit *f) {
    for (int l = 0, at = 0; l < f->layers; l++) {
        const int in = f->dims[l], out = f->dims[l + 1], inp = f->dp[l];
        float *W = f->wp + f->woff[l], *b = W + f->dp[l + 1] * inp;
        for (int j = 0; j < out; j++) memcpy(W + j * inp, f->params + at + j * in, sizeof(float) * in);
        memcpy(b, f->params + at + out * in, sizeof(float) * out);
        at += out * in + out;
    }
    memset(f->G, 0, sizeof(Sum) * f->wpad);
    f->sse = 0.0;
    for (int c = 0; c < f->nchunks; c++) {
        atomic_store_explicit(&f->nextA[c], 0, memory_order_relaxed);
        atomic_store_explicit(&f->nextB[c], 0, memory_order_relaxed);
    }
}

/* padded lane sums -> real gradient, the loss, and Rprop's step */
static void epoch_end(Fit *f, int e) {
    for (int l = 0, at = 0; l < f->layers; l++) {
        const int in = f->dims[l], out = f->dims[l + 1], inp = f->dp[l];
        const Sum *Gl = f->G + f->woff[l], *Gb = Gl + f->dp[l + 1] * inp;
        for (int j = 0; j < out; j++)
            for (int k = 0; k < in; k++) f->grad[at + j * in + k] = hsum(&Gl[j * inp + k]);
        for (int j = 0; j < out; j++) f->grad[at + out * in + j] = hsum(&Gb[j]);
        at += out * in + out;
    }
    f->history[e] = (float)(f->sse / f->n);
    rprop(f->count, f->params, f->grad, f->prev, f->step, f->etaminus, f->etaplus, f->smin, f->smax);
}

static void run_one_thread(Fit *f) {
    for (int e = 0; e < f->epochs; e++) {
        epoch_begin(f);
        for (long b = 0; b < f->nblocks; b++) {
            stage_a(f, b);
            for (int u = f->layers; u >= 0; u--) stage_b(f, u, b, b + 1);  /* the top layer first */
        }
        epoch_end(f, e);
    }
}

/* thread `me` of f->threads; thread 0 also begins and ends each epoch */
static void run_threads(Fit *f, int me) {
    long spin = SPIN_MAX_NS;
    for (int e = 0; e < f->epochs; e++) {
        if (me == 0) epoch_begin(f);
        barrier_wait(&f->barrier, &spin);
        for (long c = 0; c <= f->nchunks; c++) {
            if (c > 0) {                       /* B of chunk c-1 (all of its A is done) */
                int u;
                while ((u = atomic_fetch_add_explicit(&f->nextB[c - 1], 1, memory_order_relaxed)) <= f->layers)
                    stage_b(f, u, (c - 1) * f->chunk, chunk_end(f, c - 1));
            }
            if (c < f->nchunks) {              /* A of chunk c, into the other buffer half */
                int i;
                const long b0 = c * f->chunk, nb = chunk_end(f, c) - b0;
                while ((i = atomic_fetch_add_explicit(&f->nextA[c], 1, memory_order_relaxed)) < nb)
                    stage_a(f, b0 + i);
            }
            barrier_wait(&f->barrier, &spin);
        }
        if (me == 0) epoch_end(f, e);
    }
    barrier_wait(&f->barrier, &spin);         /* the last step is written before any returns */
}

typedef struct {
    Fit *f;
    int me;
} Helper;

static void *helper_main(void *arg) {
    Helper *h = arg;
    int go;
    while ((go = atomic_load_explicit(&h->f->go, memory_order_acquire)) == 0) sched_yield();
    if (go > 0) run_threads(h->f, h->me);
    return NULL;
}

/* The whole fit: `epochs` epochs of full-batch Rprop on the mean squared error, from `params`
   (torch's order: per layer W (out x in, row-major) then b), updated in place. xt is the
   inputs feature-major (dims[0] x n), y the n targets; history[e] is the loss before epoch e;
   `threads` threads share it (the same result at any count). Returns 0, or 1 for bad sizes,
   2 when out of memory. */
int nfq_fit(int layers, const int *dims, float *params, const float *xt, const float *y, long n,
            int epochs, int sigmoid_out, float lr, float etaminus, float etaplus, float smin,
            float smax, float *history, int threads) {
    if (layers < 1 || layers > MAXL || n < 1 || epochs < 0 || threads < 1) return 1;
    Fit *f = calloc(1, sizeof(Fit));
    if (!f) return 2;
    *f = (Fit){.layers = layers, .dims = dims, .params = params, .xt = xt, .y = y, .n = n,
               .epochs = epochs, .sigmoid_out = sigmoid_out, .history = history,
               .etaminus = etaminus, .etaplus = etaplus, .smin = smin, .smax = smax};
    for (int l = 0; l <= layers; l++) {
        if (dims[l] < 1) { free(f); return 1; }
        f->dp[l] = pad4(dims[l]);
        f->roff[l] = f->rows;
        f->rows += f->dp[l];
    }
    for (int l = 0; l < layers; l++) {
        f->count += dims[l + 1] * dims[l] + dims[l + 1];
        f->woff[l] = f->wpad;
        f->wpad += f->dp[l + 1] * f->dp[l] + f->dp[l + 1];
    }
    f->nblocks = (n + P - 1) / P;
    const long most = f->nblocks / (2 * K);   /* threads with 2 chunks each at least */
    f->threads = threads > most ? (most > 1 ? (int)most : 1) : threads;
    f->chunk = f->threads > 1 ? K : 1;
    f->nchunks = (int)((f->nblocks + f->chunk - 1) / f->chunk);
    f->buf = f->threads > 1 ? 2 * K : 1;
    const long buf = f->buf;
    f->wp = calloc(f->wpad, sizeof(float));
    f->grad = calloc(f->count, sizeof(float));
    f->prev = calloc(f->count, sizeof(float));
    f->step = malloc(sizeof(float) * f->count);
    f->act = aligned_alloc(64, sizeof(float) * buf * f->rows * P);   /* a_l per block */
    f->del = aligned_alloc(64, sizeof(float) * buf * f->rows * P);   /* delta_l per block */
    f->err = aligned_alloc(64, sizeof(float) * buf * P);
    f->G = aligned_alloc(64, sizeof(Sum) * f->wpad);                  /* lane-wise sums */
    f->nextA = calloc(f->nchunks, sizeof(atomic_int));
    f->nextB = calloc(f->nchunks, sizeof(atomic_int));
    int status = 0;
    if (!f->wp || !f->grad || !f->prev || !f->step || !f->act || !f->del || !f->err || !f->G ||
        !f->nextA || !f->nextB) {
        status = 2;
        goto done;
    }
    memset(f->act, 0, sizeof(float) * buf * f->rows * P);
    memset(f->del, 0, sizeof(float) * buf * f->rows * P);
    for (int i = 0; i < f->count; i++) f->step[i] = lr;
    f->scale = ldexpf(2.0f / (float)n, 64); /* dE/d(output) times 2^64, see above */
    if (f->threads == 1) {
        run_one_thread(f);
        goto done;
    }
    pthread_t tid[64];
    Helper helpers[64];
    int started = 0;
    if (f->threads > 64) f->threads = 64;
    f->barrier.n = f->threads;
    pthread_mutex_init(&f->barrier.lock, NULL);
    pthread_cond_init(&f->barrier.wake, NULL);
    for (int t = 1; t < f->threads; t++) {
        helpers[t] = (Helper){f, t};
        if (pthread_create(&tid[t], NULL, helper_main, &helpers[t]) != 0) break;
        started = t;
    }
    if (started == f->threads - 1) {
        atomic_store_explicit(&f->go, 1, memory_order_release);
        run_threads(f, 0);
    } else {                                   /* a helper did not start: one thread */
        atomic_store_explicit(&f->go, -1, memory_order_release);
    }
    for (int t = 1; t <= started; t++) pthread_join(tid[t], NULL);
    if (started != f->threads - 1) {
        f->threads = 1;
        run_one_thread(f);
    }
    pthread_cond_destroy(&f->barrier.wake);
    pthread_mutex_destroy(&f->barrier.lock);
done:
    free(f->wp); free(f->grad); free(f->prev); free(f->step); free(f->act); free(f->del);
    free(f->err); free(f->G); free(f->nextA); free(f->nextB); free(f);
    return status;
}
