// The sample period of armtrack's sampled loop, in C++ on Pinocchio.
//
// One period k (h = 1/rate, t_k = k h), as in armtrack.simulation.loop:
//   measure    m_k = Q(θ(q_k) + n_k),  y_k = neutral ⊕ m_{max(k−d_s, 0)}   (encoder, delay d_s)
//   estimate   q̂̇_k = q̇_d,k + L_d (y_k ⊖ q̂_k)                          (eq. 15, linear observer)
//              or q̂̇_k = B (y_k ⊖ w_k)                                   (dirty derivative)
//   torque     z1 = y_k ⊖ q_d,k,  q̇_r = q̇_d,k − Λ1 z1,  s = q̂̇_k − q̇_r
//              u_k = M(y_k) q̈_d,k + C(y_k, q̂̇_k) q̇_r + G(y_k) − z1 − K1 s   (eq. 14)
//   actuate    w = u_{max(k−d_a, 0)},  r = clip(w, τ_{k−1} ± ρ h),  τ_k = clip(r, ±τ_max)
//   observer   q̂_{k+1} = q̂_k ⊕ h q̂̇_k   (Euler) or the exact-ZOH rule
//   plant      (q, q̇)_{k+1}: `substeps` RK4 steps of q̈ = ABA(q, q̇, τ_k − τ_f(q̇) + τ_ext), τ held,
//              τ_f(q̇) = b q̇ + f_c tanh(q̇ / v_s)  (viscous + smooth Coulomb friction);
//              ABA in Pinocchio's WORLD convention (about 13 % faster than LOCAL, the Python
//              default, for these arms; the same accelerations to round-off)
// Units: rad, rad/s, N·m, s. Shapes: configurations (nq), everything else (nv).
// Per step nothing is allocated: every vector lives in a Period, sized once per run.
#pragma once

#include <Eigen/Dense>
#include <memory>
#include <string>

#include "models.hpp"

