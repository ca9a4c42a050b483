/* Closed-loop rollouts of a MuJoCo model for iLQR's forward pass: sim_bridge/compiled_rollout.py
 * compiles this file at first use against the installed mujoco wheel's headers and library and
 * calls it through ctypes. Why compiled C, and the contract (same states as the Python loop of
 * MujocoModel, step by step), are in that module's docstring.
 *
 * One rollout a of qr_rollout, for t = 0 .. T-1 (row-major arrays, a = 0 .. nalpha-1):
 *   u_t     = clip(Ubar_t + alpha_a k_t + K_t (x_t - Xbar_t), umin, umax)   (closed != 0)
 *   u_t     = Ubar_t                                                        (closed == 0: open loop)
 *   x_{t+1} = from_mj(mj_step(to_mj(x_t), u_t)), with MuJoCo's state carried from step to step,
 * starting from mj_resetData and the given qpos0, qvel0 (the state map's image of x_0 = Xbar_0).
 * Every rollout starts from that same reset state, so a rollout depends on its inputs only: not on
 * which mjData runs it, on the thread, or on what ran before.
 *
 * State maps (our x <-> MuJoCo's qpos, qvel), sim_bridge/state_maps.py and sim_bridge/chart.py:
 *   QR_PERM  (cart-pole): x[i] = (qpos ++ qvel)[perm[i]]
 *   QR_QUAD  (quadrotor): x = [p, v, rpy, w], rpy from the free joint's quaternion nearest x_t's rpy
 *                          (a port of quat_to_rpy_scalar, quattro_ros/systems/rotations.py)
 *   QR_CHART (task robots): x = [mj_differentiatePos(origin -> qpos), qvel]
 * Build with -ffp-contract=off and no -ffast-math: the arithmetic must be the Python loop's, one
 * IEEE operation at a time, in the same order.
 */
#include <math.h>
#include <pthread.h>
#include <string.h>

#include <mujoco/mujoco.h>

#define QR_ABI 2
#define QR_PERM 0
#define QR_QUAD 1
#define QR_CHART 2
#define QR_MAX_THREADS 64

/* rotations.py: math.pi, TWO_PI = 2.0 * math.pi, GIMBAL_EPS */
static const double QR_PI = 3.141592653589793;
static const double QR_TWO_PI = 6.283185307179586;
static const double QR_GIMBAL_EPS = 1e-8;

int qr_abi(void) { return QR_ABI; }
int qr_header_version(void) { return mjVERSION_HEADER; }
int qr_library_version(void) { return mj_version(); }

/* Python's float a % b (CPython's float_divmod, which numba copies): the sign of b. */
static double py_mod(double a, double b) {
  double mod = fmod(a, b);
  if (mod != 0.0) {
    if ((b < 0.0) != (mod < 0.0)) mod += b;
  } else {
    mod = copysign(0.0, b);
  }
  return mod;
}

/* rotations._nearest: ref + (a - ref + math.pi) % TWO_PI - math.pi, evaluated left to right. */
static double nearest(double a, double ref) {
  double r = ref + py_mod(a - ref + QR_PI, QR_TWO_PI);
  return r - QR_PI;
}

/* rotations.quat_to_rpy_scalar with use_ref = True. */
static void quat_to_rpy_ref(double w, double x, double y, double z, const double* ref, double* rpy) {
  double nrm = sqrt(w * w + x * x + y * y + z * z);
  w = w / nrm;
  x = x / nrm;
  y = y / nrm;
  z = z / nrm;
  double r21 = 2.0 * (w * x + y * z);
  double r22 = 1.0 - 2.0 * (x * x + y * y);
  double roll = atan2(r21, r22);
  double pitch = atan2(2.0 * (w * y - x * z), hypot(r21, r22));
  double yaw = atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z));
  if (hypot(r21, r22) < QR_GIMBAL_EPS) {
    yaw = ref[2];
    double r01 = 2.0 * (x * y - w * z), r11 = 1.0 - 2.0 * (x * x + z * z);
    roll = pitch > 0.0 ? atan2(r01, r11) + yaw : atan2(-r01, r11) - yaw;
  }
  double a0 = nearest(roll, ref[0]), a1 = nearest(pitch, ref[1]), a2 = nearest(yaw, ref[2]);
  double b0 = nearest(roll + QR_PI, ref[0]), b1 = nearest(QR_PI - pitch, ref[1]),
         b2 = nearest(yaw + QR_PI, ref[2]);
  double e0 = a0 - ref[0], e1 = a1 - ref[1], e2 = a2 - ref[2];
  double f0 = b0 - ref[0], f1 = b1 - ref[1], f2 = b2 - ref[2];
  double da = e0 * e0 + e1 * e1 + e2 * e2;
  double db = f0 * f0 + f1 * f1 + f2 * f2;
  if (db < da) {
    rpy[0] = b0; rpy[1] = b1; rpy[2] = b2;
  } else {
    rpy[0] = a0; rpy[1] = a1; rpy[2] = a2;
  }
}

typedef struct {
  const mjModel* m;
  int kind, n, nu, T, closed, nalpha;
  const int* perm;          /* QR_PERM */
  const double* origin;     /* QR_CHART */
  const double *qpos0, *qvel0;
  const double *Xbar, *Ubar, *k, *K, *umin, *umax, *alphas;
  double *X, *U;
} qr_job;

