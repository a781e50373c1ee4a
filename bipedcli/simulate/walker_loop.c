/* The 5-link closed loop's integration segment in C (bipedcli.simulate.walker_loop).
 *
 * One call integrates from (t, x) towards t_bound with the RK45C method of
 * bipedcli/simulate/rk45c.py (SciPy RK45's step-size control around the compiled one-call
 * Dormand-Prince step), evaluates the walker's guards after every step
 * (ClosedLoop._guards), locates crossings with Brent's method on the dense output (SciPy's
 * brentq, xtol = rtol = 4 eps), writes the output samples, and handles the reference knots
 * itself (the identity reset, the next segment written into P, the integrator restarted
 * with the last accepted step) together with the record events (the VLO section). It
 * returns to Python only at the segment's end, at a terminal event that needs Python
 * (touch-down, a fall), on a failure, or when its event log is nearly full.
 *
 * The arithmetic is the Python engine's, operation for operation, except the dense-output
 * dot products and RMS norms (NumPy's BLAS may sum in another order): results agree to
 * round-off (tests/test_walker_loop.py).
 */
#include <math.h>
#include <string.h>

typedef int (*cfun_t)(const double **arg, double **res, long long *iw, double *w, int mem);

typedef struct {
  cfun_t f;
  void *arg;
  void *res;
  long long *iw;
  double *w;
  long long mem;
} kern_t;

#define NG 14 /* guards: ClosedLoop._system's event order (13 without the VLO section) */

typedef struct {
  long long nx, n_guards;
  kern_t step, rhs, geom, vlo;
  long long has_vlo;
  /* buffers the kernels are bound to */
  double *s_t, *s_x, *s_f, *s_h, *s_ynew, *s_K, *s_Q, *s_err;
  double *r_t, *r_x, *r_xdot;
  double *g_t, *g_x, *g_out;
  double *v_x, *v_out;
  double *P;
  /* integrator */
  double rtol, atol, max_step, first_step; /* first_step <= 0: none */
  double min_dwell;
  /* reference segments: lo, hi and the P slots each writes */
  long long n_segs, seg_i, n_slots, seg_stride;
  double *seg_lo, *seg_hi, *seg_data;
  long long *slot_off, *slot_len;
  /* phase variable (ClosedLoop._phase) */
  long long is_time, qo;
  double l1, l2, remap_a, remap_b, remap_merge, t_imp;
  /* guards */
  long long soft, terrain_kind, n_ter; /* terrain_kind 0 flat, 1 piecewise linear, 2 slope */
  double h0, tan_slope;
  double *ter_x, *ter_y;
  double xs, ys;
  long long hip_on, torso_top_on, torso_on, knee_on, knee_ground, step_timeout, phase_on;
  double hip_min, torso_top_min, torso_max, knee_min, min_progress, min_step_time,
      max_step_time, phase_lo;
  double direction[NG];
  long long priority[NG], terminal[NG], knot_dir[NG]; /* knot_dir: +1 knot, -1 back, 0 */
  double arm_after[NG];
  /* output grid */
  double *grid, *X;
  long long *M;
  long long ng, k, mi;
  /* state in / out */
  double t, t_bound, mode_entry, h_carry; /* h_carry <= 0: none */
  double *x;
  double last_cont_t;
  long long n_cont, max_continuous;
  /* event log: kind (guard index), t, segment after, state */
  long long log_cap, log_n;
  long long *log_gi, *log_seg;
  double *log_t, *log_x;
  /* counters */
  long long n_steps, nfev, n_guard_evals, n_segments, n_transitions;
  /* result */
  long long hit_gi;
  double hit_t;
  double *x_hit;
  /* scratch (length >= 4 nx) */
  double *work;
} ctx_t;

enum { RET_END = 0, RET_HIT = 1, RET_FAILED = 2, RET_ZENO = 3, RET_FLUSH = 4, RET_SIGN = 5,
       RET_KERNEL = 6 };

static int call(kern_t *k) {
  return k->f((const double **)k->arg, (double **)k->res, k->iw, k->w, (int)k->mem);
}

