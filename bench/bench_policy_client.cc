// fpc's openpi websocket client in a tight loop, for bench/policy_latency.py: the same calls
// `fpc eval --policy ws://` makes each step (the spec's observation encoded and packed, one
// request, the answer unpacked and decoded into actions), against a server the script started.
// Usage: bench_policy_client URL [SPEC=fpc] [SIZE=128] [IMAGE.rgb]
// URL: ws://HOST:PORT (openpi), http://HOST:PORT/act (OpenVLA) or http://HOST:PORT/api/inference
// (CogACT); IMAGE.rgb: SIZE x SIZE x 3 raw bytes for every camera (default: random pixels).
// Reads a count N per line on standard input, makes N calls and prints their latencies in
// milliseconds on one line, so a script can alternate it with another client call for call.
#include <chrono>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <iterator>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "policy/remote_policy.h"

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: %s URL [SPEC=fpc] [SIZE=128] [IMAGE.rgb]\n", argv[0]);
    return 2;
  }
  try {
    fpc::policy::RemoteOptions options;
    options.spec = argc > 2 ? argv[2] : "fpc";
    const int size = argc > 3 ? std::stoi(argv[3]) : 128;
    auto policy = fpc::policy::make_remote_policy(argv[1], options);
    std::mt19937 rng(0);
    std::vector<std::vector<std::uint8_t>> images(2, std::vector<std::uint8_t>(3 * size * size));
    for (auto& im : images)
      for (auto& b : im) b = static_cast<std::uint8_t>(rng());
    if (argc > 4) {
      std::ifstream f(argv[4], std::ios::binary);
      std::vector<char> raw((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
      if (raw.size() != images[0].size())
        throw std::invalid_argument(std::string(argv[4]) + ": " + std::to_string(raw.size()) + " bytes, expected " +
                                    std::to_string(images[0].size()));
      for (auto& im : images) std::copy(raw.begin(), raw.end(), im.begin());
    }
    fpc::learn::PolicyObservation obs;
    for (const auto& im : images) obs.images.push_back(im.data());
    obs.width = obs.height = size;
    obs.instruction = "put the blue block on the cyan plate";
    std::string line;
    std::uint64_t seed = 1;
    while (std::getline(std::cin, line)) {
      const int n = std::stoi(line);
      std::string out;
      for (int i = 0; i < n; ++i) {
        const auto t = std::chrono::steady_clock::now();
        policy->predict(obs, seed);
        const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t).count();
        char buf[32];
        std::snprintf(buf, sizeof buf, "%s%.4f", i ? " " : "", ms);
        out += buf;
      }
      std::cout << out << std::endl;
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_policy_client: %s\n", e.what());
    return 1;
  }
  return 0;
}
