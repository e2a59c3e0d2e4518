# libFuzzer harnesses (clang only): cmake -DCMAKE_CXX_COMPILER=clang++ -DUPE_BUILD_FUZZERS=ON
# Each run first replays its committed corpus (fuzz/corpus/<name>: seeds and any
# input that once crashed), so regressions are caught before new inputs are tried.
foreach(harness fuzz_weights fuzz_bvh fuzz_asf_amc)
  add_executable(${harness} ${harness}.cpp)
  target_link_libraries(${harness} PRIVATE upe::upe)
  upe_internal_target(${harness})
  target_compile_options(${harness} PRIVATE -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all)
  target_link_options(${harness} PRIVATE -fsanitize=fuzzer,address,undefined)
endforeach()
