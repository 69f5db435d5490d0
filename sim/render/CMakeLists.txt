# Headless rendering: EGL surfaceless (Mesa) + MuJoCo offscreen; OpenCV for JPEG/PNG.
add_library(tether_render offscreen_renderer.cpp)
target_include_directories(tether_render PUBLIC ${PROJECT_SOURCE_DIR})
target_include_directories(tether_render SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})
target_link_libraries(tether_render PUBLIC mujoco::mujoco ${OpenCV_LIBS} OpenGL::EGL)
