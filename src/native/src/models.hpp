// A Pinocchio model from Pinocchio's own text serialisation. Kept apart from the loop so that
// the serialisation unit, the costliest to compile, does not depend on it.
#pragma once

#include <memory>
#include <string>

#include <pinocchio/multibody.hpp>

namespace armtrack {

// The model of a pin.Model.saveToString() text.
std::shared_ptr<const pinocchio::Model> load_model(const std::string& text);

}  // namespace armtrack
