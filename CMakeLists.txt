cmake_minimum_required(VERSION 3.25)
project(tether VERSION 0.1.0 LANGUAGES C CXX)

# One build for the whole stack. Options switch optional parts; everything else is required
# and comes from Debian packages (deploy/packages.txt, installed by deploy/setup.sh).
option(TETHER_WERROR "Treat warnings as errors (CI sets this)" OFF)
option(TETHER_BUILD_JAVA "Build the Java types jar for lcm-spy (needs a JDK)" ON)
option(TETHER_BUILD_TESTS "Build the test suite" ON)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

# ccache (deploy/packages.txt) when present: rebuilds and CI runs on the same machine reuse objects.
find_program(TETHER_CCACHE ccache)
if(TETHER_CCACHE AND NOT CMAKE_CXX_COMPILER_LAUNCHER)
  set(CMAKE_C_COMPILER_LAUNCHER ${TETHER_CCACHE})
  set(CMAKE_CXX_COMPILER_LAUNCHER ${TETHER_CCACHE})
endif()

# Warnings apply to our code only (add_compile_options before any target).
add_compile_options(-Wall -Wextra -Wpedantic)
if(TETHER_WERROR)
  add_compile_options(-Werror)
endif()

find_package(PkgConfig REQUIRED)
pkg_check_modules(LCM REQUIRED IMPORTED_TARGET lcm)   # LCM 1.3.1 ships no CMake config
pkg_check_modules(SODIUM REQUIRED IMPORTED_TARGET libsodium)  # libsodium-dev: bus key generation, constant-time compare
pkg_check_modules(LIBCRYPTO REQUIRED IMPORTED_TARGET libcrypto)  # libssl-dev: the sealed bus's HMAC-SHA-256 (SHA-NI)
find_program(LCM_GEN lcm-gen REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(tomlplusplus REQUIRED)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(Threads REQUIRED)
find_package(orocos_kdl REQUIRED)
find_package(urdfdom REQUIRED)   # its pkg-config file forces -std=c++11; the CMake config does not
find_package(fcl REQUIRED)
find_package(mujoco REQUIRED)    # needs libqhull-dev for its include path
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs ml dnn)
find_package(HDF5 REQUIRED COMPONENTS C)  # libhdf5-dev: tether-dataset writes robomimic-compatible HDF5
find_package(OpenGL REQUIRED COMPONENTS EGL)
find_package(NLopt REQUIRED)    # libnlopt-cxx-dev: the hand retargeter's SLSQP (nlopt.hpp wraps the C API)
add_library(tether_nlopt INTERFACE)
target_link_libraries(tether_nlopt INTERFACE $<IF:$<TARGET_EXISTS:NLopt::nlopt_cxx>,NLopt::nlopt_cxx,NLopt::nlopt>)
find_package(benchmark REQUIRED)  # Google Benchmark (libbenchmark-dev), for tools/bench

include(cmake/TetherLcmTypes.cmake)
tether_lcmtypes(tether_lcmtypes ${CMAKE_CURRENT_SOURCE_DIR}/lcmtypes/tether)

# Software version for manifests and --version: git describe at configure time.
execute_process(COMMAND git describe --always --dirty --tags
                WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}
                OUTPUT_VARIABLE TETHER_GIT_DESCRIBE OUTPUT_STRIP_TRAILING_WHITESPACE
                ERROR_QUIET)
if(NOT TETHER_GIT_DESCRIBE)
  set(TETHER_GIT_DESCRIBE "unknown")
endif()

# Binaries in bin/ and data in share/tether/, in the build tree as in an install (cmake/TetherInstall.cmake).
include(cmake/TetherInstall.cmake)
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
tether_link_build_data()

add_subdirectory(common)
add_subdirectory(sim)
add_subdirectory(services)
add_subdirectory(session)
add_subdirectory(tools)
tether_install()

if(TETHER_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
