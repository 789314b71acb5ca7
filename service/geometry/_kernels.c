/* The service's compiled kernels, one frame at a time (service/geometry/native.py has the interface and the
 * array layouts):
 *
 * - the features of posed hands: FK (§3) and the flat ASM (§4.2 in the §5.1 layout), the arithmetic of
 *   skeleton.forward_kinematics and asm.asm_features (the numpy reference, which training uses);
 * - the cosines of two flat ASMs' vector pairs summed over the frames (the scores' S_finger and S_palm);
 * - TBS Euler angles from rotations and back, the former in the solution nearer the anatomical limits
 *   (metrics.limit_angles, metrics.euler_to_tbs);
 * - rotation matrices to quaternions and back (quat.matrix_to_quat, quat.quat_to_matrix), and a hand's
 *   hand-local rotations from a rig's node-local ones (retarget.nodes.hand_local_rotations);
 * - contact distances, and the contact refinement's Levenberg–Marquardt solve (service/geometry/refine.py has
 *   the method): the same arithmetic as the batched numpy formulation (service/geometry/contact_objective.py:
 *   the pull and push residuals, their Jacobian rows through the joints' world axes;
 *   kinematics.pose_from_angles: TBS Euler angles → FK), per frame, so each frame stops at its own
 *   convergence and pays no per-batch overhead; and the 115 distances of contact.pair_distances.
 *
 * At the service's sizes numpy spends this work in array-call overhead. Plain C99, no Python API: loaded with
 * ctypes, it runs without the GIL. */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#define NQ 15          /* rotated joints (5 fingers × MCP, PIP, DIP) */
#define NA 45          /* TBS Euler angles: (finger, joint, twist/bend/splay) */
#define NH 21          /* hand joints */
#define NPTS 30        /* the hand joints, then the 9 palm anchors */
#define MAXP 115       /* contact pairs */
#define MAXK (2 * MAXP) /* weighted residual rows: a pull and a push per pair */
#define EPS 1e-12      /* TOL.normalize_eps */
#define CLOSE 0.15     /* contact_objective._CLOSE */

typedef struct {
    double Q[NQ][3][3];   /* TBS rotations */
    double G[NH][3][3];   /* global rotations */
    double p[NPTS][3];    /* positions, then palm anchors */
} Pose;

typedef struct {
    double v[MAXP][3];    /* each pair's tip minus its closest point on the segment (rig units) */
    double t[MAXP];       /* the closest point's parameter on the segment */
    double norm[MAXP];    /* |v| */
    double cost;          /* Σ r² over the pairs, plus the prior */
} Eval;

typedef struct {
    const double *R;      /* (21, 3, 3) flattening */
    const double *M;      /* (20, 3, 3) rest TBS frames */
    const double *off;    /* (21, 3) rest offsets */
    double sigma;         /* hand size */
} Hand;

typedef struct {
    int n_pairs;
    const int64_t *tip, *a, *b;  /* (P,) point indices (0..29) of each pair's tip and segment ends */
    const int64_t *joints;       /* (P, 3) hand joints the pair's distance moves with (anchors: the wrist) */
    const double *near;          /* (P,) σ */
    int iterations;
    double prior, damping, converged, relative;
} Problem;

/* fmax and fmin, NaN arguments included (the other one is returned), without libm's function call. */
static inline double max2(double a, double b) { return (a > b || b != b) ? a : b; }
static inline double min2(double a, double b) { return (a < b || b != b) ? a : b; }

static void matmul3(const double a[3][3], const double b[3][3], double out[3][3]) {
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) out[i][j] = a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j];
}

/* Rx(twist) Ry(bend) Rz(splay), metrics.euler_to_tbs. */
static void euler(const double *e, double Q[3][3]) {
    double c0 = cos(e[0]), s0 = sin(e[0]), c1 = cos(e[1]), s1 = sin(e[1]), c2 = cos(e[2]), s2 = sin(e[2]);
    Q[0][0] = c1 * c2; Q[0][1] = -c1 * s2; Q[0][2] = s1;
    Q[1][0] = c0 * s2 + s0 * s1 * c2; Q[1][1] = c0 * c2 - s0 * s1 * s2; Q[1][2] = -s0 * c1;
    Q[2][0] = s0 * s2 - c0 * s1 * c2; Q[2][1] = s0 * c2 + c0 * s1 * s2; Q[2][2] = c0 * c1;
}

