add_library(tether_supervisor deploy_file.cpp supervisor.cpp process_host.cpp supervisor_node.cpp)
target_link_libraries(tether_supervisor PUBLIC tether_common)
add_executable(tether-supervisor main.cpp)
target_link_libraries(tether-supervisor PRIVATE tether_supervisor)
