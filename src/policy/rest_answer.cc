#include "policy/rest_answer.h"

#include <cmath>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "core/json_limits.h"
#include "core/strings.h"
#include "data/base64.h"
#include "policy/msgpack_numpy.h"

namespace fpc::policy {

namespace {

ActionValues json_numpy_actions(const nlohmann::json& j, std::size_t max_rows, const std::string& what) {
  NdArray a;
  const nlohmann::json& dtype = j.contains("dtype") ? j["dtype"] : nlohmann::json();
  const nlohmann::json& shape = j.contains("shape") ? j["shape"] : nlohmann::json();
  const nlohmann::json& data = j["__numpy__"];
  if (!dtype.is_string()) throw std::runtime_error(what + ": a json_numpy array without a 'dtype' string");
  if (!data.is_string()) throw std::runtime_error(what + ": a json_numpy array whose '__numpy__' is not base64 text");
  if (!shape.is_array() || shape.size() > 2)
    throw std::runtime_error(what + ": a json_numpy 'shape' of " + json_brief(shape) + " (expected [D] or [H, D])");
  for (const auto& d : shape) {
    if (!d.is_number_integer() || d.get<std::int64_t>() < 0)
      throw std::runtime_error(what + ": a json_numpy shape entry " + json_brief(d) + " is not a size");
    a.shape.push_back(d.get<std::int64_t>());
  }
  a.dtype = dtype.get<std::string>();
  ActionValues out;
  out.rows = a.shape.size() == 2 ? static_cast<std::size_t>(a.shape[0]) : 1;
  out.cols = a.shape.empty() ? 1 : static_cast<std::size_t>(a.shape.back());
  check_chunk_shape(out.rows, out.cols, max_rows, what);
  a.data = base64_decode(data.get<std::string>(), what + " __numpy__");
  out.values = a.to_doubles(what);
  if (out.values.size() != out.rows * out.cols || a.data.size() != out.values.size() * dtype_width(a.dtype))
    throw std::runtime_error(what + ": a json_numpy array of shape " + shape_text(a.shape) + " and dtype " + a.dtype +
                             " holds " + std::to_string(a.data.size()) + " bytes");
  return out;
}

double number(const nlohmann::json& x, const std::string& what) {
  if (x.is_boolean()) return x.get<bool>() ? 1.0 : 0.0;
  if (x.is_number()) return x.get<double>();
  if (x.is_null()) return std::nan("");  // Python's json writes NaN as NaN; nlohmann reads null
  throw std::runtime_error(what + ": an action value is " + json_brief(x));
}

}  // namespace

void check_chunk_shape(std::size_t rows, std::size_t cols, std::size_t max_rows, const std::string& what) {
  if (rows > max_rows)
    throw std::runtime_error(what + ": a chunk of " + std::to_string(rows) + " rows, more than the " +
                             std::to_string(max_rows) + " rows the policy spec allows (its action.max_rows)");
  if (cols > kMaxActionColumns)
    throw std::runtime_error(what + ": actions of " + std::to_string(cols) + " values a row, more than " +
                             std::to_string(kMaxActionColumns));
}

ActionValues rest_actions(const std::string& body, std::size_t max_rows, const std::string& what) {
  const nlohmann::json j = parse_json_bounded(body, what + ": the answer");
  if (j.is_string())
    throw std::runtime_error(what + ": the server answered \"" + truncate(j.get<std::string>(), 200) +
                             "\" (OpenVLA's server answers \"error\" when the request does not fit the model; its "
                             "log has the traceback)");
  if (j.is_object() && j.contains("__numpy__")) return json_numpy_actions(j, max_rows, what);
  if (!j.is_array() || j.empty())
    throw std::runtime_error(what + ": expected a list of action values, got " + json_brief(j));
  ActionValues out;
  if (j[0].is_array()) {
    out.rows = j.size();
    out.cols = j[0].size();
    check_chunk_shape(out.rows, out.cols, max_rows, what);
    for (const auto& r : j) {
      if (!r.is_array() || r.size() != out.cols) throw std::runtime_error(what + ": action rows of different lengths");
      for (const auto& x : r) out.values.push_back(number(x, what));
    }
  } else {
    out.rows = 1;
    out.cols = j.size();
    check_chunk_shape(out.rows, out.cols, max_rows, what);
    for (const auto& x : j) out.values.push_back(number(x, what));
  }
  return out;
}

}  // namespace fpc::policy
