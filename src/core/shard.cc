#include "core/shard.h"

#include <sched.h>

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string>

namespace fpc {

namespace {

// A whole non-negative decimal number, or -1.
long long whole(const std::string& s) {
  if (s.empty() || s.size() > 12) return -1;
  for (char c : s)
    if (c < '0' || c > '9') return -1;
  return std::stoll(s);
}

std::pair<int, int> slurm_shard(const std::function<const char*(const char*)>& getenv) {
  auto var = [&](const char* name) -> long long {
    const char* v = getenv(name);
    if (!v) return -2;
    const long long x = whole(v);
    if (x < 0)
      throw std::invalid_argument(std::string("--shard slurm: ") + name + "='" + v + "' is not a whole number");
    return x;
  };
  const long long id = var("SLURM_ARRAY_TASK_ID");
  if (id == -2)
    throw std::invalid_argument(
        "--shard slurm: not inside a Slurm array job (SLURM_ARRAY_TASK_ID is unset); submit with sbatch "
        "--array=0-N, or give --shard I/N");
  const long long lo = var("SLURM_ARRAY_TASK_MIN"), hi = var("SLURM_ARRAY_TASK_MAX"),
                  step_raw = var("SLURM_ARRAY_TASK_STEP"), count = var("SLURM_ARRAY_TASK_COUNT");
  const long long step = step_raw > 0 ? step_raw : 1;
  long long index = 0, n = 0;
  if (lo >= 0 && hi >= lo) {
    if ((id - lo) % step != 0 || id < lo || id > hi)
      throw std::invalid_argument("--shard slurm: SLURM_ARRAY_TASK_ID=" + std::to_string(id) + " is not in the array " +
                                  std::to_string(lo) + "-" + std::to_string(hi) + ":" + std::to_string(step));
    index = (id - lo) / step;
    n = (hi - lo) / step + 1;
    // An array like --array=0-9%2 or 1,3,7 has a count that min/max/step do not give: the count
    // is the size, and the task's index needs a regular array.
    if (count >= 0 && count != n)
      throw std::invalid_argument("--shard slurm: the array " + std::to_string(lo) + "-" + std::to_string(hi) + ":" +
                                  std::to_string(step) + " has SLURM_ARRAY_TASK_COUNT=" + std::to_string(count) +
                                  " tasks, not " + std::to_string(n) +
                                  "; use a regular array (--array=0-N or 0-N:S) or --shard I/N");
  } else if (count >= 1) {
    index = id;
    n = count;
  } else {
    throw std::invalid_argument(
        "--shard slurm: SLURM_ARRAY_TASK_MIN/MAX and SLURM_ARRAY_TASK_COUNT are unset: cannot tell the array's size");
  }
  if (index >= n)
    throw std::invalid_argument("--shard slurm: task index " + std::to_string(index) + " >= " + std::to_string(n) +
                                " tasks");
  return {static_cast<int>(index), static_cast<int>(n)};
}

}  // namespace

std::pair<int, int> parse_shard(const std::string& spec, const std::function<const char*(const char*)>& getenv) {
  if (spec == "slurm") return slurm_shard(getenv);
  const auto slash = spec.find('/');
  if (slash != std::string::npos) {
    const long long i = whole(spec.substr(0, slash)), n = whole(spec.substr(slash + 1));
    if (n >= 1 && n <= 1000000 && i >= 0 && i < n) return {static_cast<int>(i), static_cast<int>(n)};
  }
  throw std::invalid_argument("--shard '" + spec + "': expected I/N with 0 <= I < N, or slurm");
}

std::pair<int, int> parse_shard(const std::string& spec) {
  return parse_shard(spec, [](const char* name) -> const char* { return std::getenv(name); });
}

void check_shards_complete(const std::vector<std::string>& shards, const std::string& what) {
  int count = -1;
  std::vector<int> seen;
  for (const std::string& name : shards) {
    std::pair<int, int> shard;
    try {
      shard = parse_shard(name, [](const char*) -> const char* { return nullptr; });
    } catch (const std::invalid_argument&) {
      throw std::invalid_argument(what + ": an input has shard '" + name + "', not I/N");
    }
    if (count < 0) {
      count = shard.second;
      seen.assign(static_cast<std::size_t>(count), 0);
    }
    if (shard.second != count)
      throw std::invalid_argument(what + ": inputs come from different splits (" + shards.front() + " and " + name +
                                  ")");
    if (seen[static_cast<std::size_t>(shard.first)]++)
      throw std::invalid_argument(what + ": shard " + name + " is given twice");
  }
  std::string missing;
  for (int i = 0; i < count; ++i)
    if (!seen[static_cast<std::size_t>(i)])
      missing += (missing.empty() ? "" : ", ") + std::to_string(i) + "/" + std::to_string(count);
  if (!missing.empty())
    throw std::invalid_argument(what + ": shard(s) " + missing +
                                " missing; run them (resubmitting the array job with --skip-done reruns only the "
                                "unfinished ones), then merge again");
}

int available_cores() {
  int cores = 0;
  cpu_set_t set;
  CPU_ZERO(&set);
  if (::sched_getaffinity(0, sizeof set, &set) == 0) cores = CPU_COUNT(&set);
  if (cores < 1) cores = 1;
  // cgroup v2: "max 100000" (no quota) or "QUOTA PERIOD" in microseconds.
  std::ifstream in("/sys/fs/cgroup/cpu.max");
  std::string quota, period;
  if (in >> quota >> period && quota != "max") {
    const long long q = whole(quota), p = whole(period);
    if (q > 0 && p > 0) cores = std::min(cores, std::max(1, static_cast<int>(std::ceil(static_cast<double>(q) / p))));
  }
  return cores;
}

}  // namespace fpc
