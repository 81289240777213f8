// TFRecord files: each record is framed as
//   uint64 length | uint32 masked_crc32c(length bytes) | data[length] | uint32 masked_crc32c(data)
// little-endian. The reader memory-maps the file and hands out views; both CRCs are verified.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "core/atomic_file.h"

namespace fpc {

class MappedFile {
 public:
  // populate: map every page up front (fast for files read whole); otherwise pages fault in
  // as they are touched (better when only some records are used). With a buffer, the file is
  // read into it instead (faster still for files read whole; the views live as long as the
  // buffer's contents). Only regular files open. Throws DataError.
  explicit MappedFile(const std::string& path, bool populate = true, std::vector<char>* buffer = nullptr);
  ~MappedFile();
  MappedFile(const MappedFile&) = delete;
  MappedFile& operator=(const MappedFile&) = delete;
  std::string_view bytes() const { return {data_, size_}; }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
  const char* data_ = nullptr;
  std::size_t size_ = 0;
  bool mapped_ = false;
};

class TFRecordReader {
 public:
  explicit TFRecordReader(const std::string& path, bool populate = true, std::vector<char>* buffer = nullptr);

  // Reads the next record into `record` (a view into the mapped file) and returns true, or
  // returns false at the end of the file. verify_data = false skips the data CRC (the length CRC
  // is always checked), for records the caller will not use. Throws DataError naming the file,
  // record index and byte offset on a truncated record or a CRC mismatch.
  bool next(std::string_view& record, bool verify_data = true);

  // For a view next() returned with verify_data = false (the mapping still open): true when its
  // data CRC, which follows it in the file, matches. Safe to call from any thread.
  static bool data_intact(std::string_view record);

  // After a DataError: true when only the record's data was bad (a data CRC mismatch) and next()
  // can go on with the following record; false when the framing is lost.
  bool resumable() const { return resumable_; }
  std::size_t record_index() const { return index_; }      // of the record last returned
  std::uint64_t record_offset() const { return offset_; }  // its byte offset in the file
  const std::string& path() const { return file_.path(); }
  std::uint64_t size() const { return file_.bytes().size(); }

 private:
  MappedFile file_;
  std::uint64_t pos_ = 0;
  std::uint64_t offset_ = 0;
  std::size_t index_ = static_cast<std::size_t>(-1);
  bool resumable_ = true;
};

// Writes records atomically: the file appears under its name only after commit().
class TFRecordWriter {
 public:
  explicit TFRecordWriter(std::string path) : file_(std::move(path)) {}
  void write(std::string_view record);
  void commit() { file_.commit(); }
  std::size_t records() const { return records_; }

 private:
  AtomicFile file_;
  std::size_t records_ = 0;
};

}  // namespace fpc
