# Offline and operator programs, one folder each, one binary each: tether-<tool>.
function(tether_tool name)
  add_executable(tether-${name} ${ARGN})
  target_link_libraries(tether-${name} PRIVATE tether_common)
endfunction()

tether_tool(fingerprints fingerprints/main.cpp)
tether_tool(bus-check bus_check/main.cpp)
tether_tool(keys keys/main.cpp)
tether_tool(spy-tap spy_tap/main.cpp)

# Benchmarks: programs that print figures (and JSON), never timed tests.
add_executable(tether-bench-follower bench/follower_bench.cpp)
target_link_libraries(tether-bench-follower PRIVATE tether_follower tether_render)
target_compile_definitions(tether-bench-follower PRIVATE
  TETHER_FOLLOWER_SIM_BIN="$<TARGET_FILE:tether-follower-sim>")
add_dependencies(tether-bench-follower tether-follower-sim)

# Calibration rehearsal (issue 6): the plan, the capture core and the fit (pure); the node and
# tether-calibrate below, after the session.
add_library(tether_calibrate calibrate/rehearsal_plan.cpp calibrate/rehearsal.cpp calibrate/calibration_fit.cpp)
target_link_libraries(tether_calibrate PUBLIC tether_common)

# The whole loop in one process (lockstep): tether_session, in session/.
add_executable(tether-lockstep lockstep/main.cpp)
target_link_libraries(tether-lockstep PRIVATE tether_session)
tether_tool(episode episode/main.cpp)

# Evidence tools on recorded episodes.
add_library(tether_plot plot/plot.cpp)
target_include_directories(tether_plot PUBLIC ${PROJECT_SOURCE_DIR})
target_include_directories(tether_plot SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})
target_link_libraries(tether_plot PUBLIC ${OpenCV_LIBS})
add_library(tether_latency latency/latency.cpp)
target_link_libraries(tether_latency PUBLIC tether_common)
tether_tool(latency latency/main.cpp)
target_link_libraries(tether-latency PRIVATE tether_latency tether_plot)
add_library(tether_audit audit/audit.cpp)
target_link_libraries(tether_audit PUBLIC tether_common tether_plot)
tether_tool(audit audit/main.cpp)
target_link_libraries(tether-audit PRIVATE tether_audit)
add_library(tether_review review/review.cpp)
target_link_libraries(tether_review PUBLIC tether_common tether_plot tether_authority)
tether_tool(review review/main.cpp)
target_link_libraries(tether-review PRIVATE tether_review)

# Fault drills: scenarios in deploy/faults, lockstep or live against tether-supervisor.
add_library(tether_fault fault/scenario.cpp fault/fault_runner.cpp fault/fault_judge.cpp fault/process_control.cpp fault/run.cpp)
target_link_libraries(tether_fault PUBLIC tether_session tether_feedback tether_supervisor tether_link)
add_executable(tether-fault fault/main.cpp)
target_link_libraries(tether-fault PRIVATE tether_fault)

# Replay tests: reference logs and the field-by-field comparison.
add_library(tether_replay replay/replay_compare.cpp)
target_link_libraries(tether_replay PUBLIC tether_common)
add_executable(tether-replay replay/main.cpp)
target_link_libraries(tether-replay PRIVATE tether_replay tether_session)

# tether-calibrate: the rehearsal on the bus, from a log, or in lockstep with the simulated rig.
add_library(tether_calibrate_node calibrate/calibrate_node.cpp calibrate/step_test.cpp)
target_link_libraries(tether_calibrate_node PUBLIC tether_calibrate tether_latency tether_plot)
add_executable(tether-calibrate calibrate/main.cpp)
target_link_libraries(tether-calibrate PRIVATE tether_calibrate_node tether_session)
add_executable(tether-bench-calibrate bench/calibrate_bench.cpp)
target_link_libraries(tether-bench-calibrate PRIVATE tether_calibrate tether_operator)

# Benchmarks of issue 8 (tools/bench/run-all runs them all and writes bench-results.json).
add_executable(tether-bench-pipeline bench/pipeline_bench.cpp)
target_link_libraries(tether-bench-pipeline PRIVATE tether_common tether_robot tether_plot)
add_dependencies(tether-bench-pipeline tether-follower-sim tether-authority tether-mapper tether-servo tether-device-sim)
add_executable(tether-bench-seal bench/seal_gbench.cpp)
target_link_libraries(tether-bench-seal PRIVATE tether_common benchmark::benchmark)
add_executable(tether-bench-servo-cycle bench/servo_gbench.cpp)
target_link_libraries(tether-bench-servo-cycle PRIVATE tether_servo tether_follower benchmark::benchmark)
add_executable(tether-bench-logger bench/logger_bench.cpp)
target_link_libraries(tether-bench-logger PRIVATE tether_common)
add_dependencies(tether-bench-logger tether-logger)
add_executable(tether-bench-lockstep bench/lockstep_bench.cpp)
target_link_libraries(tether-bench-lockstep PRIVATE tether_session)
add_executable(tether-bench-step bench/step_bench.cpp)
target_link_libraries(tether-bench-step PRIVATE tether_session tether_plot)
add_executable(tether-bench-seal-loop bench/seal_loop_bench.cpp)
target_link_libraries(tether-bench-seal-loop PRIVATE tether_session)
add_executable(tether-bench-cpu bench/cpu_bench.cpp)
target_link_libraries(tether-bench-cpu PRIVATE tether_common tether_latency)
add_dependencies(tether-bench-cpu tether-supervisor tether-episode tether-logger tether-follower-sim tether-authority tether-mapper
                 tether-servo tether-device-sim tether-feedback)

