/* The SQP loop of mjnmpc.control.backends.condensed.CondensedSqp, in C, for up to
 * condensed.py's C_LOOP_MAXN (64) decision variables.
 *
 * Compiled into the same shared library as the CasADi-generated nmpc_eval / nmpc_fg (see
 * condensed.py), so one call from Python runs a whole solve: no interpreter between the
 * iterations. It is the Python loop of CondensedSqp.solve, step for step:
 *
 *   - nmpc_eval gives f, its gradient, the l1 violation, the constraint Jacobian, the QP's
 *     shifted bounds and, up to condensed.py's SMALL (12) variables (the "small" layout), the
 *     condensed exact Hessian H and its LDL Newton step (pivot test, predicted decrease, bound
 *     excess); beyond (the "stage" layout) the condensed sensitivities S_q,j and the exact
 *     stage Hessians d2 l_j/dq_j2, projected onto the PSD cone per nq x nq block (tridiagonal
 *     QL, eig_sym; numpy's eigh in Python) and condensed here (condense_stages:
 *     CondensedSqp._hessian's large branch, step for step) -- unless the exact blocks'
 *     condensed sum is positive definite already (condense_stages_plain), which
 *     is then used (by the QP's own Cholesky test);
 *   - small layout: H positive definite and its Newton step within every bound: that step is
 *     the QP's solution. Otherwise H is projected (eigenvalues raised to 1e-9 of the largest,
 *     cyclic Jacobi) if it is not positive definite, and the QP is solved by a dense dual
 *     active-set method (Goldfarb & Idnani 1983, with the active set's QR recomputed at each
 *     change). It starts from the unconstrained minimum, so in the stage layout a Newton step
 *     within every bound is its first and last iterate;
 *   - l1-merit backtracking line search, the full step tried with nmpc_eval, shorter ones
 *     with the cheap nmpc_fg (halving in the small layout; in the stage layout each trial the
 *     safeguarded minimiser of the quadratic through the last one, next_step_length); after a rejected full step the next full step is tested on
 *     nmpc_fg first too, and nmpc_eval runs only if it is accepted (condensed.py: the same
 *     f and violation, so the same iterates, and 2.4 of 8.3 evaluations a solve saved at
 *     Np = Nc = 5, where half the full steps are rejected).
 *
 * No global state: every call allocates its own workspace, so concurrent calls are safe.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#ifndef casadi_int
#define casadi_int long long int
#endif

int nmpc_eval(const double** arg, double** res, casadi_int* iw, double* w, int mem);
int nmpc_eval_work(casadi_int* sz_arg, casadi_int* sz_res, casadi_int* sz_iw, casadi_int* sz_w);
int nmpc_fg(const double** arg, double** res, casadi_int* iw, double* w, int mem);
int nmpc_fg_work(casadi_int* sz_arg, casadi_int* sz_res, casadi_int* sz_iw, casadi_int* sz_w);

/* status codes, mapped to text in condensed.py */
enum {
  SQP_SUCCESS = 0,
  SQP_SUCCESS_NO_DECREASE = 1,
  SQP_MAX_ITER = 2,
  SQP_NONFINITE = 3,
  SQP_QP_FAILED = 4,
  SQP_LINE_SEARCH_FAILED = 5,
  SQP_BAD_SIZE = 6,
  SQP_NO_MEMORY = 7
};

enum { QP_OK = 0, QP_NONCONVEX = 1, QP_INFEASIBLE = 2, QP_MAX_ITER = 3 };

/* The work arrays' size, passed by the build as -DMJNMPC_MAXN: condensed.py's SMALL (12) for
 * up to SMALL variables, else the problem's own n (<= C_LOOP_MAXN = 64). The arrays are on the
 * stack: at the deepest call (mjnmpc_sqp -> condense_stages -> project_psd, the stage blocks'
 * Jacobi fallback, 5 MAXN^2 doubles) 169 kB at 64; mjnmpc_sqp -> qp_solve (4 MAXN^2) 138 kB at
 * 64 and 9 kB at 12 (gcc 12 -O3 -fstack-usage; a thread's stack is 8 MB on Linux, 512 kB for
 * macOS's secondary threads). Each library is built for
 * one problem shape, so MAXN costs no more than that shape needs; and a library of the
 * paper's shape is compiled from the same arrays as before, to the same bits (gcc's
 * vectorisation of the in-order sums, hence the rounding, depends on the array sizes). */
#ifndef MJNMPC_MAXN
#error "compile with -DMJNMPC_MAXN=<the work arrays' size, see mjnmpc/control/backends/condensed.py>"
#endif
#define MAXN MJNMPC_MAXN
#define QP_PRIMAL_TOL 1e-9 /* a constraint counts as violated past this (scaled by |c_k|) */
#define N_EVAL_OUT 11
/* the backtracking's shortest trial step, halving's 30th (condensed.MIN_STEP_LENGTH): below it a
 * step can pass Armijo's test on rounding alone */
#define MIN_STEP_LENGTH 9.313225746154785e-10 /* 2^-30 */

