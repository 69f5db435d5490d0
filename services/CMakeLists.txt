# One folder per process: services/<name>/ holds its node adapter and a thin main.cpp; pure
# cores live beside it or in sim/ (the follower). Binaries are named tether-<name>.
add_subdirectory(follower_sim)
add_subdirectory(authority)
add_subdirectory(mapper)
add_subdirectory(servo)
add_subdirectory(device_sim)
add_subdirectory(feedback)
add_subdirectory(logger)
add_subdirectory(supervisor)
add_subdirectory(policy)
add_subdirectory(device_evdev)
add_subdirectory(leader)
add_subdirectory(retarget)
