// Helpers shared by the joint-map tests (test_joint_map.cpp, test_joint_map_gltf.cpp).
#pragma once

#include <doctest/doctest.h>

#include <initializer_list>
#include <string>
#include <utility>

#include "upe/retarget/joint_map.hpp"

namespace upe_test {

inline std::string data_path(const std::string& rel) { return std::string(UPE_TEST_DATA_DIR) + "/" + rel; }

inline std::string mapped(const upe::Skeleton& s, const upe::JointMap& m, const char* anchor) {
  const int j = m[anchor];
  return j < 0 ? std::string("-") : s.names[static_cast<std::size_t>(j)];
}

inline void check_map(const upe::Skeleton& s, std::initializer_list<std::pair<const char*, const char*>> expect,
                      upe::Span<const upe::JointNameOverride> overrides = {}) {
  upe::JointMap m;
  const upe::Status st = upe::map_joints_by_name(s, overrides, m);
  REQUIRE_MESSAGE(st.is_ok(), st.message());
  for (const auto& e : expect) {
    const char* anchor = e.first;  // not a structured binding: CAPTURE's lambda must capture it
    CAPTURE(anchor);
    CHECK(mapped(s, m, anchor) == e.second);
  }
}

}  // namespace upe_test
