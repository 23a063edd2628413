# The report's controller as a C++ library for `mrv-agent --controller` (copy this file for
# your own controller: one MODULE library per controller, the mrv-swarm headers on its path).
#
#     cmake -S examples/cpp -B build/cpp && cmake --build build/cpp
#     swarm run fig10 --variant cooperation --controller build/cpp/libreport_controller.so
cmake_minimum_required(VERSION 3.16)
project(report_controller LANGUAGES CXX)

# The checkout whose ipc/include has mrv_protocol.h, mrv_controller.h and mrv_controller.hpp
# (of the same build as the mrv-agent that loads the library: it checks the versions).
set(MRV_SWARM_DIR "${CMAKE_CURRENT_SOURCE_DIR}/../.." CACHE PATH "the mrv-swarm checkout")
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

add_library(report_controller MODULE report_controller.cpp)
target_include_directories(report_controller PRIVATE "${MRV_SWARM_DIR}/ipc/include")
target_compile_features(report_controller PRIVATE cxx_std_17)
# No fused multiply-add (it rounds once where the Rust agent rounds twice), and only the C ABI
# exported.
target_compile_options(report_controller PRIVATE -ffp-contract=off)
set_target_properties(report_controller PROPERTIES PREFIX "lib" CXX_VISIBILITY_PRESET hidden)
target_link_libraries(report_controller PRIVATE m)
