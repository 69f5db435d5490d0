add_library(tether_clock_service clock_service.cpp clock_node.cpp)
target_link_libraries(tether_clock_service PUBLIC tether_common)
add_executable(tether-clock main.cpp)
target_link_libraries(tether-clock PRIVATE tether_clock_service)
