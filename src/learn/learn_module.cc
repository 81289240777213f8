// The entry point of libfpc_learn.so.
#include "learn/learn_functions.h"

extern "C" const fpc::learn::LearnApi* fpc_learn_api() {
  using namespace fpc::learn;
  static const LearnApi api{&train_policy, &train_supervisor, &load_policy, &load_torchscript_policy, &load_supervisor};
  return &api;
}
