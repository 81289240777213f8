#include <stdexcept>

#include "core/module.h"
#include "learn/learn_api.h"

namespace fpc::learn {

const LearnApi& learn_api() {
  static const LearnApi* api = reinterpret_cast<const LearnApi* (*)()>(load_module_entry("learn", "fpc_learn_api"))();
  return *api;
}

}  // namespace fpc::learn