/* The 9 palm anchors (asm.palm_anchors) after the 21 joints of p. */
static void anchors(double (*p)[3]) { /* p: NPTS rows */
    for (int f = 0; f < 5; f++) {
        const double *w = p[0], *root = p[1 + 4 * f];
        for (int c = 0; c < 3; c++) {
            if (f < 4) {
                p[21 + f][c] = 2.0 / 3.0 * w[c] + 1.0 / 3.0 * root[c];
                p[25 + f][c] = 1.0 / 3.0 * w[c] + 2.0 / 3.0 * root[c];
            } else {
                p[29][c] = 0.5 * w[c] + 0.5 * root[c];
            }
        }
    }
}

static void transpose3(const double a[3][3], double out[3][3]) {
    for (int r = 0; r < 3; r++)
        for (int c = 0; c < 3; c++) out[r][c] = a[c][r];
}

/* FK of one frame of hand-local rotations (skeleton.forward_kinematics on the hand's parents: the first joint
 * of each finger on the wrist, the others on the joint before): G_h = G_par L_h, p_h = p_par + G_par o_h, the
 * root G_0 = L_0 at o_0. */
static void hand_fk(const double L[NH][3][3], const double off[NH][3], double G[NH][3][3], double p[NH][3]) {
    memcpy(G[0], L[0], sizeof G[0]);
    for (int c = 0; c < 3; c++) p[0][c] = off[0][c];
    for (int h = 1; h < NH; h++) {
        int par = (h - 1) % 4 == 0 ? 0 : h - 1;
        for (int r = 0; r < 3; r++)
            p[h][r] = p[par][r] + (G[par][r][0] * off[h][0] + G[par][r][1] * off[h][1] + G[par][r][2] * off[h][2]);
        matmul3(G[par], L[h], G[h]);
    }
}

/* Angles → Q, the hand-local rotations L_h = R_h M_k Q_k M_kᵀ (the identity for the wrist and the tips), FK
 * (hand_fk) and the palm anchors (asm.palm_anchors). */
static void pose(const double *ang, const Hand *hd, Pose *ps) {
    const double (*R)[3][3] = (const double (*)[3][3])hd->R;
    const double (*M)[3][3] = (const double (*)[3][3])hd->M;
    double L[NH][3][3];
    memset(L, 0, sizeof L);
    for (int h = 0; h < NH; h++) L[h][0][0] = L[h][1][1] = L[h][2][2] = 1.0;
    for (int f = 0; f < 5; f++) {
        for (int j = 0; j < 3; j++) {
            int h = 1 + 4 * f + j, q = 3 * f + j, k = h - 1;
            double rm[3][3], rmq[3][3], mt[3][3];
            euler(ang + 3 * q, ps->Q[q]);
            matmul3(R[h], M[k], rm);
            matmul3((const double (*)[3])rm, (const double (*)[3])ps->Q[q], rmq);
            transpose3(M[k], mt);
            matmul3((const double (*)[3])rmq, (const double (*)[3])mt, L[h]);
        }
    }
    hand_fk((const double (*)[3][3])L, (const double (*)[3])hd->off, ps->G, ps->p);
    anchors(ps->p);
}

/* Pair i's tip minus its closest point on the segment, v (rig units), and the closest point's parameter t;
 * returns |v| (contact._pair_vectors). */
static double segment_vector(const double p[NPTS][3], int64_t i_tip, int64_t i_a, int64_t i_b, double v[3],
                             double *t) {
    const double *tip = p[i_tip], *a = p[i_a], *b = p[i_b];
    double ab[3], ta = 0.0, aa = 0.0;
    for (int c = 0; c < 3; c++) {
        ab[c] = b[c] - a[c];
        ta += (tip[c] - a[c]) * ab[c];
        aa += ab[c] * ab[c];
    }
    double s = ta / max2(aa, EPS * EPS);
    s = s < 0.0 ? 0.0 : (s > 1.0 ? 1.0 : s);
    for (int c = 0; c < 3; c++) v[c] = tip[c] - (a[c] + s * ab[c]);
    *t = s;
    return sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
}

