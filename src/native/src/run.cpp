// The period's plant (the joint torque, RK4 with τ held) and the three ways the period is
// driven: a sampled run (run), one sample at a time (online_start, online_step) and the
// continuous right-hand side (continuous_*). Members of Period (period.hpp).
#include <chrono>
#include <cmath>

#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/rnea.hpp>

#include "chart.hpp"
#include "period.hpp"

namespace armtrack::detail {

// What reaches the rigid body: τ − (b ⊙ q̇ + f_c ⊙ tanh(q̇ / v_s)) + τ_ext, into tau_net_.
void Period::joint_torque(const Vec& v, const Vec& tau) {
  const PinocchioPlantForm& p = *setup_.plant;
  if (has_friction_) {
    tau_net_ = tau - (p.damping.cwiseProduct(v) + p.friction.cwiseProduct((v / p.friction_velocity).array().tanh().matrix()));
  } else {
    tau_net_ = tau;
  }
  if (p.disturbance) tau_net_ += *p.disturbance;
}

// One classical RK4 step of the plant with τ held, in the tangent chart at q; x += dx.
void Period::rk4(const Vec& tau, double dt) {
  const double hdt = 0.5 * dt, dt6 = dt / 6.0;
  joint_torque(v_, tau);
  a1_ = pinocchio::aba(pm_, pdata_, CRef(q_), CRef(v_), CRef(tau_net_), kWorld);
  v2_ = v_ + hdt * a1_;
  step_ = hdt * v_;
  integ(pm_, flat_p_, q_, step_, q_stage_);
  joint_torque(v2_, tau);
  a2_ = pinocchio::aba(pm_, pdata_, CRef(q_stage_), CRef(v2_), CRef(tau_net_), kWorld);
  v3_ = v_ + hdt * a2_;
  step_ = hdt * v2_;
  integ(pm_, flat_p_, q_, step_, q_stage_);
  joint_torque(v3_, tau);
  a3_ = pinocchio::aba(pm_, pdata_, CRef(q_stage_), CRef(v3_), CRef(tau_net_), kWorld);
  v4_ = v_ + dt * a3_;
  step_ = dt * v3_;
  integ(pm_, flat_p_, q_, step_, q_stage_);
  joint_torque(v4_, tau);
  a4_ = pinocchio::aba(pm_, pdata_, CRef(q_stage_), CRef(v4_), CRef(tau_net_), kWorld);
  dx_ = dt6 * ((v_ + v4_) + 2.0 * (v2_ + v3_));
  integ(pm_, flat_p_, q_, dx_, q_stage_);
  q_ = q_stage_;
  v_ = v_ + dt6 * ((a1_ + a4_) + 2.0 * (a2_ + a3_));
  x_ += dx_;
}

bool Period::inside() const {
  const double bound = settings_.velocity_bound, xb = 1e3 * std::max(1.0, bound);
  for (Eigen::Index j = 0; j < nv_; ++j)
    if (!(std::abs(v_[j]) <= bound) || !(std::abs(x_[j]) <= xb)) return false;
  return state_.allFinite() && sv_.allFinite();
}

void Period::record(const RunOut& out, long r, const Eigen::Map<const Vec>& theta0, const Vec& tau) {
  theta_rec_ = theta0 + x_;
  RowMap(out.q, r + 1, nv_).row(r) = theta_rec_.transpose();
  RowMap(out.v, r + 1, nv_).row(r) = v_.transpose();
  RowMap(out.v_hat, r + 1, nv_).row(r) = v_hat_.transpose();
  RowMap(out.tau, r + 1, nv_).row(r) = tau.transpose();
  diff(om_, flat_o_, state_, q_, delta_);  // q̂ in unwrapped coordinates: θ − (q ⊖ q̂)
  RowMap(out.q_hat, r + 1, nv_).row(r) = (theta_rec_ - delta_).transpose();
}

void Period::run(const RunIn& in, RunOut& out) {
  const long n_steps = in.n_steps;
  sensor_line_.reset(nv_, setup_.sensor ? setup_.sensor->delay : 0);
  actuator_line_.reset(nv_, setup_.actuator ? setup_.actuator->delay : 0);
  q_ = Eigen::Map<const Vec>(in.q0, nq_);
  v_ = Eigen::Map<const Vec>(in.v0, nv_);
  start_state(Eigen::Map<const Vec>(in.q_hat0, nq_));
  const Eigen::Map<const Vec> theta0(in.theta0, nv_);
  x_.setZero();
  last_.setZero();
  dob_started_ = false;
  dob_n_ = 0;
  start_compensation();
  out.rows = 0;
  out.controller_steps = out.controller_events = 0;
  out.diverged_step = -1;
  const double dt = settings_.h / settings_.substeps;
  const ConstRowMap q_ref(in.q_ref, n_steps + 1, nq_), v_ref(in.v_ref, n_steps + 1, nv_),
      a_ref(in.a_ref, n_steps + 1, nv_);
  for (long k = 0; k <= n_steps; ++k) {
    const Vec& y = measure(q_, in.noise, k, out);
    q_d_ = q_ref.row(k).transpose();
    auto v_d = v_ref.row(k).transpose();
    estimate(y, v_d, v_);
    torque(y, q_d_, v_d, a_ref.row(k).transpose());
    if (out.residual != nullptr) RowMap(out.residual, n_steps + 1, nv_).row(k) = r_.transpose();
    const Vec& tau = actuate(k, out);
    if (k % settings_.every == 0) record(out, out.rows++, theta0, tau);
    if (k == n_steps) break;
    if (exact_) q_next_ = q_ref.row(k + 1).transpose();
    advance(y, q_d_, q_next_, tau);
    if (law_ == Law::disturbance_observer) dob_advance(y, tau);
    compensation_advance(out);
    for (int i = 0; i < settings_.substeps; ++i) rk4(tau, dt);
    if (!inside()) {
      out.diverged_step = k;
      break;
    }
  }
  Eigen::Map<Vec>(out.x_end, nv_) = x_;
  Eigen::Map<Vec>(out.v_end, nv_) = v_;
  Eigen::Map<Vec>(out.state_end, nq_) = state_;
  Eigen::Map<Vec>(out.state_end + nq_, nv_) = sv_;
  write_compensation(out);
}

void Period::online_start(const Vec& q_hat0) {
  start_state(q_hat0);
  k_prev_ = -1;
}

void Period::online_step(long k, const Eigen::Map<const Vec>& q, const ConstRowMap& q_ref, const ConstRowMap& v_ref,
                         const ConstRowMap& a_ref, double* tau, double* v_hat, double* q_hat) {
  for (long j = k_prev_; k_prev_ >= 0 && j < k; ++j) {  // the periods since the last sample
    q_d_ = q_ref.row(j).transpose();
    if (j > k_prev_) estimate(y_prev_, v_ref.row(j).transpose(), zero_);  // a missed sample: y held
    if (exact_) q_next_ = q_ref.row(j + 1).transpose();
    advance(y_prev_, q_d_, q_next_, u_);  // the last torque held
  }
  y_prev_ = q;
  q_d_ = q_ref.row(k).transpose();
  estimate(y_prev_, v_ref.row(k).transpose(), zero_);
  torque(y_prev_, q_d_, v_ref.row(k).transpose(), a_ref.row(k).transpose());
  k_prev_ = k;
  Eigen::Map<Vec>(tau, nv_) = u_;
  Eigen::Map<Vec>(v_hat, nv_) = v_hat_;
  Eigen::Map<Vec>(q_hat, nq_) = state_;
}

void Period::continuous_state(const Vec& q0, const Vec& q_hat0, const double* y, const double* th_d, const double* v_d,
                              const double* a_d) {
  const Eigen::Map<const Vec> vd(v_d, nv_), ad(a_d, nv_);
  x_ = Eigen::Map<const Vec>(y, nv_);
  v_ = Eigen::Map<const Vec>(y + nv_, nv_);
  s_tan_ = Eigen::Map<const Vec>(y + 2 * nv_, nv_);
  th_ = Eigen::Map<const Vec>(th_d, nv_);
  integ(pm_, flat_p_, q0, x_, q_);
  integ(om_, flat_o_, q_hat0, s_tan_, state_);
  if (has_velocity_part()) {  // the velocity part: its start (zero) + s
    sv_.setZero();
    sv_ += Eigen::Map<const Vec>(y + 3 * nv_, nv_);
  }
  integ(cm_, flat_c_, neutral_, th_, q_d_);
  estimate(q_, vd, v_);
  torque(q_, q_d_, vd, ad);
  if (setup_.actuator && setup_.actuator->limits) clip(u_, *setup_.actuator->limits);
}

void Period::continuous_record(const Vec& q0, const Vec& q_hat0, const Vec& theta0, const double* y,
                               const double* th_d, const double* v_d, const double* a_d, double* v_hat, double* tau,
                               double* q_hat) {
  continuous_state(q0, q_hat0, y, th_d, v_d, a_d);
  Eigen::Map<Vec>(v_hat, nv_) = v_hat_;
  Eigen::Map<Vec>(tau, nv_) = u_;
  diff(om_, flat_o_, state_, q_, delta_);  // q̂ in unwrapped coordinates: θ − (q ⊖ q̂)
  theta_rec_ = theta0 + x_;
  Eigen::Map<Vec>(q_hat, nv_) = theta_rec_ - delta_;
}

void Period::continuous_rhs(const Vec& q0, const Vec& q_hat0, const double* y, const double* th_d, const double* v_d,
                            const double* a_d, double* ydot) {
  continuous_state(q0, q_hat0, y, th_d, v_d, a_d);
  joint_torque(v_, u_);
  Eigen::Map<Vec> out(ydot, 2 * nv_ + tangent_size());
  out.head(nv_) = v_;
  out.segment(nv_, nv_) = pinocchio::aba(pm_, pdata_, CRef(q_), CRef(v_), CRef(tau_net_), kWorld);
  out.segment(2 * nv_, nv_) = v_hat_;  // d/dt of the position part: q̂̇ (and x̂₂ + (α₁/ε) e, high-gain)
  if (obs_ == Obs::high_gain) {
    diff(om_, flat_o_, state_, q_, e_);
    out.segment(2 * nv_, nv_) = sv_ + hg1_ * e_;
    out.tail(nv_) = hg2_ * e_;
  } else if (obs_ == Obs::model_based) {  // ABA(q, v̂, τ) + L_v e
    acc_ = pinocchio::aba(om_, odata_, CRef(q_), CRef(sv_), CRef(u_), kWorld);
    o2_.apply(e_, tmp_);
    out.tail(nv_) = acc_ + tmp_;
  }
}

}  // namespace armtrack::detail

