#include "data/crc32c.h"

#include <array>
#include <cstring>

#if defined(__x86_64__)
#include <nmmintrin.h>
#endif

namespace fpc {

namespace {

constexpr std::uint32_t kPoly = 0x82f63b78u;  // reflected Castagnoli polynomial

using Tables = std::array<std::array<std::uint32_t, 256>, 8>;

constexpr Tables make_tables() {
  Tables t{};
  for (std::uint32_t i = 0; i < 256; ++i) {
    std::uint32_t c = i;
    for (int k = 0; k < 8; ++k) c = (c >> 1) ^ ((c & 1u) ? kPoly : 0u);
    t[0][i] = c;
  }
  for (std::uint32_t i = 0; i < 256; ++i)
    for (int s = 1; s < 8; ++s) t[s][i] = (t[s - 1][i] >> 8) ^ t[0][t[s - 1][i] & 0xffu];
  return t;
}

constexpr Tables kTables = make_tables();

// crc(A || B) = crc(A) * x^(8|B|) mod P  xor  crc(B), in the reflected bit order (zlib's
// crc32_combine, for the Castagnoli polynomial). x^(2^k) mod P is tabulated, so a shift costs
// one GF(2) multiplication per set bit of |B|.
std::uint32_t multiply_mod_p(std::uint32_t a, std::uint32_t b) {
  std::uint32_t m = 1u << 31, p = 0;
  for (;;) {
    if (a & m) {
      p ^= b;
      if ((a & (m - 1)) == 0) break;
    }
    m >>= 1;
    b = (b & 1u) ? (b >> 1) ^ kPoly : b >> 1;
  }
  return p;
}

using PowerTable = std::array<std::uint32_t, 32>;
const PowerTable kX2n = [] {
  PowerTable t{};
  std::uint32_t p = 1u << 30;  // x^1
  t[0] = p;
  for (int n = 1; n < 32; ++n) t[n] = p = multiply_mod_p(p, p);
  return t;
}();

// x^(n * 2^k) mod P
std::uint32_t x2n_mod_p(std::size_t n, unsigned k) {
  std::uint32_t p = 1u << 31;  // x^0
  for (; n; n >>= 1, ++k)
    if (n & 1u) p = multiply_mod_p(kX2n[k & 31], p);
  return p;
}

std::uint32_t crc32c_combine(std::uint32_t crc1, std::uint32_t crc2, std::size_t len2) {
  return multiply_mod_p(x2n_mod_p(len2, 3), crc1) ^ crc2;
}

#if defined(__x86_64__)
// The crc32 instruction has a 3-cycle latency and 1-cycle throughput: three independent streams
// over thirds of a large buffer keep it busy; their CRCs are combined at the end.
__attribute__((target("sse4.2"))) std::uint32_t crc32c_sse42_one(const unsigned char* p, std::size_t n) {
  std::uint64_t c = 0xffffffffu;
  for (; n >= 8; p += 8, n -= 8) {
    std::uint64_t word;
    std::memcpy(&word, p, 8);
    c = _mm_crc32_u64(c, word);
  }
  std::uint32_t c32 = static_cast<std::uint32_t>(c);
  while (n--) c32 = _mm_crc32_u8(c32, *p++);
  return c32 ^ 0xffffffffu;
}

__attribute__((target("sse4.2"))) std::uint32_t crc32c_sse42(const unsigned char* p, std::size_t n) {
  constexpr std::size_t kMinSplit = 4096;
  if (n < kMinSplit) return crc32c_sse42_one(p, n);
  const std::size_t third = (n / 3) & ~std::size_t{7};
  const unsigned char* p1 = p + third;
  const unsigned char* p2 = p + 2 * third;
  std::uint64_t c0 = 0xffffffffu, c1 = 0xffffffffu, c2 = 0xffffffffu;
  for (std::size_t i = 0; i < third; i += 8) {
    std::uint64_t w0, w1, w2;
    std::memcpy(&w0, p + i, 8);
    std::memcpy(&w1, p1 + i, 8);
    std::memcpy(&w2, p2 + i, 8);
    c0 = _mm_crc32_u64(c0, w0);
    c1 = _mm_crc32_u64(c1, w1);
    c2 = _mm_crc32_u64(c2, w2);
  }
  // The third stream also covers the tail beyond 3 * third.
  std::uint32_t t2 = static_cast<std::uint32_t>(c2);
  const unsigned char* q = p2 + third;
  std::size_t rest = n - 3 * third;
  for (; rest >= 8; q += 8, rest -= 8) {
    std::uint64_t w;
    std::memcpy(&w, q, 8);
    t2 = static_cast<std::uint32_t>(_mm_crc32_u64(t2, w));
  }
  while (rest--) t2 = _mm_crc32_u8(t2, *q++);
  const std::uint32_t r0 = static_cast<std::uint32_t>(c0) ^ 0xffffffffu;
  const std::uint32_t r1 = static_cast<std::uint32_t>(c1) ^ 0xffffffffu;
  const std::uint32_t r2 = t2 ^ 0xffffffffu;
  return crc32c_combine(crc32c_combine(r0, r1, third), r2, n - 2 * third);
}
#endif

const bool kHardware = [] {
#if defined(__x86_64__)
  return __builtin_cpu_supports("sse4.2") != 0;
#else
  return false;
#endif
}();

}  // namespace

std::uint32_t crc32c_portable(const void* data, std::size_t n) {
  const auto* p = static_cast<const unsigned char*>(data);
  std::uint32_t c = 0xffffffffu;
  while (n >= 8) {
    std::uint32_t lo, hi;
    std::memcpy(&lo, p, 4);
    std::memcpy(&hi, p + 4, 4);
    lo ^= c;
    c = kTables[7][lo & 0xff] ^ kTables[6][(lo >> 8) & 0xff] ^ kTables[5][(lo >> 16) & 0xff] ^ kTables[4][lo >> 24] ^
        kTables[3][hi & 0xff] ^ kTables[2][(hi >> 8) & 0xff] ^ kTables[1][(hi >> 16) & 0xff] ^ kTables[0][hi >> 24];
    p += 8;
    n -= 8;
  }
  while (n--) c = (c >> 8) ^ kTables[0][(c ^ *p++) & 0xffu];
  return c ^ 0xffffffffu;
}

bool crc32c_hardware_available() { return kHardware; }

std::uint32_t crc32c(const void* data, std::size_t size) {
#if defined(__x86_64__)
  if (kHardware) return crc32c_sse42(static_cast<const unsigned char*>(data), size);
#endif
  return crc32c_portable(data, size);
}

}  // namespace fpc
