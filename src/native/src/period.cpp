// The sample period: the parts of forms.hpp, term by term as the Python parts compute them.
// Construction, measurement, estimation, the control laws and the actuator are here; the
// compensating laws are in compensation.cpp, the plant and the three drivers (a sampled run,
// the online step, the continuous right-hand side) in run.cpp.
#include "period.hpp"

#include <algorithm>
#include <cmath>
#include <type_traits>

#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/rnea.hpp>

#include "chart.hpp"

namespace armtrack::detail {

namespace {

template <class... Ts>
struct overloaded : Ts... {
  using Ts::operator()...;
};
template <class... Ts>
overloaded(Ts...) -> overloaded<Ts...>;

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

}  // namespace armtrack::detail
