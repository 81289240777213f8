#include "data/lerobot_query.h"

#include <cmath>
#include <cstdio>
#include <stdexcept>

#include "core/error.h"
#include "core/module.h"

namespace fpc {

const LeRobotApi& lerobot_api() {
  static const LeRobotApi* loaded = [] {
    try {
      return reinterpret_cast<const LeRobotApi* (*)()>(load_module_entry("lerobot", "fpc_lerobot_api"))();
    } catch (const std::runtime_error& e) {
      throw DataError(std::string("LeRobot support (parquet through DuckDB, video through libav): ") + e.what() +
                      "; scripts/setup.sh fetches DuckDB and builds the module");
    }
  }();
  return *loaded;
}

std::string sql_literal(const std::string& s) {
  std::string out = "'";
  for (char c : s) out += c == '\'' ? std::string("''") : std::string(1, c);
  return out + "'";
}

std::string sql_ident(const std::string& s) {
  std::string out = "\"";
  for (char c : s) out += c == '"' ? std::string("\"\"") : std::string(1, c);
  return out + "\"";
}

void lerobot_query(const std::string& sql, QueryTable& out, const std::string& where) {
  try {
    lerobot_api().query(sql, out);
  } catch (const DataError&) {
    throw;
  } catch (const std::exception& e) {
    std::string why = e.what();  // DuckDB's message, without the SQL it quotes after it
    if (const std::size_t cut = why.find("\n"); cut != std::string::npos) why.resize(cut);
    if (why.find("No magic bytes") != std::string::npos) why += " (truncated, or not parquet)";
    throw DataError(where + ": " + why);
  }
}

std::map<std::string, std::string> parquet_columns(const std::string& file, const std::string& where) {
  QueryTable t;
  lerobot_query("DESCRIBE SELECT * FROM read_parquet(" + sql_literal(file) + ")", t, where);
  const QueryColumn* name = t.find("column_name");
  const QueryColumn* type = t.find("column_type");
  if (!name || !type) throw DataError(where + ": DuckDB's DESCRIBE returned no column_name/column_type");
  std::map<std::string, std::string> columns;
  for (std::int64_t r = 0; r < t.rows; ++r) columns[name->texts[r]] = type->texts[r];
  return columns;
}

std::int64_t parquet_rows(const std::string& file, const std::string& where_sql, const std::string& where) {
  QueryTable t;
  lerobot_query("SELECT COUNT(*) FROM read_parquet(" + sql_literal(file) + ")" + where_sql, t, where);
  if (t.rows != 1 || t.columns.size() != 1) throw DataError(where + ": DuckDB's COUNT(*) returned no count");
  return index_of(t.columns[0].numbers[0], where, "the row count");
}

std::int64_t index_of(double v, const std::string& where, const std::string& field) {
  if (!(v >= 0 && v <= 9007199254740992.0) || v != std::floor(v)) {
    char text[64];
    std::snprintf(text, sizeof text, std::isfinite(v) && v == std::floor(v) ? "%.0f" : "%.17g", v);
    throw DataError(where + ": " + field + " " + text + " is not an index (a whole number from 0)");
  }
  return static_cast<std::int64_t>(v);
}

}  // namespace fpc
