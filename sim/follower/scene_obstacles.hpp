#pragma once
// The scene's static obstacles (table, walls) as FCL objects, read from the MuJoCo scene: every
// collidable geom on a body welded to the world that is not part of the robot.
#include <mujoco/mujoco.h>

#include <set>
#include <string>
#include <vector>

#include "common/robot/collision_checker.hpp"

namespace tether {

// Poses are expressed in the frame of body `base_body` (the robot base). d must have had
// mj_forward (or mj_kinematics) run. Throws on a geom type FCL shapes do not cover here (mesh).
std::vector<Obstacle> static_obstacles(const mjModel* m, const mjData* d, const std::string& base_body,
                                       const std::set<std::string>& robot_bodies);

// The same from an MJCF file (loaded, forwarded, read, freed): the servo's ObstacleReader.
std::vector<Obstacle> read_scene_obstacles(const std::string& scene_path, const std::string& base_body,
                                           const std::set<std::string>& robot_bodies);

}  // namespace tether
