// The tangent-chart helpers every file of the sample period uses: q1 ⊖ q0, q ⊕ v and clip.
#pragma once

#include <algorithm>

#include <pinocchio/algorithm/joint-configuration.hpp>

#include "period.hpp"

namespace armtrack::detail {

inline constexpr auto kWorld = pinocchio::Convention::WORLD;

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
inline long clip(Vec& x, const Vec& limit) {
  long hits = 0;
  for (Eigen::Index j = 0; j < x.size(); ++j) {
    const double r = std::min(std::max(x[j], -limit[j]), limit[j]);
    hits += r != x[j] ? 1 : 0;
    x[j] = r;
  }
  return hits;
}

}  // namespace armtrack::detail