/* ---------------------------------------------------------------------------------------- */
/* symmetric eigenvalue projection: h <- V max(lambda, floor * max|lambda|) V^T (cyclic Jacobi) */
static void project_psd(int n, double* h, double floor_rel) {
  double a[MAXN * MAXN], v[MAXN * MAXN], lam[MAXN];
  int i, j, k, p, q, sweep;
  memcpy(a, h, sizeof(double) * n * n);
  for (i = 0; i < n * n; ++i) v[i] = 0.0;
  for (i = 0; i < n; ++i) v[i * n + i] = 1.0;
  for (sweep = 0; sweep < 100; ++sweep) {
    double off = 0.0, tot = 0.0;
    for (i = 0; i < n; ++i)
      for (j = 0; j < n; ++j) {
        double x = a[i * n + j] * a[i * n + j];
        tot += x;
        if (i != j) off += x;
      }
    if (off <= 1e-30 * tot || off == 0.0) break;
    for (p = 0; p < n - 1; ++p)
      for (q = p + 1; q < n; ++q) {
        double apq = a[p * n + q], theta, t, c, s;
        if (fabs(apq) <= 1e-300) continue;
        theta = (a[q * n + q] - a[p * n + p]) / (2.0 * apq);
        t = (theta >= 0 ? 1.0 : -1.0) / (fabs(theta) + sqrt(theta * theta + 1.0));
        c = 1.0 / sqrt(t * t + 1.0);
        s = t * c;
        for (k = 0; k < n; ++k) { /* columns p, q */
          double akp = a[k * n + p], akq = a[k * n + q];
          a[k * n + p] = c * akp - s * akq;
          a[k * n + q] = s * akp + c * akq;
        }
        for (k = 0; k < n; ++k) { /* rows p, q */
          double apk = a[p * n + k], aqk = a[q * n + k];
          a[p * n + k] = c * apk - s * aqk;
          a[q * n + k] = s * apk + c * aqk;
        }
        for (k = 0; k < n; ++k) {
          double vkp = v[k * n + p], vkq = v[k * n + q];
          v[k * n + p] = c * vkp - s * vkq;
          v[k * n + q] = s * vkp + c * vkq;
        }
      }
  }
  {
    double top = 1e-12;
    for (i = 0; i < n; ++i) {
      lam[i] = a[i * n + i];
      if (fabs(lam[i]) > top) top = fabs(lam[i]);
    }
    for (i = 0; i < n; ++i)
      if (lam[i] < floor_rel * top) lam[i] = floor_rel * top;
    for (i = 0; i < n; ++i)
      for (j = 0; j < n; ++j) {
        double x = 0.0;
        for (k = 0; k < n; ++k) x += v[i * n + k] * lam[k] * v[j * n + k];
        h[i * n + j] = x;
      }
  }
}

#define V(i, j) v[(i) * n + (j)]
/* tred2: v (symmetric, row-major) <- the orthogonal Q of Q' v Q = tridiag(d, e) */
static void tred2(int n, double* v, double* d, double* e) {
  double f, g, h, hh, scale;
  int i, j, k;
  for (j = 0; j < n; ++j) d[j] = V(n - 1, j);
  for (i = n - 1; i > 0; --i) { /* tred2 */
    scale = 0.0;
    h = 0.0;
    for (k = 0; k < i; ++k) scale += fabs(d[k]);
    if (scale == 0.0) {
      e[i] = d[i - 1];
      for (j = 0; j < i; ++j) {
        d[j] = V(i - 1, j);
        V(i, j) = 0.0;
        V(j, i) = 0.0;
      }
    } else {
      for (k = 0; k < i; ++k) {
        d[k] /= scale;
        h += d[k] * d[k];
      }
      f = d[i - 1];
      g = sqrt(h);
      if (f > 0) g = -g;
      e[i] = scale * g;
      h -= f * g;
      d[i - 1] = f - g;
      for (j = 0; j < i; ++j) e[j] = 0.0;
      for (j = 0; j < i; ++j) {
        f = d[j];
        V(j, i) = f;
        g = e[j] + V(j, j) * f;
        for (k = j + 1; k <= i - 1; ++k) {
          g += V(k, j) * d[k];
          e[k] += V(k, j) * f;
        }
        e[j] = g;
      }
      f = 0.0;
      for (j = 0; j < i; ++j) {
        e[j] /= h;
        f += e[j] * d[j];
      }
      hh = f / (h + h);
      for (j = 0; j < i; ++j) e[j] -= hh * d[j];
      for (j = 0; j < i; ++j) {
        f = d[j];
        g = e[j];
        for (k = j; k <= i - 1; ++k) V(k, j) -= (f * e[k] + g * d[k]);
        d[j] = V(i - 1, j);
        V(i, j) = 0.0;
      }
    }
    d[i] = h;
  }
  for (i = 0; i < n - 1; ++i) { /* accumulate the transformations */
    V(n - 1, i) = V(i, i);
    V(i, i) = 1.0;
    h = d[i + 1];
    if (h != 0.0) {
      for (k = 0; k <= i; ++k) d[k] = V(k, i + 1) / h;
      for (j = 0; j <= i; ++j) {
        g = 0.0;
        for (k = 0; k <= i; ++k) g += V(k, i + 1) * V(k, j);
        for (k = 0; k <= i; ++k) V(k, j) -= g * d[k];
      }
    }
    for (k = 0; k <= i; ++k) V(k, i + 1) = 0.0;
  }
  for (j = 0; j < n; ++j) {
    d[j] = V(n - 1, j);
    V(n - 1, j) = 0.0;
  }
  V(n - 1, n - 1) = 1.0;
  e[0] = 0.0;
}

/* sqrt(a^2 + b^2): by the plain formula where the squares neither overflow nor underflow
 * (within 1 ulp of glibc's hypot on 10^6 draws over 16 decades, half its time here), else by
 * hypot */
static double hypot_fast(double a, double b) {
  const double m = fmax(fabs(a), fabs(b));
  return (m < 1e150 && m > 1e-150) ? sqrt(a * a + b * b) : hypot(a, b);
}

/* tql2: the tridiagonal (d, e) diagonalised by implicit QL shifts, the rotations applied to v's
 * columns; d <- the eigenvalues. 1 if an eigenvalue takes more than 60 iterations, else 0. */
