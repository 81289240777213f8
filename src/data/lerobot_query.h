// What the LeRobot reader and writer share: the LeRobot module (DuckDB and libav, loaded on first
// use), SQL quoting, parquet queries with errors that name the file, and the bounds of what fpc
// reads of a LeRobot dataset.
#pragma once

#include <cstdint>
#include <map>
#include <string>

#include "data/lerobot_module.h"

namespace fpc {

// What info.json may declare: episodes and tasks (DROID, among the largest, has 92,233 episodes).
inline constexpr std::int64_t kMaxLeRobotEpisodes = 10000000;

// The LeRobot module's entry points; DataError saying how to get it when it is missing.
const LeRobotApi& lerobot_api();

std::string sql_literal(const std::string& s);  // 'text', quotes doubled
std::string sql_ident(const std::string& s);    // "name", quotes doubled

// Runs `sql`; DuckDB's error (its first line) as a DataError naming `where`.
void lerobot_query(const std::string& sql, QueryTable& out, const std::string& where);
// The parquet file's columns and their DuckDB types.
std::map<std::string, std::string> parquet_columns(const std::string& file, const std::string& where);
// The number of rows of a parquet file (or of those `where_sql` keeps), before any is loaded.
std::int64_t parquet_rows(const std::string& file, const std::string& where_sql, const std::string& where);

// A count or index that came through DuckDB as a double: a whole number in [0, 2^53], or a
// DataError naming `where` and the field (a UBIGINT of 2^64 - 1 is no index, and casting it is undefined).
std::int64_t index_of(double v, const std::string& where, const std::string& field);

}  // namespace fpc
