// The sample period of armtrack's sampled loop, in C++ on Pinocchio, for the parts of forms.hpp.
//
// One period k (h = 1/rate, t_k = k h), as in armtrack.simulation.loop:
//   measure    m_k = Q(θ(q_k) + n_k),  y_k = neutral ⊕ m_{max(k−d_s, 0)}   (encoder, delay d_s)
//   estimate   q̂̇_k from y_k and the observer state (forms.hpp: eq. 15, dirty derivative,
//              backward difference, Kalman, high-gain, true velocity, model-based)
//   torque     u_k from y_k, q̂̇_k and the reference (eq. 14, Slotine–Li, computed torque,
//              PD + gravity, eq. 14 minus a disturbance observer's residual, integral and
//              adaptive backstepping; optionally plus a friction feed-forward on q̇_d or
//              clipped at the controller's own limits)
//   actuate    w = u_{max(k−d_a, 0)},  r = clip(w, τ_{k−1} ± ρ h),  τ_k = clip(r, ±τ_max)
//   observer   its discrete rule over [t_k, t_k+1) (the measurement and τ_k held), then a
//              stateful controller's (the disturbance observer's σ, the integral ξ, the
//              adapted parameters θ̂)
//   plant      (q, q̇)_{k+1}: `substeps` RK4 steps of q̈ = ABA(q, q̇, τ_k − τ_f(q̇) + τ_ext), τ held,
//              τ_f(q̇) = b q̇ + f_c tanh(q̇ / v_s)  (viscous + smooth Coulomb friction);
//              ABA in Pinocchio's WORLD convention (about 13 % faster than LOCAL, the Python
//              default, for these arms; the same accelerations to round-off)
// Units: rad, rad/s, N·m, s. Shapes: configurations (nq), everything else (nv).
// Per step nothing is allocated: every vector lives in a Period, sized once.
#pragma once

#include <Eigen/Dense>
#include <memory>
#include <optional>
#include <string>

#include "forms.hpp"