static int tql2(int n, double* v, double* d, double* e) {
  double f, g, h, tst1, eps = 2.220446049250313e-16;
  int i, k, l, m, iter;
  for (i = 1; i < n; ++i) e[i - 1] = e[i];
  e[n - 1] = 0.0;
  f = 0.0;
  tst1 = 0.0;
  for (l = 0; l < n; ++l) {
    tst1 = fmax(tst1, fabs(d[l]) + fabs(e[l]));
    for (m = l; m < n; ++m)
      if (fabs(e[m]) <= eps * tst1) break;
    if (m == n) m = n - 1; /* e[n - 1] = 0 ends the search there */
    iter = 0;
    if (m > l) {
      do {
        double p, r, dl1, c, c2, c3, el1, s, s2;
        if (++iter > 60) return 1;
        g = d[l];
        p = (d[l + 1] - g) / (2.0 * e[l]);
        r = hypot_fast(p, 1.0);
        if (p < 0) r = -r;
        d[l] = e[l] / (p + r);
        d[l + 1] = e[l] * (p + r);
        dl1 = d[l + 1];
        h = g - d[l];
        for (i = l + 2; i < n; ++i) d[i] -= h;
        f += h;
        p = d[m];
        c = 1.0;
        c2 = c;
        c3 = c;
        el1 = e[l + 1];
        s = 0.0;
        s2 = 0.0;
        for (i = m - 1; i >= l; --i) {
          c3 = c2;
          c2 = c;
          s2 = s;
          g = c * e[i];
          h = c * p;
          r = hypot_fast(p, e[i]);
          e[i + 1] = s * r;
          s = e[i] / r;
          c = p / r;
          p = c * d[i] - s * g;
          d[i + 1] = h + s * (c * g + s * d[i]);
          for (k = 0; k < n; ++k) {
            h = V(k, i + 1);
            V(k, i + 1) = s * V(k, i) + c * h;
            V(k, i) = c * V(k, i) - s * h;
          }
        }
        p = -s * s2 * c3 * el1 * e[l] / dl1;
        e[l] = s * p;
        d[l] = c * p;
      } while (fabs(e[l]) > eps * tst1);
    }
    d[l] += f;
    e[l] = 0.0;
  }
  return 0;
}
#undef V

/* The eigen-decomposition of the symmetric n x n matrix in v (row-major; out: its eigenvectors
 * as columns, eigenvalues in d): Householder tridiagonalisation and the implicit QL method, as
 * the public-domain JAMA library's tred2 and tql2 (from EISPACK). For the stage blocks: a
 * 7-joint arm's solves 1.16-1.19x faster than with the cyclic Jacobi (docs/design/solver.md).
 * Returns 1 if QL did not converge in 60 iterations for an eigenvalue (the caller falls back to
 * Jacobi), else 0. */
static int eig_sym(int n, double* v, double* d) {
  double e[MAXN];
  tred2(n, v, d, e);
  return tql2(n, v, d, e);
}

/* project_psd by eig_sym (Jacobi where QL does not converge): the stage blocks' projection */
static void project_psd_ql(int n, double* h, double floor_rel) {
  double v[MAXN * MAXN], lam[MAXN], top = 1e-12;
  int i, j, k;
  memcpy(v, h, sizeof(double) * n * n);
  if (eig_sym(n, v, lam)) {
    project_psd(n, h, floor_rel);
    return;
  }
  for (i = 0; i < n; ++i)
    if (fabs(lam[i]) > top) top = fabs(lam[i]);
  for (i = 0; i < n; ++i)
    if (lam[i] < floor_rel * top) lam[i] = floor_rel * top;
  for (i = 0; i < n; ++i)
    for (j = 0; j <= i; ++j) {
      double x = 0.0;
      for (k = 0; k < n; ++k) x += v[i * n + k] * lam[k] * v[j * n + k];
      h[i * n + j] = h[j * n + i] = x;
    }
}

/* for the tests: h (n x n, symmetric, row-major) projected as the stage blocks are */
int mjnmpc_project_psd_stage(int n, double* h, double floor_rel) {
  if (n < 1 || n > MAXN) return 1;
  project_psd_ql(n, h, floor_rel);
  return 0;
}

/* ---------------------------------------------------------------------------------------- */
/* Cholesky a = L L' of the symmetric n x n (row-major) a into l's lower triangle (l may be a:
 * in place; l's upper triangle is left as it was), if every pivot (an LDL pivot, L_jj^2) is
 * above piv_min (NaN failing): returns 1; else 0, l partly written. The QP's factorisation and
 * the stage blocks' positive definite test. */
static int cholesky(int n, const double* a, double* l, double piv_min) {
  int i, j, k;
  for (j = 0; j < n; ++j) {
    double d = a[j * n + j];
    for (k = 0; k < j; ++k) d -= l[j * n + k] * l[j * n + k];
    if (!(d > piv_min)) return 0;
    d = sqrt(d);
    l[j * n + j] = d;
    for (i = j + 1; i < n; ++i) {
      double x = a[i * n + j];
      for (k = 0; k < j; ++k) x -= l[i * n + k] * l[j * n + k];
      l[i * n + j] = x / d;
    }
  }
  return 1;
}

/* Dense strictly convex QP: min g'x + x'Hx/2  s.t.  lo_k <= c_k'x <= hi_k, k < n + m, where
 * c_k = e_k for k < n and c_k = row k - n of the m x n Jacobian, stored as jt (n x m,
 * column-major: row r of the Jacobian is jt[r n .. r n + n - 1]). Goldfarb-Idnani dual
 * active set on one-sided constraints s'(c_k x) >= s b_k. Returns the QP status; x, fval and
 * lam (lam_k > 0 at an active upper bound, < 0 at a lower one) on QP_OK. QP_NONCONVEX if a
 * Cholesky pivot of H (its square, an LDL pivot) is not above pivot_rel times the largest
 * |H_kk| (0: not above 0; 1e-12: the small layout's test of newton_step, which the stage
 * layout applies to its unprojected H here, without factoring it twice). */
typedef struct {
  int n, m;
  const double *h, *g, *jt, *lo, *hi;
  double pivot_rel;
} Qp;

static void qp_normal(const Qp* qp, int k, double* out) { /* c_k */
  int i, n = qp->n;
  if (k < n) {
    for (i = 0; i < n; ++i) out[i] = 0.0;
    out[k] = 1.0;
  } else {
    memcpy(out, qp->jt + (size_t)(k - n) * n, sizeof(double) * n);
  }
}

static double qp_dot_row(const Qp* qp, int k, const double* x) {
  int i, n = qp->n;
  double s = 0.0;
  if (k < n) return x[k];
  for (i = 0; i < n; ++i) s += qp->jt[(size_t)(k - n) * n + i] * x[i];
  return s;
}

