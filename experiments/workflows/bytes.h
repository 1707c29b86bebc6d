// Values as their bytes, bit-exact (memcpy), for the formats that carry them between processes
// and files: the verify checkpoint and its MPI gather (verify_campaign.cpp), the tune ranks'
// messages (tune_ranks.cpp). Little-endian machines only (checked).
#pragma once

#include <bit>
#include <cstring>
#include <string>
#include <type_traits>

namespace quadtune::bytes {

static_assert(std::endian::native == std::endian::little, "the formats are little-endian");

template <class T>
void put(std::string& out, const T& v) {
  static_assert(std::is_trivially_copyable_v<T>);
  out.append(reinterpret_cast<const char*>(&v), sizeof(T));
}

template <class T>
T take(const char*& p) {
  static_assert(std::is_trivially_copyable_v<T>);
  T v;
  std::memcpy(&v, p, sizeof(T));
  p += sizeof(T);
  return v;
}

}  // namespace quadtune::bytes
