#include "policy/msgpack_numpy.h"

#include <cstring>
#include <msgpack.hpp>
#include <stdexcept>

namespace fpc::policy {

namespace {

template <typename T>
void append(std::vector<double>& out, const std::string& data) {
  const std::size_t n = data.size() / sizeof(T);
  out.reserve(n);
  for (std::size_t i = 0; i < n; ++i) {
    T v;
    std::memcpy(&v, data.data() + i * sizeof(T), sizeof(T));
    out.push_back(static_cast<double>(v));
  }
}

}  // namespace

// An order character (<, >, |, =), a kind and a count; the count is bytes for b, i, u, f, c, S
// and V, and characters of 4 bytes for U ("<U1" holds 4 bytes an element).

std::size_t dtype_width(const std::string& dtype) {
  if (dtype.size() < 3 || dtype.size() > 12 || std::string("<>|=").find(dtype[0]) == std::string::npos) return 0;
  std::size_t n = 0;
  for (std::size_t i = 2; i < dtype.size(); ++i) {
    if (dtype[i] < '0' || dtype[i] > '9') return 0;
    n = n * 10 + static_cast<std::size_t>(dtype[i] - '0');
  }
  switch (dtype[1]) {
    case 'b':
    case 'i':
    case 'u':
    case 'f':
    case 'c':
    case 'S':
    case 'V':
      return n;
    case 'U':
      return 4 * n;  // n < 10^10: no overflow
    default:
      return 0;
  }
}

namespace {

Value from_object(const msgpack::object& o, int depth);

Value map_from_object(const msgpack::object& o, int depth) {
  Value v = Value::object();
  const msgpack::object_map& m = o.via.map;
  for (std::uint32_t k = 0; k < m.size; ++k) {
    const msgpack::object& key = m.ptr[k].key;
    std::string name;
    if (key.type == msgpack::type::STR) {
      name.assign(key.via.str.ptr, key.via.str.size);
    } else if (key.type == msgpack::type::BIN) {
      name.assign(key.via.bin.ptr, key.via.bin.size);
    } else if (key.type == msgpack::type::POSITIVE_INTEGER) {
      name = std::to_string(key.via.u64);
    } else {
      throw std::runtime_error("a map key is neither text nor bytes");
    }
    v.map.emplace_back(std::move(name), from_object(m.ptr[k].val, depth + 1));
  }
  const Value* marker = v.find("__ndarray__");
  if (marker && marker->kind == Value::Kind::kBool && marker->b) {
    const Value* data = v.find("data");
    const Value* dtype = v.find("dtype");
    const Value* shape = v.find("shape");
    if (!data || (data->kind != Value::Kind::kBinary && data->kind != Value::Kind::kString))
      throw std::runtime_error("an __ndarray__ without 'data' bytes");
    if (!dtype || dtype->kind != Value::Kind::kString) throw std::runtime_error("an __ndarray__ without a 'dtype'");
    if (!shape || shape->kind != Value::Kind::kArray) throw std::runtime_error("an __ndarray__ without a 'shape'");
    NdArray a;
    a.dtype = dtype->s;
    for (const Value& d : shape->items) {
      if (d.kind != Value::Kind::kInt || d.i < 0) throw std::runtime_error("an __ndarray__ shape entry is not a size");
      a.shape.push_back(d.i);
    }
    a.data = data->s;
    const std::size_t width = dtype_width(a.dtype);
    if (width == 0) throw std::runtime_error("an __ndarray__ with dtype '" + a.dtype + "'");
    std::size_t bytes = 0;
    if (__builtin_mul_overflow(a.size(), width, &bytes) || a.data.size() != bytes)
      throw std::runtime_error("an __ndarray__ of dtype " + a.dtype + " (" + std::to_string(width) +
                               " bytes an element) and shape " + shape_text(a.shape) + " holds " +
                               std::to_string(a.data.size()) + " bytes");
    return Value::ndarray(std::move(a));
  }
  const Value* generic = v.find("__npgeneric__");
  if (generic && generic->kind == Value::Kind::kBool && generic->b) {
    const Value* data = v.find("data");
    if (!data) throw std::runtime_error("an __npgeneric__ without 'data'");
    return *data;
  }
  return v;
}

Value from_object(const msgpack::object& o, int depth) {
  if (depth > 64) throw std::runtime_error("nested deeper than 64 levels");
  switch (o.type) {
    case msgpack::type::NIL:
      return Value::nil();
    case msgpack::type::BOOLEAN:
      return Value::boolean(o.via.boolean);
    case msgpack::type::POSITIVE_INTEGER:
      return Value::integer(static_cast<std::int64_t>(o.via.u64));
    case msgpack::type::NEGATIVE_INTEGER:
      return Value::integer(o.via.i64);
    case msgpack::type::FLOAT32:
    case msgpack::type::FLOAT64:
      return Value::number(o.via.f64);
    case msgpack::type::STR:
      return Value::string(std::string(o.via.str.ptr, o.via.str.size));
    case msgpack::type::BIN: {
      Value v;
      v.kind = Value::Kind::kBinary;
      v.s.assign(o.via.bin.ptr, o.via.bin.size);
      return v;
    }
    case msgpack::type::ARRAY: {
      Value v;
      v.kind = Value::Kind::kArray;
      for (std::uint32_t k = 0; k < o.via.array.size; ++k)
        v.items.push_back(from_object(o.via.array.ptr[k], depth + 1));
      return v;
    }
    case msgpack::type::MAP:
      return map_from_object(o, depth);
    default:
      throw std::runtime_error("an unsupported msgpack type (ext)");
  }
}

// msgpack-cxx's packer writes to anything with write(data, size): here straight into the string
// that goes on the wire (no sbuffer grown by doubling and copied out).
struct StringSink {
  std::string* out;
  void write(const char* p, std::size_t n) { out->append(p, n); }
};
using Packer = msgpack::packer<StringSink>;

void pack_text(Packer& pk, const std::string& s) {
  pk.pack_str(static_cast<std::uint32_t>(s.size()));
  pk.pack_str_body(s.data(), static_cast<std::uint32_t>(s.size()));
}

void pack_bin(Packer& pk, const std::string& s) {
  pk.pack_bin(static_cast<std::uint32_t>(s.size()));
  pk.pack_bin_body(s.data(), static_cast<std::uint32_t>(s.size()));
}

void pack_value(Packer& pk, const Value& v) {
  switch (v.kind) {
    case Value::Kind::kNil:
      pk.pack_nil();
      break;
    case Value::Kind::kBool:
      v.b ? pk.pack_true() : pk.pack_false();
      break;
    case Value::Kind::kInt:
      pk.pack_int64(v.i);
      break;
    case Value::Kind::kFloat:
      pk.pack_double(v.f);
      break;
    case Value::Kind::kString:
      pack_text(pk, v.s);
      break;
    case Value::Kind::kBinary:
      pack_bin(pk, v.s);
      break;
    case Value::Kind::kArray:
      pk.pack_array(static_cast<std::uint32_t>(v.items.size()));
      for (const Value& x : v.items) pack_value(pk, x);
      break;
    case Value::Kind::kMap:
      pk.pack_map(static_cast<std::uint32_t>(v.map.size()));
      for (const auto& [k, x] : v.map) {
        pack_text(pk, k);
        pack_value(pk, x);
      }
      break;
    case Value::Kind::kNdArray:  // bin keys, as numpy's packer writes them
      pk.pack_map(4);
      pack_bin(pk, "__ndarray__");
      pk.pack_true();
      pack_bin(pk, "data");
      pack_bin(pk, v.array.data);
      pack_bin(pk, "dtype");
      pack_text(pk, v.array.dtype);
      pack_bin(pk, "shape");
      pk.pack_array(static_cast<std::uint32_t>(v.array.shape.size()));
      for (std::int64_t d : v.array.shape) pk.pack_int64(d);
      break;
  }
}

}  // namespace

std::size_t NdArray::size() const {
  std::size_t n = 1;
  for (std::int64_t d : shape) {
    if (d < 0 || __builtin_mul_overflow(n, static_cast<std::size_t>(d), &n))
      throw std::length_error("an array of shape " + shape_text(shape) + ": its size does not fit in 64 bits");
  }
  return n;
}

std::string shape_text(const std::vector<std::int64_t>& shape) {
  std::string out;
  for (std::int64_t d : shape) out += (out.empty() ? "" : ", ") + std::to_string(d);
  return "[" + out + "]";
}

std::vector<double> NdArray::to_doubles(const std::string& what) const {
  std::vector<double> out;
  if (dtype.size() < 3 || dtype[0] == '>')
    throw std::runtime_error(what + ": dtype '" + dtype + "' (expected a little-endian number type)");
  const std::string t = dtype.substr(1);
  if (t == "f4") {
    append<float>(out, data);
  } else if (t == "f8") {
    append<double>(out, data);
  } else if (t == "i1") {
    append<std::int8_t>(out, data);
  } else if (t == "i2") {
    append<std::int16_t>(out, data);
  } else if (t == "i4") {
    append<std::int32_t>(out, data);
  } else if (t == "i8") {
    append<std::int64_t>(out, data);
  } else if (t == "u1" || t == "b1") {
    append<std::uint8_t>(out, data);
  } else if (t == "u2") {
    append<std::uint16_t>(out, data);
  } else if (t == "u4") {
    append<std::uint32_t>(out, data);
  } else if (t == "u8") {
    append<std::uint64_t>(out, data);
  } else {
    throw std::runtime_error(what + ": dtype '" + dtype +
                             "' is not a number type fpc reads (f4, f8, i1-i8, u1-u8, b1)");
  }
  return out;
}

NdArray NdArray::from_doubles(const std::vector<double>& v, std::vector<std::int64_t> shape, const std::string& dtype) {
  NdArray a;
  a.dtype = dtype;
  a.shape = std::move(shape);
  if (a.size() != v.size()) throw std::invalid_argument("ndarray: shape does not match the values");
  if (dtype == "<f4") {
    a.data.resize(v.size() * 4);
    for (std::size_t i = 0; i < v.size(); ++i) {
      const float f = static_cast<float>(v[i]);
      std::memcpy(a.data.data() + 4 * i, &f, 4);
    }
  } else if (dtype == "<f8") {
    a.data.resize(v.size() * 8);
    std::memcpy(a.data.data(), v.data(), v.size() * 8);
  } else {
    throw std::invalid_argument("ndarray: dtype '" + dtype + "' (float32 <f4 or float64 <f8)");
  }
  return a;
}

NdArray NdArray::from_bytes(std::string bytes, std::vector<std::int64_t> shape) {
  NdArray a;
  a.dtype = "|u1";
  a.shape = std::move(shape);
  a.data = std::move(bytes);
  if (a.size() != a.data.size()) throw std::invalid_argument("ndarray: shape does not match the bytes");
  return a;
}

Value Value::boolean(bool x) {
  Value v;
  v.kind = Kind::kBool;
  v.b = x;
  return v;
}
Value Value::integer(std::int64_t x) {
  Value v;
  v.kind = Kind::kInt;
  v.i = x;
  return v;
}
Value Value::number(double x) {
  Value v;
  v.kind = Kind::kFloat;
  v.f = x;
  return v;
}
Value Value::string(std::string x) {
  Value v;
  v.kind = Kind::kString;
  v.s = std::move(x);
  return v;
}
Value Value::ndarray(NdArray a) {
  Value v;
  v.kind = Kind::kNdArray;
  v.array = std::move(a);
  return v;
}
Value Value::object() {
  Value v;
  v.kind = Kind::kMap;
  return v;
}

Value& Value::set(const std::string& key, Value v) {
  for (auto& [k, x] : map)
    if (k == key) {
      x = std::move(v);
      return *this;
    }
  map.emplace_back(key, std::move(v));
  return *this;
}

const Value* Value::find(const std::string& key) const {
  if (kind != Kind::kMap) return nullptr;
  for (const auto& [k, x] : map)
    if (k == key) return &x;
  return nullptr;
}

double Value::as_double() const {
  if (kind == Kind::kInt) return static_cast<double>(i);
  if (kind == Kind::kFloat) return f;
  if (kind == Kind::kBool) return b ? 1.0 : 0.0;
  throw std::runtime_error("expected a number, got " + kind_name());
}

std::string Value::kind_name() const {
  switch (kind) {
    case Kind::kNil:
      return "nil";
    case Kind::kBool:
      return "a bool";
    case Kind::kInt:
      return "an integer";
    case Kind::kFloat:
      return "a float";
    case Kind::kString:
      return "a string";
    case Kind::kBinary:
      return "bytes";
    case Kind::kArray:
      return "a list";
    case Kind::kMap:
      return "a map";
    case Kind::kNdArray:
      return "an array of dtype " + array.dtype;
  }
  return "?";
}

namespace {

// The bytes of the arrays and strings in `v`: what the packed message holds besides its headers.
std::size_t payload_bytes(const Value& v) {
  std::size_t n = v.s.size() + v.array.data.size();
  for (const Value& x : v.items) n += payload_bytes(x);
  for (const auto& [k, x] : v.map) n += k.size() + payload_bytes(x);
  return n;
}

}  // namespace

void pack(const Value& v, std::string& out) {
  out.clear();
  out.reserve(payload_bytes(v) + 1024);
  StringSink sink{&out};
  Packer pk(sink);
  pack_value(pk, v);
}

std::string pack(const Value& v) {
  std::string out;
  pack(v, out);
  return out;
}

Value unpack(const std::string& bytes, const std::string& what) {
  try {
    std::size_t offset = 0;
    // A header may claim any length (array32 of 2^32 entries in 5 bytes), and msgpack-cxx allocates
    // for the claim before reading the entries: every element takes at least one byte, so no
    // honest frame claims more elements or bytes than it has (found by fuzz/msgpack_numpy.cc).
    const std::size_t n = bytes.size();
    const msgpack::unpack_limit limit(/*array=*/n, /*map=*/n / 2, /*str=*/n, /*bin=*/n, /*ext=*/n, /*depth=*/64);
    msgpack::object_handle h = msgpack::unpack(bytes.data(), n, offset, nullptr, nullptr, limit);
    if (offset != bytes.size())
      throw std::runtime_error(std::to_string(bytes.size() - offset) + " bytes after the first object");
    return from_object(h.get(), 0);
  } catch (const std::exception& e) {
    throw std::runtime_error(what + ": not a msgpack-numpy message (" + e.what() + ")");
  }
}

}  // namespace fpc::policy