/* The P pair distances of one posed hand (its joints, then its anchors, in p) ÷ s, into out (P,). */
static void distances(const double p[NPTS][3], double s, int64_t n_pairs, const int64_t *tip, const int64_t *a,
                      const int64_t *b, double *out) {
    double v[3], t;
    for (int64_t k = 0; k < n_pairs; k++) out[k] = segment_vector(p, tip[k], a[k], b[k], v, &t) / s;
}


/* The pull and push weights of pair i at distance d (contact_objective.contact_residuals), its residuals. */
static void residual(double d, double d_src, double near, double w[2], double r[2]) {
    double fade = (near - d_src) / (0.5 * near);
    fade = fade < 0.0 ? 0.0 : (fade > 1.0 ? 1.0 : fade);
    double push_to = min2(d_src, near);
    w[0] = sqrt(fade) * CLOSE / (d_src + CLOSE);
    w[1] = d < push_to ? sqrt(1.0 - fade) : 0.0;
    r[0] = w[0] * (d - d_src);
    r[1] = w[1] * (d - push_to);
}

static double prior_cost(const double *ang, const double *ang0, double prior) {
    double s = 0.0;
    for (int i = 0; i < NA; i++) s += (ang[i] - ang0[i]) * (ang[i] - ang0[i]);
    return prior * s;
}

/* The pairs' vectors at ps and the cost there: once per pose, for its cost and (accepted) the next step. */
static void evaluate(const Pose *ps, const double *ang, const double *ang0, const double *d_src,
                     const Problem *pb, double sigma, Eval *ev) {
    double s = 0.0, w[2], r[2];
    for (int i = 0; i < pb->n_pairs; i++) {
        ev->norm[i] = segment_vector((const double (*)[3])ps->p, pb->tip[i], pb->a[i], pb->b[i], ev->v[i],
                                     &ev->t[i]);
        residual(ev->norm[i] / sigma, d_src[i], pb->near[i], w, r);
        s += r[0] * r[0] + r[1] * r[1];
    }
    ev->cost = s + prior_cost(ang, ang0, pb->prior);
}

/* World rotation axes of the 45 angles (kinematics.joint_axes): axes[q][c] = F_q Q_qᵀ e_c, F_q = G_h M_k. */
static void joint_axes(const Pose *ps, const double *ang, const Hand *hd, double axes[NQ][3][3]) {
    const double (*M)[3][3] = (const double (*)[3][3])hd->M;
    for (int q = 0; q < NQ; q++) {
        int h = 1 + 4 * (q / 3) + q % 3, k = h - 1;
        double F[3][3], ca = cos(ang[3 * q]), sa = sin(ang[3 * q]), cb = cos(ang[3 * q + 1]),
                        sb = sin(ang[3 * q + 1]);
        double e[3][3] = {{1.0, 0.0, 0.0}, {0.0, ca, sa}, {sb, -sa * cb, ca * cb}};
        matmul3(ps->G[h], M[k], F);
        for (int c = 0; c < 3; c++) {
            double qe[3];
            for (int r = 0; r < 3; r++)
                qe[r] = ps->Q[q][0][r] * e[c][0] + ps->Q[q][1][r] * e[c][1] + ps->Q[q][2][r] * e[c][2];
            for (int r = 0; r < 3; r++) axes[q][c][r] = F[r][0] * qe[0] + F[r][1] * qe[1] + F[r][2] * qe[2];
        }
    }
}