static double rms(const double *v, long long n) {
  double s = 0.0;
  for (long long i = 0; i < n; i++) s += v[i] * v[i];
  return sqrt(s) / sqrt((double)n);
}

static double height(ctx_t *c, double x) { /* numpy.interp with end values held */
  if (c->terrain_kind == 0) return c->h0;
  if (c->terrain_kind == 2) return c->tan_slope * x;
  const double *xp = c->ter_x, *fp = c->ter_y;
  long long n = c->n_ter;
  if (isnan(x)) return x;
  if (x < xp[0]) return fp[0];
  if (x > xp[n - 1]) return fp[n - 1];
  if (x == xp[n - 1]) return fp[n - 1];
  long long lo = 0, hi = n - 1; /* xp[lo] <= x < xp[hi] */
  while (hi - lo > 1) {
    long long mid = (lo + hi) / 2;
    if (xp[mid] <= x) lo = mid; else hi = mid;
  }
  if (xp[lo] == x) return fp[lo];
  double slope = (fp[lo + 1] - fp[lo]) / (xp[lo + 1] - xp[lo]);
  double r = slope * (x - xp[lo]) + fp[lo];
  if (isnan(r)) {
    r = slope * (x - xp[lo + 1]) + fp[lo + 1];
    if (isnan(r) && fp[lo] == fp[lo + 1]) r = fp[lo];
  }
  return r;
}

/* ClosedLoop._guards at (t, x) into g (n_guards values). */
static int guards(ctx_t *c, double t, const double *x, double *g) {
  long long nx = c->nx;
  c->n_guard_evals++;
  c->g_t[0] = t;
  memcpy(c->g_x, x, (size_t)nx * sizeof(double));
  if (call(&c->geom)) return 1;
  const double *gl = c->g_out;
  double xs = c->soft ? x[0] : c->xs, ys = c->soft ? x[1] : c->ys;
  double d[6];
  for (int i = 0; i < 6; i++) {
    double py = gl[2 + 2 * i] + ys;
    d[i] = py - (c->terrain_kind == 0 ? c->h0 : height(c, gl[1 + 2 * i] + xs));
  }
  double s = gl[0], dt = t - c->t_imp;
  int armed = gl[9] > c->min_progress && dt > c->min_step_time;
  g[0] = armed ? d[4] : 1.0;
  g[1] = s - c->seg_hi[c->seg_i];
  g[2] = c->seg_lo[c->seg_i] - s;
  g[3] = c->hip_on ? d[2] - c->hip_min : 1.0;
  g[4] = c->torso_top_on ? d[5] - c->torso_top_min : 1.0;
  g[5] = c->torso_on ? gl[13] - c->torso_max : -1.0;
  g[6] = c->torso_on ? -c->torso_max - gl[13] : -1.0;
  g[7] = c->knee_on ? c->knee_min - gl[14] : -1.0;
  g[8] = c->knee_on ? c->knee_min - gl[15] : -1.0;
  g[9] = c->knee_ground ? d[1] : 1.0;
  g[10] = c->knee_ground ? d[3] : 1.0;
  g[11] = c->step_timeout ? dt - c->max_step_time : -1.0;
  g[12] = c->phase_on ? s - c->phase_lo : 1.0;
  if (c->has_vlo) {
    memcpy(c->v_x, x, (size_t)nx * sizeof(double));
    if (call(&c->vlo)) return 1;
    g[13] = c->v_out[0];
  }
  return 0;
}

static double phase(ctx_t *c, double t, const double *x) { /* ClosedLoop._phase */
  if (c->is_time) return t - c->t_imp;
  long long o = c->qo;
  double c1 = c->l1 * sin(x[o]) + c->l2 * sin(x[o + 1]);
  double c2 = c->l1 * cos(x[o]) + c->l2 * cos(x[o + 1]);
  double alpha = atan2(c1, c2);
  return alpha < c->remap_merge ? alpha + c->remap_a * alpha + c->remap_b : alpha;
}

