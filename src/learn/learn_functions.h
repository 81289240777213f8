// Direct (in-process) access to the module's functions, for tests and benchmarks that link
// fpc_learn; everything else goes through learn_api().
#pragma once

#include "learn/learn_api.h"

namespace fpc::learn {
nlohmann::json train_policy(const TrainPolicyOptions&);
nlohmann::json train_supervisor(const TrainSupervisorOptions&);
std::unique_ptr<PolicyBackend> load_policy(const std::string& dir, int threads);
std::unique_ptr<PolicyBackend> load_torchscript_policy(const std::string& path, int threads);
std::unique_ptr<SupervisorBackend> load_supervisor(const std::string& dir, int threads);
}  // namespace fpc::learn
