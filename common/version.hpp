#pragma once
// The software version every record carries (manifests, checkpoints, calibration records, reports),
// without the command-line parser: a library that stamps a version needs no CLI11 (common/cli.hpp).
namespace tether {

const char* software_version();  // git describe at configure time (common/cli.cpp)

}  // namespace tether