# The learned-policy cycle (issue 7): dataset -> train -> eval; the policy itself is services/policy.
add_library(tether_dataset dataset/episode_frames.cpp dataset/hdf5_io.cpp dataset/dataset.cpp)
target_link_libraries(tether_dataset PUBLIC tether_policy tether_audit hdf5::hdf5)
tether_tool(dataset dataset/main.cpp)
target_link_libraries(tether-dataset PRIVATE tether_dataset)
# LibTorch (CPU) is the learner; torch/torch.h is in train/torch_mlp.cpp only (about 25 s to compile).
find_package(Torch REQUIRED)
add_library(tether_torch_mlp train/torch_mlp.cpp)
target_include_directories(tether_torch_mlp SYSTEM PRIVATE ${TORCH_INCLUDE_DIRS})
target_compile_options(tether_torch_mlp PRIVATE ${TORCH_CXX_FLAGS})
target_link_libraries(tether_torch_mlp PUBLIC tether_policy PRIVATE ${TORCH_LIBRARIES} ${CMAKE_DL_LIBS})
add_library(tether_train train/train.cpp)
target_link_libraries(tether_train PUBLIC tether_dataset tether_plot tether_torch_mlp)
tether_tool(train train/main.cpp)
target_link_libraries(tether-train PRIVATE tether_train)
add_library(tether_eval eval/eval_stats.cpp eval/evaluator.cpp eval/report.cpp)
target_link_libraries(tether_eval PUBLIC tether_dataset tether_session tether_plot)
add_executable(tether-eval eval/main.cpp)
target_link_libraries(tether-eval PRIVATE tether_eval)
add_executable(tether-bench-policy bench/policy_gbench.cpp)
target_link_libraries(tether-bench-policy PRIVATE tether_policy benchmark::benchmark)
target_compile_definitions(tether-bench-policy PRIVATE TETHER_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# tether-viewer (issue 11): a GLFW window with MuJoCo's renderer; the keyboard and mouse as a device.
find_package(PkgConfig REQUIRED)
pkg_check_modules(GLFW3 REQUIRED IMPORTED_TARGET glfw3)
add_library(tether_viewer viewer/viewer_world.cpp viewer/keyboard_device.cpp)
target_link_libraries(tether_viewer PUBLIC tether_mapper tether_authority mujoco::mujoco)
add_executable(tether-viewer viewer/main.cpp)
target_link_libraries(tether-viewer PRIVATE tether_viewer tether_robot PkgConfig::GLFW3 ${OpenCV_LIBS})
target_include_directories(tether-viewer SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})

# Issue 9: the hand retargeter vs joint copy (pose suite x hand sizes, jerk, solve time).
add_executable(tether-bench-retarget bench/retarget_bench.cpp)
target_link_libraries(tether-bench-retarget PRIVATE tether_retarget tether_operator tether_render)
# tether-hand-report: the retargeting error recorded in a log (issue 9).
add_library(tether_hand_report hand_report/hand_report.cpp)
target_link_libraries(tether_hand_report PUBLIC tether_hand tether_plot)
add_executable(tether-hand-report hand_report/main.cpp)
target_link_libraries(tether-hand-report PRIVATE tether_hand_report)

# The two-host rig (deploy/two-host): a time namespace with a fractional offset, and the link
# between the hosts' namespaces with its impairments (the netem this kernel lacks).
add_library(tether_link two_host/link_impairment.cpp two_host/link_control.cpp)
target_include_directories(tether_link PUBLIC ${PROJECT_SOURCE_DIR})
tether_tool(link two_host/link_main.cpp)
target_link_libraries(tether-link PRIVATE tether_link)
tether_tool(timens two_host/timens.cpp)

# Issue 25: planned motion around the pillar, executed in lockstep and judged by MuJoCo.
add_executable(tether-bench-planner bench/planner_bench.cpp)
target_link_libraries(tether-bench-planner PRIVATE tether_session)

# Bring your own robot (issue 26): URDF -> robot folder (import), and what the stack needs of a
# robot, check by check (check). The planner's IK solves the home and the reachability poses.
add_library(tether_robot_tools robot/urdf_import.cpp robot/robot_check.cpp)
target_link_libraries(tether_robot_tools PUBLIC tether_planner tether_servo_node tether_follower)
add_executable(tether-robot robot/main.cpp)
target_link_libraries(tether-robot PRIVATE tether_robot_tools)

# The commissioning ladder (issue 26): gates run by the tools above, as child processes.
add_library(tether_commission commission/ladder.cpp)
target_link_libraries(tether_commission PUBLIC tether_robot)
add_executable(tether-commission commission/main.cpp)
target_link_libraries(tether-commission PRIVATE tether_commission)
add_dependencies(tether-commission tether-lockstep tether-latency tether-fault tether-calibrate tether-robot tether-bench-planner tether-twin
                 tether-dataset tether-audit tether-eval)

# tether-twin (issue 26): the model's follower beside a stand-in for the real arm, in lockstep.
add_executable(tether-twin twin/main.cpp)
target_link_libraries(tether-twin PRIVATE tether_session)
