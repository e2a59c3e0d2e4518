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
