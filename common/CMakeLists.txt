# libtether_common: clocks, frames, config, channel table, validation, node runtime, stats.
add_library(tether_common
  channels.cpp
  cli.cpp
  data_dir.cpp
  clock.cpp
  clock_offset.cpp
  host_clocks.cpp
  config.cpp
  fingerprint_lock.cpp
  calibration_record.cpp
  frames.cpp
  node.cpp
  process_spawn.cpp
  runtime.cpp
  stats.cpp
  validate.cpp
  wire_names.cpp
  decode.cpp
  bus_filter.cpp
  transport/lcm_bus.cpp
  transport/udpm_bus.cpp
  transport/inprocess_bus.cpp
  transport/subscription_table.cpp
  hmac_sha256.cpp
  seal.cpp)
target_include_directories(tether_common PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(tether_common PUBLIC
  tether_lcmtypes PkgConfig::LCM Eigen3::Eigen tomlplusplus::tomlplusplus CLI11::CLI11
  nlohmann_json::nlohmann_json Threads::Threads PkgConfig::SODIUM PkgConfig::LIBCRYPTO)
target_compile_definitions(tether_common PRIVATE TETHER_GIT_DESCRIBE="${TETHER_GIT_DESCRIBE}")

# The domain models, each its own library and folder:
#   common/robot/ -> libtether_robot: URDF -> KDL chain, limits, FK, FCL collision shapes and distances
#   common/hand/  -> libtether_hand: the dexterous hand, the human hand it is driven by, glove calibrations
add_subdirectory(robot)
add_subdirectory(hand)
