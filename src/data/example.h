// A tf.train.Example parsed with Debian's libprotobuf (schema: proto/example.proto), with typed
// look-ups whose errors name the record and the feature key.
#pragma once

#include <google/protobuf/arena.h>

#include <cstdint>
#include <span>
#include <string>
#include <string_view>

#include "data/proto/example.pb.h"

namespace fpc {

class ExampleRecord {
 public:
  ExampleRecord();
  // Parses one serialized Example; `where` (file and record) prefixes every error.
  void parse(std::string_view bytes, std::string where);

  bool has(const std::string& key) const;
  std::span<const float> floats(const std::string& key) const;
  std::span<const std::int64_t> int64s(const std::string& key) const;
  // The bytes list of a feature, mutable so callers can move large values (images) out.
  google::protobuf::RepeatedPtrField<std::string>& bytes(const std::string& key);
  const std::string& where() const { return where_; }
  const tensorflow::Example& proto() const { return *example_; }

 private:
  const tensorflow::Feature& feature(const std::string& key, tensorflow::Feature::KindCase kind) const;
  google::protobuf::Arena arena_;
  tensorflow::Example* example_ = nullptr;
  std::string where_;
};

std::string_view kind_name(tensorflow::Feature::KindCase kind);

}  // namespace fpc
