// The sample period (internal to the extension): one object that runs the parts of forms.hpp
// over one run, one sample or one right-hand-side evaluation. Equations in loop.hpp and
// forms.hpp; the arithmetic follows the Python parts term by term (same operations in the same
// order), so both paths agree to round-off.
#pragma once

#include <Eigen/Dense>

#include "loop.hpp"

namespace armtrack::detail {

// A ring of the last d + 1 vectors: push x_k, read x_{max(k−d, 0)} (a delay line of d samples).
struct Delay {
  Mat buf;  // (nv, d + 1), column k mod (d + 1)
  int d = 0;
  void reset(Eigen::Index nv, int delay) {
    d = delay;
    buf.setZero(nv, d + 1);
  }
  // Stores x as sample k and returns sample max(k − d, 0).
  auto push(long k, const Vec& x) {
    buf.col(k % (d + 1)) = x;
    return buf.col(std::max(k - d, 0L) % (d + 1));
  }
};

// A gain matrix (nv, nv) and, when it is diagonal, its diagonal: G x is then the elementwise
// product, the same numbers as the dense product (the zero terms are exact).
struct Gain {
  Mat m;
  Vec d;
  bool diag = false;
  void set(const Mat& g) {
    m = g;
    d = m.diagonal();
    Mat off = m;
    off.diagonal().setZero();
    diag = off.size() == 0 || off.cwiseAbs().maxCoeff() == 0.0;
  }
  template <class X>
  void apply(const X& x, Vec& out) const {
    if (diag) {
      out = d.cwiseProduct(x);
    } else {
      out.noalias() = m * x;
    }
  }
};

// The compensating controllers' gains, state and work vectors (their arithmetic: compensation.cpp).
struct Compensation {
  Gain gain_i;                 // Λ_I (integral)
  Vec limits;                  // τ_max for the conditional integration, empty = integrate always
  Vec xi, rate;                // ξ (nv) and ξ̇ of the last sample
  bool frozen = false;         // a joint of the last sample stopped integrating
  bool friction = false;       // adaptive: b and f_c among the parameters
  double v_s = 1.0;            // adaptive: v_s of the Coulomb columns (rad/s)
  Vec nominal, rates, floor;   // adaptive: θ̂(0) (p), γ g² (p), the bodies' eigenvalue floors
  Vec theta, grad, tanh_r;     // θ̂ (p), Y_aᵀ s (p), tanh(q̇_r / v_s) (nv)
  Mat Y;                       // Y_a (nv, p)
  Eigen::Index bodies = 0;
  bool feedforward = false;    // friction feed-forward on q̇_d
  Vec damping, coulomb;        // its b, f_c (nv)
  Vec ff_v_s;                  // its v_s (nv), rad/s
};

// Pinocchio's algorithms are called with the argument types its library instantiates
// (Eigen::Ref<const VectorXd> for the dynamics, VectorXd for the configuration operations), so
// this unit links to them instead of instantiating them again (build time and memory).
using CRef = Eigen::Ref<const Vec>;

// The laws and observers of forms.hpp, as the period dispatches on them.
enum class Law {
  backstepping,
  slotine_li,
  computed_torque,
  pd_gravity,
  disturbance_observer,
  integral_backstepping,
  adaptive_backstepping
};
enum class Obs { linear, dirty_derivative, backward_difference, kalman, high_gain, true_velocity, model_based };

class Period {
 public:
  explicit Period(const Setup& setup);

  // The controller's and observer's laws and gains for what follows (one run, a tracker, ...).
  void configure(const ControllerForm& ctrl, const ObserverForm& obs);

  // One sampled run of in.n_steps periods (configure first).
  void run(const RunIn& in, RunOut& out);

  // The measurement half of one period for an outside clock (OnlineStep): the observer
  // advances from the last sample k_prev to k (the last measurement and torque held), then
  // q̂̇_k and u_k from q_k. Writes u_k, q̂̇_k and the observer's q̂ after the advance.
  void online_start(const Vec& q_hat0);
  void online_step(long k, const Eigen::Map<const Vec>& q, const ConstRowMap& q_ref, const ConstRowMap& v_ref,
                   const ConstRowMap& a_ref, double* tau, double* v_hat, double* q_hat);

  // The continuous right-hand side (ContinuousRhs) at y = (x, q̇, s), from q0 and q̂0.
  Eigen::Index tangent_size() const { return has_velocity_part() ? 2 * nv_ : nv_; }
  bool has_continuous_form() const {
    return obs_ != Obs::kalman && obs_ != Obs::backward_difference && !stateful();
  }
  // Whether the controller has a state of its own (the disturbance observer's σ, β_prev; the
  // integral ξ; the adapted θ̂).
  bool stateful() const { return law_ >= Law::disturbance_observer; }
  void continuous_rhs(const Vec& q0, const Vec& q_hat0, const double* y, const double* th_d, const double* v_d,
                      const double* a_d, double* ydot);
  // What continuous mode records at y (ContinuousRhs::record): q̂̇, τ and q̂ as θ0 + x − (q ⊖ q̂).
  void continuous_record(const Vec& q0, const Vec& q_hat0, const Vec& theta0, const double* y, const double* th_d,
                         const double* v_d, const double* a_d, double* v_hat, double* tau, double* q_hat);

