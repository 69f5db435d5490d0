# tether-device-evdev: evdev joysticks, gamepads and SpaceMice (libevdev) as a rate device.
pkg_check_modules(LIBEVDEV REQUIRED IMPORTED_TARGET libevdev)
add_library(tether_device_evdev device_map.cpp evdev_core.cpp event_source.cpp evdev_node.cpp)
target_link_libraries(tether_device_evdev PUBLIC tether_common PkgConfig::LIBEVDEV)
add_executable(tether-device-evdev main.cpp)
target_link_libraries(tether-device-evdev PRIVATE tether_device_evdev)
