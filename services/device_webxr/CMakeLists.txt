# tether-device-webxr: a WebXR headset's controllers (through its browser) as a tracked device.
pkg_check_modules(LIBWEBSOCKETS REQUIRED IMPORTED_TARGET libwebsockets)
pkg_check_modules(LIBSSL REQUIRED IMPORTED_TARGET libssl)
add_library(tether_device_webxr webxr_core.cpp webxr_node.cpp webxr_server.cpp tls_cert.cpp pairing.cpp)
target_link_libraries(tether_device_webxr PUBLIC tether_common PkgConfig::LIBWEBSOCKETS PkgConfig::LIBSSL PkgConfig::LIBCRYPTO)
add_executable(tether-device-webxr main.cpp)
target_link_libraries(tether-device-webxr PRIVATE tether_device_webxr)