static int qp_solve(const Qp* qp, double* x, double* fval, double* lam) {
  const int n = qp->n, nc = qp->n + qp->m;
  double L[MAXN * MAXN], B[MAXN * MAXN], Q[MAXN * MAXN], R[MAXN * MAXN];
  double w[MAXN], v[MAXN], z[MAXN], r[MAXN], u_act[MAXN], tmp[MAXN], np_[MAXN];
  int act[MAXN], q = 0, n_qr = 0, i, j, k, it, max_it = 10 * (nc + n) + 50;
  double piv_min = 0.0;
  if (qp->pivot_rel > 0.0) {
    for (i = 0; i < n; ++i)
      if (fabs(qp->h[i * n + i]) > piv_min) piv_min = fabs(qp->h[i * n + i]);
    piv_min *= qp->pivot_rel;
  }
  if (!cholesky(n, qp->h, L, piv_min)) return QP_NONCONVEX; /* H = L L' */
  for (j = 0; j < n; ++j)
    for (i = 0; i < j; ++i) L[i * n + j] = 0.0;
  /* unconstrained minimum x = -H^-1 g */
  for (i = 0; i < n; ++i) { /* L y = -g */
    double s = -qp->g[i];
    for (k = 0; k < i; ++k) s -= L[i * n + k] * tmp[k];
    tmp[i] = s / L[i * n + i];
  }
  for (i = n - 1; i >= 0; --i) { /* L' x = y */
    double s = tmp[i];
    for (k = i + 1; k < n; ++k) s -= L[k * n + i] * x[k];
    x[i] = s / L[i * n + i];
  }
  for (it = 0; it < max_it; ++it) {
    /* most violated one-sided constraint (violation scaled by |c_k|) */
    int p = -1, p_upper = 0;
    double worst = 0.0, sp, up = 0.0;
    for (k = 0; k < nc; ++k) {
      double ck = qp_dot_row(qp, k, x), scale = 1.0, viol;
      int a_low = 0, a_up = 0;
      for (j = 0; j < q; ++j) {
        if (act[j] == 2 * k) a_low = 1;
        if (act[j] == 2 * k + 1) a_up = 1;
      }
      if (k >= n) {
        double s2 = 0.0;
        for (i = 0; i < n; ++i) s2 += qp->jt[(size_t)(k - n) * n + i] * qp->jt[(size_t)(k - n) * n + i];
        scale = sqrt(s2) + 1e-300;
      }
      if (!a_low && isfinite(qp->lo[k])) {
        viol = (ck - qp->lo[k]) / scale;
        if (viol < -QP_PRIMAL_TOL && viol < worst) { worst = viol; p = k; p_upper = 0; }
      }
      if (!a_up && isfinite(qp->hi[k])) {
        viol = (qp->hi[k] - ck) / scale;
        if (viol < -QP_PRIMAL_TOL && viol < worst) { worst = viol; p = k; p_upper = 1; }
      }
    }
    if (p < 0) break; /* primal feasible: optimal */
    qp_normal(qp, p, np_);
    if (p_upper)
      for (i = 0; i < n; ++i) np_[i] = -np_[i];
    sp = 0.0; /* s_p = n_p'x - b_p < 0 */
    for (i = 0; i < n; ++i) sp += np_[i] * x[i];
    sp -= p_upper ? -qp->hi[p] : qp->lo[p];
    /* w = L^-1 n_p */
    for (i = 0; i < n; ++i) {
      double s = np_[i];
      for (k = 0; k < i; ++k) s -= L[i * n + k] * w[k];
      w[i] = s / L[i * n + i];
    }
    for (;;) {
      double t1 = INFINITY, t2 = INFINITY, t, vv = 0.0, ww = 0.0;
      int l = -1;
      /* QR of B = [L^-1 n_j], j in the active set (modified Gram-Schmidt, twice). Column j's
       * factors depend on B's columns 0..j only, so the first n_qr, unchanged since they were
       * computed, are kept: the same arithmetic as a full recomputation, O(n q) an addition. */
      for (j = n_qr; j < q; ++j) {
        for (i = 0; i < n; ++i) Q[i * MAXN + j] = B[i * MAXN + j];
        for (k = 0; k < j; ++k) R[k * MAXN + j] = 0.0;
        for (int pass = 0; pass < 2; ++pass)
          for (k = 0; k < j; ++k) {
            double s = 0.0;
            for (i = 0; i < n; ++i) s += Q[i * MAXN + k] * Q[i * MAXN + j];
            R[k * MAXN + j] += s;
            for (i = 0; i < n; ++i) Q[i * MAXN + j] -= s * Q[i * MAXN + k];
          }
        {
          double s = 0.0;
          for (i = 0; i < n; ++i) s += Q[i * MAXN + j] * Q[i * MAXN + j];
          s = sqrt(s);
          R[j * MAXN + j] = s;
          for (i = 0; i < n; ++i) Q[i * MAXN + j] /= (s > 0 ? s : 1.0);
        }
      }
      n_qr = q;
      /* r = R^-1 Q'w, v = w - Q Q'w, z = L^-T v */
      for (j = 0; j < q; ++j) {
        double s = 0.0;
        for (i = 0; i < n; ++i) s += Q[i * MAXN + j] * w[i];
        tmp[j] = s;
      }
      for (j = q - 1; j >= 0; --j) {
        double s = tmp[j];
        for (k = j + 1; k < q; ++k) s -= R[j * MAXN + k] * r[k];
        r[j] = s / R[j * MAXN + j];
      }
      for (i = 0; i < n; ++i) {
        double s = w[i];
        for (j = 0; j < q; ++j) s -= Q[i * MAXN + j] * tmp[j];
        v[i] = s;
        vv += s * s;
        ww += w[i] * w[i];
      }
      for (i = n - 1; i >= 0; --i) {
        double s = v[i];
        for (k = i + 1; k < n; ++k) s -= L[k * n + i] * z[k];
        z[i] = s / L[i * n + i];
      }
      if (vv > 1e-20 * ww) t2 = -sp / vv; /* z'n_p = v'w = |v|^2 */
      for (j = 0; j < q; ++j)
        if (r[j] > 0.0 && u_act[j] / r[j] < t1) {
          t1 = u_act[j] / r[j];
          l = j;
        }
      t = t1 < t2 ? t1 : t2;
      if (!isfinite(t)) return QP_INFEASIBLE;
      if (isfinite(t2))
        for (i = 0; i < n; ++i) x[i] += t * z[i];
      for (j = 0; j < q; ++j) u_act[j] -= t * r[j];
      up += t;
      if (isfinite(t2)) sp += t * vv;
      if (t2 <= t1) { /* full step: p joins the active set */
        if (q >= n) return QP_INFEASIBLE;
        act[q] = 2 * p + p_upper;
        u_act[q] = up;
        for (i = 0; i < n; ++i) B[i * MAXN + q] = w[i];
        ++q;
        n_qr = q - 1;
        break;
      }
      /* partial step: drop l and try p again */
      for (j = l; j < q - 1; ++j) {
        act[j] = act[j + 1];
        u_act[j] = u_act[j + 1];
        for (i = 0; i < n; ++i) B[i * MAXN + j] = B[i * MAXN + j + 1];
      }
      --q;
      n_qr = l;
      if (++it >= max_it) return QP_MAX_ITER;
    }
  }
  if (it >= max_it) return QP_MAX_ITER;
  for (k = 0; k < nc; ++k) lam[k] = 0.0;
  for (j = 0; j < q; ++j) lam[act[j] / 2] += (act[j] % 2) ? u_act[j] : -u_act[j];
  {
    double f = 0.0;
    for (i = 0; i < n; ++i) {
      double hx = 0.0;
      for (k = 0; k < n; ++k) hx += qp->h[i * n + k] * x[k];
      f += qp->g[i] * x[i] + 0.5 * x[i] * hx;
    }
    *fval = f;
  }
  return QP_OK;
}