static void set_segment(ctx_t *c, long long i) { /* ClosedLoop._set_segment */
  if (i < 0) i = 0;
  if (i > c->n_segs - 1) i = c->n_segs - 1;
  c->seg_i = i;
  const double *src = c->seg_data + i * c->seg_stride;
  for (long long j = 0; j < c->n_slots; j++) {
    memcpy(c->P + c->slot_off[j], src, (size_t)c->slot_len[j] * sizeof(double));
    src += c->slot_len[j];
  }
}

/* Dense output of the last step: y_old + h Q p(x), p = (x, x^2, x^3, x^4). */
typedef struct {
  double t_old, h;
  const double *y_old, *Q; /* Q: the step kernel's (4, nx) buffer */
} dense_t;

static void dense_eval(const dense_t *d, long long nx, double t, double *out) {
  double x = (t - d->t_old) / d->h, x2 = x * x, x3 = x2 * x, x4 = x3 * x;
  const double *Q = d->Q;
  for (long long i = 0; i < nx; i++) {
    double q = Q[i] * x + Q[nx + i] * x2 + Q[2 * nx + i] * x3 + Q[3 * nx + i] * x4;
    out[i] = d->y_old[i] + d->h * q;
  }
}

/* The function whose zero is sought: guard gi (or the knot's locate function) on the dense
 * output at time s. */
typedef struct {
  ctx_t *c;
  const dense_t *d;
  long long gi;
  double *xbuf, *gbuf;
  int err;
} root_fn_t;

static double root_eval(root_fn_t *r, double s) {
  ctx_t *c = r->c;
  dense_eval(r->d, c->nx, s, r->xbuf);
  long long kd = c->knot_dir[r->gi];
  if (kd > 0) return phase(c, s, r->xbuf) - c->seg_hi[c->seg_i];
  if (kd < 0) return c->seg_lo[c->seg_i] - phase(c, s, r->xbuf);
  if (guards(c, s, r->xbuf, r->gbuf)) r->err = 1;
  return r->gbuf[r->gi];
}

/* SciPy's brentq (scipy/optimize/Zeros/brentq.c), maxiter 100. Returns 0, or 1 when f(a) and
 * f(b) have the same sign. */
static int brentq(root_fn_t *r, double xa, double xb, double xtol, double rtol, double *root) {
  double xpre = xa, xcur = xb, xblk = 0., fpre, fcur, fblk = 0., spre = 0., scur = 0., sbis;
  double delta, stry, dpre, dblk;
  fpre = root_eval(r, xpre);
  fcur = root_eval(r, xcur);
  if (fpre == 0) { *root = xpre; return 0; }
  if (fcur == 0) { *root = xcur; return 0; }
  if (signbit(fpre) == signbit(fcur)) return 1;
  for (int i = 0; i < 100; i++) {
    if (fpre != 0 && fcur != 0 && (signbit(fpre) != signbit(fcur))) {
      xblk = xpre;
      fblk = fpre;
      spre = scur = xcur - xpre;
    }
    if (fabs(fblk) < fabs(fcur)) {
      xpre = xcur; xcur = xblk; xblk = xpre;
      fpre = fcur; fcur = fblk; fblk = fpre;
    }
    delta = (xtol + rtol * fabs(xcur)) / 2;
    sbis = (xblk - xcur) / 2;
    if (fcur == 0 || fabs(sbis) < delta) { *root = xcur; return 0; }
    if (fabs(spre) > delta && fabs(fcur) < fabs(fpre)) {
      if (xpre == xblk) {
        stry = -fcur * (xcur - xpre) / (fcur - fpre); /* interpolate */
      } else { /* extrapolate */
        dpre = (fpre - fcur) / (xpre - xcur);
        dblk = (fblk - fcur) / (xblk - xcur);
        stry = -fcur * (fblk * dblk - fpre * dpre) / (dblk * dpre * (fblk - fpre));
      }
      double m = fabs(spre) < 3 * fabs(sbis) - delta ? fabs(spre) : 3 * fabs(sbis) - delta;
      if (2 * fabs(stry) < m) { spre = scur; scur = stry; }
      else { spre = sbis; scur = sbis; }
    } else {
      spre = sbis; scur = sbis;
    }
    xpre = xcur; fpre = fcur;
    if (fabs(scur) > delta) xcur += scur;
    else xcur += (sbis > 0 ? delta : -delta);
    fcur = root_eval(r, xcur);
  }
  *root = xcur;
  return 0;
}

