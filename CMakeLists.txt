cmake_minimum_required(VERSION 3.21)
project(upe VERSION 0.1.0 DESCRIPTION "Unified pose embeddings runtime" LANGUAGES CXX)

# The library: header-only, an INTERFACE target. Nothing here changes global
# flags; our warning and ISA flags go on our own test/benchmark/example targets.
include(GNUInstallDirs)
find_package(glm REQUIRED)

add_library(upe INTERFACE)
add_library(upe::upe ALIAS upe)
target_include_directories(upe INTERFACE $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                                         $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_compile_features(upe INTERFACE cxx_std_17)
target_link_libraries(upe INTERFACE glm::glm)

option(UPE_BUILD_TESTS "Build upe's tests" ${PROJECT_IS_TOP_LEVEL})
option(UPE_BUILD_BENCHMARKS "Build upe's benchmarks (needs Google Benchmark)" ${PROJECT_IS_TOP_LEVEL})
option(UPE_BUILD_EXAMPLES "Build upe's examples" ${PROJECT_IS_TOP_LEVEL})
option(UPE_BUILD_FUZZERS "Build the libFuzzer harnesses (clang only)" OFF)
option(UPE_FORCE_SCALAR "Build our own targets with the scalar reference kernels" OFF)
set(UPE_ARCH_FLAGS "-march=native" CACHE STRING "ISA flags for our own targets (empty: compiler default)")
set(UPE_SANITIZE "" CACHE STRING "Sanitizers for our own targets, e.g. address,undefined or thread")

# Flags for targets this project builds (never for consumers of upe::upe).
function(upe_internal_target target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wno-sign-conversion -Werror)
  if(UPE_ARCH_FLAGS)
    separate_arguments(arch_flags UNIX_COMMAND "${UPE_ARCH_FLAGS}")
    target_compile_options(${target} PRIVATE ${arch_flags})
  endif()
  if(UPE_FORCE_SCALAR)
    target_compile_definitions(${target} PRIVATE UPE_FORCE_SCALAR=1)
  endif()
  if(UPE_SANITIZE)
    target_compile_options(${target} PRIVATE -fsanitize=${UPE_SANITIZE} -fno-sanitize-recover=all -fno-omit-frame-pointer)
    target_link_options(${target} PRIVATE -fsanitize=${UPE_SANITIZE})
  endif()
endfunction()

if(UPE_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(UPE_BUILD_BENCHMARKS)
  add_subdirectory(benchmarks)
endif()
if(UPE_BUILD_EXAMPLES)
  add_subdirectory(examples)
endif()
if(UPE_BUILD_FUZZERS)
  add_subdirectory(fuzz)
endif()

# Install + export: find_package(upe) gives upe::upe.
include(CMakePackageConfigHelpers)
install(TARGETS upe EXPORT upeTargets)
install(DIRECTORY include/upe DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(EXPORT upeTargets NAMESPACE upe:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/upe)
configure_package_config_file(cmake/upeConfig.cmake.in ${CMAKE_CURRENT_BINARY_DIR}/upeConfig.cmake
                              INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/upe)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/upeConfigVersion.cmake COMPATIBILITY SameMinorVersion
                                 ARCH_INDEPENDENT)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/upeConfig.cmake ${CMAKE_CURRENT_BINARY_DIR}/upeConfigVersion.cmake
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/upe)