/* ∂|v|/σ / ∂θ of pair i (contact.pair_gradients, contact_objective.distance_rows) into row (45). */
static void distance_row(const Pose *ps, const Eval *ev, const Problem *pb, int i, double sigma,
                         const double axes[NQ][3][3], double *row) {
    double u[3], scale = 1.0 / max2(ev->norm[i], EPS) / sigma, t = ev->t[i];
    for (int c = 0; c < 3; c++) u[c] = ev->v[i][c] * scale;
    double weight[3] = {1.0, t - 1.0, -t};
    if (pb->a[i] >= NH) weight[1] = weight[2] = 0.0;  /* anchors are fixed */
    memset(row, 0, NA * sizeof *row);
    for (int s = 0; s < 3; s++) {
        int js = (int)pb->joints[3 * i + s];
        if (js == 0 || weight[s] == 0.0) continue;
        int f = (js - 1) / 4, jj = (js - 1) % 4;  /* joint js moves with its finger's joints before it */
        double g[3] = {weight[s] * u[0], weight[s] * u[1], weight[s] * u[2]};
        for (int j = 0; j < jj && j < 3; j++) {
            int q = 3 * f + j;
            const double *pv = ps->p[1 + 4 * f + j], *pj = ps->p[js];
            double x[3] = {pj[0] - pv[0], pj[1] - pv[1], pj[2] - pv[2]};
            double m[3] = {x[1] * g[2] - x[2] * g[1], x[2] * g[0] - x[0] * g[2], x[0] * g[1] - x[1] * g[0]};
            for (int c = 0; c < 3; c++)
                row[3 * q + c] += axes[q][c][0] * m[0] + axes[q][c][1] * m[1] + axes[q][c][2] * m[2];
        }
    }
}

/* Solve A x = b for a symmetric positive definite A (n × n, row-major, overwritten) by Cholesky. */
static void spd_solve(double *A, double *b, int n) {
    for (int j = 0; j < n; j++) {
        double s = A[j * n + j];
        for (int k = 0; k < j; k++) s -= A[j * n + k] * A[j * n + k];
        double d = sqrt(s);
        A[j * n + j] = d;
        for (int i = j + 1; i < n; i++) {
            double x = A[i * n + j];
            for (int k = 0; k < j; k++) x -= A[i * n + k] * A[j * n + k];
            A[i * n + j] = x / d;
        }
    }
    for (int i = 0; i < n; i++) {
        double x = b[i];
        for (int k = 0; k < i; k++) x -= A[i * n + k] * b[k];
        b[i] = x / A[i * n + i];
    }
    for (int i = n - 1; i >= 0; i--) {
        double x = b[i];
        for (int k = i + 1; k < n; k++) x -= A[k * n + i] * b[k];
        b[i] = x / A[i * n + i];
    }
}

/* One damped Gauss–Newton step from ang at ps (its pairs evaluated in ev): the candidate angles, clipped to
 * [lo, hi]. */
static void lm_step(const Pose *ps, const Eval *ev, const double *ang, const double *ang0, const double *d_src,
                    const double *lo, const double *hi, const Problem *pb, const Hand *hd, double lam,
                    double *cand) {
    static __thread double J[MAXK][NA];
    double res[MAXK], axes[NQ][3][3], g[NA];
    int K = 0;
    joint_axes(ps, ang, hd, axes);
    for (int i = 0; i < pb->n_pairs; i++) {
        double w[2], r[2];
        residual(ev->norm[i] / hd->sigma, d_src[i], pb->near[i], w, r);
        if (w[0] <= 0.0 && w[1] <= 0.0) continue;
        double row[NA];
        distance_row(ps, ev, pb, i, hd->sigma, axes, row);
        for (int kind = 0; kind < 2; kind++) {
            if (w[kind] <= 0.0) continue;
            for (int a = 0; a < NA; a++) J[K][a] = w[kind] * row[a];
            res[K++] = r[kind];
        }
    }
    for (int a = 0; a < NA; a++) {
        double s = pb->prior * (ang[a] - ang0[a]);
        for (int k = 0; k < K; k++) s += J[k][a] * res[k];
        g[a] = s;
    }
    double c = pb->prior + lam, step[NA];
    if (K < NA) {  /* (c I + JᵀJ)⁻¹ g = (g − Jᵀ (c I + J Jᵀ)⁻¹ J g) / c (Woodbury): K × K */
        double A[NA * NA], y[NA];
        for (int i = 0; i < K; i++) {
            for (int j = 0; j <= i; j++) {
                double s = 0.0;
                for (int a = 0; a < NA; a++) s += J[i][a] * J[j][a];
                A[i * K + j] = A[j * K + i] = s + (i == j ? c : 0.0);
            }
            double s = 0.0;
            for (int a = 0; a < NA; a++) s += J[i][a] * g[a];
            y[i] = s;
        }
        spd_solve(A, y, K);
        for (int a = 0; a < NA; a++) {
            double s = 0.0;
            for (int k = 0; k < K; k++) s += J[k][a] * y[k];
            step[a] = (s - g[a]) / c;
        }
    } else {
        static __thread double B[NA * NA];
        for (int i = 0; i < NA; i++)
            for (int j = 0; j <= i; j++) {
                double s = 0.0;
                for (int k = 0; k < K; k++) s += J[k][i] * J[k][j];
                B[i * NA + j] = B[j * NA + i] = s + (i == j ? c : 0.0);
            }
        for (int a = 0; a < NA; a++) step[a] = -g[a];
        spd_solve(B, step, NA);
    }
    for (int a = 0; a < NA; a++) {
        double x = ang[a] + step[a];
        cand[a] = x < lo[a] ? lo[a] : (x > hi[a] ? hi[a] : x);
    }
}

