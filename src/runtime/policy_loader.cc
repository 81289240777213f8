#include "runtime/policy_loader.h"

#include <filesystem>
#include <stdexcept>

namespace fpc::runtime {

std::unique_ptr<learn::PolicyBackend> load_policy(const std::string& policy, int threads,
                                                  const policy::RemoteOptions& remote) {
  namespace fs = std::filesystem;
  if (policy::is_remote_policy(policy)) return policy::make_remote_policy(policy, remote);
  if (fs::is_regular_file(policy)) return learn::learn_api().load_torchscript_policy(policy, threads);
  if (!fs::exists(fs::path(policy) / "model.pt"))
    throw std::invalid_argument("policy '" + policy +
                                "': neither a model directory (model.pt), a TorchScript file, nor a server URL "
                                "(ws://HOST:PORT, http://HOST:PORT/act, http://HOST:PORT/api/inference)");
  return learn::learn_api().load_policy(policy, threads);
}

}  // namespace fpc::runtime
