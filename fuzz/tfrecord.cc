// libFuzzer: the TFRecord reader on any file: every record's framing and data CRC. A bad file is
// a DataError naming the record and offset, never a crash or an endless loop.
#include "data/tfrecord.h"

#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <exception>
#include <string>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const std::string path = "/dev/shm/fpc_fuzz_tfrecord." + std::to_string(::getpid());
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) return 0;
  std::fwrite(data, 1, size, f);
  std::fclose(f);
  for (int buffered = 0; buffered < 2; ++buffered) {
    std::vector<char> buffer;
    try {
      fpc::TFRecordReader reader(path, true, buffered ? &buffer : nullptr);
      std::string_view record;
      while (reader.next(record, /*verify_data=*/false)) (void)fpc::TFRecordReader::data_intact(record);
    } catch (const std::exception&) {
    }
  }
  return 0;
}
