// Errors about bad input data. The message always names where: the file, the record or byte
// offset, and the field, so a user can find the bad bytes.
#pragma once

#include <stdexcept>
#include <string>

namespace fpc {

class DataError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

}  // namespace fpc
