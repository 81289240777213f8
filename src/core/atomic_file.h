// Atomic file writes: data goes to a temporary file beside the target, which is renamed over the
// target only on commit(), so an interrupted run never leaves a partial file that looks complete.
#pragma once

#include <cstdio>
#include <string>
#include <string_view>

namespace fpc {

class AtomicFile {
 public:
  explicit AtomicFile(std::string path);  // creates parent directories; throws on failure
  ~AtomicFile();                          // removes the temporary file unless committed
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;

  void write(std::string_view data);
  void commit();  // flush, close, rename over the target
  const std::string& path() const { return path_; }

 private:
  std::string path_;
  std::string temp_;
  std::FILE* file_ = nullptr;
};

void write_file_atomic(const std::string& path, std::string_view data);
// A file that belongs to an output whose completeness another file marks (gen-data's images:
// fpc_failure.jsonl appears last): created in place in one system call, which on 2 cores took
// gen-data on 100 Bridge shards (7600 images) from 0.25 to 0.20 s against write_file_atomic. An
// existing file is replaced atomically; a failed write removes the file. Throws on failure.
void write_new_file(const std::string& path, std::string_view data);
std::string read_file(const std::string& path);  // throws DataError naming the file

}  // namespace fpc
