#include "data/example.h"

#include <google/protobuf/io/coded_stream.h>
#include <google/protobuf/wire_format_lite.h>

#include "core/error.h"

namespace fpc {

using google::protobuf::io::CodedInputStream;
using WFL = google::protobuf::internal::WireFormatLite;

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

namespace {

constexpr std::uint32_t kLengthDelimited(int field) {
  return static_cast<std::uint32_t>(field << 3 | WFL::WIRETYPE_LENGTH_DELIMITED);
}

// Reads a length-delimited field's payload as a view into `base`.
bool read_view(CodedInputStream& in, const char* base, std::string_view& out) {
  std::uint32_t length = 0;
  if (!in.ReadVarint32(&length)) return false;
  const int at = in.CurrentPosition();
  if (!in.Skip(static_cast<int>(length))) return false;
  out = std::string_view(base + at, length);
  return true;
}

}  // namespace

void ExampleRecord::parse(std::string_view bytes, std::string where) {
  where_ = std::move(where);
  entries_.clear();
  arena_.Reset();
  auto bad = [&] { throw DataError(where_ + ": not a valid tf.train.Example protobuf"); };
  const auto* base = reinterpret_cast<const std::uint8_t*>(bytes.data());
  // Example { Features features = 1; }  Features { map<string, Feature> feature = 1; }
  // A map entry is a message { string key = 1; Feature value = 2; }.
  CodedInputStream example(base, static_cast<int>(bytes.size()));
  example.SetTotalBytesLimit(INT32_MAX);
  while (const std::uint32_t tag = example.ReadTag()) {
    if (tag != kLengthDelimited(1)) {
      if (!WFL::SkipField(&example, tag)) bad();
      continue;
    }
    std::string_view features;
    if (!read_view(example, bytes.data(), features)) bad();
    CodedInputStream map(reinterpret_cast<const std::uint8_t*>(features.data()), static_cast<int>(features.size()));
    while (const std::uint32_t mtag = map.ReadTag()) {
      if (mtag != kLengthDelimited(1)) {
        if (!WFL::SkipField(&map, mtag)) bad();
        continue;
      }
      std::string_view entry_bytes;
      if (!read_view(map, features.data(), entry_bytes)) bad();
      CodedInputStream entry(reinterpret_cast<const std::uint8_t*>(entry_bytes.data()),
                             static_cast<int>(entry_bytes.size()));
      Entry e;
      while (const std::uint32_t etag = entry.ReadTag()) {
        if (etag == kLengthDelimited(1)) {
          if (!read_view(entry, entry_bytes.data(), e.key)) bad();
        } else if (etag == kLengthDelimited(2)) {
          if (!read_view(entry, entry_bytes.data(), e.value)) bad();
        } else if (!WFL::SkipField(&entry, etag)) {
          bad();
        }
      }
      if (!entry.ConsumedEntireMessage()) bad();
      // A repeated key in a protobuf map: the last one wins, as in a full parse.
      bool replaced = false;
      for (Entry& old : entries_)
        if (old.key == e.key) {
          old = e;
          replaced = true;
        }
      if (!replaced) entries_.push_back(e);
    }
    if (!map.ConsumedEntireMessage()) bad();
  }
  if (!example.ConsumedEntireMessage()) bad();
}

bool ExampleRecord::has(std::string_view key) const {
  for (const Entry& e : entries_)
    if (e.key == key) return true;
  return false;
}

std::vector<std::string_view> ExampleRecord::keys() const {
  std::vector<std::string_view> k;
  for (const Entry& e : entries_) k.push_back(e.key);
  return k;
}

tensorflow::Feature& ExampleRecord::feature(std::string_view key, tensorflow::Feature::KindCase kind) {
  for (Entry& e : entries_) {
    if (e.key != key) continue;
    if (!e.parsed) {
      e.parsed = google::protobuf::Arena::CreateMessage<tensorflow::Feature>(&arena_);
      if (!e.parsed->ParseFromArray(e.value.data(), static_cast<int>(e.value.size())))
        throw DataError(where_ + ": feature '" + std::string(key) + "' is not a valid tf.train.Feature");
    }
    if (e.parsed->kind_case() != kind)
      throw DataError(where_ + ": feature '" + std::string(key) + "' is " +
                      std::string(kind_name(e.parsed->kind_case())) + ", expected " + std::string(kind_name(kind)));
    return *e.parsed;
  }
  throw DataError(where_ + ": missing feature '" + std::string(key) + "'");
}

std::span<const float> ExampleRecord::floats(std::string_view key) {
  const auto& v = feature(key, tensorflow::Feature::kFloatList).float_list().value();
  return {v.data(), static_cast<std::size_t>(v.size())};
}

std::span<const std::int64_t> ExampleRecord::int64s(std::string_view key) {
  const auto& v = feature(key, tensorflow::Feature::kInt64List).int64_list().value();
  return {reinterpret_cast<const std::int64_t*>(v.data()), static_cast<std::size_t>(v.size())};
}

google::protobuf::RepeatedPtrField<std::string>& ExampleRecord::bytes(std::string_view key) {
  return *feature(key, tensorflow::Feature::kBytesList).mutable_bytes_list()->mutable_value();
}

}  // namespace fpc
