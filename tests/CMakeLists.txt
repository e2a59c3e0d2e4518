find_package(doctest REQUIRED)
# tinygltf (tests only, test_fk_gltf.cpp): Debian's libtinygltf-dev header + libtinygltf2d shared library,
# which holds the implementation (so no test TU defines TINYGLTF_IMPLEMENTATION).
# Optional so that cross builds (no target-architecture tinygltf) still test everything else.
find_package(TinyGLTF QUIET)
include(${doctest_DIR}/doctest.cmake)

# One test binary; every tests/test_*.cpp is part of it (one file per area).
file(GLOB upe_test_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
if(NOT TinyGLTF_FOUND)
  message(STATUS "tinygltf not found: the glTF tests (test_*gltf*.cpp) are not built")
  list(FILTER upe_test_sources EXCLUDE REGEX "test_[a-z_]*gltf[a-z_]*\\.cpp$")
endif()
add_executable(upe_tests doctest_main.cpp allocation_counter.cpp ${upe_test_sources})
target_link_libraries(upe_tests PRIVATE upe::upe doctest::doctest)
if(TinyGLTF_FOUND)
  target_link_libraries(upe_tests PRIVATE TinyGLTF::TinyGLTF)
  # For test files that are not glTF tests as a whole but have glTF cases (test_humanoid_map.cpp).
  target_compile_definitions(upe_tests PRIVATE UPE_TESTS_HAVE_GLTF=1)
endif()
target_compile_definitions(upe_tests PRIVATE UPE_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data"
                                             UPE_SHARED_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data")
upe_internal_target(upe_tests)
doctest_discover_tests(upe_tests)

