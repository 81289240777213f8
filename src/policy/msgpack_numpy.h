// openpi's wire format (openpi_client/msgpack_numpy.py): msgpack maps whose numpy arrays are
// maps with *bin* keys {b"__ndarray__": true, b"data": bytes, b"dtype": "<f4", b"shape": [..]}
// and numpy scalars {b"__npgeneric__": true, b"data": x, b"dtype": ...}. Value is the decoded
// tree; pack()/unpack() convert it to and from bytes with msgpack-cxx.
#pragma once

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

namespace fpc::policy {

// A numpy array: raw little-endian bytes, a dtype string ("<f4", "|u1", ...) and a shape.
struct NdArray {
  std::string dtype;
  std::vector<std::int64_t> shape;
  std::string data;

  std::size_t size() const;  // elements (the product of the shape); std::length_error when it overflows
  // Element i as a double; throws naming `what` for dtypes other than b1, u1/2/4/8, i1/2/4/8, f4/8.
  std::vector<double> to_doubles(const std::string& what) const;
  static NdArray from_doubles(const std::vector<double>& v, std::vector<std::int64_t> shape, const std::string& dtype);
  static NdArray from_bytes(std::string bytes, std::vector<std::int64_t> shape);  // |u1
};

struct Value {
  enum class Kind { kNil, kBool, kInt, kFloat, kString, kBinary, kArray, kMap, kNdArray };
  Kind kind = Kind::kNil;
  bool b = false;
  std::int64_t i = 0;
  double f = 0;
  std::string s;  // string or binary bytes
  std::vector<Value> items;
  std::vector<std::pair<std::string, Value>> map;  // keys as text (str and bin keys alike)
  NdArray array;

  static Value nil() { return {}; }
  static Value boolean(bool v);
  static Value integer(std::int64_t v);
  static Value number(double v);
  static Value string(std::string v);
  static Value ndarray(NdArray a);
  static Value object();                        // an empty map
  Value& set(const std::string& key, Value v);  // map: adds or replaces; returns *this
  const Value* find(const std::string& key) const;
  bool is_number() const { return kind == Kind::kInt || kind == Kind::kFloat; }
  double as_double() const;  // int, float or bool
  std::string kind_name() const;
};

// The bytes of one element of a numpy dtype string ("<f4": 4, "<U1": 4, "|S3": 3); 0 when numpy
// would not write it.
std::size_t dtype_width(const std::string& dtype);
std::string shape_text(const std::vector<std::int64_t>& shape);  // "[16, 7]"

std::string pack(const Value& v);
// The same bytes into `out` (replacing what it held, keeping its capacity: a caller that packs
// every step reuses one buffer).
void pack(const Value& v, std::string& out);
// Throws std::runtime_error naming `what` when the bytes are not one msgpack object.
Value unpack(const std::string& bytes, const std::string& what);

}  // namespace fpc::policy
