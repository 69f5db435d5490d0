add_library(tether_operator scripted_operator.cpp device_conventions.cpp rehearsal_operator.cpp)
# tether_calibrate (tools/calibrate): the rehearsal plan the simulated person follows.
target_link_libraries(tether_operator PUBLIC tether_common tether_calibrate)