/* exported for the tests: one QP, the arguments as above */
int mjnmpc_qp(int n, int m, const double* h, const double* g, const double* jt, const double* lo,
              const double* hi, double* x, double* fval, double* lam) {
  Qp qp = {n, m, h, g, jt, lo, hi, 0.0};
  if (n < 1 || n > MAXN || m < 0) return -1;
  return qp_solve(&qp, x, fval, lam);
}

int mjnmpc_project(int n, double* h, double floor_rel) {
  if (n < 1 || n > MAXN) return -1;
  project_psd(n, h, floor_rel);
  return 0;
}

/* Both condensings' end: h's upper triangle mirrored, the speed penalty's exact Hessian
 * added if any, and the Levenberg term 1e-9 max(tr H / n, 1e-12) + 1e-12 on the diagonal. */
static void finish_condensed(int n, const double* hspeed, double* h) {
  double tr = 0.0, lev;
  int i, c, c2;
  for (c = 0; c < n; ++c)
    for (c2 = c + 1; c2 < n; ++c2) h[c2 * n + c] = h[c * n + c2];
  if (hspeed)
    for (i = 0; i < n * n; ++i) h[i] += hspeed[i];
  for (i = 0; i < n; ++i) tr += h[i * n + i];
  lev = 1e-9 * (tr / n > 1e-12 ? tr / n : 1e-12) + 1e-12;
  for (i = 0; i < n; ++i) h[i * n + i] += lev;
}

/* The stage layout's per-stage pieces, shared by condense_stages and condense_stages_plain:
 * S_j's leading nonzero columns (rows j nq .. j nq + nq - 1 of the column-major (nq ns) x n
 * array s; causality leaves the rest zero), S_j row-major into st (row stride n), and
 * h's upper triangle += S_j' H_j S_j for a symmetric block H_j (t: scratch, H_j S_j; the
 * arrays distinct, restrict, as the local arrays they replaced were for the compiler). */
static int stage_columns(int n, int nq, size_t rows, const double* sj) {
  int ncol, a;
  for (ncol = n; ncol > 0; --ncol) {
    for (a = 0; a < nq; ++a)
      if (sj[(size_t)(ncol - 1) * rows + a] != 0.0) return ncol;
  }
  return 0;
}

static void stage_rows(int n, int nq, int ncol, size_t rows, const double* restrict sj,
                       double* restrict st) {
  int a, c;
  for (a = 0; a < nq; ++a)
    for (c = 0; c < ncol; ++c) st[a * n + c] = sj[(size_t)c * rows + a];
}

static void add_stage(int n, int nq, int ncol, const double* restrict hj,
                      const double* restrict st, double* restrict t, double* restrict h) {
  int a, b, c, c2;
  for (a = 0; a < nq; ++a) { /* t = H_j S_j, row by row */
    double* ta = t + (size_t)a * n;
    for (c = 0; c < ncol; ++c) ta[c] = 0.0;
    for (b = 0; b < nq; ++b) {
      const double hab = hj[a * nq + b];
      for (c = 0; c < ncol; ++c) ta[c] += hab * st[b * n + c];
    }
  }
  for (a = 0; a < nq; ++a) /* h's upper triangle += S_j' t */
    for (c = 0; c < ncol; ++c) {
      const double sa = st[a * n + c];
      const double* ta = t + (size_t)a * n;
      double* hr = h + (size_t)c * n;
      for (c2 = c; c2 < ncol; ++c2) hr[c2] += sa * ta[c2];
    }
}

/* The stage layout's QP Hessian (CondensedSqp._hessian for n > SMALL): each stage Hessian
 * (block j of hq, nq x nq, symmetric) projected onto the PSD cone (eigenvalues below 0 raised
 * to 0), then H = sum_j S_j' Hc_j S_j over the leading nonzero columns of S_j (rows j nq ..
 * j nq + nq - 1 of the column-major (nq ns) x n array s; causality leaves the rest zero), plus
 * the speed penalty's exact n x n Hessian if any, plus the Levenberg term
 * 1e-9 max(tr H / n, 1e-12) + 1e-12 on the diagonal.
 *
 * Factored: S_j' Hc_j S_j = W_j' W_j, with W_j = L' S_j if the block is positive definite
 * (Hc_j = L L', Cholesky: it is its own projection; 96 % of the paper arm's blocks at Np = Nc
 * = 5, a quarter of a 7-joint arm's), else, with Hc_j = V diag(lam+) V' (eig_sym), the rows
 * W_j = sqrt(lam_k) v_k' S_j of the positive eigenvalues only (a rank-r block gives r rows),
 * and H's upper triangle is accumulated row by row of W_j (contiguous, vectorised), then
 * mirrored: about half the multiplications of S_j' (Hc_j S_j), which the Jacobi fallback
 * (eig_sym not converged, not seen in practice) still does (add_stage). */
