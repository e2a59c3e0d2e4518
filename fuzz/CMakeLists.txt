# libFuzzer harnesses (clang only): cmake -DCMAKE_CXX_COMPILER=clang++ -DUPE_BUILD_FUZZERS=ON
# CI (scripts/test_all.sh) seeds each run with the fixtures in tests/data (fuzz_skeleton: fuzz/seeds/skeleton) and
# replays fuzz/regressions/<name> first, so old crashes are caught before new inputs are tried.
foreach(harness fuzz_weights fuzz_bvh fuzz_asf_amc fuzz_skeleton)
  add_executable(${harness} ${harness}.cpp)
  target_link_libraries(${harness} PRIVATE upe::upe)
  upe_internal_target(${harness})
  target_compile_options(${harness} PRIVATE -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all)
  target_link_options(${harness} PRIVATE -fsanitize=fuzzer,address,undefined)
endforeach()

# fuzz_gltf: the glTF path (tinygltf -> skeleton_from_skin -> map_joints_by_name). tinygltf is Debian's
# libtinygltf-dev (header + shared library, as in tests/CMakeLists.txt); without it the harness is not built.
find_package(TinyGLTF QUIET)
if(TinyGLTF_FOUND)
  add_executable(fuzz_gltf fuzz_gltf.cpp)
  target_link_libraries(fuzz_gltf PRIVATE upe::upe TinyGLTF::TinyGLTF)
  upe_internal_target(fuzz_gltf)
  target_compile_options(fuzz_gltf PRIVATE -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all)
  target_link_options(fuzz_gltf PRIVATE -fsanitize=fuzzer,address,undefined)
else()
  message(STATUS "tinygltf not found: fuzz_gltf is not built")
endif()