static int rhs(ctx_t *c, double t, const double *x, double *out) {
  c->r_t[0] = t;
  memcpy(c->r_x, x, (size_t)c->nx * sizeof(double));
  if (call(&c->rhs)) return 1;
  memcpy(out, c->r_xdot, (size_t)c->nx * sizeof(double));
  return 0;
}

/* rk45c.select_initial_step. */
static int initial_step(ctx_t *c, double t0, const double *y0, const double *f0, double *h) {
  long long n = c->nx;
  double *sc = c->work, *tmp = c->work + n, *y1 = c->work + 2 * n, *f1 = c->work + 3 * n;
  double interval = fabs(c->t_bound - t0);
  if (interval == 0.0) { *h = 0.0; return 0; }
  for (long long i = 0; i < n; i++) sc[i] = c->atol + fabs(y0[i]) * c->rtol;
  for (long long i = 0; i < n; i++) tmp[i] = y0[i] / sc[i];
  double d0 = rms(tmp, n);
  for (long long i = 0; i < n; i++) tmp[i] = f0[i] / sc[i];
  double d1 = rms(tmp, n);
  double h0 = (d0 < 1e-5 || d1 < 1e-5) ? 1e-6 : 0.01 * d0 / d1;
  if (interval < h0) h0 = interval;
  for (long long i = 0; i < n; i++) y1[i] = y0[i] + h0 * f0[i];
  if (rhs(c, t0 + h0, y1, f1)) return 1;
  for (long long i = 0; i < n; i++) tmp[i] = (f1[i] - f0[i]) / sc[i];
  double d2 = rms(tmp, n) / h0;
  double h1;
  if (d1 <= 1e-15 && d2 <= 1e-15) h1 = 1e-6 > h0 * 1e-3 ? 1e-6 : h0 * 1e-3;
  else h1 = pow(0.01 / (d1 > d2 ? d1 : d2), 1.0 / 5.0);
  double r = 100 * h0;
  if (h1 < r) r = h1;
  if (interval < r) r = interval;
  if (c->max_step < r) r = c->max_step;
  *h = r;
  return 0;
}

static int active(ctx_t *c, long long i, double go, double gn) {
  int up = go <= 0 && gn >= 0, down = go >= 0 && gn <= 0;
  double d = c->direction[i];
  return (up && d > 0) || (down && d < 0) || ((up || down) && d == 0);
}

static void log_event(ctx_t *c, long long gi, double t, const double *x) {
  long long j = c->log_n++;
  c->log_gi[j] = gi;
  c->log_t[j] = t;
  c->log_seg[j] = c->seg_i;
  memcpy(c->log_x + j * c->nx, x, (size_t)c->nx * sizeof(double));
}

#define EPS 2.220446049250313e-16