static void condense_stages(int n, int nq, int ns, const double* s, const double* hq,
                            const double* hspeed, double* h) {
  const size_t rows = (size_t)nq * ns;
  double hc[MAXN * MAXN], t[MAXN * MAXN], st[MAXN * MAXN], lam[MAXN];
  int i, j, a, c, c2, k, r, ncol;
  for (i = 0; i < n * n; ++i) h[i] = 0.0;
  for (j = 0; j < ns; ++j) {
    const double* sj = s + (size_t)j * nq; /* S_j[a][c] = sj[c rows + a] */
    ncol = stage_columns(n, nq, rows, sj);
    if (ncol == 0) continue;
    stage_rows(n, nq, ncol, rows, sj, st); /* t holds W_j */
    memcpy(hc, hq + (size_t)j * nq * nq, sizeof(double) * nq * nq);
    r = -1; /* W_j's rows; -1: the fallback below */
    if (cholesky(nq, hc, hc, 0.0)) { /* positive definite, its own projection: W_j = L' S_j */
      r = nq;
      for (k = 0; k < nq; ++k) {
        double* w = t + (size_t)k * n;
        for (c = 0; c < ncol; ++c) w[c] = 0.0;
        for (a = k; a < nq; ++a) {
          const double la = hc[a * nq + k];
          for (c = 0; c < ncol; ++c) w[c] += la * st[a * n + c];
        }
      }
    } else {
      memcpy(hc, hq + (size_t)j * nq * nq, sizeof(double) * nq * nq);
      if (!eig_sym(nq, hc, lam)) /* hc: the eigenvectors as columns */
        r = 0;
      for (k = 0; r >= 0 && k < nq; ++k) {
        double* w = t + (size_t)r * n;
        double sk;
        if (lam[k] <= 0.0) continue; /* (a NaN goes on, into H and the QP's failure) */
        sk = sqrt(lam[k]);
        for (c = 0; c < ncol; ++c) w[c] = 0.0;
        for (a = 0; a < nq; ++a) {
          const double va = sk * hc[a * nq + k];
          for (c = 0; c < ncol; ++c) w[c] += va * st[a * n + c];
        }
        ++r;
      }
    }
    if (r >= 0) {
      for (k = 0; k < r; ++k) { /* h's upper triangle += W_j' W_j */
        const double* w = t + (size_t)k * n;
        for (c = 0; c < ncol; ++c) {
          const double wc = w[c];
          double* hr = h + (size_t)c * n;
          for (c2 = c; c2 < ncol; ++c2) hr[c2] += wc * w[c2];
        }
      }
      continue;
    }
    memcpy(hc, hq + (size_t)j * nq * nq, sizeof(double) * nq * nq);
    project_psd(nq, hc, 0.0); /* QL did not converge: Jacobi's projected block, condensed */
    add_stage(n, nq, ncol, hc, st, t, h);
  }
  finish_condensed(n, hspeed, h);
}

/* The stage layout's first Hessian: H = sum_j S_j' H_j S_j with the exact stage Hessians, not
 * projected, plus the speed Hessian and the Levenberg term as in condense_stages. The stage
 * Hessians' negative curvature is mostly outweighed in the sum: this H is positive definite
 * (by that test) at 99.5 % of rs_panda's iterations and 96 % of the paper arm's at Np = Nc = 5,
 * and then the loop uses it, without any eigen-decomposition; where it is not, the loop falls
 * back to condense_stages (CondensedSqp._hessian the same). The test is the small layout's
 * (newton_step): every LDL pivot above 1e-12 of the largest |H_kk|, made by the QP's own
 * Cholesky factorisation (Qp.pivot_rel). */
static void condense_stages_plain(int n, int nq, int ns, const double* s, const double* hq,
                                  const double* hspeed, double* h) {
  const size_t rows = (size_t)nq * ns;
  double t[MAXN * MAXN], st[MAXN * MAXN];
  int i, j, ncol;
  for (i = 0; i < n * n; ++i) h[i] = 0.0;
  for (j = 0; j < ns; ++j) {
    const double* sj = s + (size_t)j * nq;
    ncol = stage_columns(n, nq, rows, sj);
    if (ncol == 0) continue;
    stage_rows(n, nq, ncol, rows, sj, st);
    add_stage(n, nq, ncol, hq + (size_t)j * nq * nq, st, t, h);
  }
  finish_condensed(n, hspeed, h);
}

/* for the tests: condense_stages on caller's arrays (0, or 1 for sizes beyond MAXN) */
int mjnmpc_condense_stages(int n, int nq, int ns, const double* s, const double* hq,
                           const double* hspeed, double* h, int projected) {
  if (n < 1 || n > MAXN || nq < 1 || nq > MAXN || ns < 1) return 1;
  if (projected)
    condense_stages(n, nq, ns, s, hq, hspeed, h);
  else
    condense_stages_plain(n, nq, ns, s, hq, hspeed, h);
  return 0;
}

/* for the tests: 1 if the stage layout's loop takes h as positive definite (qp_solve's
 * Cholesky with pivot_rel 1e-12, on the QP min x'Hx/2 without constraints), else 0 */
int mjnmpc_pd_relative(int n, const double* h) {
  double g[MAXN], lo[MAXN], hi[MAXN], x[MAXN], lam[MAXN], fval;
  int i;
  Qp qp;
  if (n < 1 || n > MAXN) return 0;
  for (i = 0; i < n; ++i) {
    g[i] = 0.0;
    lo[i] = -INFINITY;
    hi[i] = INFINITY;
  }
  qp.n = n;
  qp.m = 0;
  qp.h = h;
  qp.g = g;
  qp.jt = 0;
  qp.lo = lo;
  qp.hi = hi;
  qp.pivot_rel = 1e-12;
  return qp_solve(&qp, x, &fval, lam) != QP_NONCONVEX;
}

