add_library(tether_servo servo.cpp)
target_link_libraries(tether_servo PUBLIC tether_robot)
