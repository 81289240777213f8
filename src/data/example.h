// A tf.train.Example read through Debian's libprotobuf (schema: proto/example.proto), lazily:
// the record's feature map is indexed with protobuf's wire-format reader, and only the features
// asked for are parsed (as tensorflow::Feature messages). An RLDS episode carries every camera
// and a language embedding per step, most of which a given job never looks at.
// Typed look-ups throw DataError naming the record and the feature key.
#pragma once

#include <google/protobuf/arena.h>

#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "data/proto/example.pb.h"

namespace fpc {

class ExampleRecord {
 public:
  // Indexes one serialized Example (the bytes must outlive this record's use); `where` (file
  // and record) prefixes every error. Throws DataError when the bytes are not an Example.
  void parse(std::string_view bytes, std::string where);

  bool has(std::string_view key) const;
  std::span<const float> floats(std::string_view key);
  std::span<const std::int64_t> int64s(std::string_view key);
  // The bytes list of a feature, mutable so callers can move large values (images) out.
  google::protobuf::RepeatedPtrField<std::string>& bytes(std::string_view key);
  const std::string& where() const { return where_; }
  std::vector<std::string_view> keys() const;

 private:
  struct Entry {
    std::string_view key, value;  // value: the serialized Feature
    tensorflow::Feature* parsed = nullptr;
  };
  tensorflow::Feature& feature(std::string_view key, tensorflow::Feature::KindCase kind);
  google::protobuf::Arena arena_;
  std::vector<Entry> entries_;
  std::string where_;
};

std::string_view kind_name(tensorflow::Feature::KindCase kind);

}  // namespace fpc