/* Levenberg–Marquardt on one frame: ang from start, the prior towards ang0; λ ÷ 3 after an accepted step,
 * × 10 after a rejected one; the frame stops once an accepted step gains less than max(converged,
 * relative × cost). */
static void solve_frame(double *ang, const double *ang0, const double *d_src, const double *lo,
                        const double *hi, const Problem *pb, const Hand *hd) {
    Pose ps, cand_ps;
    Eval ev, cand_ev;
    double cand[NA], lam = pb->damping;
    pose(ang, hd, &ps);
    evaluate(&ps, ang, ang0, d_src, pb, hd->sigma, &ev);
    for (int it = 0; it < pb->iterations; it++) {
        lm_step(&ps, &ev, ang, ang0, d_src, lo, hi, pb, hd, lam, cand);
        pose(cand, hd, &cand_ps);
        evaluate(&cand_ps, cand, ang0, d_src, pb, hd->sigma, &cand_ev);
        if (!(cand_ev.cost < ev.cost)) {
            lam *= 10.0;
            continue;
        }
        double gain = ev.cost - cand_ev.cost, before = ev.cost;
        memcpy(ang, cand, sizeof cand);
        ps = cand_ps;
        ev = cand_ev;
        lam /= 3.0;
        if (!(gain > max2(pb->converged, pb->relative * before))) break;
    }
}

/* Solve n frames; frame i on hand hand[i] (of the stacked R, M, off, sigma), its angles (n, 45) in ang (the
 * start, overwritten with the solution), the prior's ang0, the bounds lo/hi (n, 45) and the source's
 * distances d_src (n, P) of the P pairs. Returns 0, or −1 for more than MAXP pairs. */
int s2h_solve_contacts(int64_t n, const int64_t *hand, const double *R, const double *M, const double *off,
                       const double *sigma, double *ang, const double *ang0, const double *lo,
                       const double *hi, const double *d_src, int64_t n_pairs, const int64_t *tip,
                       const int64_t *a, const int64_t *b, const int64_t *joints, const double *near,
                       int64_t iterations, double prior, double damping, double converged, double relative) {
    if (n_pairs > MAXP) return -1;
    Problem pb = {(int)n_pairs, tip, a, b, joints, near, (int)iterations, prior, damping, converged, relative};
    for (int64_t i = 0; i < n; i++) {
        int64_t h = hand[i];
        Hand hd = {R + h * NH * 9, M + h * 20 * 9, off + h * NH * 3, sigma[h]};
        solve_frame(ang + i * NA, ang0 + i * NA, d_src + i * n_pairs, lo + i * NA, hi + i * NA, &pb, &hd);
    }
    return 0;
}

/* The distances (÷ sigma[i], floored at EPS) of the P pairs of n posed hands: pos (n, 21, 3), out (n, P). */
void s2h_pair_distances(int64_t n, const double *pos, const double *sigma, int64_t n_pairs, const int64_t *tip,
                        const int64_t *a, const int64_t *b, double *out) {
    double p[NPTS][3];
    for (int64_t i = 0; i < n; i++) {
        memcpy(p, pos + i * NH * 3, NH * 3 * sizeof(double));
        anchors(p);
        distances((const double (*)[3])p, max2(sigma[i], EPS), n_pairs, tip, a, b, out + i * n_pairs);
    }
}

