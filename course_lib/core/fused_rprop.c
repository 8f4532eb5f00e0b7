/* Full-batch Rprop fit of a sigmoid MLP (course_lib.nfq.QFunction.fit), fused and blocked.

   The patterns are processed in blocks of P: forward pass, error and back-propagation of a
   block run one after another, so every intermediate stays in the first-level cache; products
   are register-blocked 4 units x P patterns, the gradient is summed lane-wise over the epoch.
   Unit counts are padded to multiples of 4 with zero weights, which the gradient ignores.
   Rprop acts on the gradient's sign only, so the kernel back-propagates 2^64 times the error
   (exact: a power of two): on saturated sigmoids the deltas then stay normal floats instead
   of subnormal ones, each of which costs a microcode assist (a 14k-pattern fit on random
   targets: 1.07 -> 0.39 s). Flushing subnormals to zero instead would change the fit: a tiny
   gradient's sign counts (measured: the 1-D reach test's seeds 0 and 3 fell from 1.0 to 0.6).
   The sigmoid is written out in vectors (sigmoid_rows), inline, instead of a call to libm's
   vector expf and a division per 16 units. Saturated units whose activation is a subnormal
   float (z < -87) still cost an assist in each vector product they enter; clamping them to
   the smallest normal float would avoid that but changes the inputs of the gradient sums, as
   flush-to-zero does.
   The optimiser is torch.optim.Rprop's step (iRprop-). Built and loaded by fused_rprop.py;
   tests/test_nfq.py checks it against autograd and torch.optim.Rprop. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#define P 64                 /* patterns per block */
#define V 16                 /* floats per vector */
#define NV (P / V)           /* vectors per block row */
#define MAXL 8               /* layers at most */
typedef float vf __attribute__((vector_size(64)));

static inline int pad4(int n) { return (n + 3) & ~3; }

typedef int vi __attribute__((vector_size(64)));

static inline vf pick(vi mask, vf a, vf b) { return (vf)(((vi)a & mask) | ((vi)b & ~mask)); }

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
        t = pick(t > hi, hi, t);
        t = pick(t < lo, lo, t);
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

/* out rows (outp x P) = W (outp x inp) . in rows (inp x P) + b, 4 output rows at a time */
static void forward(int in_real, int inp, int outp, const float *restrict W,
                    const float *restrict b, const float *restrict in, float *restrict out) {
    for (int j = 0; j < outp; j += 4) {
        vf acc[4][NV];
        for (int r = 0; r < 4; r++)
            for (int v = 0; v < NV; v++) acc[r][v] = (vf){} + b[j + r];
        for (int k = 0; k < in_real; k++) {
            const vf *a = (const vf *)(in + k * P);
            const float w0 = W[(j + 0) * inp + k], w1 = W[(j + 1) * inp + k];
            const float w2 = W[(j + 2) * inp + k], w3 = W[(j + 3) * inp + k];
            for (int v = 0; v < NV; v++) {
                vf x = a[v];
                acc[0][v] += w0 * x; acc[1][v] += w1 * x;
                acc[2][v] += w2 * x; acc[3][v] += w3 * x;
            }
        }
        for (int r = 0; r < 4; r++) memcpy(out + (j + r) * P, acc[r], sizeof acc[r]);
    }
}

/* below rows (inp x P) = W^T . D (outp x P), then times a(1 - a) of the input rows */
static void backward_delta(int inp, int outp, const float *restrict W, const float *restrict D,
                           const float *restrict a, float *restrict below) {
    for (int k = 0; k < inp; k += 4) {
        vf acc[4][NV] = {};
        for (int j = 0; j < outp; j++) {
            const vf *d = (const vf *)(D + j * P);
            const float *w = W + j * inp + k;
            for (int v = 0; v < NV; v++) {
                vf x = d[v];
                acc[0][v] += w[0] * x; acc[1][v] += w[1] * x;
                acc[2][v] += w[2] * x; acc[3][v] += w[3] * x;
            }
        }
        for (int r = 0; r < 4; r++) {
            const vf *ar = (const vf *)(a + (k + r) * P);
            vf *o = (vf *)(below + (k + r) * P);
            for (int v = 0; v < NV; v++) o[v] = acc[r][v] * ar[v] * (1.0f - ar[v]);
        }
    }
}

/* lane-wise gradient sums: G[j][k] += D_j * a_k, Gb[j] += D_j, 4 x 4 pairs at a time */
static void backward_grad(int inp, int outp, const float *restrict D, const float *restrict a,
                          vf *restrict G, vf *restrict Gb) {
    for (int j = 0; j < outp; j += 4) {
        for (int r = 0; r < 4; r++) {
            const vf *d = (const vf *)(D + (j + r) * P);
            vf s = Gb[j + r];
            for (int v = 0; v < NV; v++) s += d[v];
            Gb[j + r] = s;
        }
        for (int k = 0; k < inp; k += 4) {
            vf g[4][4];
            for (int r = 0; r < 4; r++)
                for (int c = 0; c < 4; c++) g[r][c] = G[(j + r) * inp + k + c];
            for (int v = 0; v < NV; v++) {
                vf d0 = ((const vf *)(D + (j + 0) * P))[v], d1 = ((const vf *)(D + (j + 1) * P))[v];
                vf d2 = ((const vf *)(D + (j + 2) * P))[v], d3 = ((const vf *)(D + (j + 3) * P))[v];
                for (int c = 0; c < 4; c++) {
                    vf x = ((const vf *)(a + (k + c) * P))[v];
                    g[0][c] += d0 * x; g[1][c] += d1 * x; g[2][c] += d2 * x; g[3][c] += d3 * x;
                }
            }
            for (int r = 0; r < 4; r++)
                for (int c = 0; c < 4; c++) G[(j + r) * inp + k + c] = g[r][c];
        }
    }
}

