// The compensating controllers of the sample period (forms.hpp): the disturbance observer,
// integral backstepping, adaptive backstepping and the friction feed-forward on q̇_d, term by
// term as their Python per-run forms compute them (armtrack.parts.controllers.disturbance_observer,
// .integral, .adaptive, .feedforward), so both paths agree to round-off. Members of Period
// (period.hpp); the rest of the period is in period.cpp and run.cpp.
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>

#include <pinocchio/algorithm/regressor.hpp>
#include <pinocchio/algorithm/rnea.hpp>

#include "chart.hpp"
#include "period.hpp"

namespace armtrack::detail {

namespace {

// J (4×4) of one body's 10 parameters p (Pinocchio's order m, mx, my, mz, Ixx, Ixy, Iyy, Ixz,
// Iyz, Izz): J = [[½ tr(I) 𝟙 − I, h], [hᵀ, m]] (adaptive.pseudo_inertias).
Eigen::Matrix4d pseudo_inertia(const Eigen::Ref<const Vec>& p) {
  const double half = 0.5 * ((p[4] + p[6]) + p[9]);
  Eigen::Matrix4d J;
  J << half - p[4], 0.0 - p[5], 0.0 - p[7], p[1],  //
      0.0 - p[5], half - p[6], 0.0 - p[8], p[2],   //
      0.0 - p[7], 0.0 - p[8], half - p[9], p[3],   //
      p[1], p[2], p[3], p[0];
  return J;
}

// The 10 parameters of a pseudo-inertia J: m = J₄₄, h = J[:3, 3], I = tr(Σ) 𝟙 − Σ (adaptive.parameters_of).
void parameters_of(const Eigen::Matrix4d& J, Eigen::Ref<Vec> p) {
  const double tr = (J(0, 0) + J(1, 1)) + J(2, 2);
  p[0] = J(3, 3);
  p[1] = J(0, 3);
  p[2] = J(1, 3);
  p[3] = J(2, 3);
  p[4] = tr - J(0, 0);
  p[5] = 0.0 - J(0, 1);
  p[6] = tr - J(1, 1);
  p[7] = 0.0 - J(0, 2);
  p[8] = 0.0 - J(1, 2);
  p[9] = tr - J(2, 2);
}

}  // namespace

void Period::configure_compensation(const IntegralBacksteppingForm& f) {
  form_ = TorqueForm::matrix;  // the law's model part (IntegralBacksteppingController's law)
  g1_.set(f.Lambda1);
  g2_.set(f.K1);
  comp_.gain_i.set(f.Lambda_I);
  comp_.limits = f.limits ? *f.limits : Vec();
  comp_.xi.setZero(nv_);
  comp_.rate.setZero(nv_);
}

void Period::configure_compensation(const AdaptiveBacksteppingForm& f) {
  g1_.set(f.Lambda1);
  g2_.set(f.K1);
  comp_.friction = f.friction;
  comp_.v_s = f.friction_velocity;
  comp_.nominal = f.nominal;
  comp_.rates = f.rates;
  comp_.floor = f.floor;
  comp_.bodies = f.floor.size();
  comp_.theta = f.nominal;
  comp_.grad.setZero(f.nominal.size());
  comp_.tanh_r.setZero(nv_);
  comp_.Y.setZero(nv_, f.nominal.size());
}

void Period::configure_feedforward(const FrictionFeedforwardForm* f) {
  comp_.feedforward = f != nullptr;
  if (f == nullptr) return;
  comp_.damping = f->damping;
  comp_.coulomb = f->friction;
  comp_.ff_v_s = f->friction_velocity;
}

// ξ = 0 and θ̂ = nominal at the first sample of a run.
void Period::start_compensation() {
  comp_.xi.setZero(nv_);
  comp_.theta = comp_.nominal;
}

// τ = τ_law + (b ⊙ q̇_d + f_c ⊙ tanh(q̇_d / v_s)) (FrictionCompensated: the law's torque plus
// FrictionModel.torque(q̇_d)).
void Period::add_feedforward(const CRef& v_d) {
  tmp_ = (v_d.array() / comp_.ff_v_s.array()).tanh().matrix();
  u_ += comp_.damping.cwiseProduct(v_d) + comp_.coulomb.cwiseProduct(tmp_);
}

// The integral or adaptive law into u_ (z1 computed), and what its rule needs kept.
void Period::compensation_torque(const Vec& y, const CRef& v_d, const CRef& a_d) {
  if (law_ == Law::integral_backstepping) {  // q̇_r = q̇_d − Λ1 z1 − Λ_I ξ; eq. (14) on it
    g1_.apply(z1_, tmp_);
    v_r_ = v_d - tmp_;
    comp_.gain_i.apply(comp_.xi, tmp_);
    v_r_ -= tmp_;
    s_ = v_hat_ - v_r_;
    model_torque(y, a_d);
    u_ -= z1_;
    g2_.apply(s_, tmp_);
    u_ -= tmp_;
    comp_.rate = z1_;  // ξ̇ = z1, frozen where u saturates and z1 winds it further
    comp_.frozen = false;
    for (Eigen::Index j = 0; comp_.limits.size() > 0 && j < nv_; ++j) {
      if (std::abs(u_[j]) >= comp_.limits[j] && u_[j] * z1_[j] < 0.0) {
        comp_.rate[j] = 0.0;
        comp_.frozen = comp_.frozen || z1_[j] != 0.0;
      }
    }
    return;
  }
  // adaptive: q̇_r = q̇_d − Λ1 z1, s = q̂̇ − q̇_r, q̈_r = q̈_d − Λ1 (q̂̇ − q̇_d); τ = Y_a θ̂ − z1 − K1 s
  g1_.apply(z1_, tmp_);
  v_r_ = v_d - tmp_;
  s_ = v_hat_ - v_r_;
  arg2_ = v_hat_ - v_d;
  g1_.apply(arg2_, tmp_);
  acc_ = a_d - tmp_;
  adaptive_regressor(y, acc_);
  u_.noalias() = comp_.Y * comp_.theta;
  u_ -= z1_;
  g2_.apply(s_, tmp_);
  u_ -= tmp_;
}

// Y_a = [2 Y(q, (q̂̇ + q̇_r)/(2√2), q̈_r/2) − Y(q, (q̂̇ − q̇_r)/2, 0), diag(q̇_r), diag(tanh(q̇_r / v_s))].
void Period::adaptive_regressor(const Vec& y, const Vec& a_r) {
  const Eigen::Index n = 10 * comp_.bodies;
  arg1_ = (v_hat_ + v_r_) * c_u_;
  arg2_ = 0.5 * a_r;
  comp_.Y.leftCols(n) = 2.0 * pinocchio::computeJointTorqueRegressor(cm_, cdata_, y, arg1_, arg2_);
  arg1_ = 0.5 * (v_hat_ - v_r_);
  comp_.Y.leftCols(n) -= pinocchio::computeJointTorqueRegressor(cm_, cdata_, y, arg1_, zero_);
  if (!comp_.friction) return;
  comp_.tanh_r = (v_r_ / comp_.v_s).array().tanh().matrix();
  comp_.Y.middleCols(n, nv_) = v_r_.asDiagonal();
  comp_.Y.rightCols(nv_) = comp_.tanh_r.asDiagonal();
}

// The state's rule over one period: ξ ← ξ + h ξ̇ (integral); θ̂ ← Π(θ̂ − h rates ⊙ (Y_aᵀ s)) (adaptive).
void Period::compensation_advance(RunOut& out) {
  const double h = settings_.h;
  if (law_ == Law::integral_backstepping) {
    comp_.xi = comp_.xi + h * comp_.rate;
    out.controller_events += comp_.frozen ? 1 : 0;
  } else if (law_ == Law::adaptive_backstepping) {
    comp_.grad.noalias() = comp_.Y.transpose() * s_;
    comp_.theta = comp_.theta + h * (-comp_.rates.cwiseProduct(comp_.grad));
    project(comp_.theta);
  } else {
    return;
  }
  out.controller_steps += 1;
}

// Π(θ): a body whose pseudo-inertia's smallest eigenvalue is below its floor gets J = V max(Λ,
// floor) Vᵀ (the others are kept as they are), then b, f_c ≥ 0 (AdaptiveBacksteppingController.project).
void Period::project(Vec& theta) {
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix4d> eig;
  for (Eigen::Index b = 0; b < comp_.bodies; ++b) {
    auto p = theta.segment(10 * b, 10);
    const Eigen::Matrix4d J = pseudo_inertia(p);
    eig.compute(J, Eigen::EigenvaluesOnly);
    if (!(eig.eigenvalues()[0] < comp_.floor[b])) continue;
    eig.compute(J, Eigen::ComputeEigenvectors);
    const Eigen::Vector4d lam = eig.eigenvalues().cwiseMax(comp_.floor[b]);
    const Eigen::Matrix4d V = eig.eigenvectors();
    parameters_of(V * lam.asDiagonal() * V.transpose(), p);
  }
  if (comp_.friction) {
    auto joint = theta.tail(theta.size() - 10 * comp_.bodies);
    joint = joint.cwiseMax(0.0);
  }
}

// ξ or θ̂ after the run's last period into out.controller_state (when asked for).
void Period::write_compensation(RunOut& out) const {
  if (out.controller_state == nullptr) return;
  if (law_ == Law::integral_backstepping) {
    Eigen::Map<Vec>(out.controller_state, nv_) = comp_.xi;
  } else if (law_ == Law::adaptive_backstepping) {
    Eigen::Map<Vec>(out.controller_state, comp_.theta.size()) = comp_.theta;
  }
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

}  // namespace armtrack::detail