namespace armtrack {

bool is_vector_space(const pinocchio::Model& model) {
  if (model.nq != model.nv) return false;
  Vec q0(model.nq), q1(model.nq), v(model.nv), out(model.nq), d(model.nv);
  for (int trial = 0; trial < 3; ++trial) {  // fixed, non-round numbers: exact equality or not
    for (Eigen::Index i = 0; i < model.nq; ++i) {
      q0[i] = std::sin(1.7 * (i + 1) + trial) * 2.3;
      q1[i] = std::cos(0.9 * (i + 1) - trial) * 1.9;
      v[i] = std::sin(0.37 * (i + 1) * (trial + 2)) * 3.1;
    }
    pinocchio::integrate(model, q0, v, out);
    if (!(out.array() == (q0 + v).array()).all()) return false;
    pinocchio::difference(model, q0, q1, d);
    if (!(d.array() == (q1 - q0).array()).all()) return false;
  }
  return true;
}

double floor_seconds(const pinocchio::Model& pm, const Vec& q, const Vec& v, const Vec& tau, long n) {
  using detail::CRef;
  pinocchio::Data data(pm);
  Vec acc = Vec::Zero(pm.nv), vv = v;
  const auto t0 = std::chrono::steady_clock::now();
  for (long i = 0; i < n; ++i) {
    for (int j = 0; j < 4; ++j) acc += pinocchio::aba(pm, data, CRef(q), CRef(vv), CRef(tau), detail::kWorld);
    for (int j = 0; j < 2; ++j) acc += pinocchio::rnea(pm, data, CRef(q), CRef(vv), CRef(tau));
    vv[0] = v[0] + 1e-300 * acc[0];  // keeps the calls from being hoisted out of the loop
  }
  const auto t1 = std::chrono::steady_clock::now();
  return std::chrono::duration<double>(t1 - t0).count() / static_cast<double>(n) + 0.0 * acc[0];
}

}  // namespace armtrack