/* The flat ASM of one posed hand (asm._asm_buffer): positions made wrist-relative and divided by
 * σ = |p_Middle1 − p_wrist|, D^F_{k,m} = F_kᵀ (p_m − p_k) (channel (k·20 + m)·3 + c, the diagonal exactly 0)
 * and D^P_{k,n} = F_kᵀ (a_n − p_k) (channel 1200 + (k·9 + n)·3 + c), F_k = G_{k+1} M_k. Returns −1 when σ <
 * EPS (flat left unwritten), else 0. */
static int hand_asm(const double G[NH][3][3], const double pos[NH][3], const double M[20][3][3], double *flat) {
    double x[NPTS][3];
    for (int h = 0; h < NH; h++)
        for (int c = 0; c < 3; c++) x[h][c] = pos[h][c] - pos[0][c];
    double sigma = sqrt(x[1][0] * x[1][0] + x[1][1] * x[1][1] + x[1][2] * x[1][2]);
    if (sigma < EPS) return -1;
    for (int h = 0; h < NH; h++)
        for (int c = 0; c < 3; c++) x[h][c] /= sigma;
    anchors(x);
    for (int k = 0; k < 20; k++) {
        double F[3][3];
        matmul3(G[k + 1], M[k], F);
        const double *pk = x[k + 1];
        for (int m = 0; m < 29; m++) {
            double *out = m < 20 ? flat + (k * 20 + m) * 3 : flat + 1200 + (k * 9 + m - 20) * 3;
            const double *xm = m < 20 ? x[m + 1] : x[NH + m - 20];
            double d[3] = {xm[0] - pk[0], xm[1] - pk[1], xm[2] - pk[2]};
            for (int c = 0; c < 3; c++)
                out[c] = m == k ? 0.0 : F[0][c] * d[0] + F[1][c] * d[1] + F[2][c] * d[2];
        }
    }
    return 0;
}

/* FK and the flat ASM of n frames of hand-local rotations L (n, 21, 3, 3) on one hand (rest offsets off
 * (21, 3), rest TBS frames M (20, 3, 3)): positions pos (n, 21, 3), flat (n, 1740). Returns 0, or 1 + the
 * first frame whose σ < EPS. */
int64_t s2h_hand_features(int64_t n, const double *L, const double *off, const double *M, double *pos,
                          double *flat) {
    double G[NH][3][3];
    for (int64_t i = 0; i < n; i++) {
        double (*p)[3] = (double (*)[3])(pos + i * NH * 3);
        hand_fk((const double (*)[3][3])(L + i * NH * 9), (const double (*)[3])off, G, p);
        if (hand_asm((const double (*)[3][3])G, (const double (*)[3])p, (const double (*)[3][3])M,
                     flat + i * 1740) != 0)
            return i + 1;
    }
    return 0;
}

/* The P pair distances (÷ max(sigma, EPS)) of n poses of one hand (R, M, off, as s2h_solve_contacts) given as
 * TBS Euler angles ang (n, 45): out (n, P) (contact.pair_distances of kinematics.pose_from_angles). */
void s2h_posed_distances(int64_t n, const double *R, const double *M, const double *off, double sigma,
                         const double *ang, int64_t n_pairs, const int64_t *tip, const int64_t *a,
                         const int64_t *b, double *out) {
    Hand hd = {R, M, off, sigma};
    Pose ps;
    for (int64_t i = 0; i < n; i++) {
        pose(ang + i * NA, &hd, &ps);
        distances((const double (*)[3])ps.p, max2(sigma, EPS), n_pairs, tip, a, b, out + i * n_pairs);
    }
}

/* Quaternions (x, y, z, w) of n rotation matrices m (n, 3, 3) into q (n, 4): the largest of 4w², 4x², 4y², 4z²
 * (the first on ties) picks the branch, then the result is normalised (the formula quat.matrix_to_quat
 * documents). */
