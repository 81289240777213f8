// Work split across processes (`--shard I/N` of gen-data and eval) and the cores a process may
// use. A Slurm array job names its shard with `--shard slurm`.
#pragma once

#include <functional>
#include <string>
#include <utility>
#include <vector>

namespace fpc {

// "I/N" (0 <= I < N), or "slurm": I and N from the array job's environment
// (SLURM_ARRAY_TASK_ID and SLURM_ARRAY_TASK_COUNT, or MIN / MAX / STEP when the array has a step
// or the count is missing). Throws std::invalid_argument naming what is wrong, also outside an
// array job. `getenv` is the environment (tests pass their own).
std::pair<int, int> parse_shard(const std::string& spec);
std::pair<int, int> parse_shard(const std::string& spec, const std::function<const char*(const char*)>& getenv);

// Checks that shard names ("I/N", one per merged input) are N distinct shards of one split:
// throws std::invalid_argument naming the missing or repeated ones (`what` opens the message).
void check_shards_complete(const std::vector<std::string>& shards, const std::string& what);

// The cores this process may run on: its CPU affinity (a Slurm allocation or taskset restricts it,
// as `nproc` counts), further limited by a cgroup v2 CPU quota (cpu.max, containers); >= 1.
int available_cores();

}  // namespace fpc