/* Integrate until t_bound, a terminal event Python handles, a failure or a full log. */
int walker_segment(ctx_t *c) {
  long long nx = c->nx, ngd = c->n_guards;
  double y[32], f[32], yold[32], gold[NG], gnew[NG], xr[32], gtmp[NG];
  if (nx > 32 || ngd > NG) return RET_KERNEL;
  for (;;) { /* one integrator run per iteration (restarted after each knot) */
    if (c->log_n + NG + 2 > c->log_cap) return RET_FLUSH;
    double t = c->t, tb = c->t_bound;
    memcpy(y, c->x, (size_t)nx * sizeof(double));
    c->n_segments++;
    long long nfev = 1;
    if (rhs(c, t, y, f)) return RET_KERNEL;
    double h_abs;
    if (c->h_carry > 0) {
      h_abs = c->h_carry;
      if (c->max_step < h_abs) h_abs = c->max_step;
      if (tb - t < h_abs) h_abs = tb - t;
    } else if (c->first_step > 0) {
      h_abs = c->first_step < tb - t ? c->first_step : tb - t;
    } else {
      nfev++;
      if (initial_step(c, t, y, f, &h_abs)) return RET_KERNEL;
    }
    c->h_carry = 0.0;
    if (guards(c, t, y, gold)) return RET_KERNEL;
    double *err = c->s_err;
    for (;;) { /* accepted steps */
      double min_step = 10 * fabs(nextafter(t, INFINITY) - t), t_new, h;
      if (h_abs > c->max_step) h_abs = c->max_step;
      else if (h_abs < min_step) h_abs = min_step;
      int rejected = 0;
      for (;;) {
        if (h_abs < min_step) {
          c->nfev += nfev;
          c->t = t;
          memcpy(c->x, y, (size_t)nx * sizeof(double));
          return RET_FAILED;
        }
        t_new = t + h_abs;
        if (t_new - tb > 0) t_new = tb;
        h = t_new - t;
        h_abs = fabs(h);
        c->s_t[0] = t;
        c->s_h[0] = h;
        memcpy(c->s_x, y, (size_t)nx * sizeof(double));
        memcpy(c->s_f, f, (size_t)nx * sizeof(double));
        if (call(&c->step)) return RET_KERNEL;
        nfev += 6;
        double e = err[0];
        if (e < 1) {
          double factor = e == 0 ? 10.0 : 0.9 * pow(e, -0.2);
          if (factor > 10.0) factor = 10.0;
          if (rejected && factor > 1.0) factor = 1.0;
          h_abs *= factor;
          break;
        }
        double shrink = 0.9 * pow(e, -0.2);
        h_abs *= shrink > 0.2 ? shrink : 0.2;
        rejected = 1;
      }
      double t_old = t;
      memcpy(yold, y, (size_t)nx * sizeof(double));
      t = t_new;
      memcpy(y, c->s_ynew, (size_t)nx * sizeof(double));
      memcpy(f, c->s_K + 6 * nx, (size_t)nx * sizeof(double));
      int finished = t - tb >= 0;
      c->n_steps++;
      dense_t d = {t_old, h, yold, c->s_Q};
      if (guards(c, t, y, gnew)) return RET_KERNEL;
      long long hit = -1;
      double hit_t = 0.0;
      double pmin = gold[0] * gnew[0];
      for (long long i = 1; i < ngd; i++)
        if (gold[i] * gnew[i] < pmin) pmin = gold[i] * gnew[i];
      if (!(pmin > 0)) {
        double rt[NG];
        long long ri[NG], nr = 0;
        for (long long i = 0; i < ngd; i++) {
          if (!active(c, i, gold[i], gnew[i])) continue;
          root_fn_t rf = {c, &d, i, xr, gtmp, 0};
          double tr;
          if (brentq(&rf, t_old, t, 4 * EPS, 4 * EPS, &tr)) return RET_SIGN;
          if (rf.err) return RET_KERNEL;
          /* insert sorted by (time, priority, index) */
          long long j = nr++;
          while (j > 0 && (rt[j - 1] > tr ||
                           (rt[j - 1] == tr && (c->priority[ri[j - 1]] > c->priority[i] ||
                                                (c->priority[ri[j - 1]] == c->priority[i] &&
                                                 ri[j - 1] > i))))) {
            rt[j] = rt[j - 1];
            ri[j] = ri[j - 1];
            j--;
          }
          rt[j] = tr;
          ri[j] = i;
        }
        for (long long j = 0; j < nr; j++) {
          long long gi = ri[j];
          if (rt[j] < c->mode_entry + c->arm_after[gi]) continue;
          if (c->terminal[gi]) { hit = gi; hit_t = rt[j]; break; }
          dense_eval(&d, nx, rt[j], xr);
          log_event(c, gi, rt[j], xr);
        }
      }
      memcpy(gold, gnew, sizeof(gold));
      double t_stop = hit >= 0 ? hit_t : t;
      /* output samples in (t_old, t_stop] */
      if (c->k < c->ng && c->grid[c->k] <= t_stop) {
        long long k_end = c->k;
        while (k_end < c->ng && c->grid[k_end] <= t_stop) k_end++;
        for (long long j = c->k; j < k_end; j++) {
          dense_eval(&d, nx, c->grid[j], c->X + j * nx);
          c->M[j] = c->mi;
        }
        if (c->grid[k_end - 1] == t) memcpy(c->X + (k_end - 1) * nx, y, (size_t)nx * sizeof(double));
        c->k = k_end;
      }
      if (hit >= 0) {
        c->nfev += nfev;
        dense_eval(&d, nx, hit_t, c->x_hit);
        if (c->knot_dir[hit] == 0) {
          c->hit_t = hit_t;
          c->hit_gi = hit;
          return RET_HIT;
        }
        /* a reference knot: identity reset, next segment, restart with the last step */
        double h_last = t - t_old;
        c->h_carry = h_abs < h_last ? h_abs : h_last;
        set_segment(c, c->seg_i + c->knot_dir[hit]);
        log_event(c, hit, hit_t, c->x_hit);
        c->n_cont = hit_t - c->last_cont_t < c->min_dwell ? c->n_cont + 1 : 0;
        c->last_cont_t = hit_t;
        c->t = hit_t;
        memcpy(c->x, c->x_hit, (size_t)nx * sizeof(double));
        if (c->n_cont >= c->max_continuous) return RET_ZENO;
        c->n_transitions++;
        c->mode_entry = hit_t;
        break; /* restart */
      }
      if (finished) {
        c->nfev += nfev;
        c->t = tb;
        memcpy(c->x, y, (size_t)nx * sizeof(double));
        return RET_END;
      }
    }
  }
}

