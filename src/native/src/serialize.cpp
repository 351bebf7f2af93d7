// Models from Pinocchio's own text serialisation: kept in a translation unit of its own,
// because Boost.Serialization's templates dominate the build time.
#include <pinocchio/serialization.hpp>

#include "models.hpp"

namespace armtrack {

std::shared_ptr<const pinocchio::Model> load_model(const std::string& text) {
  auto model = std::make_shared<pinocchio::Model>();
  model->loadFromString(text);
  return model;
}

}  // namespace armtrack