static float hsum(vf x) {
    float s = 0.0f;
    for (int i = 0; i < V; i++) s += x[i];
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

/* The whole fit: `epochs` epochs of full-batch Rprop on the mean squared error, from `params`
   (torch's order: per layer W (out x in, row-major) then b), updated in place. xt is the
   inputs feature-major (dims[0] x n), y the n targets; history[e] is the loss before epoch e.
   Returns 0, or 1 for bad sizes, 2 when out of memory. */
int nfq_fit(int layers, const int *dims, float *params, const float *xt, const float *y, long n,
            int epochs, int sigmoid_out, float lr, float etaminus, float etaplus, float smin,
            float smax, float *history) {
    if (layers < 1 || layers > MAXL || n < 1 || epochs < 0) return 1;
    int dp[MAXL + 1], count = 0, wpad = 0, rows = 0;
    long woff[MAXL], roff[MAXL + 1];
    for (int l = 0; l <= layers; l++) {
        if (dims[l] < 1) return 1;
        dp[l] = pad4(dims[l]);
        roff[l] = rows;
        rows += dp[l];
    }
    for (int l = 0; l < layers; l++) {
        count += dims[l + 1] * dims[l] + dims[l + 1];
        woff[l] = wpad;
        wpad += dp[l + 1] * dp[l] + dp[l + 1];
    }
    float *wp = calloc(wpad, sizeof(float)), *grad = calloc(count, sizeof(float));
    float *prev = calloc(count, sizeof(float)), *step = malloc(sizeof(float) * count);
    float *act = aligned_alloc(64, sizeof(float) * rows * P);   /* a_l per block */
    float *del = aligned_alloc(64, sizeof(float) * rows * P);   /* delta_l per block */
    vf *G = aligned_alloc(64, sizeof(vf) * wpad);               /* lane-wise sums */
    if (!wp || !grad || !prev || !step || !act || !del || !G) {
        free(wp); free(grad); free(prev); free(step); free(act); free(del); free(G);
        return 2;
    }
    memset(act, 0, sizeof(float) * rows * P);
    memset(del, 0, sizeof(float) * rows * P);
    for (int i = 0; i < count; i++) step[i] = lr;
    const float scale = ldexpf(2.0f / (float)n, 64); /* dE/d(output) times 2^64, see above */
    for (int e = 0; e < epochs; e++) {
        for (int l = 0, at = 0; l < layers; l++) {   /* real -> padded parameters */
            const int in = dims[l], out = dims[l + 1], inp = dp[l];
            float *W = wp + woff[l], *b = W + dp[l + 1] * inp;
            for (int j = 0; j < out; j++) memcpy(W + j * inp, params + at + j * in, sizeof(float) * in);
            memcpy(b, params + at + out * in, sizeof(float) * out);
            at += out * in + out;
        }
        memset(G, 0, sizeof(vf) * wpad);
        double sse = 0.0;
        for (long start = 0; start < n; start += P) {
            const int valid = (int)(n - start < P ? n - start : P);
            for (int k = 0; k < dims[0]; k++) {
                float *dst = act + k * P;
                memcpy(dst, xt + k * n + start, sizeof(float) * valid);
                for (int i = valid; i < P; i++) dst[i] = 0.0f;
            }
            for (int l = 0; l < layers; l++) {
                const float *W = wp + woff[l];
                float *out = act + roff[l + 1] * P;
                forward(dims[l], dp[l], dp[l + 1], W, W + dp[l + 1] * dp[l], act + roff[l] * P, out);
                if (l < layers - 1 || sigmoid_out) sigmoid_rows(out, dp[l + 1] * P);
            }
            const float *o = act + roff[layers] * P;   /* output unit 0 */
            float *d = del + roff[layers] * P;
            for (int i = 0; i < P; i++) {
                float err = i < valid ? o[i] - y[start + i] : 0.0f;
                sse += (double)err * err;
                float dd = err * scale;
                d[i] = sigmoid_out ? dd * o[i] * (1.0f - o[i]) : dd;
            }
            for (int l = layers - 1; l >= 0; l--) {
                const float *W = wp + woff[l];
                const float *D = del + roff[l + 1] * P;
                vf *Gl = G + woff[l];
                backward_grad(dp[l], dp[l + 1], D, act + roff[l] * P, Gl, Gl + dp[l + 1] * dp[l]);
                if (l > 0) backward_delta(dp[l], dp[l + 1], W, D, act + roff[l] * P, del + roff[l] * P);
            }
        }
        for (int l = 0, at = 0; l < layers; l++) {   /* padded lane sums -> real gradient */
            const int in = dims[l], out = dims[l + 1], inp = dp[l];
            const vf *Gl = G + woff[l], *Gb = Gl + dp[l + 1] * inp;
            for (int j = 0; j < out; j++)
                for (int k = 0; k < in; k++) grad[at + j * in + k] = hsum(Gl[j * inp + k]);
            for (int j = 0; j < out; j++) grad[at + out * in + j] = hsum(Gb[j]);
            at += out * in + out;
        }
        history[e] = (float)(sse / n);
        rprop(count, params, grad, prev, step, etaminus, etaplus, smin, smax);
    }
    free(wp); free(grad); free(prev); free(step); free(act); free(del); free(G);
    return 0;
}
