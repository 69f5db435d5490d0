# tether-planner: OMPL (Debian's libompl-dev 1.5) plans, the project's robot model and collision
# checker validate, a synchronized trapezoid times the path; execution is the servo's joint mode.
# libompl.so alone: it carries its Boost dependencies itself (the config's OMPL_LIBRARIES also lists
# Boost's development .so files, which libompl-dev does not install).
find_package(ompl CONFIG REQUIRED)
find_library(OMPL_LIBRARY NAMES ompl REQUIRED)
add_library(tether_planner motion_planner.cpp trajectory.cpp planner.cpp)
target_include_directories(tether_planner SYSTEM PUBLIC ${OMPL_INCLUDE_DIR})
target_link_libraries(tether_planner PUBLIC tether_robot ${OMPL_LIBRARY})
add_library(tether_planner_node planner_node.cpp)
target_link_libraries(tether_planner_node PUBLIC tether_planner tether_servo_node)
add_executable(tether-planner main.cpp)
target_link_libraries(tether-planner PRIVATE tether_planner_node tether_follower)
