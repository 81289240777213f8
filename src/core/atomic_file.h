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
std::string read_file(const std::string& path);  // throws DataError naming the file

}  // namespace fpc