void s2h_matrix_to_quat(int64_t n, const double *m, double *q) {
    for (int64_t i = 0; i < n; i++) {
        const double *a = m + 9 * i;
        double m00 = a[0], m01 = a[1], m02 = a[2], m10 = a[3], m11 = a[4], m12 = a[5];
        double m20 = a[6], m21 = a[7], m22 = a[8];
        double sq[4] = {1.0 + m00 + m11 + m22, 1.0 + m00 - m11 - m22, 1.0 - m00 + m11 - m22,
                        1.0 - m00 - m11 + m22};
        double r[4];
        int best = 0;
        for (int k = 0; k < 4; k++) {
            r[k] = sqrt(sq[k] < 0.0 ? 0.0 : sq[k]);
            if (r[k] > r[best]) best = k;
        }
        double c[4];
        switch (best) {
            case 0: c[0] = m21 - m12; c[1] = m02 - m20; c[2] = m10 - m01; c[3] = sq[0]; break;
            case 1: c[0] = sq[1]; c[1] = m10 + m01; c[2] = m02 + m20; c[3] = m21 - m12; break;
            case 2: c[0] = m10 + m01; c[1] = sq[2]; c[2] = m12 + m21; c[3] = m02 - m20; break;
            default: c[0] = m02 + m20; c[1] = m21 + m12; c[2] = sq[3]; c[3] = m10 - m01; break;
        }
        double denom = max2(2.0 * r[best], EPS), *out = q + 4 * i;
        for (int k = 0; k < 4; k++) c[k] /= denom;
        double norm = sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2] + c[3] * c[3]);
        for (int k = 0; k < 4; k++) out[k] = c[k] / norm;
    }
}

/* The rotation matrix of a quaternion (x, y, z, w), normalised (quat.quat_to_matrix). */
static void quat_matrix(const double *q, double m[3][3]) {
    double x = q[0], y = q[1], z = q[2], w = q[3];
    double s = 2.0 / max2(x * x + y * y + z * z + w * w, EPS);
    double xx = x * x * s, yy = y * y * s, zz = z * z * s, xy = x * y * s, xz = x * z * s, yz = y * z * s;
    double wx = w * x * s, wy = w * y * s, wz = w * z * s;
    m[0][0] = 1.0 - (yy + zz); m[0][1] = xy - wz; m[0][2] = xz + wy;
    m[1][0] = xy + wz; m[1][1] = 1.0 - (xx + zz); m[1][2] = yz - wx;
    m[2][0] = xz - wy; m[2][1] = yz + wx; m[2][2] = 1.0 - (xx + yy);
}

/* Rotation matrices (n, 3, 3) of n quaternions (n, 4). */
void s2h_quat_to_matrix(int64_t n, const double *q, double *m) {
    for (int64_t i = 0; i < n; i++) quat_matrix(q + 4 * i, (double (*)[3])(m + 9 * i));
}

/* Hand-local rotations from node-local ones (nodes.hand_local_rotations), frame by frame along a chain of
 * nodes, parents first: world_n = world_parent · local_n (parent[n] = -1: a root), local_n the node's posed
 * quaternion posed[(posed_index[n], t)] ((k, T, 4); index -1: its rest rotation rest_local[n]), delta_n =
 * world_n · rest_world[n]ᵀ; then for each of the n_out joints, out[t, j] = delta_a[j]ᵀ · delta_b[j]
 * ((T, n_out, 3, 3)). Returns -1 if the work arrays cannot be allocated, else 0. */
int s2h_hand_local(int64_t frames, int64_t n_chain, const int64_t *parent, const int64_t *posed_index,
                   const double *posed, const double *rest_local, const double *rest_world, int64_t n_out,
                   const int64_t *a, const int64_t *b, double *out) {
    double (*world)[3][3] = malloc((size_t)n_chain * sizeof *world);
    double (*delta)[3][3] = malloc((size_t)n_chain * sizeof *delta);
    if (world == NULL || delta == NULL) {
        free(world);
        free(delta);
        return -1;
    }
    const double (*rest)[3][3] = (const double (*)[3][3])rest_local;
    const double (*W)[3][3] = (const double (*)[3][3])rest_world;
    for (int64_t t = 0; t < frames; t++) {
        for (int64_t n = 0; n < n_chain; n++) {
            double posed_local[3][3], wt[3][3];
            const double (*local)[3] = rest[n];
            if (posed_index[n] >= 0) {
                quat_matrix(posed + 4 * (posed_index[n] * frames + t), posed_local);
                local = (const double (*)[3])posed_local;
            }
            if (parent[n] < 0)
                memcpy(world[n], local, sizeof world[n]);
            else
                matmul3((const double (*)[3])world[parent[n]], local, world[n]);
            transpose3(W[n], wt);
            matmul3((const double (*)[3])world[n], (const double (*)[3])wt, delta[n]);
        }
        for (int64_t j = 0; j < n_out; j++) {
            double at[3][3];
            transpose3((const double (*)[3])delta[a[j]], at);
            matmul3((const double (*)[3])at, (const double (*)[3])delta[b[j]],
                    (double (*)[3])(out + 9 * (t * n_out + j)));
        }
    }
    free(world);
    free(delta);
    return 0;
}

