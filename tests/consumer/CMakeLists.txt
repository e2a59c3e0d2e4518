# A tiny downstream project: builds against upe either through
# find_package(upe) (an installed package) or add_subdirectory (a source tree).
cmake_minimum_required(VERSION 3.21)
project(upe_consumer LANGUAGES CXX)

set(UPE_CONSUMER_MODE "find_package" CACHE STRING "find_package or add_subdirectory")
if(UPE_CONSUMER_MODE STREQUAL "add_subdirectory")
  add_subdirectory(${CMAKE_CURRENT_SOURCE_DIR}/../.. upe)
else()
  find_package(upe 0.1 REQUIRED CONFIG)
endif()

# upe must not impose compile flags on its consumers (its warnings are for its own targets).
get_target_property(upe_leaked_options upe::upe INTERFACE_COMPILE_OPTIONS)
if(upe_leaked_options)
  message(FATAL_ERROR "upe::upe leaks compile options to consumers: ${upe_leaked_options}")
endif()

add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE upe::upe)