int mjnmpc_maxn(void) { return MAXN; }

/* ---------------------------------------------------------------------------------------- */
typedef struct {
  const double* arg[64];
  double* res[64];
  casadi_int* iw;
  double* w;
} Call;

static double clip(double x, double lo, double hi) { return x < lo ? lo : (x > hi ? hi : x); }

/* The l1 merit f + mu viol at xp from the cheap nmpc_fg (the line search's function). */
static double fg_merit(Call* cf, const double* xp, double mu) {
  double fo[2];
  cf->arg[0] = xp;
  cf->res[0] = fo;
  cf->res[1] = fo + 1;
  nmpc_fg(cf->arg, cf->res, cf->iw, cf->w, 0);
  return fo[0] + mu * fo[1];
}

/* The stage layout's next backtracking step length after a rejected a_prev (merit m_prev):
 * the minimiser of the quadratic through (0, merit) with slope `slope` and (a_prev, m_prev),
 * kept within [0.1, 0.5] a_prev (Nocedal & Wright, Sec. 3.5); half of a_prev where that
 * quadratic has no minimum or m_prev is not finite. condensed.next_step_length's arithmetic. */
static double next_step_length(double a_prev, double m_prev, double merit, double slope) {
  double den, a;
  if (!isfinite(m_prev)) return 0.5 * a_prev;
  den = 2.0 * (m_prev - merit - slope * a_prev);
  if (!(den > 0.0)) return 0.5 * a_prev;
  a = -slope * a_prev * a_prev / den;
  if (a < 0.1 * a_prev) a = 0.1 * a_prev;
  if (a > 0.5 * a_prev) a = 0.5 * a_prev;
  return a;
}

/* for the tests */
double mjnmpc_next_step_length(double a_prev, double m_prev, double merit, double slope) {
  return next_step_length(a_prev, m_prev, merit, slope);
}

/* One solve. u: in, the initial guess; out, the solution. info: [f, iterations, QP solves,
 * violation at u]. Returns an SQP_* status. nmpc_eval's outputs: nq = 0, the small layout (f,
 * grad, viol, J^T, qp_lo, qp_hi, H, d, pivot, predicted, excess); nq > 0, the stage layout
 * for ns stages of nq joints (f, grad, viol, J^T, qp_lo, qp_hi, S_q stacked (nq ns) x n,
 * the stage Hessians nq x (nq ns), and if speed the speed penalty's Hessian n x n). */
