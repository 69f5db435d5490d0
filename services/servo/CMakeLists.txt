add_library(tether_servo servo.cpp servo_stages.cpp)
target_link_libraries(tether_servo PUBLIC tether_robot)
add_library(tether_servo_node servo_node.cpp)
# The node links no simulator: scene obstacles come through an ObstacleReader; the binary passes
# MuJoCo's (sim/follower/scene_obstacles).
target_link_libraries(tether_servo_node PUBLIC tether_servo)
add_executable(tether-servo main.cpp)
target_link_libraries(tether-servo PRIVATE tether_servo_node tether_follower)
