// CRC-32C (Castagnoli), as TFRecord frames use it, with the SSE4.2 crc32 instruction where the
// CPU has it (checked once at run time) and a slicing-by-8 table otherwise.
#pragma once

#include <cstddef>
#include <cstdint>

namespace fpc {

std::uint32_t crc32c(const void* data, std::size_t size);
// The table implementation, exposed so tests can check both paths agree.
std::uint32_t crc32c_portable(const void* data, std::size_t size);
bool crc32c_hardware_available();

// TFRecord's masked CRC: ((crc >> 15) | (crc << 17)) + 0xa282ead8.
inline std::uint32_t mask_crc(std::uint32_t crc) { return ((crc >> 15) | (crc << 17)) + 0xa282ead8u; }
inline std::uint32_t masked_crc32c(const void* data, std::size_t size) { return mask_crc(crc32c(data, size)); }

}  // namespace fpc