 private:
  // The observer's rule and gains (configure's second half).
  void configure_observer(const ObserverForm& obs);
  bool has_velocity_part() const { return obs_ == Obs::kalman || obs_ == Obs::high_gain || obs_ == Obs::model_based; }
  // The loop at y = (x, q̇, s) and the reference at t: q, the observer state, q_d, q̂̇ and τ (clipped).
  void continuous_state(const Vec& q0, const Vec& q_hat0, const double* y, const double* th_d, const double* v_d,
                        const double* a_d);
  void start_state(const Eigen::Ref<const Vec>& q_hat0);
  const Vec& measure(const Vec& q, const double* noise, long k, RunOut& out);
  const Vec& estimate(const Vec& y, const CRef& v_d, const Vec& v_plant);
  const Vec& torque(const Vec& y, const Vec& q_d, const CRef& v_d, const CRef& a_d);
  // Eq. (14) into u_ (z1 computed).
  void backstepping_torque(const Vec& y, const CRef& v_d, const CRef& a_d);
  void model_torque(const Vec& y, const CRef& a_d);
  void other_torque(const Vec& y, const CRef& v_d, const CRef& a_d);
  // The disturbance observer's law (forms.hpp) into u_ and its residual into r_ (z1 computed).
  void dob_torque(const Vec& y, const Vec& q_d, const CRef& v_d, const CRef& a_d);
  // Its state's rule over one period with τ held.
  void dob_advance(const Vec& y, const Vec& tau);
  // The compensating controllers (compensation.cpp): their gains from a form, their state at
  // the start of a run and after it, their laws into u_ (z1 computed) and their rules over a
  // period; the friction feed-forward on q̇_d added to u_.
  void configure_compensation(const IntegralBacksteppingForm& f);
  void configure_compensation(const AdaptiveBacksteppingForm& f);
  void configure_feedforward(const FrictionFeedforwardForm* f);
  void start_compensation();
  void compensation_torque(const Vec& y, const CRef& v_d, const CRef& a_d);
  void compensation_advance(RunOut& out);
  void write_compensation(RunOut& out) const;
  void add_feedforward(const CRef& v_d);
  void adaptive_regressor(const Vec& y, const Vec& a_r);
  void project(Vec& theta);
  const Vec& actuate(long k, RunOut& out);
  // The observer's rule over one period: y and τ held, q_d and q_next the reference's q at
  // both ends (the exact rule's), e = y ⊖ q̂ from the last estimate().
  void advance(const Vec& y, const Vec& q_d, const Vec& q_next, const Vec& tau);
  void advance_second_order(const Vec& y, const Vec& tau);
  void joint_torque(const Vec& v, const Vec& tau);
  void rk4(const Vec& tau, double dt);
  bool inside() const;
  void record(const RunOut& out, long r, const Eigen::Map<const Vec>& theta0, const Vec& tau);

  const Setup& setup_;
  const pinocchio::Model &pm_, &cm_, &om_;
  const LoopSettings settings_;
  pinocchio::Data pdata_, cdata_, odata_;
  // the controller's model without gravity and its data: rnea gives M a + c(v, v) in one call
  // (the disturbance observer's residual)
  pinocchio::Model dob_model_;
  pinocchio::Data dob_data_;
  Eigen::Index nv_, nq_;
  Vec neutral_;
  bool flat_p_, flat_c_, flat_o_;
  // plant, sensor, actuator (from the setup)
  bool has_friction_ = false;
  Vec rate_step_;  // ρ h (nv), empty = no rate limit
  // controller
  Law law_ = Law::backstepping;
  TorqueForm form_ = TorqueForm::rnea;
  Gain g1_, g2_;  // Λ1, K1 | Λ, K_D | K_p, K_d
  Vec clip_;      // the controller's own limits (TorqueLimited), empty = none
  Vec dob_k_, dob_dead_;  // the disturbance observer's bandwidth (nv, 1/s) and dead band (nv, N·m)
  bool dob_compensate_ = false, dob_started_ = false, dob_has_dead_ = false;
  double dob_fade_ = 0.0;  // its fade-in time (s)
  long dob_n_ = 0;         // samples since the run's first
  // its state (q̂̇, τ, G of the last sample) and the stages r1 (r_), r2 of this sample; G(q_k), q_m
  Vec dob_v_prev_, dob_tau_prev_, dob_g_prev_, dob_g_, r_, r2_, dob_qm_, dob_qbar_;
  // γ (1/s) of the smoothed configuration q̄ (DisturbanceObserverController's SMOOTHING)
  static constexpr double kDobSmoothing = 5.0;
  Compensation comp_;  // integral and adaptive backstepping, friction feed-forward
  // observer
  Obs obs_ = Obs::linear;
  bool exact_ = false;
  Gain o1_, o2_;  // L_d, exact gain | B | L_p, L_v
  Vec k_q_, k_v_;
  double oh_ = 0.0, hg1_ = 0.0, hg2_ = 0.0;
  Eigen::Matrix2d phi_ = Eigen::Matrix2d::Zero();
  double c_u_;
  Delay sensor_line_, actuator_line_;
  Vec theta_, meas_, e_, v_hat_, z1_, v_r_, s_, u_, w_, tau_, last_, arg1_, arg2_, dx_, step_, total_;
  Vec a1_, a2_, a3_, a4_, v2_, v3_, v4_, tau_net_, zero_, tmp_, x_, v_, delta_, theta_rec_, sv_, sv_next_, acc_;
  Vec q_meas_, q_stage_, q_, state_, next_, q_d_, q_next_, th_, s_tan_, delayed_, y_prev_;
  long k_prev_ = -1;
};

}  // namespace armtrack::detail
