// Shared includes, the FFI namespace and the generated layout of the Python/C++ contract.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <type_traits>
#include <vector>

#include "xla/ffi/api/ffi.h"
#include "gearpd_layout.h"  // generated from gearpd_jax/engine/layout.py by the build

namespace ffi = xla::ffi;