namespace armtrack {

using RowMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using ConstRowMap = Eigen::Map<const RowMat>;
using RowMap = Eigen::Map<RowMat>;

// What every run of a loop shares: the models, the loop settings and the plant, sensor and
// actuator forms (the controller and observer may differ per run, on these models).
struct Setup {
  std::shared_ptr<const pinocchio::Model> plant_model, ctrl_model, obs_model;
  LoopSettings settings;
  std::optional<PinocchioPlantForm> plant;  // none for the online step
  std::optional<EncoderForm> sensor;
  std::optional<ActuatorForm> actuator;
};

// The model a controller or observer form runs on.
const Model& model_of(const ControllerForm& form);
const Model& model_of(const ObserverForm& form);

// Throws std::invalid_argument when a form's sizes do not fit `nv` (what it received and expected)
// or, for a sampled loop, a sampled rule lacks its matrix (exact_gain, transition).
void check_forms(const Setup& setup, const ControllerForm& ctrl, const ObserverForm& obs, bool sampled);

// One run's inputs; row-major arrays owned by the caller.
struct RunIn {
  long n_steps = 0;
  const double *q_ref = nullptr, *v_ref = nullptr, *a_ref = nullptr;  // (n_steps+1, nq | nv)
  const double* noise = nullptr;  // (n_steps+1, nv) σ ⊙ standard normal, or nullptr
  const double *q0 = nullptr, *v0 = nullptr, *q_hat0 = nullptr, *theta0 = nullptr;  // nq, nv, nq, nv
  const ControllerForm* controller = nullptr;
  const ObserverForm* observer = nullptr;
};

// One run's outputs: recorded rows (caller-owned, row-major (rows, nv)) and counters.
struct RunOut {
  double *q = nullptr, *v = nullptr, *q_hat = nullptr, *v_hat = nullptr, *tau = nullptr;
  long rows = 0;
  long diverged_step = -1;  // the k at whose end the state left the bounds
  long samples = 0, saturated_samples = 0, saturated_entries = 0, rate_limited_samples = 0;
  double sensor_max_error = 0.0;
  // where it stopped: x (nv), q̇ (nv), the observer state (nq + nv: position, velocity part)
  double *x_end = nullptr, *v_end = nullptr, *state_end = nullptr;
  // a stateful controller's series at every sample k = 0 … n_steps ((n_steps+1, nv)): the
  // disturbance observer's residual r_k (N·m); nullptr = not recorded
  double* residual = nullptr;
  // a compensating controller's state after its last period (controller_state_size numbers: the
  // integral ξ, the adapted θ̂), nullptr = not returned; the periods it advanced, and of those the
  // periods in which the integral held a joint (conditional integration)
  double* controller_state = nullptr;
  long controller_steps = 0, controller_events = 0;
};

// The size of the state a run returns in RunOut::controller_state for this form (0: none).
Eigen::Index controller_state_size(const ControllerForm& form);

// Runs many sampled loops on `threads` threads (each run on one thread; results independent of the count).
void run_batch(const Setup& setup, const RunIn* in, RunOut* out, long n_runs, int threads);

// The continuous closed loop as the right-hand side of an ODE, for the same parts in
// continuous time: state y = (x, q̇, s), q = q0 ⊕ x, the observer state = its start ⊕ s,
//   q̂̇ from the observer at (q, state),  u = the controller at (q, q̂̇),  τ = clip(u, ±τ_max),
//   ẏ = (q̇, ABA(q, q̇, τ − τ_f(q̇) + τ_ext), the observer's derivative)
// (the tangent rate of s, as in the Python form; exact where q ⊕ δ = q + δ). Observers with a
// continuous form: linear, dirty derivative, high-gain, true velocity, model-based (s of size
// nv, or 2 nv for the last two with a velocity part). The reference (θ_d, q̇_d, q̈_d) at t comes
// from the caller; θ_d are joint coordinates, q_d = neutral ⊕ θ_d. τ_max: the actuator's limits.
class ContinuousRhs {
 public:
  ContinuousRhs(const Setup& setup, const ControllerForm& ctrl, const ObserverForm& obs, const Vec& q0,
                const Vec& q_hat0);
  ~ContinuousRhs();
  // The size of s: nv, or 2 nv for an observer with a velocity part.
  Eigen::Index tangent_size() const;
  // ẏ (2 nv + tangent_size) at y and the reference θ_d (nv), q̇_d (nv), q̈_d (nv).
  void eval(const double* y, const double* th_d, const double* v_d, const double* a_d, double* ydot);
  // What continuous mode records at y: q̂̇ (nv), τ (nv) and q̂ (nv) as θ0 + x − (q ⊖ q̂).
  void record(const double* y, const double* th_d, const double* v_d, const double* a_d, const Vec& theta0,
              double* v_hat, double* tau, double* q_hat);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// The measurement half of the period for an outside clock (armtrack.online.Tracker): at
// sample k the observer first advances over the periods since the last sample (the last
// measurement and torque held), then q̂̇_k and u_k from q_k. The reference (q_d as
// configurations (n, nq), q̇_d, q̈_d (n, nv), row-major) is the caller's, on the grid k h, and
// must outlive this object. No plant, sensor or actuator stage; no true-velocity observer.
class OnlineStep {
 public:
  OnlineStep(const Setup& setup, const ControllerForm& ctrl, const ObserverForm& obs, long n, const double* q_ref,
             const double* v_ref, const double* a_ref);
  ~OnlineStep();
  // q̂(t0) (nq); the velocity part at zero; forgets the previous samples.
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

// Seconds per step of the floor of a sampled step: 4 ABA (RK4) + 2 RNEA (eq. 14) on `model`,
// over n steps at (q, v, tau).
double floor_seconds(const pinocchio::Model& model, const Vec& q, const Vec& v, const Vec& tau, long n);

}  // namespace armtrack
