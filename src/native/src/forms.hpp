// The compiled forms of armtrack's parts: one struct per part, with the field names of the
// Python part (armtrack.parts.compiled holds the same structs as frozen dataclasses; module.cpp
// binds these one-to-one and tests/test_native_contract.py checks the two agree).
//
// Units: rad, rad/s, N·m, s. Gains are (nv, nv) matrices, per-joint values (nv) vectors; an
// optional field is None in Python where the part has no such effect.
#pragma once

#include <Eigen/Dense>
#include <memory>
#include <optional>
#include <type_traits>
#include <variant>

#include "models.hpp"

namespace armtrack {

using Vec = Eigen::VectorXd;
using Mat = Eigen::MatrixXd;

// A Pinocchio model loaded once (from pin.Model.saveToString()) and shared by the forms that
// run on it.
struct Model {
  std::shared_ptr<const pinocchio::Model> model;
};

// The two evaluations of eq. (14)'s model part (BacksteppingController's `form`).
enum class TorqueForm { matrix, rnea };
// LinearVelocityObserver's `discretization`: forward Euler or the exact rule with the error held.
enum class Discretization { euler, exact };

// ---------------------------------------------------------------------- controllers
// Eq. (14): z1 = q ⊖ q_d, q̇_r = q̇_d − Λ1 z1, s = q̂̇ − q̇_r,
//           τ = M(q) q̈_d + C(q, q̂̇) q̇_r + G(q) − z1 − K1 s.
struct BacksteppingForm {
  Model model;
  TorqueForm form;
  Mat Lambda1, K1;
};
// Slotine–Li: q̈_r = q̈_d − Λ (q̂̇ − q̇_d), τ = M(q) q̈_r + C(q, q̂̇) q̇_r + G(q) − K_D s.
struct SlotineLiForm {
  Model model;
  Mat Lambda, K_D;
};
// Computed torque: τ = rnea(q, q̂̇, q̈_d − K_d (q̂̇ − q̇_d) − K_p z1).
struct ComputedTorqueForm {
  Model model;
  Mat K_p, K_d;
};
// PD + gravity: τ = G(q) − K_p z1 − K_d (q̂̇ − q̇_d).
struct PDGravityForm {
  Model model;
  Mat K_p, K_d;
};
// Eq. (14) in its RNEA form minus the second stage of a disturbance observer's residual
// (DisturbanceObserverController's sampled rule), with the observer's q̂̇ in place of q̇:
//   u_k = rnea₀(q_m, v_m, (q̂̇_k − q̂̇_{k−1})/h) + (G(q_k) + G(q_{k−1}))/2 − τ_{k−1}
//   (rnea₀: the model without gravity, M a + c(v, v)),
//   q_m = q̄_k ⊕ (−h/2 q̂̇_{k−1}), v_m = q̇_d − h/2 q̈_d (the period's midpoint),
//   q̄_{k+1} = q̄_k ⊕ h (q̂̇_k + γ (q_k ⊖ q̄_k)), q̄_0 = q_0, γ = 5 1/s (a smoothed configuration),
//   r1 ← r1 + h bandwidth ⊙ (u − r1),  r2 ← r2 + h bandwidth ⊙ (r1 − r2)  (0 at the first sample),
//   τ = M q̈_d + C(q, q̂̇) q̇_r + G − z1 − K1 s − φ(t) dz(r2)   (without the last term unless `compensate`),
//   dz(r)_j = sign(r_j) max(|r_j| − deadband_j, 0),  φ = 3x² − 2x³, x = clip(t / fade_in, 0, 1)
//   (φ = 1 for fade_in = 0), t = k h from the run's first sample; τ_{k−1} as delivered.
// A sampled-loop form only (its state is integrated in Python in continuous time).
struct DisturbanceObserverForm {
  Model model;
  Mat Lambda1, K1;
  Vec bandwidth;  // (nv) 1/s
  bool compensate;
  Vec deadband;          // (nv) N·m
  double fade_in = 0.0;  // s
};
// Integral backstepping (IntegralBacksteppingController): eq. (14) in its matrix form with the
// integral ξ (nv, rad·s) of z1 in the reference velocity,
//   q̇_r = q̇_d − Λ1 z1 − Λ_I ξ,  τ = M q̈_d + C(q, q̂̇) q̇_r + G − z1 − K1 s,
//   ξ ← ξ + h ξ̇,  ξ̇_j = 0 where |u_j| ≥ limits_j and u_j z1_j < 0 (conditional integration), else z1_j
// (u the commanded τ; ξ = 0 at the first sample; no limits: always integrate). A sampled-loop form only.
struct IntegralBacksteppingForm {
  Model model;
  Mat Lambda1, K1, Lambda_I;  // Λ_I (nv, nv) 1/s²
  std::optional<Vec> limits;  // (nv) N·m; none = integrate always
};
// Adaptive backstepping (AdaptiveBacksteppingController): eq. (14) on the adapted model θ̂ (p)
// through the joint-torque regressor Y(q, w, α) (computeJointTorqueRegressor), with
//   q̇_r = q̇_d − Λ1 z1,  s = q̂̇ − q̇_r,  q̈_r = q̈_d − Λ1 (q̂̇ − q̇_d),
//   Y_a = [2 Y(q, (q̂̇ + q̇_r)/(2√2), q̈_r/2) − Y(q, (q̂̇ − q̇_r)/2, 0), diag(q̇_r), diag(tanh(q̇_r / v_s))]
//   (the friction columns only with `friction`),  τ = Y_a θ̂ − z1 − K1 s,
//   θ̂ ← Π(θ̂ − h rates ⊙ (Y_aᵀ s)),  θ̂ = nominal at the first sample,
// Π: each body's pseudo-inertia J (4×4) with its eigenvalues raised to at least floor_b (where the
// smallest is below it), then the friction parameters ≥ 0. A sampled-loop form only.
struct AdaptiveBacksteppingForm {
  Model model;
  Mat Lambda1, K1;
  bool friction;
  double friction_velocity;  // v_s, rad/s
  Vec nominal;               // θ̂(0) (p): 10 per body (Pinocchio's order), then b, f_c (nv each)
  Vec rates;                 // γ g_i² (p), 1/(N·m·s) times the parameters' units squared
  Vec floor;                 // (bodies) the pseudo-inertias' eigenvalue floors
};
using ControlLaw = std::variant<BacksteppingForm, SlotineLiForm, ComputedTorqueForm, PDGravityForm,
                                DisturbanceObserverForm, IntegralBacksteppingForm, AdaptiveBacksteppingForm>;
// A law behind effort limits: τ_j = clip(τ_j, ±limits_j).
struct TorqueLimitedForm {
  ControlLaw controller;
  Vec limits;
};
// A law plus the friction model's torque on the reference velocity (FrictionCompensated):
//   τ = τ_law + damping ⊙ q̇_d + friction ⊙ tanh(q̇_d / friction_velocity)
// (the plant's and the identification's smooth law, evaluated on q̇_d, not on q̂̇).
struct FrictionFeedforwardForm {
  ControlLaw controller;
  Vec damping, friction;     // (nv) N·m·s/rad, N·m
  Vec friction_velocity;     // v_s (nv), rad/s: one per joint (identify chooses each joint's own)
};
using ControllerForm = std::variant<BacksteppingForm, SlotineLiForm, ComputedTorqueForm, PDGravityForm,
                                    TorqueLimitedForm, DisturbanceObserverForm, FrictionFeedforwardForm,
                                    IntegralBacksteppingForm, AdaptiveBacksteppingForm>;

// The law a wrapper (limits, friction feed-forward) holds, or the form itself.
inline ControlLaw law_of(const ControllerForm& form) {
  return std::visit(
      [](const auto& f) -> ControlLaw {
        using T = std::decay_t<decltype(f)>;
        if constexpr (std::is_same_v<T, TorqueLimitedForm> || std::is_same_v<T, FrictionFeedforwardForm>) {
          return f.controller;
        } else {
          return f;
        }
      },
      form);
}

// ---------------------------------------------------------------------- observers
// State: q̂ (nq) and, for the second-order observers, a velocity part (nv).
// Eq. (15): q̂̇ = q̇_d + L_d (y ⊖ q̂); q̂ ← q̂ ⊕ h q̂̇ (euler) or
//           q̂ ← q̂ ⊕ [q_d,k+1 ⊖ q_d,k + exact_gain (y ⊖ q̂)] (exact, exact_gain = I − e^{−L_d h}).
struct LinearObserverForm {
  Model model;
  Mat L_d;
  Discretization discretization;
  std::optional<Mat> exact_gain;  // (nv, nv) for the exact rule, none for euler
};
// q̂̇ = B (y ⊖ w), w ← w ⊕ h q̂̇.
struct DirtyDerivativeForm {
  Model model;
  Mat bandwidth;
};
// q̂̇ = (y ⊖ w) / h, w ← y (h: the observer's own period).
struct BackwardDifferenceForm {
  Model model;
  double h;
};
// e = y ⊖ q⁻, q̂̇ = v⁻ + K_v e; q⁻ ← (q⁻ ⊕ K_q e) ⊕ h q̂̇, v⁻ ← q̂̇ (h: the filter's own period).
struct KalmanForm {
  Model model;
  double h;
  Vec K_q, K_v;
};
// q̂̇ = x̂₂; sampled: d = x̂₁ ⊖ y, (d, x̂₂) ← transition (d, x̂₂) per joint, x̂₁ ← y ⊕ d;
// continuous: d/dt (x̂₁, x̂₂) = (x̂₂ + (α₁/ε) e, (α₂/ε²) e), e = y ⊖ x̂₁.
struct HighGainForm {
  Model model;
  double epsilon;                // s
  Eigen::Vector2d alpha;         // (α₁, α₂)
  std::optional<Eigen::Matrix2d> transition;  // e^{A h}, A = [[−α₁/ε, 1], [−α₂/ε², 0]]; none in continuous time
};
// q̂̇ = the plant's q̇; q̂ ← q̂ ⊕ h q̂̇.
struct TrueVelocityForm {
  Model model;
};
// e = y ⊖ q̂, q̂̇ = v̂ + L_p e; q̂ ← q̂ ⊕ h q̂̇, v̂ ← v̂ + h (ABA(y, v̂, τ) + L_v e).
struct ModelBasedForm {
  Model model;
  Mat L_p, L_v;
};
using ObserverForm = std::variant<LinearObserverForm, DirtyDerivativeForm, BackwardDifferenceForm, KalmanForm,
                                  HighGainForm, TrueVelocityForm, ModelBasedForm>;

// ---------------------------------------------------------------------- plant, sensor, actuator
// q̈ = ABA(q, q̇, τ − damping ⊙ q̇ − friction ⊙ tanh(q̇ / friction_velocity) + disturbance), the
// armature in the model; RK4 with τ held.
struct PinocchioPlantForm {
  Model model;
  Vec damping, friction;       // (nv) N·m·s/rad, N·m
  double friction_velocity;    // v_s, rad/s
  std::optional<Vec> disturbance;  // (nv) N·m, constant; none = no disturbance
};
// θ_meas = resolution ⊙ round((θ + n) / resolution) (0 = exact joint), `delay` samples late;
// the noise n is drawn in Python and passed with the run.
struct EncoderForm {
  Vec resolution;  // (nv) rad
  int delay;
};
// τ = clip(clip(u_{k−delay}, τ_{k−1} ± rate_limit h), ±limits).
struct ActuatorForm {
  std::optional<Vec> limits;      // (nv) N·m; none = no saturation
  std::optional<Vec> rate_limit;  // (nv) N·m/s; none = no rate limit
  int delay;
};

// What the loop itself needs: the period, the plant's substeps, the recording stride and the
// velocity bound past which a run stops.
struct LoopSettings {
  double h;
  int substeps;
  int every;
  double velocity_bound;  // rad/s
};

}  // namespace armtrack