static void from_mj(const qr_job* j, const mjData* d, const double* ref, double* out) {
  const mjModel* m = j->m;
  int nq = m->nq, nv = m->nv;
  if (j->kind == QR_PERM) {
    for (int i = 0; i < j->n; i++) {
      int p = j->perm[i];
      out[i] = p < nq ? d->qpos[p] : d->qvel[p - nq];
    }
  } else if (j->kind == QR_QUAD) {
    const double* q = d->qpos;
    for (int i = 0; i < 3; i++) {
      out[i] = q[i];
      out[3 + i] = d->qvel[i];
      out[9 + i] = d->qvel[3 + i];
    }
    quat_to_rpy_ref(q[3], q[4], q[5], q[6], ref + 6, out + 6);
  } else {
    mj_differentiatePos(m, out, 1.0, j->origin, d->qpos);
    memcpy(out + nv, d->qvel, sizeof(double) * nv);
  }
}

static void rollout_one(const qr_job* j, mjData* d, int a) {
  const mjModel* m = j->m;
  const int n = j->n, nu = j->nu, T = j->T;
  const double alpha = j->closed ? j->alphas[a] : 0.0;
  double* X = j->X + (size_t)a * (T + 1) * n;
  double* U = j->U + (size_t)a * T * nu;
  mj_resetData(m, d);
  memcpy(d->qpos, j->qpos0, sizeof(double) * m->nq);
  memcpy(d->qvel, j->qvel0, sizeof(double) * m->nv);
  memcpy(X, j->Xbar, sizeof(double) * n);
  for (int t = 0; t < T; t++) {
    const double* x = X + (size_t)t * n;
    double* u = U + (size_t)t * nu;
    if (j->closed) {
      const double* xb = j->Xbar + (size_t)t * n;
      const double* Kt = j->K + (size_t)t * nu * n;
      for (int i = 0; i < nu; i++) {
        /* integrators.feedback_control: min(max(v, umin), umax) with Python's comparisons */
        double v = j->Ubar[(size_t)t * nu + i] + alpha * j->k[(size_t)t * nu + i];
        for (int c = 0; c < n; c++) v += Kt[(size_t)i * n + c] * (x[c] - xb[c]);
        if (j->umin[i] > v) v = j->umin[i];
        if (j->umax[i] < v) v = j->umax[i];
        u[i] = v;
      }
    } else {
      memcpy(u, j->Ubar + (size_t)t * nu, sizeof(double) * nu);
    }
    memcpy(d->ctrl, u, sizeof(double) * nu);
    mj_step(m, d);
    from_mj(j, d, x, X + (size_t)(t + 1) * n);
  }
}

typedef struct {
  const qr_job* job;
  mjData* d;
  int first, stride;
} qr_worker;

static void* worker(void* arg) {
  qr_worker* w = (qr_worker*)arg;
  for (int a = w->first; a < w->job->nalpha; a += w->stride) rollout_one(w->job, w->d, a);
  return NULL;
}

/* The arguments of qr_rollout, in one struct that the caller keeps (its pointers to buffers it
 * reuses), so that a call passes one pointer. Mirrored by compiled_rollout._Args: keep in step. */
typedef struct {
  const mjModel* m;
  mjData** datas;           /* one per thread */
  int nthread, kind, n, nu, T, nalpha, closed;
  const int* perm;
  const double *origin, *qpos0, *qvel0, *Xbar, *Ubar, *k, *K, *umin, *umax, *alphas;
  double *X, *U;            /* [nalpha, T+1, n], [nalpha, T, nu] */
} qr_args;

/* nalpha rollouts; with nthread > 1 rollout a runs on thread a % nthread with datas[a % nthread].
 * Returns 0, or -1 when a thread could not be started (its rollouts then ran on the caller's). */
int qr_rollout(const qr_args* args) {
  qr_job j = {args->m, args->kind, args->n, args->nu, args->T, args->closed, args->nalpha, args->perm,
              args->origin, args->qpos0, args->qvel0, args->Xbar, args->Ubar, args->k, args->K,
              args->umin, args->umax, args->alphas, args->X, args->U};
  mjData** datas = args->datas;
  int nthread = args->nthread, nalpha = args->nalpha;
  if (nthread > nalpha) nthread = nalpha;
  if (nthread > QR_MAX_THREADS) nthread = QR_MAX_THREADS;
  if (nthread <= 1) {
    for (int a = 0; a < nalpha; a++) rollout_one(&j, datas[0], a);
    return 0;
  }
  pthread_t th[QR_MAX_THREADS];
  qr_worker w[QR_MAX_THREADS];
  int started = 0, rc = 0;
  for (int i = 1; i < nthread; i++) {
    w[i] = (qr_worker){&j, datas[i], i, nthread};
    if (pthread_create(&th[i], NULL, worker, &w[i]) != 0) {
      rc = -1;
      break;
    }
    started = i;
  }
  /* the caller's thread takes rollouts 0, nthread, ...; and those of workers that did not start */
  w[0] = (qr_worker){&j, datas[0], 0, nthread};
  worker(&w[0]);
  for (int i = started + 1; i < nthread; i++) {
    w[i] = (qr_worker){&j, datas[0], i, nthread};
    worker(&w[i]);
  }
  for (int i = 1; i <= started; i++) pthread_join(th[i], NULL);
  return rc;
}
