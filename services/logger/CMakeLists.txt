add_library(tether_logger episode_log.cpp logger_node.cpp)
target_link_libraries(tether_logger PUBLIC tether_common)
add_executable(tether-logger main.cpp)
target_link_libraries(tether-logger PRIVATE tether_logger)
