# The MuJoCo follower core (no I/O): command gate, physics, task predicate.
add_library(tether_follower follower.cpp command_gate.cpp scene_obstacles.cpp)
target_link_libraries(tether_follower PUBLIC tether_robot mujoco::mujoco)
