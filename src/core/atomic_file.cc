#include "core/atomic_file.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "core/error.h"

namespace fpc {

namespace {
std::string temp_name(const std::string& path) {
  static std::atomic<unsigned> counter{0};
  return path + ".tmp." + std::to_string(::getpid()) + "." + std::to_string(counter++);
}

[[noreturn]] void fail(const std::string& what, const std::string& path) {
  throw std::runtime_error(what + " '" + path + "': " + std::strerror(errno));
}

// Writes all of data to fd (retrying short writes and EINTR); false with errno set on failure.
bool write_all(int fd, std::string_view data) {
  const char* p = data.data();
  std::size_t left = data.size();
  while (left > 0) {
    const ssize_t n = ::write(fd, p, left);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return false;
    p += n;
    left -= static_cast<std::size_t>(n);
  }
  return true;
}
}  // namespace

AtomicFile::AtomicFile(std::string path) : path_(std::move(path)), temp_(temp_name(path_)) {
  const std::filesystem::path parent = std::filesystem::path(path_).parent_path();
  if (!parent.empty()) std::filesystem::create_directories(parent);
  file_ = std::fopen(temp_.c_str(), "wb");
  if (!file_) fail("cannot create", temp_);
}

AtomicFile::~AtomicFile() {
  if (file_) {
    std::fclose(file_);
    std::remove(temp_.c_str());
  }
}

void AtomicFile::write(std::string_view data) {
  if (!file_) throw std::logic_error("AtomicFile: write after commit for '" + path_ + "'");
  if (!data.empty() && std::fwrite(data.data(), 1, data.size(), file_) != data.size()) fail("cannot write", temp_);
}

void AtomicFile::commit() {
  if (!file_) throw std::logic_error("AtomicFile: commit twice for '" + path_ + "'");
  std::FILE* f = file_;
  file_ = nullptr;
  if (std::fclose(f) != 0) {
    std::remove(temp_.c_str());
    fail("cannot write", temp_);
  }
  if (std::rename(temp_.c_str(), path_.c_str()) != 0) {
    std::remove(temp_.c_str());
    fail("cannot rename into place", path_);
  }
}

void write_file_atomic(const std::string& path, std::string_view data) {
#if defined(O_TMPFILE)
  // An unnamed file in the target's directory, linked under its name once written: atomic like
  // temp-then-rename, with one directory update instead of three.
  const std::filesystem::path target(path);
  const std::string dir = target.has_parent_path() ? target.parent_path().string() : ".";
  int fd = ::open(dir.c_str(), O_TMPFILE | O_WRONLY | O_CLOEXEC, 0644);
  if (fd < 0 && errno == ENOENT) {
    std::filesystem::create_directories(dir);
    fd = ::open(dir.c_str(), O_TMPFILE | O_WRONLY | O_CLOEXEC, 0644);
  }
  if (fd >= 0) {
    if (!write_all(fd, data)) {
      const int err = errno;
      ::close(fd);
      errno = err;
      fail("cannot write", path);
    }
    const std::string proc = "/proc/self/fd/" + std::to_string(fd);
    int rc = ::linkat(AT_FDCWD, proc.c_str(), AT_FDCWD, path.c_str(), AT_SYMLINK_FOLLOW);
    if (rc != 0 && errno == EEXIST) {
      // Replace atomically: link under a temporary name, then rename over the old file.
      const std::string temp = temp_name(path);
      rc = ::linkat(AT_FDCWD, proc.c_str(), AT_FDCWD, temp.c_str(), AT_SYMLINK_FOLLOW);
      if (rc == 0 && std::rename(temp.c_str(), path.c_str()) != 0) {
        std::remove(temp.c_str());
        rc = -1;
      }
    }
    const int err = errno;
    ::close(fd);
    if (rc == 0) return;
    if (err != ENOENT && err != EPERM && err != EXDEV) {  // else: no /proc; fall back below
      errno = err;
      fail("cannot link into place", path);
    }
  }
#endif
  AtomicFile f(path);
  f.write(data);
  f.commit();
}

void write_new_file(const std::string& path, std::string_view data) {
  int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
  if (fd < 0 && errno == ENOENT) {
    std::filesystem::create_directories(std::filesystem::path(path).parent_path());
    fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
  }
  if (fd < 0) {
    if (errno == EEXIST) return write_file_atomic(path, data);  // replaced atomically
    fail("cannot create", path);
  }
  if (!write_all(fd, data)) {
    const int err = errno;
    ::close(fd);
    ::unlink(path.c_str());
    errno = err;
    fail("cannot write", path);
  }
  if (::close(fd) != 0) {
    const int err = errno;
    ::unlink(path.c_str());
    errno = err;
    fail("cannot write", path);
  }
}

std::string read_file(const std::string& path) {
  // O_NONBLOCK: opening a FIFO must not wait for a writer; only regular files are read.
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC | O_NONBLOCK);
  if (fd < 0) throw DataError("cannot open '" + path + "': " + std::strerror(errno));
  struct stat st {};
  if (::fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
    ::close(fd);
    throw DataError("cannot read '" + path + "': not a regular file");
  }
  std::string out(static_cast<std::size_t>(st.st_size), '\0');
  std::size_t done = 0;
  while (true) {
    if (done == out.size()) out.resize(out.size() + 65536);  // the file grew since fstat
    const ssize_t n = ::read(fd, out.data() + done, out.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) {
      const int err = errno;
      ::close(fd);
      throw DataError("cannot read '" + path + "': " + std::strerror(err));
    }
    if (n == 0) break;
    done += static_cast<std::size_t>(n);
  }
  ::close(fd);
  out.resize(done);
  return out;
}

}  // namespace fpc