/* ClosedLoop.samples' per-sample loop: the aux function (inputs, phase, tracking error,
 * points, contact) at every output sample, with each sample's step (t_imp, remap, ground
 * height) and reference segment written into P as the Python loop does. */
typedef struct {
  kern_t aux;
  double *a_t, *a_x, *P; /* the aux kernel's bound inputs (P: a private copy) */
  double *o_u, *o_s, *o_e, *o_pts, *o_ur, *o_c; /* its bound outputs */
  long long n, nx, n_u, n_e;
  double *t, *X;
  long long *step, *seg;
  double *st_t, *st_remap, *st_yg; /* per step */
  long long lay_t, lay_m, g_at; /* g_at < 0: rigid ground */
  long long n_slots, seg_stride;
  double *seg_data;
  long long *slot_off, *slot_len;
  double *U, *S, *E, *PTS, *UR, *C; /* (n, n_u), (n), (n, n_e), (n, 12), (n, n_u), (n, 3) */
} samples_t;

int walker_samples(samples_t *s) {
  long long last_step = -1, last_seg = -1;
  for (long long i = 0; i < s->n; i++) {
    long long ki = s->step[i], j = s->seg[i];
    if (ki != last_step) {
      s->P[s->lay_t] = s->st_t[ki];
      memcpy(s->P + s->lay_m, s->st_remap + 3 * ki, 3 * sizeof(double));
      if (s->g_at >= 0) s->P[s->g_at] = s->st_yg[ki];
      last_step = ki;
    }
    if (j != last_seg) {
      const double *src = s->seg_data + j * s->seg_stride;
      for (long long m = 0; m < s->n_slots; m++) {
        memcpy(s->P + s->slot_off[m], src, (size_t)s->slot_len[m] * sizeof(double));
        src += s->slot_len[m];
      }
      last_seg = j;
    }
    s->a_t[0] = s->t[i];
    memcpy(s->a_x, s->X + i * s->nx, (size_t)s->nx * sizeof(double));
    if (call(&s->aux)) return 1;
    memcpy(s->U + i * s->n_u, s->o_u, (size_t)s->n_u * sizeof(double));
    memcpy(s->UR + i * s->n_u, s->o_ur, (size_t)s->n_u * sizeof(double));
    memcpy(s->E + i * s->n_e, s->o_e, (size_t)s->n_e * sizeof(double));
    memcpy(s->PTS + i * 12, s->o_pts, 12 * sizeof(double));
    memcpy(s->C + i * 3, s->o_c, 3 * sizeof(double));
    s->S[i] = s->o_s[0];
  }
  return 0;
}