int mjnmpc_sqp(int n, int m, int nq, int ns, int speed, const double* p, double* u,
               const double* lbx, const double* ubx, double tol, int max_iter, int final_step,
               double* info) {
  const int nc = n + m, stage = nq > 0, n_out = stage ? 8 + (speed != 0) : N_EVAL_OUT;
  casadi_int e_arg, e_res, e_iw, e_w, f_arg, f_res, f_iw, f_w;
  size_t sz_out, nd;
  double *mem, *out[2], *ut, *d, *hw, *lam, *x;
  double mu = 10.0, f, fval = 0.0;
  int cur = 0, it, status = SQP_MAX_ITER, n_qp = 0, i, tried_cheap = 0;
  Call ce, cf;
  size_t off[N_EVAL_OUT + 1];
  if (n < 1 || n > MAXN || m < 0 || nq < 0 || nq > MAXN || (stage && ns < 1)) return SQP_BAD_SIZE;
  nmpc_eval_work(&e_arg, &e_res, &e_iw, &e_w);
  nmpc_fg_work(&f_arg, &f_res, &f_iw, &f_w);
  if (e_arg > 64 || e_res > 64 || f_arg > 64 || f_res > 64 || e_res < n_out) return SQP_BAD_SIZE;
  {
    size_t s[N_EVAL_OUT] = {1, (size_t)n, 1, (size_t)n * m, (size_t)nc, (size_t)nc,
                            (size_t)n * n, (size_t)n, 1, 1, 1};
    if (stage) { /* S_q, the stage Hessians, the speed Hessian; nothing after */
      s[6] = (size_t)nq * ns * n;
      s[7] = (size_t)nq * nq * ns;
      s[8] = speed ? (size_t)n * n : 0;
      s[9] = s[10] = 0;
    }
    off[0] = 0;
    for (i = 0; i < N_EVAL_OUT; ++i) off[i + 1] = off[i] + s[i];
    sz_out = off[N_EVAL_OUT];
  }
  nd = 2 * sz_out + 3 * (size_t)n + (size_t)n * n + (size_t)nc + 2 +
       (size_t)(e_w > f_w ? e_w : f_w);
  mem = (double*)malloc(sizeof(double) * nd);
  ce.iw = (casadi_int*)malloc(sizeof(casadi_int) * (size_t)((e_iw > f_iw ? e_iw : f_iw) + 1));
  if (!mem || !ce.iw) {
    free(mem);
    free(ce.iw);
    return SQP_NO_MEMORY;
  }
  out[0] = mem;
  out[1] = mem + sz_out;
  ut = mem + 2 * sz_out;
  d = ut + n;
  x = d + n;
  hw = x + n;
  lam = hw + (size_t)n * n;
  ce.w = lam + nc + 2;
  cf.iw = ce.iw;
  cf.w = ce.w;
  for (i = 0; i < 64; ++i) {
    ce.arg[i] = cf.arg[i] = 0;
    ce.res[i] = cf.res[i] = 0;
  }
  ce.arg[1] = cf.arg[1] = p;

#define EVAL(xp, set)                                              \
  do {                                                             \
    int o_;                                                        \
    ce.arg[0] = (xp);                                              \
    for (o_ = 0; o_ < n_out; ++o_) ce.res[o_] = out[set] + off[o_];      \
    nmpc_eval(ce.arg, ce.res, ce.iw, ce.w, 0);                     \
  } while (0)
#define O(set, k) (out[set] + off[k])

  for (i = 0; i < n; ++i) u[i] = clip(u[i], lbx[i], ubx[i]);
  EVAL(u, cur);
  f = O(cur, 0)[0];
  for (it = 1; it <= max_iter; ++it) {
    const double* grad = O(cur, 1);
    double viol = O(cur, 2)[0], merit, slope, mt, alpha, a_prev, dmax;
    int accepted = 0, k;
    if (!isfinite(f)) {
      status = SQP_NONFINITE;
      goto done;
    }
    if (!stage && O(cur, 8)[0] > 1e-12 && O(cur, 10)[0] <= 1e-12) {
      /* H positive definite and its Newton step within every bound: the QP's solution */
      memcpy(d, O(cur, 7), sizeof(double) * n);
      fval = -O(cur, 9)[0];
    } else {
      Qp qp;
      int rc;
      qp.n = n;
      qp.m = m;
      qp.h = hw;
      qp.g = grad;
      qp.jt = O(cur, 3);
      qp.lo = O(cur, 4);
      qp.hi = O(cur, 5);
      qp.pivot_rel = 0.0;
      if (stage) {
        /* the exact blocks' condensed sum where it is positive definite (the QP's own
         * Cholesky, pivot_rel 1e-12: condensed.pd_relative's test), else the projected blocks' */
        condense_stages_plain(n, nq, ns, O(cur, 6), O(cur, 7), speed ? O(cur, 8) : 0, hw);
        qp.pivot_rel = 1e-12;
        rc = qp_solve(&qp, x, &fval, lam);
        qp.pivot_rel = 0.0;
        if (rc == QP_NONCONVEX) {
          condense_stages(n, nq, ns, O(cur, 6), O(cur, 7), speed ? O(cur, 8) : 0, hw);
          rc = qp_solve(&qp, x, &fval, lam);
        }
      } else {
        memcpy(hw, O(cur, 6), sizeof(double) * n * n);
        if (!(O(cur, 8)[0] > 1e-12)) project_psd(n, hw, 1e-9);
        rc = qp_solve(&qp, x, &fval, lam);
      }
      ++n_qp;
      if (rc == QP_NONCONVEX) {
        project_psd(n, hw, 1e-9);
        rc = qp_solve(&qp, x, &fval, lam);
        ++n_qp;
      }
      if (rc != QP_OK || !isfinite(fval)) {
        status = SQP_QP_FAILED;
        goto done;
      }
      memcpy(d, x, sizeof(double) * n);
      for (k = n; k < nc; ++k)
        if (2.0 * fabs(lam[k]) > mu) mu = 2.0 * fabs(lam[k]);
    }
    /* stop on the QP's predicted decrease (see condensed.py); with final_step, this last
     * step taken: a Newton step of at most that decrease, it ends nearer the optimum (not
     * evaluated: f is the QP's prediction, viol the linearisation's, both within tol) */
    if (viol <= tol && -fval <= tol * (1.0 + fabs(f))) {
      if (final_step) {
        for (i = 0; i < n; ++i) u[i] = clip(u[i] + d[i], lbx[i], ubx[i]);
        f += fval;
      }
      status = SQP_SUCCESS;
      goto done;
    }
    merit = f + mu * viol;
    slope = -mu * viol;
    for (i = 0; i < n; ++i) slope += grad[i] * d[i];
    if (slope > 0.0) slope = 0.0;
    for (i = 0; i < n; ++i) ut[i] = clip(u[i] + d[i], lbx[i], ubx[i]);
    if (tried_cheap) { /* the last full step was rejected: test this one on nmpc_fg first */
      mt = fg_merit(&cf, ut, mu);
      if (isfinite(mt) && mt <= merit + 1e-4 * slope) EVAL(ut, 1 - cur);
    } else {
      EVAL(ut, 1 - cur);
      mt = O(1 - cur, 0)[0] + mu * O(1 - cur, 2)[0];
    }
    if (isfinite(mt) && mt <= merit + 1e-4 * slope) {
      memcpy(u, ut, sizeof(double) * n);
      f = O(1 - cur, 0)[0];
      cur = 1 - cur;
      tried_cheap = 0;
      continue;
    }
    tried_cheap = 1;
    a_prev = 1.0; /* mt: the rejected full step's merit */
    for (k = 0; k < 30; ++k) {
      alpha = stage ? next_step_length(a_prev, mt, merit, slope) : 0.5 * a_prev;
      if (!(alpha >= MIN_STEP_LENGTH)) break; /* (halving's 30th trial is that floor) */
      for (i = 0; i < n; ++i) ut[i] = clip(u[i] + alpha * d[i], lbx[i], ubx[i]);
      mt = fg_merit(&cf, ut, mu);
      if (isfinite(mt) && mt <= merit + 1e-4 * alpha * slope) {
        accepted = 1;
        break;
      }
      a_prev = alpha;
    }
    if (!accepted) {
      dmax = 0.0;
      for (i = 0; i < n; ++i)
        if (fabs(d[i]) > dmax) dmax = fabs(d[i]);
      status = (dmax <= 1e3 * tol && viol <= tol) ? SQP_SUCCESS_NO_DECREASE
                                                  : SQP_LINE_SEARCH_FAILED;
      goto done;
    }
    memcpy(u, ut, sizeof(double) * n);
    EVAL(u, cur);
    f = O(cur, 0)[0];
  }
  it = max_iter;
done:
  info[0] = f;
  info[1] = (double)it;
  info[2] = (double)n_qp;
  info[3] = O(cur, 2)[0];
  free(ce.iw);
  free(mem);
  return status;
#undef EVAL
#undef O
}

/* mjnmpc_sqp's arguments in one struct (condensed_codegen.SqpArgs, the same fields in the same
 * order): a ctypes call converts each argument it is given, 2.3 us for mjnmpc_sqp's thirteen
 * against 0.4 us for one pointer, measured -- 6 % of a paper solve. */
typedef struct {
  int n, m, nq, ns, speed, max_iter, final_step;
  double tol;
  const double* p;
  double* u;
  const double *lbx, *ubx;
  double* info;
} SqpArgs;

int mjnmpc_sqp_packed(const SqpArgs* a) {
  return mjnmpc_sqp(a->n, a->m, a->nq, a->ns, a->speed, a->p, a->u, a->lbx, a->ubx, a->tol,
                    a->max_iter, a->final_step, a->info);
}
