// Every policy a --policy argument can name, behind one PolicyBackend: a model directory (the
// embedded DiT VLA), a TorchScript file, or a remote server (ws://, http://.../act,
// http://.../api/inference; policy/remote_policy.h). The sim's scripted expert ("expert") needs
// its environment and comes from sim_env.h instead.
#pragma once

#include <memory>
#include <string>

#include "learn/learn_api.h"
#include "policy/remote_policy.h"

namespace fpc::runtime {

std::unique_ptr<learn::PolicyBackend> load_policy(const std::string& policy, int threads,
                                                  const policy::RemoteOptions& remote);

}  // namespace fpc::runtime
