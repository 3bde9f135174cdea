// Stand-in for the struct-jit header that the Mitsuba wheel does not ship. mitsuba/core/struct.h
// (reached through mitsuba/render/mesh.h) needs only the type enumeration, with a Float16 value,
// and the type_id / type_v trait; no struct-jit class is laid out or called by the plugin, so the
// values below never reach compiled code. Do not include bitmap.h or tensor.h next to this file:
// they hold struct-jit objects whose layout this stand-in does not know.
#pragma once
#include <cstdint>

namespace struct_jit {

enum class Type : uint32_t { Int8, UInt8, Int16, UInt16, Int32, UInt32, Int64, UInt64, Float16, Float32, Float64, Invalid };

template <typename T> struct type_id { static constexpr Type value = Type::Invalid; };
template <typename T> constexpr Type type_v = type_id<T>::value;

}  // namespace struct_jit