namespace armtrack {

using Vec = Eigen::VectorXd;
using Mat = Eigen::MatrixXd;
using RowMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using ConstRowMap = Eigen::Map<const RowMat>;
using RowMap = Eigen::Map<RowMat>;

enum class Form { Matrix = 0, Rnea = 1 };
enum class ObserverKind { LinearEuler = 0, LinearExact = 1, DirtyDerivative = 2 };

// What every run of a loop shares: the forms of the parts and the plant/sensor/actuator parameters.
struct LoopSpec {
  Form form = Form::Matrix;
  ObserverKind observer = ObserverKind::LinearEuler;
  bool has_friction = false;
  Vec damping, coulomb;         // (nv) N·m·s/rad, N·m
  double friction_scale = 1.0;  // v_s, rad/s
  Vec disturbance;              // (nv) N·m constant τ_ext; empty = none
  bool has_sensor = false;
  Vec resolution;               // (nv) rad, 0 = exact joint
  int sensor_delay = 0;
  Vec effort_limit;             // (nv) N·m; empty = no saturation
  Vec rate_step;                // (nv) ρ h, N·m per sample; empty = no rate limit
  int actuator_delay = 0;
  double h = 1e-3;
  int substeps = 1;
  int every = 1;
  double velocity_bound = 1e3;  // rad/s: |q̇_j| above it (or non-finite) stops the run
};

// One run's inputs; row-major arrays owned by the caller.
struct RunIn {
  long n_steps = 0;
  const double *q_ref = nullptr, *v_ref = nullptr, *a_ref = nullptr;  // (n_steps+1, nq | nv)
  const double* noise = nullptr;  // (n_steps+1, nv) σ ⊙ standard normal, or nullptr
  const double *q0 = nullptr, *v0 = nullptr, *q_hat0 = nullptr, *theta0 = nullptr;  // nq, nv, nq, nv
  const double *Lambda1 = nullptr, *K1 = nullptr, *L = nullptr, *G_exact = nullptr;  // (nv, nv)
};

// One run's outputs: recorded rows (caller-owned, row-major (rows, nv)) and counters.
struct RunOut {
  double *q = nullptr, *v = nullptr, *q_hat = nullptr, *v_hat = nullptr, *tau = nullptr;
  long rows = 0;
  long diverged_step = -1;  // the k at whose end the state left the bounds
  long samples = 0, saturated_samples = 0, saturated_entries = 0, rate_limited_samples = 0;
  double sensor_max_error = 0.0;
  double *x_end = nullptr, *v_end = nullptr, *state_end = nullptr;  // nv, nv, nq: where it stopped
};

// Runs one sampled loop of in.n_steps periods.
void run_sampled(const Models& models, const LoopSpec& spec, const RunIn& in, RunOut& out);

// Runs many, on `threads` threads (each run on one thread; results independent of the count).
void run_batch(const Models& models, const LoopSpec& spec, const RunIn* in, RunOut* out, long n_runs, int threads);

// The continuous closed loop (eqs. 1, 14, 15) as the right-hand side of an ODE, for the same
// parts in continuous time: state y = (x, q̇, s) (3 nv), q = q0 ⊕ x, q̂ = q̂0 ⊕ s,
//   q̂̇ = q̇_d + L_d (q ⊖ q̂),  u = eq. (14) at (q, q̂̇),  τ = clip(u, ±τ_max),
//   ẏ = (q̇, ABA(q, q̇, τ − τ_f(q̇) + τ_ext), q̂̇)
// (q̂̇ is the tangent rate of s, as in the Python form; exact where q ⊕ δ = q + δ).
// The reference (θ_d, q̇_d, q̈_d) at t comes from the caller; θ_d are joint coordinates,
// q_d = neutral ⊕ θ_d. Only the linear observer has a continuous form here.
class ContinuousRhs {
 public:
  ContinuousRhs(const Models& models, const LoopSpec& spec, const double* Lambda1, const double* K1,
                const double* L, const Vec& q0, const Vec& q_hat0);
  ~ContinuousRhs();
  // ẏ (3 nv) at y (3 nv) and the reference θ_d (nv), q̇_d (nv), q̈_d (nv).
  void eval(const double* y, const double* th_d, const double* v_d, const double* a_d, double* ydot);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// The measurement half of the period for an outside clock (armtrack.online.Tracker): at
// sample k the observer first advances over the periods since the last sample (the last
// measurement held; eq. 15's Euler or exact rule, or the dirty derivative), then
//   q̂̇_k = q̇_d,k + L_d (q_k ⊖ q̂_k),  u_k = eq. (14) at (q_k, q̂̇_k).
// The reference (q_d as configurations (n, nq), q̇_d, q̈_d (n, nv), row-major) is the
// caller's, on the grid k h, and must outlive this object. No plant, sensor or actuator stage.
class OnlineStep {
 public:
  OnlineStep(const Models& models, const LoopSpec& spec, const double* Lambda1, const double* K1, const double* L,
             const double* G, long n, const double* q_ref, const double* v_ref, const double* a_ref);
  ~OnlineStep();
  // q̂(t0) (nq); forgets the previous samples.
  void start(const double* q_hat0);
  // u_k (nv) into tau, q̂̇_k (nv) into v_hat, the observer's q̂ (nq) into q_hat, for q_k (nq).
  void step(long k, const double* q, double* tau, double* v_hat, double* q_hat);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  Eigen::Index nq_;
};

// Whether q ⊕ δ = q + δ and q1 ⊖ q0 = q1 − q0 exactly on `model` (every joint a vector space:
// revolute with limits, prismatic, ...), so those calls may be plain sums (the same numbers).
bool is_vector_space(const pinocchio::Model& model);

// Seconds per step of the floor of a sampled step: 4 ABA (RK4) + 2 RNEA (eq. 14) on `plant`,
// over n steps at (q, v, tau).
double floor_seconds(const Models& models, const Vec& q, const Vec& v, const Vec& tau, long n);

}  // namespace armtrack