/* The cosine of every vector pair of two flat ASMs a, b (n, 1740) — x/max(|x|, EPS) · y/max(|y|, EPS), a
 * zero vector giving 0 (metrics.cosine_similarity) — summed over the frames: the 400 D^F pairs into
 * pairs (400), the 180 D^P pairs into *palm. */
void s2h_cosine_sums(int64_t n, const double *a, const double *b, double *pairs, double *palm) {
    double eps2 = EPS * EPS, p = 0.0;
    for (int k = 0; k < 400; k++) pairs[k] = 0.0;
    for (int64_t i = 0; i < n; i++) {
        const double *x = a + 1740 * i, *y = b + 1740 * i;
        for (int k = 0; k < 580; k++, x += 3, y += 3) {
            double dot = x[0] * y[0] + x[1] * y[1] + x[2] * y[2];
            double nx = max2(x[0] * x[0] + x[1] * x[1] + x[2] * x[2], eps2);
            double ny = max2(y[0] * y[0] + y[1] * y[1] + y[2] * y[2], eps2);
            double c = dot / sqrt(nx * ny);
            if (k < 400)
                pairs[k] += c;
            else
                p += c;
        }
    }
    *palm = p;
}

#define PI 3.14159265358979323846

/* np.maximum(x, 0): NaN stays NaN. */
static double positive_part(double x) { return (x > 0.0 || x != x) ? x : 0.0; }

static double sign(double x) { return x != x ? x : (double)((x > 0.0) - (x < 0.0)); }

/* How far the angles ang (3) lie outside [lo, hi] (3), summed (metrics.limit_angles' excess). */
static double excess(const double *ang, const double *lo, const double *hi) {
    double e = 0.0;
    for (int c = 0; c < 3; c++) e += positive_part(ang[c] - hi[c]) + positive_part(lo[c] - ang[c]);
    return e;
}

/* The TBS Euler angles (twist, bend, splay) of n joint rotations Q (n, 3, 3), row i being joint i mod 15 of the
 * limits low, high (15, 3): twist = atan2(−Q12, Q22), bend = asin(Q02 clipped to [−1, 1]), splay =
 * atan2(−Q01, Q00), or the other solution of the same rotation (twist ∓ π, ±π − bend, splay ∓ π) where it
 * lies nearer the limits (metrics.limit_angles); into out (n, 3). */
void s2h_limit_angles(int64_t n, const double *Q, const double *low, const double *high, double *out) {
    for (int64_t i = 0; i < n; i++) {
        const double *q = Q + 9 * i, *lo = low + 3 * (i % NQ), *hi = high + 3 * (i % NQ);
        double b = q[2] < -1.0 ? -1.0 : (q[2] > 1.0 ? 1.0 : q[2]);
        double ang[3] = {atan2(-q[5], q[8]), asin(b), atan2(-q[1], q[0])};
        double alt[3] = {ang[0] - PI * sign(ang[0]), PI * (ang[1] < 0.0 ? -1.0 : 1.0) - ang[1],
                         ang[2] - PI * sign(ang[2])};
        const double *best = excess(alt, lo, hi) < excess(ang, lo, hi) ? alt : ang;
        memcpy(out + 3 * i, best, 3 * sizeof(double));
    }
}

/* Rx(twist) Ry(bend) Rz(splay) of n angle triples ang (n, 3) into out (n, 3, 3) (metrics.euler_to_tbs). */
void s2h_euler_to_tbs(int64_t n, const double *ang, double *out) {
    for (int64_t i = 0; i < n; i++) euler(ang + 3 * i, (double (*)[3])(out + 9 * i));
}
