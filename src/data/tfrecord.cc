#include "data/tfrecord.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include "core/error.h"
#include "data/crc32c.h"

namespace fpc {

MappedFile::MappedFile(const std::string& path, bool populate, std::vector<char>* buffer) : path_(path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC | O_NONBLOCK);
  if (fd < 0) throw DataError("cannot open '" + path + "': " + std::strerror(errno));
  struct stat st {};
  if (::fstat(fd, &st) != 0) {
    const int err = errno;
    ::close(fd);
    throw DataError("cannot stat '" + path + "': " + std::strerror(err));
  }
  if (!S_ISREG(st.st_mode)) {  // a FIFO or a device would block or never end
    ::close(fd);
    throw DataError("'" + path + "' is not a regular file");
  }
  size_ = static_cast<std::size_t>(st.st_size);
  if (size_ > 0 && buffer) {
    // Read into the caller's buffer: on 2 cores, 100 cached 3.5 MB shards took 0.34 s this way
    // against 0.46 s mapped with MAP_POPULATE (page-table set-up and tear-down per file), and a
    // buffer kept across files faults its pages in once.
    if (buffer->size() < size_) buffer->resize(size_);
    std::size_t done = 0;
    while (done < size_) {
      const ssize_t n = ::read(fd, buffer->data() + done, size_ - done);
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) {
        const int err = n < 0 ? errno : EIO;
        ::close(fd);
        throw DataError("cannot read '" + path + "': " + (n < 0 ? std::strerror(err) : "the file shrank"));
      }
      done += static_cast<std::size_t>(n);
    }
    data_ = buffer->data();
  } else if (size_ > 0) {
    // MAP_POPULATE maps the (usually cached) file in one go instead of one page fault per page.
    void* p = ::mmap(nullptr, size_, PROT_READ, MAP_PRIVATE | (populate ? MAP_POPULATE : 0), fd, 0);
    if (p == MAP_FAILED) {
      const int err = errno;
      ::close(fd);
      throw DataError("cannot map '" + path + "': " + std::strerror(err));
    }
    ::madvise(p, size_, MADV_SEQUENTIAL);  // advice values are not flags: one call each
    data_ = static_cast<const char*>(p);
    mapped_ = true;
  }
  ::close(fd);
}

MappedFile::~MappedFile() {
  if (mapped_) ::munmap(const_cast<char*>(data_), size_);
}

namespace {
std::uint64_t load_u64(const char* p) {
  std::uint64_t v;
  std::memcpy(&v, p, 8);
  return v;
}
std::uint32_t load_u32(const char* p) {
  std::uint32_t v;
  std::memcpy(&v, p, 4);
  return v;
}
}  // namespace

TFRecordReader::TFRecordReader(const std::string& path, bool populate, std::vector<char>* buffer)
    : file_(path, populate, buffer) {}

bool TFRecordReader::next(std::string_view& record, bool verify_data) {
  const std::string_view bytes = file_.bytes();
  if (pos_ == bytes.size()) return false;
  offset_ = pos_;
  ++index_;
  auto where = [&] {
    return "'" + file_.path() + "' record " + std::to_string(index_) + " at byte " + std::to_string(offset_);
  };
  resumable_ = false;
  // A bad header loses the framing: the rest of the file cannot be read.
  auto broken = [&](const std::string& why) {
    pos_ = bytes.size();
    throw DataError(where() + ": " + why);
  };
  const std::uint64_t left = bytes.size() - pos_;
  if (left < 12) broken("truncated record header (" + std::to_string(left) + " bytes left, need 12)");
  const char* p = bytes.data() + pos_;
  const std::uint64_t length = load_u64(p);
  if (masked_crc32c(p, 8) != load_u32(p + 8)) broken("length CRC mismatch (corrupt header)");
  if (length > left - 12 || left - 12 - length < 4)
    broken("truncated record (length " + std::to_string(length) + ", " + std::to_string(left - 12) + " bytes left)");
  const char* data = p + 12;
  pos_ += 12 + length + 4;
  resumable_ = true;
  if (verify_data && masked_crc32c(data, length) != load_u32(data + length))
    throw DataError(where() + ": data CRC mismatch (corrupt record)");
  record = std::string_view(data, length);
  return true;
}

bool TFRecordReader::data_intact(std::string_view record) {
  return masked_crc32c(record.data(), record.size()) == load_u32(record.data() + record.size());
}

void TFRecordWriter::write(std::string_view record) {
  char header[12];
  const std::uint64_t length = record.size();
  std::memcpy(header, &length, 8);
  const std::uint32_t length_crc = masked_crc32c(header, 8);
  std::memcpy(header + 8, &length_crc, 4);
  const std::uint32_t data_crc = masked_crc32c(record.data(), record.size());
  char footer[4];
  std::memcpy(footer, &data_crc, 4);
  file_.write(std::string_view(header, 12));
  file_.write(record);
  file_.write(std::string_view(footer, 4));
  ++records_;
}

}  // namespace fpc
