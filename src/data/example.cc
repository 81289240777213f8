#include "data/example.h"

#include "core/error.h"

namespace fpc {

std::string_view kind_name(tensorflow::Feature::KindCase kind) {
  switch (kind) {
    case tensorflow::Feature::kBytesList:
      return "bytes_list";
    case tensorflow::Feature::kFloatList:
      return "float_list";
    case tensorflow::Feature::kInt64List:
      return "int64_list";
    default:
      return "empty";
  }
}

ExampleRecord::ExampleRecord() = default;

void ExampleRecord::parse(std::string_view bytes, std::string where) {
  where_ = std::move(where);
  arena_.Reset();
  example_ = google::protobuf::Arena::CreateMessage<tensorflow::Example>(&arena_);
  if (!example_->ParseFromArray(bytes.data(), static_cast<int>(bytes.size())))
    throw DataError(where_ + ": not a valid tf.train.Example protobuf");
}

bool ExampleRecord::has(const std::string& key) const { return example_->features().feature().contains(key); }

const tensorflow::Feature& ExampleRecord::feature(const std::string& key, tensorflow::Feature::KindCase kind) const {
  const auto& map = example_->features().feature();
  const auto it = map.find(key);
  if (it == map.end()) throw DataError(where_ + ": missing feature '" + key + "'");
  if (it->second.kind_case() != kind)
    throw DataError(where_ + ": feature '" + key + "' is " + std::string(kind_name(it->second.kind_case())) +
                    ", expected " + std::string(kind_name(kind)));
  return it->second;
}

std::span<const float> ExampleRecord::floats(const std::string& key) const {
  const auto& v = feature(key, tensorflow::Feature::kFloatList).float_list().value();
  return {v.data(), static_cast<std::size_t>(v.size())};
}

std::span<const std::int64_t> ExampleRecord::int64s(const std::string& key) const {
  const auto& v = feature(key, tensorflow::Feature::kInt64List).int64_list().value();
  return {reinterpret_cast<const std::int64_t*>(v.data()), static_cast<std::size_t>(v.size())};
}

google::protobuf::RepeatedPtrField<std::string>& ExampleRecord::bytes(const std::string& key) {
  feature(key, tensorflow::Feature::kBytesList);
  return *(*example_->mutable_features()->mutable_feature())[key].mutable_bytes_list()->mutable_value();
}

}  // namespace fpc
