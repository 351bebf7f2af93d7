// The sample period: the parts of forms.hpp, term by term as the Python parts compute them.
#include "period.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <type_traits>

#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/algorithm/rnea.hpp>

namespace armtrack::detail {

constexpr auto kWorld = pinocchio::Convention::WORLD;

namespace {

template <class... Ts>
struct overloaded : Ts... {
  using Ts::operator()...;
};
template <class... Ts>
overloaded(Ts...) -> overloaded<Ts...>;

// q1 ⊖ q0 and q ⊕ v on `m`, as plain sums where the model is a vector space (`flat`).
inline void diff(const pinocchio::Model& m, bool flat, const Vec& q0, const Vec& q1, Vec& out) {
  if (flat) {
    out = q1 - q0;
  } else {
    pinocchio::difference(m, q0, q1, out);
  }
}
inline void integ(const pinocchio::Model& m, bool flat, const Vec& q, const Vec& v, Vec& out) {
  if (flat) {
    out = q + v;
  } else {
    pinocchio::integrate(m, q, v, out);
  }
}

// x ← clip(x, ±limit) elementwise (np.clip); returns the number of entries changed.
long clip(Vec& x, const Vec& limit) {
  long hits = 0;
  for (Eigen::Index j = 0; j < x.size(); ++j) {
    const double r = std::min(std::max(x[j], -limit[j]), limit[j]);
    hits += r != x[j] ? 1 : 0;
    x[j] = r;
  }
  return hits;
}

}  // namespace

// A copy of the model m with zero gravity.
static pinocchio::Model without_gravity(const pinocchio::Model& m) {
  pinocchio::Model out = m;
  out.gravity.setZero();
  return out;
}

Period::Period(const Setup& s)
    : setup_(s), pm_(*s.plant_model), cm_(*s.ctrl_model), om_(*s.obs_model), settings_(s.settings), pdata_(pm_),
      cdata_(cm_), odata_(om_), dob_model_(without_gravity(cm_)), dob_data_(dob_model_), nv_(pm_.nv), nq_(pm_.nq), neutral_(pinocchio::neutral(pm_)),
      flat_p_(is_vector_space(pm_)), flat_c_(is_vector_space(cm_)), flat_o_(is_vector_space(om_)) {
  for (Vec* x : {&theta_, &meas_, &e_, &v_hat_, &z1_, &v_r_, &s_, &u_, &w_, &tau_, &last_, &arg1_, &arg2_, &dx_,
                 &step_, &total_, &a1_, &a2_, &a3_, &a4_, &v2_, &v3_, &v4_, &tau_net_, &zero_, &tmp_, &x_, &v_,
                 &delta_, &theta_rec_, &sv_, &sv_next_, &acc_, &th_, &s_tan_, &delayed_})
    x->setZero(nv_);
  for (Vec* x : {&q_meas_, &q_stage_, &q_, &state_, &next_, &q_d_, &q_next_, &y_prev_}) x->setZero(nq_);
  for (Vec* x : {&dob_k_, &dob_dead_, &dob_v_prev_, &dob_tau_prev_, &dob_g_prev_, &dob_g_, &r_, &r2_}) x->setZero(nv_);
  dob_qm_.setZero(nq_);
  dob_qbar_.setZero(nq_);
  c_u_ = 0.5 / std::sqrt(2.0);
  if (s.plant) has_friction_ = (s.plant->damping.array() != 0.0).any() || (s.plant->friction.array() != 0.0).any();
  if (s.actuator && s.actuator->rate_limit) rate_step_ = *s.actuator->rate_limit * settings_.h;
}

void Period::configure(const ControllerForm& ctrl, const ObserverForm& obs) {
  const auto* limited = std::get_if<TorqueLimitedForm>(&ctrl);
  clip_ = limited != nullptr ? limited->limits : Vec();
  configure_feedforward(std::get_if<FrictionFeedforwardForm>(&ctrl));
  const ControlLaw law = law_of(ctrl);
  law_ = static_cast<Law>(law.index());
  std::visit(overloaded{[&](const BacksteppingForm& f) {
                          form_ = f.form;
                          g1_.set(f.Lambda1);
                          g2_.set(f.K1);
                        },
                        [&](const SlotineLiForm& f) {
                          g1_.set(f.Lambda);
                          g2_.set(f.K_D);
                        },
                        [&](const ComputedTorqueForm& f) {
                          g1_.set(f.K_p);
                          g2_.set(f.K_d);
                        },
                        [&](const PDGravityForm& f) {
                          g1_.set(f.K_p);
                          g2_.set(f.K_d);
                        },
                        [&](const DisturbanceObserverForm& f) {
                          g1_.set(f.Lambda1);
                          g2_.set(f.K1);
                          dob_k_ = f.bandwidth;
                          dob_compensate_ = f.compensate;
                          dob_dead_ = f.deadband;
                          dob_has_dead_ = (f.deadband.array() != 0.0).any();
                          dob_fade_ = f.fade_in;
                          form_ = TorqueForm::rnea;  // eq. (14) in two RNEA calls
                        },
                        [&](const auto& f) { configure_compensation(f); }},  // integral, adaptive
             law);
  configure_observer(obs);
}

void Period::configure_observer(const ObserverForm& obs) {
  obs_ = static_cast<Obs>(obs.index());
  exact_ = false;
  std::visit(overloaded{[&](const LinearObserverForm& f) {
                          o1_.set(f.L_d);
                          exact_ = f.discretization == Discretization::exact && f.exact_gain.has_value();
                          if (exact_) o2_.set(*f.exact_gain);
                        },
                        [&](const DirtyDerivativeForm& f) { o1_.set(f.bandwidth); },
                        [&](const BackwardDifferenceForm& f) { oh_ = f.h; },
                        [&](const KalmanForm& f) {
                          oh_ = f.h;
                          k_q_ = f.K_q;
                          k_v_ = f.K_v;
                        },
                        [&](const HighGainForm& f) {
                          if (f.transition) phi_ = *f.transition;
                          hg1_ = f.alpha[0] / f.epsilon;
                          hg2_ = f.alpha[1] / (f.epsilon * f.epsilon);
                        },
                        [&](const TrueVelocityForm&) {},
                        [&](const ModelBasedForm& f) {
                          o1_.set(f.L_p);
                          o2_.set(f.L_v);
                        }},
             obs);
}

void Period::start_state(const Eigen::Ref<const Vec>& q_hat0) {
  state_ = q_hat0;
  sv_.setZero();  // the velocity part starts at zero, as the Python observers' initial_state
}

// y_k: the encoder's reading of q at sample k (quantised, noisy, delayed), or q itself.
const Vec& Period::measure(const Vec& q, const double* noise, long k, RunOut& out) {
  if (!setup_.sensor) return q;
  const Vec& resolution = setup_.sensor->resolution;
  diff(pm_, flat_p_, neutral_, q, theta_);
  if (noise != nullptr) {
    meas_ = theta_ + Eigen::Map<const Vec>(noise + k * nv_, nv_);
  } else {
    meas_ = theta_;
  }
  for (Eigen::Index j = 0; j < nv_; ++j) {
    const double r = resolution[j];
    if (r > 0) meas_[j] = r * std::nearbyint(meas_[j] / r);  // round half to even, as numpy
  }
  out.sensor_max_error = std::max(out.sensor_max_error, (meas_ - theta_).cwiseAbs().maxCoeff());
  delayed_ = sensor_line_.push(k, meas_);
  integ(pm_, flat_p_, neutral_, delayed_, q_meas_);
  return q_meas_;
}

// q̂̇_k from the observer state, the measurement y and (true velocity only) the plant's q̇.
const Vec& Period::estimate(const Vec& y, const CRef& v_d, const Vec& v_plant) {
  switch (obs_) {
    case Obs::linear:  // q̇_d + L_d (y ⊖ q̂)
      diff(om_, flat_o_, state_, y, e_);
      o1_.apply(e_, v_hat_);
      v_hat_ = v_d + v_hat_;
      break;
    case Obs::dirty_derivative:  // B (y ⊖ w)
      diff(om_, flat_o_, state_, y, e_);
      o1_.apply(e_, v_hat_);
      break;
    case Obs::backward_difference:  // (y ⊖ w) / h
      diff(om_, flat_o_, state_, y, e_);
      v_hat_ = e_ / oh_;
      break;
    case Obs::kalman:  // v⁻ + K_v (y ⊖ q⁻)
      diff(om_, flat_o_, state_, y, e_);
      v_hat_ = sv_ + k_v_.cwiseProduct(e_);
      break;
    case Obs::high_gain:  // x̂₂
      v_hat_ = sv_;
      break;
    case Obs::true_velocity:
      v_hat_ = v_plant;
      break;
    case Obs::model_based:  // v̂ + L_p (y ⊖ q̂)
      diff(om_, flat_o_, state_, y, e_);
      o1_.apply(e_, tmp_);
      v_hat_ = sv_ + tmp_;
      break;
  }
  return v_hat_;
}

// u_k of the controller (eq. 14 or another law), clipped at its own limits if it has them.
const Vec& Period::torque(const Vec& y, const Vec& q_d, const CRef& v_d, const CRef& a_d) {
  diff(cm_, flat_c_, q_d, y, z1_);
  if (law_ == Law::backstepping) {
    backstepping_torque(y, v_d, a_d);
  } else if (law_ == Law::disturbance_observer) {
    dob_torque(y, q_d, v_d, a_d);
  } else if (law_ >= Law::integral_backstepping) {
    compensation_torque(y, v_d, a_d);
  } else {
    other_torque(y, v_d, a_d);
  }
  if (comp_.feedforward) add_feedforward(v_d);
  if (clip_.size() > 0) clip(u_, clip_);
  return u_;
}

// DisturbanceObserverController's per-run form, term by term: eq. (14) in its two RNEA calls,
// the residual's increment in one RNEA (without gravity) and one gravity call, its two stages,
// the compensation.
void Period::dob_torque(const Vec& y, const Vec& q_d, const CRef& v_d, const CRef& a_d) {
  const double h = settings_.h;
  dob_g_ = pinocchio::computeGeneralizedGravity(cm_, cdata_, CRef(y));
  if (!dob_started_) {  // r1 = r2 = 0 and q̄ = q at the first sample
    r_.setZero();
    r2_.setZero();
    dob_qbar_ = y;
  } else {
    step_ = (-0.5 * h) * dob_v_prev_;
    integ(cm_, flat_c_, dob_qbar_, step_, dob_qm_);
    arg1_ = v_d - (0.5 * h) * a_d;
    arg2_ = (v_hat_ - dob_v_prev_) / h;
    tmp_ = pinocchio::rnea(dob_model_, dob_data_, CRef(dob_qm_), CRef(arg1_), CRef(arg2_));
    tmp_ += 0.5 * (dob_g_ + dob_g_prev_);
    tmp_ -= dob_tau_prev_;
    r_ += (h * dob_k_).cwiseProduct(tmp_ - r_);
    r2_ += (h * dob_k_).cwiseProduct(r_ - r2_);
  }
  backstepping_torque(y, v_d, a_d);
  if (!dob_compensate_) return;
  double phi = 1.0;
  if (dob_fade_ > 0.0) {  // 3x² − 2x³, x = clip(t / T_f, 0, 1)
    const double x = std::min(std::max(static_cast<double>(dob_n_) * h / dob_fade_, 0.0), 1.0);
    phi = x * x * (3.0 - 2.0 * x);
  }
  for (Eigen::Index j = 0; j < nv_; ++j) {  // sign(r) max(|r| − δ, 0), as numpy
    double c = r2_[j];
    if (dob_has_dead_) {
      const double sign = c > 0.0 ? 1.0 : (c < 0.0 ? -1.0 : 0.0);
      c = sign * std::max(std::abs(c) - dob_dead_[j], 0.0);
    }
    u_[j] -= dob_fade_ > 0.0 ? phi * c : c;
  }
}

// The state after the sample: q̂̇, τ as delivered and G(q) of this sample (r1, r2 are kept), and
// q̄ ← q̄ ⊕ h (q̂̇ + γ (y ⊖ q̄)).
void Period::dob_advance(const Vec& y, const Vec& tau) {
  diff(cm_, flat_c_, dob_qbar_, y, tmp_);
  step_ = settings_.h * (v_hat_ + kDobSmoothing * tmp_);
  integ(cm_, flat_c_, dob_qbar_, step_, dob_qm_);
  dob_qbar_ = dob_qm_;
  dob_v_prev_ = v_hat_;
  dob_tau_prev_ = tau;
  dob_g_prev_ = dob_g_;
  dob_started_ = true;
  ++dob_n_;
}

// Eq. (14) into u_ (z1 computed): q̇_r = q̇_d − Λ1 z1 (11), s = q̂̇ − q̇_r, and
// u = M q̈_d + C(y, q̂̇) q̇_r + G − z1 − K1 s.
void Period::backstepping_torque(const Vec& y, const CRef& v_d, const CRef& a_d) {
  g1_.apply(z1_, tmp_);
  v_r_ = v_d - tmp_;
  s_ = v_hat_ - v_r_;
  model_torque(y, a_d);
  u_ -= z1_;
  g2_.apply(s_, tmp_);
  u_ -= tmp_;
}

// M(y) q̈_d + C(y, q̂̇) q̇_r + G(y) of eq. (14) into u_, in the RNEA or the matrix form.
void Period::model_torque(const Vec& y, const CRef& a_d) {
  if (form_ == TorqueForm::rnea) {  // 2 rnea(q, u/√2, q̈_d/2) − rnea(q, s/2, 0)
    arg1_ = (v_hat_ + v_r_) * c_u_;
    arg2_ = 0.5 * a_d;
    u_ = 2.0 * pinocchio::rnea(cm_, cdata_, CRef(y), CRef(arg1_), CRef(arg2_));
    arg1_ = 0.5 * s_;
    u_ -= pinocchio::rnea(cm_, cdata_, CRef(y), CRef(arg1_), CRef(zero_));
  } else {
    pinocchio::crba(cm_, cdata_, CRef(y));
    cdata_.M.triangularView<Eigen::StrictlyLower>() = cdata_.M.transpose().triangularView<Eigen::StrictlyLower>();
    pinocchio::computeCoriolisMatrix(cm_, cdata_, CRef(y), CRef(v_hat_));
    pinocchio::computeGeneralizedGravity(cm_, cdata_, CRef(y));
    u_.noalias() = cdata_.M * a_d;
    tmp_.noalias() = cdata_.C * v_r_;
    u_ += tmp_;
    u_ += cdata_.g;
  }
}

// The other laws of forms.hpp into u_ (z1 already computed).
void Period::other_torque(const Vec& y, const CRef& v_d, const CRef& a_d) {
  switch (law_) {
    case Law::slotine_li:  // M q̈_r + C(q, q̂̇) q̇_r + G − K_D s,  q̈_r = q̈_d − Λ (q̂̇ − q̇_d)
      g1_.apply(z1_, tmp_);
      v_r_ = v_d - tmp_;
      arg2_ = v_hat_ - v_d;
      g1_.apply(arg2_, tmp_);
      arg1_ = a_d - tmp_;
      s_ = v_hat_ - v_r_;
      pinocchio::crba(cm_, cdata_, CRef(y));
      cdata_.M.triangularView<Eigen::StrictlyLower>() = cdata_.M.transpose().triangularView<Eigen::StrictlyLower>();
      pinocchio::computeCoriolisMatrix(cm_, cdata_, CRef(y), CRef(v_hat_));
      pinocchio::computeGeneralizedGravity(cm_, cdata_, CRef(y));
      u_.noalias() = cdata_.M * arg1_;
      tmp_.noalias() = cdata_.C * v_r_;
      u_ += tmp_;
      u_ += cdata_.g;
      g2_.apply(s_, tmp_);
      u_ -= tmp_;
      break;
    case Law::computed_torque:  // rnea(q, q̂̇, q̈_d − K_d (q̂̇ − q̇_d) − K_p z1)
      arg2_ = v_hat_ - v_d;
      g2_.apply(arg2_, tmp_);
      arg1_ = a_d - tmp_;
      g1_.apply(z1_, tmp_);
      arg1_ -= tmp_;
      u_ = pinocchio::rnea(cm_, cdata_, CRef(y), CRef(v_hat_), CRef(arg1_));
      break;
    case Law::pd_gravity:  // G − K_p z1 − K_d (q̂̇ − q̇_d)
      pinocchio::computeGeneralizedGravity(cm_, cdata_, CRef(y));
      g1_.apply(z1_, tmp_);
      u_ = cdata_.g - tmp_;
      arg2_ = v_hat_ - v_d;
      g2_.apply(arg2_, tmp_);
      u_ -= tmp_;
      break;
    default:  // backstepping and the laws of their own (torque())
      break;
  }
}

// τ_k: the command after the actuator's delay, rate limit and saturation.
const Vec& Period::actuate(long k, RunOut& out) {
  out.samples += 1;
  const std::optional<ActuatorForm>& act = setup_.actuator;
  if (act && act->delay > 0) {
    w_ = actuator_line_.push(k, u_);
  } else {
    w_ = u_;
  }
  if (rate_step_.size() > 0 && k > 0) {
    bool hit = false;
    for (Eigen::Index j = 0; j < nv_; ++j) {
      const double r = std::min(std::max(w_[j], last_[j] - rate_step_[j]), last_[j] + rate_step_[j]);
      hit = hit || r != w_[j];
      w_[j] = r;
    }
    out.rate_limited_samples += hit ? 1 : 0;
  }
  if (act && act->limits) {
    const long hits = clip(w_, *act->limits);
    out.saturated_samples += hits > 0 ? 1 : 0;
    out.saturated_entries += hits;
  }
  last_ = w_;
  tau_ = w_;
  return tau_;
}

void Period::advance(const Vec& y, const Vec& q_d, const Vec& q_next, const Vec& tau) {
  switch (obs_) {
    case Obs::backward_difference:  // w ← y
      state_ = y;
      return;
    case Obs::kalman:
    case Obs::high_gain:
    case Obs::model_based:
      advance_second_order(y, tau);
      return;
    case Obs::linear:
      if (exact_) {  // q_d,k+1 ⊖ q_d,k + (I − e^{−L_d h}) e
        diff(om_, flat_o_, q_d, q_next, delta_);
        o2_.apply(e_, tmp_);
        delta_ += tmp_;
        break;
      }
      [[fallthrough]];
    default:  // forward Euler: q̂ ⊕ h q̂̇ (linear, dirty derivative, true velocity)
      delta_ = settings_.h * v_hat_;
  }
  integ(om_, flat_o_, state_, delta_, next_);
  state_ = next_;
}

// The rules of the observers with a velocity part (Kalman, high-gain, model-based).
void Period::advance_second_order(const Vec& y, const Vec& tau) {
  if (obs_ == Obs::kalman) {  // q⁺ = q⁻ ⊕ K_q e, v⁺ = v⁻ + K_v e; q⁻ ← q⁺ ⊕ h v⁺, v⁻ ← v⁺
    delta_ = k_q_.cwiseProduct(e_);
    integ(om_, flat_o_, state_, delta_, next_);
    sv_next_ = sv_ + k_v_.cwiseProduct(e_);
    delta_ = oh_ * sv_next_;
    integ(om_, flat_o_, next_, delta_, state_);
    sv_ = sv_next_;
  } else if (obs_ == Obs::high_gain) {  // d = x̂₁ ⊖ y; (d, x̂₂) ← Φ (d, x̂₂); x̂₁ ← y ⊕ d
    diff(om_, flat_o_, y, state_, delta_);
    sv_next_ = phi_(1, 0) * delta_ + phi_(1, 1) * sv_;
    tmp_ = phi_(0, 0) * delta_ + phi_(0, 1) * sv_;
    integ(om_, flat_o_, y, tmp_, state_);
    sv_ = sv_next_;
  } else {  // model-based, forward Euler: q̂ ⊕ h q̂̇, v̂ + h (ABA(y, v̂, τ) + L_v e)
    acc_ = pinocchio::aba(om_, odata_, CRef(y), CRef(sv_), CRef(tau), kWorld);
    o2_.apply(e_, tmp_);
    acc_ += tmp_;
    delta_ = settings_.h * v_hat_;
    integ(om_, flat_o_, state_, delta_, next_);
    state_ = next_;
    sv_ = sv_ + settings_.h * acc_;
  }
}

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
